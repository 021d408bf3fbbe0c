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


def test_the_look_ahead_runs_every_nth_step_and_its_answer_holds_between(monkeypatch):
    from decoup.control.sync import RobotTracker
    from decoup.rollout import Rollout

    calls = []
    original = RobotTracker.look_ahead
    monkeypatch.setattr(RobotTracker, "look_ahead", lambda self, q: calls.append(1) or original(self, q))
    cfg = config.load(["preset=smoke", "controller.lookahead_every=4", "sim.max_episode_steps=10"])
    rollout = Rollout(cfg, catalog.select(cfg.cabinets), None, "robot", obs_mode="state")
    try:
        res, _ = rollout.episode(3, dict(reconfigure=True, cabinet_index=0))
        log = rollout.tracker.log
    finally:
        rollout.close()
    assert res["length"] == 10 and len(calls) == 3  # steps 0, 4 and 8
    assert len(log.z) == 10 and log.z[1:4] == [log.z[0]] * 3 and log.z[5:8] == [log.z[4]] * 3
