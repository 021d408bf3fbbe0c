"""Point clouds: the ManiSkill-Learn sampling rule, and 1200-point clouds from the mobile Panda's cameras."""

import pytest
import torch

from decoup import config
from decoup.sim.env import make_env
from decoup.sim.pointcloud import MASKED_TOTAL, N_POINTS, PER_MASK, sample_indices


def _masks(b, N, counts, gen):
    """Random disjoint masks with the given point counts."""
    masks = torch.zeros(b, N, len(counts), dtype=torch.bool)
    for i in range(b):
        perm = torch.randperm(N, generator=gen)
        start = 0
        for k, c in enumerate(counts):
            masks[i, perm[start:start + c], k] = True
            start += c
    return masks


def test_sampling_takes_masked_points_first_and_caps_them():
    gen = torch.Generator().manual_seed(0)
    masks = _masks(2, 5000, [30, 400, 2000], gen)
    valid = torch.ones(2, 5000, dtype=torch.bool)
    idx = sample_indices(masks, valid, torch.Generator().manual_seed(1))
    assert idx.shape == (2, N_POINTS)
    picked = torch.gather(masks, 1, idx[..., None].expand(-1, -1, 3))
    counts = picked.sum(dim=1)
    assert (counts[:, 0] == 30).all()  # fewer than PER_MASK in the mask: all of them
    assert (counts[:, 1] >= PER_MASK).all()
    assert (picked.any(dim=2).sum(dim=1) == MASKED_TOTAL).all()  # masked points capped at 800
    assert all(len(set(row.tolist())) == N_POINTS for row in idx)  # no repeats when enough points


def test_sampling_is_deterministic_for_a_generator_and_pads_small_clouds():
    gen = torch.Generator().manual_seed(0)
    masks = _masks(1, 3000, [100, 100, 100], gen)
    valid = torch.ones(1, 3000, dtype=torch.bool)
    a = sample_indices(masks, valid, torch.Generator().manual_seed(5))
    b = sample_indices(masks, valid, torch.Generator().manual_seed(5))
    c = sample_indices(masks, valid, torch.Generator().manual_seed(6))
    assert torch.equal(a, b) and not torch.equal(a, c)
    valid_small = torch.zeros(1, 3000, dtype=torch.bool)
    valid_small[0, :500] = True
    small = sample_indices(masks, valid_small, torch.Generator().manual_seed(5))
    assert small.shape == (1, N_POINTS) and bool(valid_small[0, small[0]].all())
    assert len(set(small[0].tolist())) == 500


@pytest.mark.sim
def test_robot_cameras_give_1200_points_with_handle_mask_when_in_view():
    from mani_skill.envs.sapien_env import BaseEnv

    cfg = config.load(["preset=smoke", "robot.camera.width=64", "robot.camera.height=64"])
    env = make_env(cfg, agent="mobile_panda", obs_mode="pointcloud")
    u = env.unwrapped
    try:
        seen = 0
        for seed in range(4):
            obs, _ = env.reset(seed=seed)
            pc = obs["pointcloud"]
            assert pc["xyz"].shape == (1, N_POINTS, 3) and pc["rgb"].shape == (1, N_POINTS, 3)
            assert pc["mask"].shape == (1, N_POINTS, 3) and pc["mask"].dtype == torch.bool
            assert 0 <= float(pc["rgb"].min()) and float(pc["rgb"].max()) <= 1
            # "In view": some camera pixel shows the target handle (ManiSkill's raw fused cloud).
            raw = BaseEnv.get_obs(u, None, unflattened=True)["pointcloud"]["segmentation"][0, :, 0]
            in_view = int((raw == u.seg_ids["handle"][0]).sum())
            handle = pc["mask"][0, :, 0]
            assert (handle.sum() > 0) == (in_view > 0)
            if in_view:
                seen += 1
                handle_p, _ = u.handle_pose()
                assert float((pc["xyz"][0][handle] - handle_p[0]).norm(dim=1).max()) < 0.2
            assert pc["mask"][0, :, 1].sum() > 0 and pc["mask"][0, :, 2].sum() > 0
            assert bool((pc["mask"][0, :, 1] | ~handle).all())  # the drawer mask includes the handle
        assert seen >= 2
        first, _ = env.reset(seed=0)
        again, _ = env.reset(seed=0)
        assert torch.equal(again["pointcloud"]["xyz"], first["pointcloud"]["xyz"])
    finally:
        env.close()


@pytest.mark.sim
def test_the_robot_drawn_with_its_collision_geometry_hides_what_its_meshes_hide():
    """The body cameras draw the robot with its collision shapes (robot.camera.draw_robot=collision): its own
    points stay in the cloud's robot mask and it occludes the cabinet about as its visual meshes do."""
    from mani_skill.envs.sapien_env import BaseEnv

    counts = {}
    for draw in ("visual", "collision"):
        cfg = config.load(["preset=smoke", "robot.camera.width=64", "robot.camera.height=64",
                           f"robot.camera.draw_robot={draw}"])
        env = make_env(cfg, agent="mobile_panda", obs_mode="pointcloud")
        u = env.unwrapped
        try:
            rows = []
            for seed in range(3):
                obs, _ = env.reset(seed=seed)
                for _ in range(3):
                    obs, *_ = env.step(env.action_space.sample() * 0)
                raw = BaseEnv.get_obs(u, None, unflattened=True)["pointcloud"]["segmentation"][0, :, 0]
                robot = int(torch.isin(raw, u.seg_ids["robot"]).sum())
                drawer = int((raw == u.seg_ids["drawer"][0]).sum() + (raw == u.seg_ids["handle"][0]).sum())
                rows.append((robot, drawer))
                assert obs["pointcloud"]["mask"][0, :, 2].sum() > 0  # the robot is in its own cloud, masked
            counts[draw] = torch.tensor(rows, dtype=torch.float32)
        finally:
            env.close()
    ratio = counts["collision"] / counts["visual"]
    assert bool(((ratio > 0.9) & (ratio < 1.1)).all()), counts
