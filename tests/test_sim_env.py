"""The drawer task with both agents: stepping, the state layout against the simulator, reward stages,
seeding, kinematic helpers and the mobile Panda's rest pose."""

import numpy as np
import pytest
import torch

from decoup import config
from decoup.sim import floating_gripper as fg
from decoup.sim import robots
from decoup.sim.env import make_env
from decoup.sim.state import LAYOUT, ROBOT_LAYOUT


@pytest.fixture(scope="module")
def cfg():
    return config.load(["preset=smoke"])


@pytest.fixture(scope="module")
def gripper_env(cfg):
    env = make_env(cfg)
    yield env
    env.close()


@pytest.fixture(scope="module")
def robot_env(cfg):
    env = make_env(cfg, agent="mobile_panda")
    yield env
    env.close()


def _run_random(env, layout, steps=200):
    obs, _ = env.reset(seed=1)
    assert obs.shape == (1, layout.dim)
    env.action_space.seed(0)
    for t in range(steps):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert torch.isfinite(obs).all() and torch.isfinite(r).all()
        if term.any() or trunc.any():
            break
    return t + 1, trunc


@pytest.mark.sim
def test_floating_gripper_steps_200_and_truncates(gripper_env):
    n, trunc = _run_random(gripper_env, LAYOUT)
    assert n == 200 and bool(trunc[0])


@pytest.mark.sim
def test_mobile_panda_steps_200_and_truncates(robot_env):
    assert robot_env.action_space.shape == (13,)
    n, trunc = _run_random(robot_env, ROBOT_LAYOUT)
    assert n == 200 and bool(trunc[0])


@pytest.mark.sim
def test_state_layout_slices_match_the_simulator(gripper_env):
    env = gripper_env
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(env.action_space.sample())
    u = env.unwrapped
    s = LAYOUT.unpack(obs[0])
    handle_p, _ = u.handle_pose()
    assert torch.allclose(s["handle_pose"][:3], handle_p[0], atol=1e-5)
    assert torch.allclose(s["link_pose"], u.target_link.pose.raw_pose[0], atol=1e-5)
    assert torch.allclose(s["cab_pose"], u.cabinet.pose.raw_pose[0], atol=1e-6)
    assert torch.allclose(s["vq_pos"], u.agent.robot.get_qpos()[0, :6], atol=1e-6)
    assert torch.allclose(s["finger_pos"][:3], u.agent.finger1_link.pose.p[0], atol=1e-6)
    spec_travel = u.episode_targets[0].travel
    assert float(s["travel"]) == pytest.approx(spec_travel, abs=1e-6)
    assert float(s["opening"]) == pytest.approx(float(u.target_link.joint.qpos.reshape(-1)[0]), abs=1e-6)
    # Open the drawer fully: the link and handle land where the "open" slices said.
    qpos = u.cabinet.get_qpos().clone()
    qpos[0, u.target_link.joint.active_index[0]] = spec_travel
    u.cabinet.set_qpos(qpos)
    s_open = LAYOUT.unpack(u.get_obs()[0])
    assert torch.allclose(s_open["link_pose"][:3], s["link_open_pose"][:3], atol=1e-4)
    assert torch.allclose(s_open["handle_pose"][:3], s["handle_open_pose"][:3], atol=1e-4)
    assert LAYOUT.dim == 61 and LAYOUT.object_dim == 37


@pytest.mark.sim
def test_seeded_resets_repeat(gripper_env):
    a, _ = gripper_env.reset(seed=11)
    b, _ = gripper_env.reset(seed=12)
    c, _ = gripper_env.reset(seed=11)
    assert torch.equal(a, c) and not torch.equal(a, b)


@pytest.mark.sim
def test_oracle_reward_rises_stage_by_stage(cfg):
    from decoup.rollout import Rollout
    from decoup.sim import catalog
    from decoup.stages.oracle import StageTrace, stage_rewards_rise

    rollout = Rollout(cfg, catalog.select(cfg.cabinets), None, "ee")
    try:
        res, _ = rollout.episode(0, {}, hooks=[StageTrace()])
    finally:
        rollout.close()
    assert res["success"] and res["length"] < 200
    assert set(res["stages"]) == {0, 1, 2, 3}
    assert np.all(np.diff(res["stages"]) >= -1)  # never falls back from open to reaching
    assert stage_rewards_rise(res)


@pytest.mark.sim
def test_qpos_for_pose_round_trip(gripper_env):
    u = gripper_env.unwrapped
    gripper_env.reset(seed=0)
    R = torch.tensor(fg.ROOT_ROT, dtype=torch.float32)[None]
    yaw = torch.tensor(0.3)
    Rz = torch.tensor([[torch.cos(yaw), -torch.sin(yaw), 0], [torch.sin(yaw), torch.cos(yaw), 0], [0, 0, 1]])
    target_R = Rz[None] @ R
    target_p = torch.tensor([[-1.1, 0.2, 0.6]])
    q = fg.DecoupFloatingGripper.qpos_for_pose(target_p, target_R)
    u.agent.robot.set_qpos(torch.cat([q, torch.full((1, 2), 0.04)], 1))
    p, R_now = u.hand_pose()
    assert torch.allclose(p, target_p, atol=1e-4) and torch.allclose(R_now, target_R, atol=1e-4)


@pytest.mark.sim
def test_commanded_pose_is_where_a_step_takes_the_hand_in_free_space(gripper_env):
    u = gripper_env.unwrapped
    gripper_env.reset(seed=0)  # the hand starts a metre from the cabinet: nothing in reach
    action = torch.tensor([[0.6, -0.4, 0.3, 0.5, -0.2, 0.4, 1.0, 1.0]])
    for _ in range(3):
        q6 = u.agent.robot.get_qpos()[0, :6].numpy()
        gripper_env.step(action)
        p, R = fg.DecoupFloatingGripper.commanded_pose(q6, action[0].numpy(), 1 / u.control_freq)
        p_now, R_now = (x[0].numpy() for x in u.hand_pose())
        assert np.abs(p_now - p).max() < 1e-3 and np.abs(R_now - R).max() < 2e-3


def test_twist_to_joint_velocity_matches_finite_differences():
    q = torch.tensor([[0.1, 0.2, 0.3, 0.4, -0.3, 0.7]])
    v, w = torch.tensor([[0.1, -0.2, 0.05]]), torch.tensor([[0.3, -0.1, 0.2]])
    qd = fg.DecoupFloatingGripper.joint_velocity_for_twist(q, v, w)
    from transforms3d.euler import euler2mat

    R0 = fg.ROOT_ROT
    rot = lambda qq: R0 @ euler2mat(*qq[3:].tolist(), "rxyz")  # noqa: E731  Rx(a) Ry(b) Rz(c)
    dt = 1e-4
    R1, R2 = rot(q[0].double()), rot((q + qd * dt)[0].double())
    W = (R2 @ R1.T - np.eye(3)) / dt
    w_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert np.allclose(w_fd, w[0].numpy(), atol=1e-3)
    assert np.allclose(R0 @ qd[0, :3].numpy(), v[0].numpy(), atol=1e-6)


@pytest.mark.sim
def test_robot_rest_hand_matches_the_floating_gripper_start(robot_env):
    u = robot_env.unwrapped
    robot_env.reset(seed=4)
    p, R = u.hand_pose()
    xy, yaw = u.base_xy[0], float(u.base_yaw[0])
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    want_p = np.r_[xy.numpy(), 0] + Rz @ np.array(fg.HAND_REST_IN_BASE)
    assert np.allclose(p[0].numpy(), want_p, atol=0.01)
    angle = np.arccos(np.clip((np.trace((Rz @ fg.ROOT_ROT).T @ R[0].numpy()) - 1) / 2, -1, 1))
    assert np.degrees(angle) < 2.0


def test_corrected_urdf_references_only_shipped_meshes():
    import re
    from pathlib import Path

    model = robots.model_of(config.load([]))
    text = model.urdf_path().read_text()
    files = re.findall(r'filename="([^"]+)"', text)
    assert files and not any(f.endswith(".dae") for f in files)
    assert all(Path(f).is_file() for f in files)
    assert ".dae" in robots.source_urdf(model.urdf).read_text()  # the reason the correction exists


@pytest.mark.sim
def test_stretched_cabinets_are_drawn_per_episode_and_off_by_default(gripper_env):
    from decoup.sim import catalog

    specs = {s.id: s for s in catalog.select(config.load(["preset=smoke"]).cabinets)}
    gripper_env.reset(seed=3)
    ep = gripper_env.unwrapped.episode_specs[0]
    assert ep == specs[ep.id]  # off: the catalog's own cabinet
    env = make_env(config.load(["preset=smoke", "cabinets.randomize_scale=[1.15,1.3]"]))
    try:
        ratios = []
        for seed in range(3):
            env.reset(seed=seed)
            ep = env.unwrapped.episode_specs[0]
            base = specs[ep.id]
            ratios.append((ep.depth / base.depth, ep.width / base.width, ep.height / base.height))
            assert abs(env.unwrapped.travel[0].item() - ep.drawers[env.unwrapped.target_index[0]].travel) < 1e-6
        assert all(1.0 < r <= 1.3 + 1e-9 for rs in ratios for r in rs[:2]) and len(set(ratios)) == 3
    finally:
        env.close()
