"""decoup pipeline: end to end on the smoke preset, resumed after a kill, up-to-date steps skipped."""

import os
import signal
import subprocess
import time

import pytest

from decoup.artifacts import ArtifactStore
from decoup.sim import catalog
from tests.conftest import DECOUP, REPO, run_cli

pytestmark = pytest.mark.sim

# one simulation process (rl.workers=1): no worker start-up to wait for
ARGS = ("pipeline", "preset=smoke", "sim.max_episode_steps=20", "pipeline.variants=[ee-s,robot-v]",
        "pipeline.splits=[test]", "pipeline.cabinet_sets=[ood]", "rl.workers=1")


def test_pipeline_resumes_after_a_kill_and_skips_what_is_up_to_date(tmp_path):
    # Kill the first run as soon as its first step (train-rl) is done: its ledger entry names the policy. (Waiting for
    # the policy artifact alone raced the entry's write: a kill between the two makes the step run again, resuming
    # from its last checkpoint and publishing the policy a second time.)
    proc = subprocess.Popen([*DECOUP, *ARGS, f"outputs_dir={tmp_path}"], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    ledger = tmp_path / "pipeline" / "steps"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not (ledger.is_dir() and any(ledger.glob("*.json"))):
        time.sleep(0.5)
    assert proc.poll() is None, "the pipeline ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    policy = ArtifactStore(tmp_path).resolve("policy").id

    again = run_cli(*ARGS, f"outputs_dir={tmp_path}")
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"[pipeline] train-rl: up to date (policy/{policy})" in again.stderr
    store = ArtifactStore(tmp_path)
    assert len(store.list("policy")) == 1  # not trained twice
    # each variant on the test split, then on the out-of-distribution family's test cabinets
    assert [(a.manifest["variant"], a.manifest["config"]["cabinets"]["catalog"]) for a in store.list("results")] == \
        [("ee-s", "default"), ("ee-s", "ood"), ("robot-v", "default"), ("robot-v", "ood")]
    robot_v = store.list("results")[2]
    assert robot_v.manifest["parents"] == {"policy": policy, "vision": store.resolve("vision").id}
    assert "| robot-v |" in store.resolve("report").file("report.md").read_text()
    _assert_nothing_trained_on_held_out_cabinets(store)

    third = run_cli(*ARGS, f"outputs_dir={tmp_path}")
    assert third.returncode == 0 and "pipeline: 0 steps run, 8 up to date" in third.stdout
    assert len(ArtifactStore(tmp_path).list("results")) == 4

    # --check tells what a run would do, and runs nothing: another evaluation setting redoes the evaluations only
    plan = run_cli(*ARGS, "eval.episodes=2", f"outputs_dir={tmp_path}", "--check")
    assert plan.returncode == 0 and "pipeline: 4 steps to run, 4 up to date (nothing was run)" in plan.stdout
    assert f"[pipeline] train-rl: up to date (policy/{policy})" in plan.stderr
    assert "[pipeline] eval robot-v test: to run" in plan.stderr
    assert len(ArtifactStore(tmp_path).list("results")) == 4


def _assert_nothing_trained_on_held_out_cabinets(store):
    """Every model the pipeline trained records the cabinets it learned from: train ones only. Its held-out vision
    data comes from the val cabinets, never from test."""
    split = catalog.load_catalog("default").splits[0]
    trained = {a.id: a.manifest["trained_on"] for kind in ("policy", "vision", "il-policy") for a in store.list(kind)}
    assert len(trained) >= 2  # the skill and the vision ensembles
    for art_id, ids in trained.items():
        assert ids and set(ids) <= set(split["train"]), (art_id, ids)
        assert not set(ids) & (set(split["test"]) | set(split["val"])), (art_id, ids)
    recorded = {a.manifest["split"]: set(a.manifest["cabinets"]) for a in store.list("dataset")}
    assert set(recorded) == {"train", "val"} and recorded["val"] <= set(split["val"])
