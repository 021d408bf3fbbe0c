"""The rollout layer: every stage that moves the robot obeys the `controller` section."""

import numpy as np
import pytest
import torch

from decoup import config
from decoup.sim import catalog

pytestmark = pytest.mark.sim

OMEGAS = ["controller.omega1=20", "controller.omega1=0.5"]  # the default, and the joints' weights nearly level


def _collect_frames(tmp_path, override):
    """The robot's state vector in every frame of one collected episode (collect's own ShardMaker)."""
    from decoup.stages.collect import ShardMaker
    from decoup.viz.mcap_io import read_frames

    cfg = config.load(["preset=smoke", "collect.noise=0", "collect.max_steps=25", "collect.demos=true", override])
    maker = ShardMaker(cfg, tmp_path)
    try:
        path = tmp_path / f"{override}.mcap"
        maker.write(path, [0])
    finally:
        maker.close()
    return np.stack([fr["action"]["action"] for fr in read_frames(path)])


def test_collect_moves_the_robot_as_the_controller_section_says(tmp_path):
    default, level = (_collect_frames(tmp_path, o) for o in OMEGAS)
    assert default.shape == level.shape and default.shape[1] == 13
    assert np.abs(default - level).max() > 0.05  # another weighting of base and arm: other joint velocities
    again = _collect_frames(tmp_path, OMEGAS[0])
    np.testing.assert_array_equal(again, default)  # and nothing else differs between the runs


def _demo_actions(override):
    from decoup.rl import demos
    from decoup.rl.torchrl_env import DrawerEnv

    cfg = config.load(["preset=smoke", "rl.agent=mobile_panda", override])
    specs = catalog.select(cfg.cabinets)
    env = DrawerEnv(cfg, agent="mobile_panda", cabinets=specs, num_envs=1)
    try:
        td = demos.record_robot(env, specs, episodes=1, seed=5, max_steps=25)
    finally:
        env.close()
    return td["action"]


def test_sac_robots_demonstrations_move_the_robot_as_the_controller_section_says():
    default, level = (_demo_actions(o) for o in OMEGAS)
    assert default.shape == level.shape
    assert float((default - level).abs().max()) > 0.05
    assert torch.equal(_demo_actions(OMEGAS[0]), default)
