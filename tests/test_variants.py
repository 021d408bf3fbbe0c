"""The variant registry: every variant's name is what `identify` finds from what its evaluation ran, and the
pipeline's eval settings for it select that same variant."""

from types import SimpleNamespace

import pytest

from decoup import config, variants
from decoup.stages.evaluate import variant_name


@pytest.mark.parametrize("name", variants.VARIANTS)
def test_every_variant_is_identified_from_what_it_runs(name):
    v = variants.get(name)
    trained = config.load([f"{k}={val}" for k, val in v.training]).rl  # the recipe with the variant's settings
    assert variants.identify(v.body, v.state, v.policy, v.algo, variants.training_of(trained)) is v
    cfg = config.load([f"{k}={val}" for k, val in v.eval_overrides().items()])
    policy_agent = cfg.robot.name if v.policy == variants.SAC_ROBOT else "floating_gripper"
    pol = SimpleNamespace(algo=v.algo, rl=dict(trained)) if v.algo else SimpleNamespace(rl=dict(trained))
    assert variant_name(cfg, policy_agent, pol) == name


def test_sac_robot_is_told_apart_by_its_demonstrations():
    sac = lambda n: variants.identify("robot", "truth", variants.SAC_ROBOT, training={"rl.demo_episodes": n})  # noqa: E731
    assert sac(0).name == "sac-robot"  # the paper's pure SAC
    assert sac(100).name == sac(7).name == "sac-robot+demos"
    assert set(variants.SAC_ROBOT_VARIANTS) == {"sac-robot", "sac-robot+demos"}


def test_the_derived_lists_agree_with_the_records():
    assert set(variants.TRACKED) == {"robot-s", "robot-v"}
    assert set(variants.VISION_VARIANTS) == {"ee-v", "robot-v"}
    assert set(variants.IL_VARIANTS) == {"bc-robot", "bcq-robot"}
    assert set(variants.ON_ROBOT) == set(variants.VARIANTS) - {"ee-s", "ee-v"}
    assert variants.get("robot-v").consumes == ("policy", "vision")
    with pytest.raises(KeyError):
        variants.identify("ee", "vision", variants.SAC_ROBOT)
