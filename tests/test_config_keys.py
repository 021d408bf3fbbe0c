"""Run and step keys: an option added later at its neutral value keeps earlier artifacts current."""

from decoup import config
from decoup.stages import pipeline
from decoup.stages.train_rl import run_key


def _train_step():
    return pipeline.Step("train-rl", "train_rl", "policy", pipeline.TRAIN, {"cabinets.split": "train"})


def test_later_keys_at_their_neutral_value_leave_the_keys_as_before_they_existed():
    cfg = config.load(["preset=quick"])
    before = config.to_dict(cfg)
    for dotted in config.LATER_KEYS:  # the configuration as it was before these options were added
        section, key = dotted.split(".")
        del before[section][key]
    assert config.key_dict(cfg) == before
    assert run_key(cfg) == run_key(config.load(["preset=quick", "rl.handle_offset_noise=0"]))


def test_later_keys_change_the_keys_once_they_change_behaviour():
    plain, noisy = config.load(["preset=quick"]), config.load(["preset=quick", "rl.handle_offset_noise=0.01"])
    assert run_key(plain) != run_key(noisy)
    assert pipeline.step_key(plain, _train_step()) != pipeline.step_key(noisy, _train_step())
    assert config.key_dict(noisy)["rl"]["handle_offset_noise"] == 0.01
