"""Run and step keys: what changes a run changes its key; budgets, process counts and unread settings do not."""

import pytest

from decoup import config
from decoup.stages import pipeline
from decoup.stages.train_rl import run_key
from tests.conftest import assert_user_error, run_main


def _train_step():
    return pipeline.Step("train-rl", "train_rl", "policy", pipeline.TRAIN, {"cabinets.split": "train"},
                         unread=pipeline.TRAIN_UNREAD)


def test_the_controller_is_part_of_sac_robots_run_key_only():
    keys = lambda *o: (run_key(config.load(["controller.track=reached", *o])), run_key(config.load(list(o))))  # noqa: E731
    skill, sac_robot = keys(), keys("rl.agent=mobile_panda")  # its demonstrations: the robot tracks the oracle
    assert skill[0] == skill[1] and sac_robot[0] != sac_robot[1]
    step = _train_step()
    assert pipeline.step_key(config.load(["controller.omega1=3"]), step) == pipeline.step_key(config.load([]), step)


def test_a_changed_setting_changes_the_keys():
    plain, noisy = config.load(["preset=quick"]), config.load(["preset=quick", "rl.handle_offset_noise=0.01"])
    assert run_key(plain) != run_key(noisy)
    assert pipeline.step_key(plain, _train_step()) != pipeline.step_key(noisy, _train_step())


def test_budgets_and_process_counts_stay_out_of_the_run_keys_and_training_settings_do_not():
    from decoup.stages import collect, train_il

    def keys(*overrides):
        cfg = config.load(["preset=quick", *overrides])
        return (run_key(cfg), collect.run_key(cfg), train_il.run_key(cfg, "dataset-id"),
                pipeline.step_key(cfg, _train_step()))

    base = keys()
    assert keys("collect.workers=2", "eval.workers=2") == base
    # A training run resumes under a larger budget or another checkpoint interval, and a locked joint only matters
    # to the robot's evaluation.
    same_run = keys("rl.total_steps=12345", "il.steps=7", "il.checkpoint_every=9",
                    "robot.locked_joints=[right_panda_joint2]")
    assert (same_run[0], same_run[2]) == (base[0], base[2])
    # State-based SAC renders nothing, so the camera is no part of its keys; it is of the point-cloud data's.
    camera = keys("robot.camera.width=32")
    assert (camera[0], camera[3]) == (base[0], base[3]) and camera[1] != base[1]
    # SAC learns from what its workers collect: their number is part of the run and of the pipeline's step.
    rl_workers = keys("rl.workers=3")
    assert rl_workers[0] != base[0] and rl_workers[3] != base[3]
    changed = [a != b for a, b in zip(keys("rl.lr=1e-4", "collect.noise=0.2", "il.lr=1e-4"), base)]
    assert changed == [True, True, True, True]
    assert train_il.run_key(config.load(["preset=quick"]), "other-dataset") != base[2]


@pytest.mark.parametrize("override", ["rl.gamma=nan", "rl.tau=inf", "rl.lr=inf", "rl.utd=nan", "eval.open_margin=nan",
                                      "rl.floating_drive=[1e4,inf]", "seed=-1"])
def test_nan_inf_and_negative_seeds_are_refused_with_one_line(override):
    key = override.split("=")[0].replace("[1e4,inf]", "")
    assert_user_error(run_main("config", "show", override), f"bad value for '{key}")
