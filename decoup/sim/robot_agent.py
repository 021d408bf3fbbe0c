"""The ManiSkill agent of a robot described by a `RobotModel` (decoup/sim/robots.py): base and arm velocity
controllers, finger position targets, three body cameras, the hand frame the skill's hand maps onto."""

from __future__ import annotations

import sapien
import torch
from mani_skill.agents.base_agent import BaseAgent
from mani_skill.agents.controllers import PDJointPosControllerConfig, PDJointVelControllerConfig

from decoup.sim.floating_gripper import FINGER_LIMITS, finger_state
from decoup.sim.robots import ROBOT_COLLISION_BIT, Robot, RobotModel, body_camera_configs, drawn_urdf

HELD_STIFFNESS, HELD_DAMPING = 1e4, 1e3  # joints outside the QP (a head) stay where the rest pose puts them


class DecoupRobot(BaseAgent):
    # Each world's subclass sets these (agent_class, below).
    spec: Robot
    model: RobotModel
    camera: dict

    @property
    def _controller_configs(self):
        m = self.model
        base_lim, arm_lim = list(self.spec.base_vel_limit), self.spec.arm_vel_limit
        base = PDJointVelControllerConfig(list(m.base_joints), lower=[-v for v in base_lim], upper=base_lim,
                                          damping=2e4, force_limit=1e5, normalize_action=True)
        arm = PDJointVelControllerConfig(list(m.arm_joints), lower=-arm_lim, upper=arm_lim,
                                         damping=500.0, force_limit=200.0, normalize_action=True)
        lo, hi = (float(x) for x in m.finger_position(FINGER_LIMITS))
        fingers = PDJointPosControllerConfig(list(m.finger_joints), lower=lo, upper=hi, stiffness=1e3, damping=1e2,
                                             force_limit=100, normalize_action=True)
        return dict(pd_joint_vel=dict(base=base, arm=arm, gripper=fingers))

    @property
    def _sensor_configs(self):
        return body_camera_configs(self.camera, self.robot.links_map[self.model.camera_mount])

    def _after_init(self):
        m = self.model
        lm = self.robot.links_map
        self.hand = lm[m.hand_link]
        self.finger1_link, self.finger2_link = (lm[name] for name in m.finger_links)
        for link in self.robot.links:
            link.set_collision_group_bit(group=2, bit_idx=ROBOT_COLLISION_BIT, bit=1)
        names = [j.name for j in self.robot.active_joints]
        self.qp_index = torch.tensor([names.index(j) for j in m.qp_joints])
        self.finger_index = torch.tensor([names.index(j) for j in m.finger_joints])
        self._offset = torch.as_tensor(m.hand_offset_matrix, dtype=torch.float32)
        # [2, N, 3] points along both finger pads, each in its finger link's frame (the task's grasp test)
        self.pad_points_local = torch.as_tensor(m.pad_points(), dtype=torch.float32)
        # The joints' physical velocity limits (PhysX maxJointVelocity, default 100): like a real arm's, they hold
        # even when a contact (grasping, pulling) kicks a joint past its drive's target.
        for name, cap in zip(m.qp_joints, self.spec.caps):
            for joint in self.robot.joints_map[name]._objs:
                joint.set_max_velocity(float(cap))
        for name, value in m.held_joints:
            for joint in self.robot.joints_map[name]._objs:
                joint.set_drive_properties(HELD_STIFFNESS, HELD_DAMPING)
                joint.set_drive_target(float(value))

    def hand_matrix(self) -> torch.Tensor:
        """[b, 4, 4] world pose of the skill's hand frame on this robot."""
        return self.hand.pose.to_transformation_matrix() @ self._offset.to(self.device)

    def hand_origin_velocity(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World linear velocity of the hand frame's origin and the hand's angular velocity, [b, 3] each."""
        R = self.hand.pose.to_transformation_matrix()[:, :3, :3]
        # PhysX reports a link's linear velocity at its centre of mass.
        arm = (R @ (self.hand.cmass_local_pose.p - self._offset[:3, 3].to(self.device))[..., None])[..., 0]
        return self.hand.linear_velocity - torch.cross(self.hand.angular_velocity, arm, dim=1), \
            self.hand.angular_velocity

    def state_parts(self, finger_pos: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        return dict(robot_qpos=self.robot.get_qpos(), robot_qvel=self.robot.get_qvel(),
                    **finger_state((self.finger1_link, self.finger2_link), finger_pos))

    def qp_qpos(self) -> torch.Tensor:
        """[b, n] positions of the QP's joints (base group, then arm)."""
        return self.robot.get_qpos()[:, self.qp_index]

    def qp_qvel(self) -> torch.Tensor:
        return self.robot.get_qvel()[:, self.qp_index]

    def skill_fingers(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The fingers' positions and velocities as the floating gripper's would be, [b, 2] each."""
        lo, hi = self.model.finger_range
        scale = 0.04 / (hi - lo)
        q, qd = self.robot.get_qpos()[:, self.finger_index], self.robot.get_qvel()[:, self.finger_index]
        return (q - lo) * scale, qd * scale

    def rest_qpos(self, xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
        m = self.model
        b = xy.shape[0]
        names = [j.name for j in self.robot.active_joints]
        q = torch.zeros(b, len(names))
        q[:, names.index(m.base_joints[0])] = xy[:, 0]
        q[:, names.index(m.base_joints[1])] = xy[:, 1]
        q[:, names.index(m.base_joints[2])] = yaw
        for name, value in m.rest + m.held_joints:
            q[:, names.index(name)] = value
        open_fingers = float(m.finger_position(0.04))
        for name in m.finger_joints:
            q[:, names.index(name)] = open_fingers
        return q

    def reset_to_base_pose(self, env_idx, xy: torch.Tensor, yaw: torch.Tensor) -> None:
        q = self.rest_qpos(xy, yaw)
        self.robot.set_qpos(q)
        self.robot.set_qvel(torch.zeros_like(q))
        self.robot.set_pose(sapien.Pose())

    def camera_link_ids(self) -> list[int]:
        return [int(link.per_scene_id[0]) for link in self.robot.links]


def agent_class(robot: Robot):
    """The agent class of one robot in one world (ManiSkill builds agents from a class): DecoupRobot with the
    robot as class attributes."""
    model, camera = robot.model, robot.camera_settings
    fingers = {link: dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1) for link in model.finger_links}
    return type(f"DecoupRobot_{model.name}", (DecoupRobot,), dict(
        uid=model.uid, urdf_path=str(drawn_urdf(model.urdf_path(), camera["draw_robot"])), spec=robot, model=model,
        camera=camera,
        urdf_config=dict(_materials=dict(gripper=dict(static_friction=2.0, dynamic_friction=2.0, restitution=0.0)),
                         link=fingers)))
