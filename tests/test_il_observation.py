"""The point-cloud baselines' egocentric observation: what the robot sees does not change when the robot, the
cabinet and the cloud move together (a rigid motion in the plane), and the base action's frame change is undone
exactly on the way back."""

import math

import torch

from decoup.il.models import FEATURE_DIM, observe, rotate_xy, to_base_action, to_world_action
from decoup.sim.state import ROBOT_LAYOUT
from decoup.vision.pointnet import HANDLE


def scene(xy=(0.0, 0.0), yaw=0.0, b=2, n=50, seed=0):
    """A robot state and a world cloud (the first 5 points are the handle's), moved rigidly by (xy, yaw)."""
    g = torch.Generator().manual_seed(seed)
    s = ROBOT_LAYOUT.slices
    state = torch.zeros(b, ROBOT_LAYOUT.dim)
    q = torch.rand(b, 13, generator=g)
    q[:, :3] = 0.0  # the base at the origin, facing +x, before the motion
    qvel = torch.randn(b, 13, generator=g)
    fingers = torch.rand(b, 2, 3, generator=g)
    pts = torch.cat([torch.rand(b, n, 6, generator=g), torch.zeros(b, n, 3)], -1)
    pts[:, :5, HANDLE] = 1.0
    # the rigid motion: rotate by yaw about z, then translate by xy
    t = torch.tensor([*xy, 0.0])
    ang = torch.full((b,), yaw)
    q[:, :2], q[:, 2] = torch.tensor(xy), yaw
    qvel[:, :2] = rotate_xy(qvel[:, :2], ang)
    state[:, s["robot_qpos"]], state[:, s["robot_qvel"]] = q, qvel
    state[:, s["finger_pos"]] = (rotate_xy(fingers, ang) + t).flatten(1)
    pts[..., :3] = rotate_xy(pts[..., :3], ang) + t
    return pts, state


def test_the_observation_is_the_same_wherever_the_robot_and_the_cabinet_stand():
    pts0, state0 = scene()
    pts1, state1 = scene(xy=(2.5, -1.0), yaw=0.7)
    cloud0, feat0 = observe(pts0, state0)
    cloud1, feat1 = observe(pts1, state1)
    assert feat0.shape == (2, FEATURE_DIM) and cloud0.shape == pts0.shape
    assert torch.allclose(cloud0, cloud1, atol=1e-5) and torch.allclose(feat0, feat1, atol=1e-5)
    assert torch.allclose(cloud0[:, :5, :3].mean(1), torch.zeros(2, 3), atol=1e-6)  # anchored at the handle
    # the world-frame inputs differ, so the equality above is the frame change's doing
    assert not torch.allclose(pts0, pts1, atol=1e-2)


def test_base_actions_turn_into_the_base_frame_and_back():
    _, state = scene(yaw=-0.5)
    world = torch.zeros(2, 13)
    world[:, 0], world[:, 2:] = 0.6, 0.3  # forward-x in the world, some yaw rate, arm and fingers
    base = to_base_action(world, state)
    assert torch.allclose(base[:, :2], 0.6 * torch.tensor([math.cos(0.5), math.sin(0.5)]).expand(2, 2), atol=1e-6)
    assert torch.equal(base[:, 2:], world[:, 2:])
    assert torch.allclose(to_world_action(base, state), world, atol=1e-6)
