"""The variant registry: every variant's name is what `identify` finds from what its evaluation ran, and the
pipeline's eval settings for it select that same variant."""

import pytest

from decoup import config, variants
from decoup.stages.evaluate import variant_name


@pytest.mark.parametrize("name", variants.VARIANTS)
def test_every_variant_is_identified_from_what_it_runs(name):
    v = variants.get(name)
    assert variants.identify(v.body, v.state, v.policy, v.algo) is v
    cfg = config.load([f"{k}={val}" for k, val in v.eval_overrides().items()])
    policy_agent = cfg.robot.name if v.policy == variants.SAC_ROBOT else "floating_gripper"
    assert variant_name(cfg, policy_agent, v.algo or None) == name


def test_the_derived_lists_agree_with_the_records():
    assert set(variants.TRACKED) == {"robot-s", "robot-v"}
    assert set(variants.VISION_VARIANTS) == {"ee-v", "robot-v"}
    assert set(variants.IL_VARIANTS) == {"bc-robot", "bcq-robot"}
    assert set(variants.ON_ROBOT) == set(variants.VARIANTS) - {"ee-s", "ee-v"}
    assert variants.get("robot-v").consumes == ("policy", "vision")
    with pytest.raises(KeyError):
        variants.identify("ee", "vision", variants.SAC_ROBOT)
