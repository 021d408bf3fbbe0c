"""Honest measurement: training stages refuse val and test cabinets, eval refuses cabinets its models trained on,
reset seeds never meet across purposes, and preset=paper is the paper's recipe. All fail before any simulation."""


import pytest
from omegaconf import OmegaConf

from decoup import config, seeds
from decoup.artifacts import ArtifactStore, write_manifest
from decoup.errors import UserError
from decoup.sim import catalog
from decoup.stages import collect
from decoup.stages.evaluate import check_unseen
from tests.conftest import assert_user_error, run_main

SPLIT = catalog.load_catalog("default").splits


def _dataset(store, split: str) -> str:
    """A dataset artifact's manifest as `decoup collect --split <split>` writes it
    (no shards: the check comes first)."""
    cfg = config.load(["preset=smoke", f"cabinets.split={split}"])
    with store.write(collect.KIND, schema_version=collect.SCHEMA_VERSION, config=config.to_dict(cfg)) as w:
        w.extra.update(split=split, cabinets=[s.id for s in catalog.select(cfg.cabinets)])
    return w.run_id


def _policy(store, trained_on: list[str]) -> str:
    with store.write("policy", schema_version=1, config=config.to_dict(config.load(["preset=smoke"]))) as w:
        w.extra.update(agent="floating_gripper", trained_on=trained_on)
    return w.run_id


@pytest.mark.parametrize("split", ["test", "all"])
def test_train_rl_refuses_held_out_cabinets(tmp_path, split):
    assert_user_error(run_main("train-rl", "preset=smoke", f"cabinets.split={split}", f"outputs_dir={tmp_path}"),
                      "train-rl would train on", "--split train")
    assert not (tmp_path / "train-rl").exists()


def test_train_rl_refuses_an_explicit_test_cabinet(tmp_path):
    test_id = SPLIT[0]["test"][0]
    assert_user_error(run_main("train-rl", "preset=smoke", f"cabinets.ids=[{SPLIT[0]['train'][0]},{test_id}]",
                               f"outputs_dir={tmp_path}"), f"test cabinet '{test_id}'")


@pytest.mark.parametrize("split", ["test", "val"])
@pytest.mark.parametrize("stage,key", [("train-vision", "vision.dataset"), ("train-il", "il.dataset")])
def test_learning_stages_refuse_a_dataset_of_held_out_cabinets(tmp_path, stage, key, split):
    ds = _dataset(ArtifactStore(tmp_path), split)
    line = assert_user_error(run_main(stage, "preset=smoke", f"{key}={ds}", f"outputs_dir={tmp_path}"),
                             f"{stage} would train on {split} cabinet", f"{key}=")
    assert "--split train" in line


def test_a_policy_is_never_tested_on_its_own_training_cabinets(tmp_path):
    """Under --split-id 1 the test side holds cabinets that split 0 trains on: eval says so, before any episode."""
    store = ArtifactStore(tmp_path)
    pid = _policy(store, SPLIT[0]["train"])
    overlap = sorted(set(SPLIT[1]["test"]) & set(SPLIT[0]["train"]))
    assert overlap
    assert_user_error(run_main("eval", "preset=smoke", "--split", "test", "--split-id", "1", f"policy={pid}",
                               "--agent", "ee", f"outputs_dir={tmp_path}"),
                      f"policy {pid} trained on {len(overlap)} of these test cabinets", "--split train")
    for split in ("test", "val"):  # split 0's own held-out sides are unseen: the check passes
        check_unseen(config.load(["preset=smoke", f"cabinets.split={split}"]), store, {"policy": pid})
    unrecorded = _policy(store, SPLIT[0]["train"])
    art = store.resolve("policy", unrecorded, verify=False)
    manifest = art.manifest | {}
    del manifest["trained_on"]
    write_manifest(art.path, manifest)
    with pytest.raises(UserError, match="does not record the cabinets"):
        check_unseen(config.load(["preset=smoke", "cabinets.split=test"]), store, {"policy": unrecorded})


def test_the_held_out_sides_are_judged_by_the_catalog_and_split():
    cab = OmegaConf.create(config.to_dict(config.load([]))["cabinets"])
    assert catalog.held_out(cab, SPLIT[0]["train"]) == []
    assert catalog.held_out(cab, [SPLIT[0]["val"][0], SPLIT[0]["test"][0], "proc-9999"]) == \
        [SPLIT[0]["val"][0], SPLIT[0]["test"][0], "proc-9999"]


def test_reset_seeds_of_evaluation_and_collection_never_meet():
    top = seeds.EPISODES_PER_SEED - 1
    assert seeds.evaluation(seeds.MAX_SEED, top) < seeds.collect(0, 0)
    assert seeds.collect(seeds.MAX_SEED, top) < seeds.monitoring(0) < seeds.demonstrations(seeds.MAX_SEED) < 2**32
    assert len({seeds.evaluation(s, i) for s in range(3) for i in range(100)}) == 300
    with pytest.raises(ValueError):
        seeds.evaluation(0, seeds.EPISODES_PER_SEED)
    assert_user_error(run_main("config", "show", "seed=-1"), "bad value for 'seed': -1")
    assert_user_error(run_main("config", "show", f"eval.episodes={seeds.EPISODES_PER_SEED + 1}"), "eval.episodes")


def test_preset_paper_is_the_papers_pure_sac():
    proc = run_main("config", "show", "preset=paper")
    assert proc.returncode == 0
    for line in ("demo_episodes: 0", "relative_features: false", "critic_layer_norm: false"):
        assert line in proc.stdout, line
    paper = config.load(["preset=paper"])
    robot = config.load(["preset=paper", "rl.agent=mobile_panda"])  # SAC-robot: the same rl section
    assert robot.rl.demo_episodes == 0 and (paper.eval.episodes, list(paper.eval.seeds)) == (100, [0, 1, 2])
    quick = config.load([])
    assert quick.rl.demo_episodes > 0 and quick.rl.relative_features and quick.rl.critic_layer_norm


def test_a_train_column_is_the_skills_own_training_cabinets(tmp_path):
    """--split train under another split's settings would evaluate cabinets the skill never trained on (split 1's
    train side holds split 0's test cabinets): refused, naming the skill's own split; its own train split passes."""
    store = ArtifactStore(tmp_path)
    pid = _policy(store, SPLIT[0]["train"])
    assert_user_error(run_main("eval", "preset=smoke", "--split", "train", "--split-id", "1", f"policy={pid}",
                               "--agent", "ee", f"outputs_dir={tmp_path}"),
                      f"policy {pid} never trained on", "cabinets.split_id=0")
    check_unseen(config.load(["preset=smoke", "cabinets.split=train"]), store, {"policy": pid})
    with pytest.raises(UserError, match="never trained on"):  # a skill trained on a subset: not the train column
        check_unseen(config.load(["preset=smoke", "cabinets.split=train"]), store,
                     {"policy": _policy(store, SPLIT[0]["train"][:5])})
