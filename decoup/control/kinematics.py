"""The mobile Panda's kinematics in placo: forward kinematics, the hand Jacobian over the 11 base + arm joints,
and the fixed-base IK used by the QP's look-ahead.

placo (pinocchio + urdfdom) wants a URDF without mesh geometry and with effort/velocity on every <limit>; the
yaw joint becomes a revolute one with wide limits so that positions and velocities have the same size (11).
`kinematics_urdf()` writes that copy from the corrected ManiSkill URDF, once, into the cache.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from decoup.sim.joints import ARM_JOINTS, BASE_JOINTS
from decoup.sim.mobile_panda import cached_text_file, corrected_urdf

JOINTS = BASE_JOINTS + ARM_JOINTS  # the 11 joints the QP drives, in the robot's qpos order
HAND = "right_panda_hand"


def kinematics_urdf_text(text: str) -> str:
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.findall("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            lim = joint.find("limit")
            if lim is None:
                lim = ET.SubElement(joint, "limit")
            lim.set("lower", "-1000")
            lim.set("upper", "1000")
        lim = joint.find("limit")
        if lim is not None:
            lim.set("effort", lim.get("effort", "1000"))
            lim.set("velocity", lim.get("velocity", "10"))
    return ET.tostring(root, encoding="unicode")


def kinematics_urdf() -> Path:
    return cached_text_file("mobile_panda_kinematics", ".urdf", kinematics_urdf_text(corrected_urdf().read_text()))


class RobotKinematics:
    """Hand pose and Jacobian of the mobile Panda for joint positions q (11,), world frame = robot root frame."""

    def __init__(self):
        import placo

        self.robot = placo.RobotWrapper(str(kinematics_urdf()), placo.Flags.ignore_collisions)
        self.robot.set_T_world_fbase(np.eye(4))
        self.v_index = [self.robot.get_joint_v_offset(j) for j in JOINTS]
        lo, hi = zip(*(self.robot.get_joint_limits(j) for j in JOINTS))
        self.lower, self.upper = np.array(lo), np.array(hi)
        self._solver = None

    def set_q(self, q: np.ndarray) -> None:
        for name, v in zip(JOINTS, q):
            self.robot.set_joint(name, float(v))
        self.robot.update_kinematics()

    def hand_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        if q is not None:
            self.set_q(q)
        return self.robot.get_T_world_frame(HAND)

    def jacobian(self, q: np.ndarray | None = None) -> np.ndarray:
        """6 x 11 Jacobian of the hand frame's origin: rows (linear, angular) in the world frame."""
        if q is not None:
            self.set_q(q)
        J = self.robot.frame_jacobian(HAND, "local_world_aligned")
        return J[:, self.v_index]

    def fixed_base_ik(self, q: np.ndarray, target: np.ndarray, iters: int = 40, pos_tol: float = 0.01,
                      rot_tol: float = np.deg2rad(5)) -> tuple[bool, np.ndarray]:
        """Can the arm alone (base and lift fixed at q) put the hand at `target` (4x4) within joint limits?

        Damped least squares on the 7 arm joints, clamped to their limits each iteration.
        """
        qq = np.array(q, dtype=float)
        arm = slice(len(BASE_JOINTS), len(JOINTS))
        lo, hi = self.lower[arm], self.upper[arm]
        for _ in range(iters):
            T = self.hand_pose(qq)
            err = np.r_[target[:3, 3] - T[:3, 3], _rot_error(T[:3, :3], target[:3, :3])]
            if np.linalg.norm(err[:3]) < pos_tol and np.linalg.norm(err[3:]) < rot_tol:
                return True, qq
            J = self.jacobian()[:, arm]
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), err)
            qq[arm] = np.clip(qq[arm] + dq, lo, hi)
        return False, qq


def _rot_error(R: np.ndarray, R_target: np.ndarray) -> np.ndarray:
    """Axis-angle vector (world frame) that rotates R onto R_target."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R_target @ R.T).as_rotvec()
