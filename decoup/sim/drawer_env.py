"""`DecoupDrawer-v1`: open the target drawer of a cabinet, ManiSkill1 style (200 steps, 90% opening, dense
staged reward), with the floating gripper or the mobile Panda.

**Randomizations** (per episode on the CPU backend, where the scene is rebuilt every reset; per environment
on the GPU backend):
- the cabinet, drawn from the configured split; the target drawer, drawn among its drawers;
- drawer joint friction U(0.05, 0.15) and damping U(5, 20), as ManiSkill1;
- unless `scale_range` (`cabinets.randomize_scale`) is [1, 1] (off, the default), the cabinet's body stretched
  along depth, width and height by factors drawn from it independently (`CabinetSpec.stretched`; procedural
  cabinets only);
- the robot base 1.6-1.8 m from the cabinet centre at bearing 0.9pi-1.1pi, facing it within +-0.05pi
  (ManiSkill1's placement); the floating gripper starts where the robot's hand rests for that base pose,
  plus small noise. All drawers start closed.

**Success**: the target joint is at >= `open_extent` (0.9) of its travel and the drawer is static
(|v| <= 0.1 m/s, |w| <= 1 rad/s). The episode terminates on success and is truncated at 200 steps.

**Reward** (`dense`): ManiSkill1's `OpenCabinetDrawerEnv.compute_dense_reward` (ManiSkill-Legacy), batched:
the handle is its grasp box, so finger-to-handle distances and the signed distance between the fingers are
exact box distances instead of sampled mesh points. `normalized_dense` maps it affinely to about [0, 1].
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.building.ground import build_ground
from mani_skill.utils.geometry.rotation_conversions import quaternion_multiply, quaternion_to_matrix
from mani_skill.utils.registration import register_env
from mani_skill.utils.structs import Articulation, Link, Pose
from mani_skill.utils.structs.types import SimConfig

from decoup.sim import floating_gripper as fg
from decoup.sim.cabinets import CabinetSpec
from decoup.sim.floating_gripper import HAND_REST_IN_BASE
from decoup.sim.robots import ROBOT_COLLISION_BIT, Robot
from decoup.sim.state import LAYOUT, robot_layout

ENV_ID = "DecoupDrawer-v1"
MAX_EPISODE_STEPS = 200
CABINET_COLLISION_BIT = 29
FRICTION_RANGE = (0.05, 0.15)
DAMPING_RANGE = (5.0, 20.0)
START_NOISE_POS, START_NOISE_ROT = 0.02, 0.05
# ManiSkill1's coefficients.
VEL_COEF, DIST_COEF = 1.5, 0.5
# ManiSkill1's stage bonus by stage (evaluate's "stage": 0 far, 1 at the handle, 2 also open enough, 3 also static):
# -(5 + VEL_COEF + DIST_COEF), then + 0.5, + (VEL_COEF + 2), + 1; one lookup instead of a sum of masks per step.
STAGE_REWARD = (-7.0, -6.5, -3.0, -2.0)
DENSE_MAX = -3.5  # best possible: stage -2 (static after success), terms -1.5
DENSE_MIN = -17.5  # nominal worst: far away (>= 1.5 m), wrong orientation, nothing between the fingers


def _nc(x: torch.Tensor, lo: float, hi) -> torch.Tensor:
    """ManiSkill1's normalize_and_clip_in_interval."""
    return ((x - lo) / (hi - lo)).clamp(0.0, 1.0)


def _rot_angle(Ra: torch.Tensor, Rb: torch.Tensor) -> torch.Tensor:
    """Rotation angle (rad, [0, pi]) between batched rotation matrices [..., 3, 3] (broadcast)."""
    tr = torch.einsum("...ij,...ij->...", Ra, Rb)  # trace(Ra^T Rb)
    return torch.arccos(((tr - 1) / 2).clamp(-1.0, 1.0))


def box_signed_distance(p: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Signed distance of points p [b, n, 3] (box frame) to boxes with half sizes [b, 3]: > 0 inside (trimesh's
    convention, as ManiSkill1 used), < 0 outside."""
    q = p.abs() - half[:, None, :]
    outside = q.clamp(min=0).norm(dim=-1)
    inside = q.max(dim=-1).values.clamp(max=0)
    return -(outside + inside)


@register_env(ENV_ID, max_episode_steps=MAX_EPISODE_STEPS)
class DecoupDrawerEnv(BaseEnv):
    FLOATING = fg.DecoupFloatingGripper.uid  # any other uid is `robot`'s
    SUPPORTED_REWARD_MODES = ("dense", "normalized_dense", "sparse", "none")

    def __init__(self, *args, cabinets: list[CabinetSpec] | None = None, robot_uids="decoup_floating_gripper",
                 open_extent: float = 0.9, reconfiguration_freq=None, num_envs: int = 1,
                 camera: dict, floating_drive: tuple[float, float],
                 robot: Robot | None = None, scale_range: tuple[float, float] = (1.0, 1.0), **kwargs):
        if not cabinets:
            from decoup.sim.catalog import load_catalog

            cat = load_catalog("default")
            cabinets = [cat.specs[i] for i in cat.splits[0]["train"]]
        self.cabinet_specs = list(cabinets)
        self.open_extent = open_extent
        self.camera_cfg = dict(camera)  # the body cameras' settings (robots.camera_settings)
        self.floating_drive = tuple(float(v) for v in floating_drive)
        self.robot = robot
        self.scale_range = tuple(float(v) for v in scale_range)
        self._stage_reward = torch.tensor(STAGE_REWARD)
        self.state_layout = LAYOUT if robot_uids == self.FLOATING else robot_layout(robot.model.dof)
        if reconfiguration_freq is None:
            reconfiguration_freq = 1 if num_envs == 1 else 0  # CPU: a new cabinet every episode
        super().__init__(*args, robot_uids=robot_uids, reconfiguration_freq=reconfiguration_freq,
                         num_envs=num_envs, **kwargs)

    # ---- configuration -----------------------------------------------------------------------------
    @property
    def _default_sim_config(self):
        return SimConfig(spacing=6, sim_freq=100, control_freq=20)

    @property
    def _default_sensor_configs(self):
        # The robot's body cameras come with its agent. The floating gripper sees through the same cameras on a
        # rig standing where the robot's base would (the ee-v variant), only when an observation needs pixels.
        if self.robot_uids != self.FLOATING or self.obs_mode == "state":
            return []
        from decoup.sim.robots import body_camera_configs

        return body_camera_configs(self.camera_cfg, self.camera_rig)

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at(eye=[-2.0, -1.4, 1.8], target=[-0.2, 0.0, 0.5])
        return CameraConfig("render_camera", pose=pose, width=384, height=384, fov=1.0, near=0.01, far=20)

    # ---- scene ------------------------------------------------------------------------------------
    def _agent_class(self):
        """This world's agent: the registered class with this world's settings (drive, limits, cameras) as class
        attributes of a subclass of its own, since ManiSkill builds agents from a class; worlds of both kinds with
        other settings share a process."""
        from decoup.sim.robot_agent import agent_class
        from decoup.sim.robots import drawn_urdf, robot_urdf

        if self.robot_uids == self.FLOATING:
            urdf = drawn_urdf(robot_urdf(fg.SHIPPED_URDF), self.camera_cfg["draw_robot"])
            return type("DecoupFloatingGripperWorld", (fg.DecoupFloatingGripper,),
                        dict(drive=self.floating_drive, urdf_path=str(urdf)))

        return agent_class(self.robot)

    def _load_agent(self, options: dict):
        if not hasattr(self, "_agent_cls"):
            self._agent_cls = self._agent_class()
        pose = fg.DecoupFloatingGripper.root_pose() if self.robot_uids == self.FLOATING else sapien.Pose()
        uid, self.robot_uids = self.robot_uids, self._agent_cls  # ManiSkill builds an agent class given as the uid
        try:
            super()._load_agent(options, pose)
        finally:
            self.robot_uids = uid

    def _load_scene(self, options: dict):
        self.ground = build_ground(self.scene)
        if self.robot_uids == self.FLOATING:
            rig = self.scene.create_actor_builder()
            rig.initial_pose = sapien.Pose()
            self.camera_rig = rig.build_kinematic(name="camera_rig")  # no shapes: carries the body cameras
        self.ground.set_collision_group_bit(group=2, bit_idx=CABINET_COLLISION_BIT, bit=1)
        self.ground.set_collision_group_bit(group=2, bit_idx=ROBOT_COLLISION_BIT, bit=1)
        rng = self._batched_episode_rng
        which = rng.randint(0, len(self.cabinet_specs))
        target_draw = rng.randint(0, 2**31)
        # reset(options=dict(cabinet_index=i, target_drawer=k)) pins the episode (evaluation sweeps).
        if options.get("cabinet_index") is not None:
            which = np.broadcast_to(np.asarray(options["cabinet_index"]), (self.num_envs,))
        if options.get("target_drawer") is not None:
            target_draw = np.broadcast_to(np.asarray(options["target_drawer"]), (self.num_envs,))
        friction = rng.uniform(*FRICTION_RANGE, size=(6,))
        damping = rng.uniform(*DAMPING_RANGE, size=(6,))
        # Drawn last and only when on, so that worlds without it draw what they always drew.
        stretch = rng.uniform(*self.scale_range, size=(3,)) if self.scale_range != (1.0, 1.0) else None
        self._cabinets: list[Articulation] = []
        self.episode_specs = []
        self.target_index: list[int] = []
        self.episode_targets = []
        target_links, self.handle_links = [], []
        for i in range(self.num_envs):
            spec = self.cabinet_specs[int(which[i])]
            if stretch is not None:
                spec = spec.stretched(stretch[i])
            art = spec.build(self.scene, name=f"cabinet-{i}", scene_idxs=[i])
            self.remove_from_state_dict_registry(art)
            for link in art.links:  # no self-collision, no collision with the ground (ManiSkill's convention)
                link.set_collision_group_bit(group=2, bit_idx=CABINET_COLLISION_BIT, bit=1)
            for j, joint in enumerate(art.active_joints):
                joint.set_friction(float(friction[i, j % 6]))
                joint.set_drive_properties(stiffness=0.0, damping=float(damping[i, j % 6]))
            targets = spec.targets()
            k = int(target_draw[i]) % len(targets)
            tgt = targets[k]
            self._cabinets.append(art)
            self.episode_specs.append(spec)
            self.target_index.append(k)
            self.episode_targets.append(tgt)
            target_links.append(art.links_map[tgt.link])
            self.handle_links.append(art.links_map[tgt.handle_link or tgt.link])  # for segmentation masks
        self.cabinet = Articulation.merge(self._cabinets, name="cabinet")
        self.add_to_state_dict_registry(self.cabinet)
        self.target_link = Link.merge(target_links, name="target_link")
        ts = self.episode_targets
        as_t = lambda rows: torch.tensor(rows, dtype=torch.float32, device=self.device)  # noqa: E731
        self.grasp_center = as_t([t.grasp_center for t in ts])  # grasp box in the drawer link frame
        self.grasp_half = as_t([t.grasp_half for t in ts])
        self.travel = as_t([t.travel for t in ts])
        self.q_lower = as_t([t.q_lower for t in ts])
        # ManiSkill1's two grasp frames, in the drawer link frame: columns (hand x, y, z) = (flat x fwd, flat, fwd)
        # with fwd the approach into the cabinet and flat the axis the fingers close along, +-.
        fwd, flat = as_t([t.fwd for t in ts]), as_t([t.flat for t in ts])
        self.grasp_rot = torch.stack([
            torch.stack([torch.cross(s * flat, fwd, dim=1), s * flat, fwd], dim=2) for s in (1.0, -1.0)
        ], dim=1)  # [b, 2, 3, 3]

    # ---- episodes ---------------------------------------------------------------------------------
    def sample_base_pose(self, b: int) -> tuple[torch.Tensor, torch.Tensor]:
        """ManiSkill1's robot placement: base xy [b, 2] and yaw [b]."""
        dist = torch.rand(b) * 0.2 + 1.6
        theta = (torch.rand(b) * 0.2 + 0.9) * torch.pi
        yaw = theta - torch.pi + (torch.rand(b) * 0.1 - 0.05) * torch.pi
        return torch.stack([torch.cos(theta) * dist, torch.sin(theta) * dist], dim=1), yaw

    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        with torch.device(self.device):
            b = len(env_idx)
            self.cabinet.set_pose(Pose.create_from_pq(p=torch.zeros((b, 3))))
            qlimits = self.cabinet.get_qlimits()
            self.cabinet.set_qpos(qlimits[env_idx, :, 0])
            self.cabinet.set_qvel(torch.zeros_like(qlimits[env_idx, :, 0]))
            xy, yaw = self.sample_base_pose(b)
            self.base_xy, self.base_yaw = xy, yaw
            if self.robot_uids == self.FLOATING:
                self._place_floating_gripper(env_idx, xy, yaw)
            else:
                self.agent.reset_to_base_pose(env_idx, xy, yaw)

    def _place_floating_gripper(self, env_idx, xy, yaw):
        b = len(env_idx)
        c, s = torch.cos(yaw), torch.sin(yaw)
        zeros, ones = torch.zeros(b), torch.ones(b)
        Rz = torch.stack([torch.stack([c, -s, zeros], 1), torch.stack([s, c, zeros], 1),
                          torch.stack([zeros, zeros, ones], 1)], 1)
        rest = torch.as_tensor(HAND_REST_IN_BASE, dtype=torch.float32)
        p = torch.cat([xy, torch.zeros(b, 1)], 1) + (Rz @ rest)
        R = Rz @ torch.as_tensor(fg.ROOT_ROT, dtype=torch.float32)
        qpos = fg.DecoupFloatingGripper.qpos_for_pose(p, R)
        qpos[:, :3] += (torch.rand(b, 3) * 2 - 1) * START_NOISE_POS
        qpos[:, 3:] += (torch.rand(b, 3) * 2 - 1) * START_NOISE_ROT
        half = yaw / 2
        rig_q = torch.stack([torch.cos(half), zeros, zeros, torch.sin(half)], 1)
        self.camera_rig.set_pose(Pose.create_from_pq(p=torch.cat([xy, torch.zeros(b, 1)], 1), q=rig_q))
        full = torch.cat([qpos, torch.full((b, 2), 0.04)], 1)
        self.agent.robot.set_qpos(full)
        self.agent.robot.set_qvel(torch.zeros_like(full))
        self.agent.robot.set_pose(fg.DecoupFloatingGripper.root_pose())

    # ---- task quantities ----------------------------------------------------------------------------
    def handle_pose(self) -> tuple[torch.Tensor, torch.Tensor]:
        """World position [b, 3] of the handle's grasp box centre and its rotation [b, 3, 3] (the drawer's)."""
        m = self.target_link.pose.to_transformation_matrix()
        R = m[:, :3, :3]
        return m[:, :3, 3] + (R @ self.grasp_center[..., None])[..., 0], R

    def joint_axis(self) -> torch.Tensor:
        """World direction [b, 3] in which the target drawer opens."""
        return self.target_link.joint.get_global_pose().to_transformation_matrix()[:, :3, 0]

    def _frames(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """(position [b, 3], rotation [b, 3, 3]) of the frames the task reads every step: the target link, the
        agent's hand link and both fingers; and under "axis" the world direction the target drawer opens in. Each
        pose is read once and all rotations come from one batched conversion (per pose, this was most of the
        observation's cost); the values are those of `Pose.to_transformation_matrix`, element for element."""
        link = self.target_link.pose
        poses = dict(link=link, hand=self.agent.hand.pose, finger1=self.agent.finger1_link.pose,
                     finger2=self.agent.finger2_link.pose)
        # The joint's rotation as `Pose.__mul__` computes it (the position, which is not needed, costs more).
        joint_q = quaternion_multiply(link.q, self._joint_in_link_q)
        R = quaternion_to_matrix(torch.cat([*(p.q for p in poses.values()), joint_q])).split(link.q.shape[0])
        out = {k: (p.p, r) for (k, p), r in zip(poses.items(), R)}
        out["axis"] = R[-1][:, :, 0]
        out["link_raw"] = link.raw_pose
        return out

    def hand_pose(self) -> tuple[torch.Tensor, torch.Tensor]:
        m = self.agent.hand_matrix()
        return m[:, :3, 3], m[:, :3, :3]

    def evaluate(self) -> dict:
        opening = self.target_link.joint.qpos.reshape(-1) - self.q_lower  # m, 0 = closed
        qvel = self.target_link.joint.qvel.reshape(-1)
        open_enough = opening >= self.travel * self.open_extent
        link_speed = self.target_link.linear_velocity.norm(dim=1)
        link_turn = self.target_link.angular_velocity.norm(dim=1)
        static = (link_speed <= 0.1) & (link_turn <= 1.0)
        # Finger points in the handle's grasp-box frame. Poses computed here are reused by obs and reward.
        frames = self._frames()
        link_p, handle_R = frames["link"]
        handle_p = link_p + (handle_R @ self.grasp_center[..., None])[..., 0]
        pads = self.agent.pad_points_local.to(self.device)  # [2, n, 3] along each finger's pad, its link's frame
        pts = torch.stack([pads[k] @ R.transpose(1, 2) + p[:, None]
                           for k, (p, R) in enumerate((frames["finger1"], frames["finger2"]))], dim=1)
        local = torch.einsum("bji,bfnj->bfni", handle_R, pts - handle_p[:, None, None, :])
        b = local.shape[0]
        outside = (-box_signed_distance(local.reshape(b, 20, 3), self.grasp_half)).clamp(min=0).reshape(b, 2, 10)
        dist_ee_to_handle = outside.min(dim=-1).values  # [b, 2]: each finger's distance to the handle
        mid = local.mean(dim=1)  # [b, 10, 3] midpoints between the fingers
        dist_ee_mid_to_handle = box_signed_distance(mid, self.grasp_half).max(dim=-1).values
        close = (dist_ee_to_handle.max(dim=1).values <= 0.01) & (dist_ee_mid_to_handle > 0)
        stage = close.long() + (close & open_enough).long() + (close & open_enough & static).long()
        out = dict(success=open_enough & static, open_enough=open_enough, static=static, opening=opening, qvel=qvel,
                    opening_frac=opening / self.travel, dist_ee_to_handle=dist_ee_to_handle,
                    dist_ee_mid_to_handle=dist_ee_mid_to_handle, ee_close_to_handle=close, stage=stage,
                    handle_pos=handle_p, handle_rot=handle_R, joint_axis=frames["axis"],
                    hand_link_rot=frames["hand"][1], link_speed=link_speed, link_turn=link_turn,
                    link_raw_pose=frames["link_raw"], hand_link_pos=frames["hand"][0],
                    finger_pos=torch.cat([frames["finger1"][0], frames["finger2"][0]], 1))
        # What the scripted opener reads (decoup/sim/opener.py): every step, reset and observation evaluates, so
        # this is the state the next action is chosen in.
        self.last_evaluation = out
        return out

    # ---- observations -------------------------------------------------------------------------------
    def state_parts(self, info: dict | None = None) -> dict[str, torch.Tensor]:
        info = info if info is not None else self.evaluate()
        handle_p, axis = info["handle_pos"], info["joint_axis"]
        qpos = info["opening"][:, None]
        to_open = (self.travel[:, None] - qpos) * axis
        link = info["link_raw_pose"]
        hq = link[:, 3:]
        parts = dict(
            cab_pose=self.cabinet.pose.raw_pose,
            link_pose=link,
            link_open_pose=torch.cat([link[:, :3] + to_open, link[:, 3:]], 1),
            handle_pose=torch.cat([handle_p, hq], 1),
            handle_open_pose=torch.cat([handle_p + to_open, hq], 1),
            travel=self.travel[:, None],
            opening=qpos,
        )
        parts.update(self.agent.state_parts(info["finger_pos"]))
        return parts

    def get_obs(self, info: dict | None = None, unflattened: bool = False):
        obs = super().get_obs(info, unflattened)
        if self.obs_mode == "pointcloud":
            obs["pointcloud"] = self.sample_pointcloud(obs["pointcloud"])
        return obs

    def sample_pointcloud(self, pcd: dict) -> dict:
        from decoup.sim.pointcloud import fuse_and_sample

        # Deterministic per (episode seed, step): the same episode gives the same clouds.
        gen = torch.Generator(device=self.device)
        gen.manual_seed(int(self._episode_seed[0]) * 1000 + int(self.elapsed_steps[0]))
        return fuse_and_sample(pcd, self.seg_ids["handle"], self.seg_ids["drawer"], self.seg_ids["robot"],
                               self.seg_ids["ground"], gen)

    def _after_reconfigure(self, options):
        dev = self.device
        self.seg_ids = dict(
            handle=torch.tensor([int(h.per_scene_id[0]) for h in self.handle_links], device=dev),
            drawer=self.target_link.per_scene_id.to(dev),
            robot=torch.tensor(sorted({int(i) for link in self.agent.robot.links for i in link.per_scene_id}),
                               device=dev),
            ground=torch.tensor([int(i) for i in self.ground.per_scene_id], device=dev))
        # The target joint's frame in its drawer link's: fixed, since a prismatic joint does not turn its link.
        self._joint_in_link_q = self.target_link.joint.pose_in_child.q

    def _get_obs_agent(self):
        return dict()

    def _get_obs_extra(self, info: dict):
        return dict(state=self.state_layout.pack(self.state_parts(info)))

    # ---- reward -------------------------------------------------------------------------------------
    def compute_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        hand_R, handle_R = info["hand_link_rot"], info["handle_rot"]
        targets = handle_R[:, None] @ self.grasp_rot  # [b, 2, 3, 3]: the two grasps, one finger order each
        angle = _rot_angle(hand_R[:, None], targets).min(dim=1).values
        gripper_angle_err = angle / torch.pi / torch.pi  # ManiSkill1: angle_distance() / pi, itself angle / pi
        close, open_enough = info["ee_close_to_handle"], info["open_enough"]

        reward = (-3.0 * gripper_angle_err - 2.0 * info["dist_ee_to_handle"].mean(dim=1)
                  + _nc(info["dist_ee_mid_to_handle"], -0.01, 4e-3) - 1.0 - (DIST_COEF + VEL_COEF))
        vel_reward = _nc(info["qvel"], -0.1, 0.5) * VEL_COEF
        dist_reward = _nc(info["opening"], 0.0, self.travel * self.open_extent) * DIST_COEF
        link_vel_pen = -(info["link_speed"] + 0.5 * info["link_turn"])
        reward = reward + torch.where(close, dist_reward + torch.where(open_enough, link_vel_pen, vel_reward), 0.0)
        return reward + self._stage_reward.to(reward.device)[info["stage"]]

    @contextlib.contextmanager
    def rewardless(self):
        """Steps inside compute no reward (they return zeros): a look-ahead that only asks where the hand goes."""
        mode, self._reward_mode = self._reward_mode, "none"
        try:
            yield
        finally:
            self._reward_mode = mode

    def compute_normalized_dense_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return (self.compute_dense_reward(obs, action, info) - DENSE_MIN) / (DENSE_MAX - DENSE_MIN)
