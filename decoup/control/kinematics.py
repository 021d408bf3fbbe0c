"""A robot's kinematics in placo: forward kinematics of the skill's hand frame, its Jacobian over the QP's joints
(the base group, then the arm) and the fixed-base IK used by the QP's look-ahead. The robot is a `RobotModel`
(decoup/sim/robots.py); placo loads its geometry-free URDF (`robots.kinematics_urdf`)."""

from __future__ import annotations

import numpy as np

from decoup.sim.robots import RobotModel, kinematics_urdf


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class RobotKinematics:
    """Hand pose and Jacobian for joint positions q (the QP's joints), world frame = robot root frame."""

    def __init__(self, model: RobotModel):
        import placo

        self.model = model
        self.joints = list(model.qp_joints)
        self.n_base = len(model.base_joints)
        self.robot = placo.RobotWrapper(str(kinematics_urdf(model)), placo.Flags.ignore_collisions)
        self.robot.set_T_world_fbase(np.eye(4))
        for name, value in model.held_joints:
            self.robot.set_joint(name, float(value))
        self.v_index = [self.robot.get_joint_v_offset(j) for j in self.joints]
        lo, hi = zip(*(self.robot.get_joint_limits(j) for j in self.joints))
        self.lower, self.upper = np.array(lo), np.array(hi)
        self.offset = model.hand_offset_matrix
        self._solver = None

    def set_q(self, q: np.ndarray) -> None:
        for name, v in zip(self.joints, q):
            self.robot.set_joint(name, float(v))
        self.robot.update_kinematics()

    def hand_pose(self, q: np.ndarray | None = None) -> np.ndarray:
        if q is not None:
            self.set_q(q)
        return self.robot.get_T_world_frame(self.model.hand_link) @ self.offset

    def jacobian(self, q: np.ndarray | None = None) -> np.ndarray:
        """6 x n Jacobian of the hand frame's origin: rows (linear, angular) in the world frame."""
        if q is not None:
            self.set_q(q)
        J = self.robot.frame_jacobian(self.model.hand_link, "local_world_aligned")[:, self.v_index]
        R = self.robot.get_T_world_frame(self.model.hand_link)[:3, :3]
        lever = R @ self.offset[:3, 3]  # the frame's origin off the link's: v = v_link + w x lever
        return np.r_[J[:3] - _skew(lever) @ J[3:], J[3:]]

    def fixed_base_ik(self, q: np.ndarray, target: np.ndarray, iters: int = 40, pos_tol: float = 0.01,
                      rot_tol: float = np.deg2rad(5), movable: slice | None = None) -> tuple[bool, np.ndarray]:
        """Can the arm alone (base and lift fixed at q) put the hand at `target` (4x4) within joint limits?

        Damped least squares on the arm joints (or `movable`), clamped to their limits each iteration.
        """
        qq = np.array(q, dtype=float)
        arm = movable or slice(self.n_base, len(self.joints))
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
