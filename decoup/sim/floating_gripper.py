"""The paper's disembodied manipulator: ManiSkill's floating Panda gripper with velocity-controlled virtual joints.

Action (8, normalized to [-1, 1]): velocity targets of the 3 prismatic + 3 revolute virtual joints (scaled to
`MAX_LIN_VEL` m/s and `MAX_ANG_VEL` rad/s), then the two finger position targets (scaled to [-0.01, 0.04] m).

The articulation's root sits at the world origin, rotated by `ROOT_ROT` so that zero virtual joints put the hand
in the robot's forward "rest" orientation (approach along world +x, fingers opening along world z). Episodes thus
start near zero Euler angles, far from the gimbal lock of the x-y-z revolute chain, and the virtual joint
positions are a fixed rotation of world coordinates.
"""

from __future__ import annotations

import numpy as np
import sapien
import torch
from mani_skill.agents.controllers import PDJointPosControllerConfig, PDJointVelControllerConfig
from mani_skill.agents.registration import register_agent
from mani_skill.agents.robots.floating_panda_gripper import FloatingPandaGripper
from scipy.spatial.transform import Rotation

SHIPPED_URDF = "robots/panda/panda_v2_gripper.urdf"  # ManiSkill's, under its assets (FloatingPandaGripper's)
MAX_LIN_VEL = 0.5  # m/s
MAX_ANG_VEL = 1.0  # rad/s
JOINT_VEL_SCALE = np.array([MAX_LIN_VEL] * 3 + [MAX_ANG_VEL] * 3)  # normalized action -> virtual joint velocity
# The virtual joints' velocity drive (`rl.floating_drive`): damping (N s/m, N m s/rad), force limit (N, N m); the
# task sets `drive` per world. Under a soft drive ([1e3, 200]) the closing fingers push the hand a few mm, which an
# arm-held hand does not allow; the skill trains on a stiff one by default.
FINGER_LIMITS = (-0.01, 0.04)  # m; below zero squeezes thin handles

# Columns: hand x, y, z in world. Hand z (approach) = world x, hand y (finger axis) = world z.
ROOT_ROT = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
# Where the floating gripper starts, in the frame of the robot base it stands in for (ManiSkill1's placement puts
# that base 1.6-1.8 m from the cabinet): each robot's rest pose puts its hand here (conf/robot/*.yaml).
HAND_REST_IN_BASE = (0.5, -0.3, 0.7)
# Finger pad inner surface sample points, in each finger link's frame (ManiSkill1's ee coords: 10 per finger).
FINGER_PAD_POINTS = np.stack([np.zeros(10), np.zeros(10), np.linspace(0.036, 0.054, 10)], axis=1)


def finger_state(links, finger_pos: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """finger_pos and finger_vel slices of the state layouts: both fingers' world positions (read here unless the
    step's success test has read them: `finger_pos` [b, 6]) and velocities."""
    if finger_pos is None:
        finger_pos = torch.cat([link.pose.p for link in links], 1)
    return dict(finger_pos=finger_pos, finger_vel=torch.cat([link.linear_velocity for link in links], 1))


def rot_to_quat_wxyz(R: np.ndarray) -> list[float]:
    from transforms3d.quaternions import mat2quat

    return [float(x) for x in mat2quat(R)]


@register_agent()
class DecoupFloatingGripper(FloatingPandaGripper):
    uid = "decoup_floating_gripper"
    drive: tuple[float, float]  # each world's subclass sets it (DrawerEnv._agent_class)

    @property
    def _controller_configs(self):
        root = PDJointVelControllerConfig(
            self.root_joint_names,
            lower=[-MAX_LIN_VEL] * 3 + [-MAX_ANG_VEL] * 3,
            upper=[MAX_LIN_VEL] * 3 + [MAX_ANG_VEL] * 3,
            damping=self.drive[0], force_limit=self.drive[1], normalize_action=True)
        fingers = PDJointPosControllerConfig(
            self.gripper_joint_names, lower=FINGER_LIMITS[0], upper=FINGER_LIMITS[1],
            stiffness=self.gripper_stiffness, damping=self.gripper_damping, force_limit=self.gripper_force_limit,
            normalize_action=True)
        return dict(pd_joint_vel=dict(root=root, gripper=fingers))

    def _after_init(self):
        super()._after_init()
        self.hand = self.robot.links_map["panda_hand"]
        # [2, 10, 3] points along both finger pads, each in its finger link's frame (the task's grasp test)
        self.pad_points_local = torch.as_tensor(np.stack([FINGER_PAD_POINTS] * 2), dtype=torch.float32)

    def hand_matrix(self) -> torch.Tensor:
        """[b, 4, 4] world pose of the hand (panda_hand)."""
        return self.hand.pose.to_transformation_matrix()

    def state_parts(self, finger_pos: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """s_ee of the state layout: virtual joints, finger world positions and velocities."""
        qpos, qvel = self.robot.get_qpos(), self.robot.get_qvel()
        return dict(vq_pos=qpos[:, :6], vq_vel=qvel[:, :6],
                    **finger_state((self.finger1_link, self.finger2_link), finger_pos))

    @staticmethod
    def qpos_for_pose(p_world: torch.Tensor, R_world: torch.Tensor) -> torch.Tensor:
        """Virtual joint positions [b, 6] that put the hand at world pose (p [b,3], R [b,3,3])."""
        R0 = torch.as_tensor(ROOT_ROT, dtype=p_world.dtype, device=p_world.device)
        p = p_world @ R0  # R0^T p, batched
        R = R0.T @ R_world  # = Rx(a) Ry(b) Rz(c)
        b = torch.asin(R[:, 0, 2].clamp(-1, 1))
        a = torch.atan2(-R[:, 1, 2], R[:, 2, 2])
        c = torch.atan2(-R[:, 0, 1], R[:, 0, 0])
        return torch.cat([p, torch.stack([a, b, c], dim=1)], dim=1)

    @staticmethod
    def commanded_pose(q6: np.ndarray, action: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """World pose (p [3], R [3, 3]) the hand is driven to in one control step of dt from virtual joint positions
        q6 [6] under `action` (the env action, first six entries): where the hand goes unless a contact stops it."""
        q = np.asarray(q6, dtype=float) + np.clip(np.asarray(action[:6], dtype=float), -1, 1) * JOINT_VEL_SCALE * dt
        return ROOT_ROT @ q[:3], ROOT_ROT @ Rotation.from_euler("XYZ", q[3:]).as_matrix()  # Rx(a) Ry(b) Rz(c)

    @staticmethod
    def joint_velocity_for_twist(qpos: torch.Tensor, v_world: torch.Tensor, w_world: torch.Tensor) -> torch.Tensor:
        """Virtual joint velocities [b, 6] that move the hand origin at v_world and rotate it at w_world.

        Prismatic joints act along the root axes; the revolute chain Rx(a) Ry(b) Rz(c) has angular velocity
        a' e_x + b' Rx(a) e_y + c' Rx(a) Ry(b) e_z in the root frame, which is inverted here (singular only
        at b = +-pi/2, a quarter turn from the rest orientation).
        """
        R0 = torch.as_tensor(ROOT_ROT, dtype=v_world.dtype, device=v_world.device)
        v_r, w_r = v_world @ R0, w_world @ R0
        a, b = qpos[:, 3], qpos[:, 4]
        ca, sa, cb, sb = torch.cos(a), torch.sin(a), torch.cos(b), torch.sin(b)
        zeros, ones = torch.zeros_like(a), torch.ones_like(a)
        ex = torch.stack([ones, zeros, zeros], 1)
        ey = torch.stack([zeros, ca, sa], 1)  # Rx(a) e_y
        ez = torch.stack([sb, -sa * cb, ca * cb], 1)  # Rx(a) Ry(b) e_z
        J = torch.stack([ex, ey, ez], dim=2)
        rates = torch.linalg.solve(J, w_r[..., None])[..., 0]
        return torch.cat([v_r, rates], 1)

    @staticmethod
    def normalize_action(joint_vel: torch.Tensor, finger: torch.Tensor) -> torch.Tensor:
        """The env action [b, 8] for joint velocities [b, 6] (clipped to the limits) and finger targets [b, 1|2]."""
        scale = torch.as_tensor(JOINT_VEL_SCALE, dtype=joint_vel.dtype, device=joint_vel.device)
        lo, hi = FINGER_LIMITS
        f = (2 * (finger - lo) / (hi - lo) - 1).expand(joint_vel.shape[0], 2)
        return torch.cat([(joint_vel / scale).clamp(-1, 1), f.clamp(-1, 1)], 1)

    @staticmethod
    def root_pose() -> sapien.Pose:
        return sapien.Pose(p=[0, 0, 0], q=rot_to_quat_wxyz(ROOT_ROT))
