"""decoup pipeline: end to end on the smoke preset, resumed after a kill, up-to-date steps skipped."""

import json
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
        "pipeline.columns=[test,ood]", "rl.workers=1")


def test_pipeline_resumes_after_a_kill_and_skips_what_is_up_to_date(tmp_path):
    # Two steps at once (train-rl and collect start together), killed as soon as the first of them is done: its ledger
    # entry names its artifact. (Waiting for the artifact alone raced the entry's write: a kill between the two makes
    # the step run again, resuming from its last checkpoint and publishing a second time.)
    proc = subprocess.Popen([*DECOUP, *ARGS, "pipeline.workers=2", f"outputs_dir={tmp_path}"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    ledger = tmp_path / "pipeline" / "steps"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not (ledger.is_dir() and any(ledger.glob("*.json"))):
        time.sleep(0.5)
    assert proc.poll() is None, "the pipeline ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    finished = [json.loads(p.read_text()) for p in ledger.glob("*.json")]
    assert finished

    again = run_cli(*ARGS, "pipeline.workers=2", f"outputs_dir={tmp_path}")
    assert again.returncode == 0, again.stderr[-3000:]
    for entry in finished:
        assert f"[pipeline] {entry['step']}: up to date ({entry['kind']}/{entry['artifact']})" in again.stderr
    store = ArtifactStore(tmp_path)
    # nothing made twice: one skill, the train and val collections, one vision artifact
    assert [len(store.list(k)) for k in ("policy", "dataset", "vision")] == [1, 2, 1]
    policy = store.resolve("policy").id
    # each variant on the test split, then on the out-of-distribution family's test cabinets
    assert sorted((a.manifest["variant"], a.manifest["config"]["cabinets"]["catalog"])
                  for a in store.list("results")) == \
        [("ee-s", "default"), ("ee-s", "ood"), ("robot-v", "default"), ("robot-v", "ood")]
    robot_v = next(a for a in store.list("results") if a.manifest["variant"] == "robot-v")
    assert robot_v.manifest["parents"] == {"policy": policy, "vision": store.resolve("vision").id}
    assert "| robot-v |" in store.resolve("report").file("report.md").read_text()
    _assert_nothing_trained_on_held_out_cabinets(store)
    cells = json.loads((tmp_path / "pipeline" / "experiments" / "default.json").read_text())["cells"]
    assert sorted(c["result"] for c in cells) == sorted(a.id for a in store.list("results"))

    third = run_cli(*ARGS, f"outputs_dir={tmp_path}")
    assert third.returncode == 0 and "pipeline: 0 steps run, 8 up to date" in third.stdout
    assert len(ArtifactStore(tmp_path).list("results")) == 4

    # --check tells what a run would do, and runs nothing: another evaluation setting redoes the evaluations only
    plan = run_cli(*ARGS, "eval.episodes=2", f"outputs_dir={tmp_path}", "--check")
    assert plan.returncode == 0 and "pipeline: 4 steps to run, 4 up to date (nothing was run)" in plan.stdout
    assert f"[pipeline] train-rl: up to date (policy/{policy})" in plan.stderr
    assert "[pipeline] eval robot-v test: to run" in plan.stderr
    assert len(ArtifactStore(tmp_path).list("results")) == 4


def test_two_steps_at_once_give_the_results_of_one_at_a_time(tmp_path):
    """Worker processes (two slots: train-rl beside collect, evaluations side by side, one of two processes where a
    slot is taken) and this process (one slot) train the same skill and vision ensembles and evaluate the same
    episodes."""
    episodes = {}
    for workers in (1, 2):
        out = tmp_path / str(workers)
        proc = run_cli(*ARGS, "pipeline.columns=[test]", "pipeline.report=false", f"pipeline.workers={workers}",
                       "eval.workers=2", f"outputs_dir={out}")
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert ("output: " in proc.stderr) == (workers > 1)  # worker processes write logs
        episodes[workers] = _episodes(ArtifactStore(out))
    assert len(episodes[1]) == 2 and episodes[1] == episodes[2]


def _episodes(store) -> dict:
    """Each result's episode records without their timings, by variant and cabinets."""
    out = {}
    for art in store.list("results"):
        records = [json.loads(line) for line in art.file("episodes.jsonl").read_text().splitlines()]
        out[art.manifest["variant"], art.manifest["config"]["cabinets"]["catalog"]] = \
            [{k: v for k, v in r.items() if k != "wall_s" and "_ms" not in k} for r in records]
    return out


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
