"""The paper's 13-DoF robot: a Panda arm on a mobile base (base x, y, yaw, lift; 7 arm joints; 2 fingers), from
ManiSkill's shipped `mobile_panda_single_arm.urdf`, with three body-mounted RGB-D cameras (ManiSkill1 style).

The shipped URDF points its Panda visual meshes at `.dae` files that are not shipped; `corrected_urdf()` writes
a copy (once, into the cache) whose mesh references are absolute paths to the shipped `.glb`/`.stl` files.

Action (13, normalized to [-1, 1]): velocity targets of base x, y (world, m/s), yaw (rad/s), lift (m/s) and the
7 arm joints (rad/s), scaled to the configured limits; then the two finger position targets.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np
import sapien
import torch
from mani_skill import PACKAGE_ASSET_DIR
from mani_skill.agents.base_agent import BaseAgent
from mani_skill.agents.controllers import PDJointPosControllerConfig, PDJointVelControllerConfig
from mani_skill.agents.registration import register_agent
from mani_skill.sensors.camera import CameraConfig

from decoup.artifacts import tmp_path
from decoup.sim.floating_gripper import FINGER_LIMITS, finger_pad_points, finger_state
from decoup.sim.joints import ARM_JOINTS, BASE_JOINTS, FINGER_JOINTS

SHIPPED_URDF = Path(PACKAGE_ASSET_DIR) / "robots" / "panda" / "mobile_panda_single_arm.urdf"
ROBOT_COLLISION_BIT = 30  # shared with the ground only: the robot does not touch the floor, but does the cabinet

# Rest configuration: lift, then arm. The hand points forward (base +x) with the fingers opening vertically, the
# same orientation as the floating gripper's rest (decoup.sim.floating_gripper.ROOT_ROT). Found by IK on this
# URDF; tests/test_sim_agents.py checks it against the floating gripper's start pose.
REST_LIFT = 0.654
REST_ARM = [1.051, -1.033, -1.59, -2.129, 1.91, 2.851, 0.901]
# PhysX enforces a joint's velocity cap closely, not exactly: the kick of an impact (the hand hitting a handle at
# speed) has passed it for one step by a few per cent. The caps sit 5% inside the configured limits, and the QP
# bounds its commands there too (`control.sync`), so measured joint speeds stay under the limits
# (`tests/test_eval.py` checks max |q̇| < π).
VEL_CAP_MARGIN = 0.95
HAND_REST_IN_BASE = (0.5, -0.3, 0.7)  # where the rest configuration puts the hand, in the base frame

# Three cameras on the mobile base, 1.5 m high, looking forward and down, yawed -40 / 0 / +40 degrees.
CAMERA_HEIGHT, CAMERA_PITCH, CAMERA_YAWS = 1.5, 0.45, (-0.7, 0.0, 0.7)


def cache_dir() -> Path:
    root = Path(os.environ.get("DECOUP_CACHE", Path.home() / ".cache" / "decoup"))
    root.mkdir(parents=True, exist_ok=True)
    return root


def corrected_urdf_text(text: str, base: Path) -> str:
    """Absolute mesh paths; `.dae` visuals replaced by the shipped `.glb` of the same name."""
    def fix(m: re.Match) -> str:
        path = base / m.group(1)
        if path.suffix == ".dae" and path.with_suffix(".glb").exists():
            path = path.with_suffix(".glb")
        return f'filename="{path}"'

    return re.sub(r'filename="([^"]+)"', fix, text)


def cached_text_file(stem: str, suffix: str, text: str) -> Path:
    """`text` in the cache as <stem>.<content hash><suffix>, written once and atomically."""
    out = cache_dir() / f"{stem}.{hashlib.sha256(text.encode()).hexdigest()[:12]}{suffix}"
    if not out.exists():
        tmp = tmp_path(out)
        tmp.write_text(text)
        os.replace(tmp, out)
    return out


def corrected_urdf() -> Path:
    return cached_text_file("mobile_panda_single_arm", ".urdf",
                            corrected_urdf_text(SHIPPED_URDF.read_text(), SHIPPED_URDF.parent))


@register_agent()
class DecoupMobilePanda(BaseAgent):
    uid = "decoup_mobile_panda"
    urdf_path = str(corrected_urdf())
    urdf_config = dict(
        _materials=dict(gripper=dict(static_friction=2.0, dynamic_friction=2.0, restitution=0.0)),
        link=dict(right_panda_leftfinger=dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1),
                  right_panda_rightfinger=dict(material="gripper", patch_radius=0.1, min_patch_radius=0.1)),
    )
    # Each world's subclass sets them from the robot section of the configuration (DrawerEnv._agent_class).
    base_vel_limit: tuple[float, ...]
    arm_vel_limit: float
    camera: dict
    ee_link_name = "right_panda_hand_tcp"

    @property
    def _controller_configs(self):
        base = PDJointVelControllerConfig(BASE_JOINTS, lower=[-v for v in self.base_vel_limit],
                                          upper=list(self.base_vel_limit), damping=2e4, force_limit=1e5,
                                          normalize_action=True)
        arm = PDJointVelControllerConfig(ARM_JOINTS, lower=-self.arm_vel_limit, upper=self.arm_vel_limit,
                                         damping=500.0, force_limit=200.0, normalize_action=True)
        fingers = PDJointPosControllerConfig(FINGER_JOINTS, lower=FINGER_LIMITS[0], upper=FINGER_LIMITS[1],
                                             stiffness=1e3, damping=1e2, force_limit=100, normalize_action=True)
        return dict(pd_joint_vel=dict(base=base, arm=arm, gripper=fingers))

    @property
    def _sensor_configs(self):
        return body_camera_configs(self.camera, self.robot.links_map["mobile_base"])

    def _after_init(self):
        lm = self.robot.links_map
        self.hand = lm["right_panda_hand"]
        self.tcp = lm[self.ee_link_name]
        self.finger1_link = lm["right_panda_leftfinger"]
        self.finger2_link = lm["right_panda_rightfinger"]
        for link in self.robot.links:
            link.set_collision_group_bit(group=2, bit_idx=ROBOT_COLLISION_BIT, bit=1)
        # The joints' physical velocity limits (PhysX maxJointVelocity, default 100): like a real arm's, they hold
        # even when a contact (grasping, pulling) kicks a joint past its drive's target.
        limits = dict(zip(BASE_JOINTS, self.base_vel_limit)) | {j: self.arm_vel_limit for j in ARM_JOINTS}
        for name, v in limits.items():
            for joint in self.robot.joints_map[name]._objs:
                joint.set_max_velocity(float(v) * VEL_CAP_MARGIN)

    def finger_points(self) -> torch.Tensor:
        return finger_pad_points((self.finger1_link, self.finger2_link), self.device)

    def state_parts(self) -> dict[str, torch.Tensor]:
        return dict(robot_qpos=self.robot.get_qpos(), robot_qvel=self.robot.get_qvel(),
                    **finger_state((self.finger1_link, self.finger2_link)))

    def rest_qpos(self, xy: torch.Tensor, yaw: torch.Tensor) -> torch.Tensor:
        b = xy.shape[0]
        arm = torch.tensor([REST_LIFT, *REST_ARM], dtype=torch.float32).expand(b, 8)
        fingers = torch.full((b, 2), 0.04)
        return torch.cat([xy, yaw[:, None], arm, fingers], 1)

    def reset_to_base_pose(self, env_idx, xy: torch.Tensor, yaw: torch.Tensor) -> None:
        q = self.rest_qpos(xy, yaw)
        self.robot.set_qpos(q)
        self.robot.set_qvel(torch.zeros_like(q))
        self.robot.set_pose(sapien.Pose())

    def camera_link_ids(self) -> list[int]:
        return [int(link.per_scene_id[0]) for link in self.robot.links]


def body_camera_configs(camera: dict, mount) -> list[CameraConfig]:
    """The three body cameras, mounted on the mobile base (or, for the floating gripper's vision variant, on a
    kinematic rig standing where that base would be)."""
    cams = []
    for i, yaw in enumerate(CAMERA_YAWS):
        q = (sapien.Pose(q=_quat_z(yaw)) * sapien.Pose(q=_quat_y(CAMERA_PITCH))).q
        cams.append(CameraConfig(
            uid=f"body_camera_{i}", pose=sapien.Pose(p=[-0.1, 0.0, CAMERA_HEIGHT], q=q), width=camera["width"],
            height=camera["height"], fov=np.deg2rad(camera["fov_deg"]), near=0.05, far=5.0, mount=mount,
            shader_pack=camera["shader"]))
    return cams


def _quat_z(a: float) -> list[float]:
    return [float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2))]


def _quat_y(a: float) -> list[float]:
    return [float(np.cos(a / 2)), 0.0, float(np.sin(a / 2)), 0.0]



