"""BC-robot / BCQ-robot: demonstrations that record the robot's applied action, smoke BC and BCQ artifacts that
load and drive the robot in `decoup eval`, a dataset without actions refused, exact resume from a checkpoint."""

import json
import shutil

import numpy as np
import pytest
import torch

from decoup import config
from decoup.artifacts import ArtifactStore, write_manifest
from decoup.il import policy as il_policy
from decoup.sim.state import ROBOT_LAYOUT
from decoup.stages import train_il
from decoup.viz.mcap_io import read_frames, shard_metadata
from tests.conftest import assert_user_error, run_cli, run_main

pytestmark = pytest.mark.sim


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """One smoke demonstration dataset (2 episodes of 6 frames) shared by the tests of this module."""
    out = tmp_path_factory.mktemp("il")
    proc = run_cli("collect", "preset=smoke", "--demos", "true", f"outputs_dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_demos_record_the_action_applied_to_the_robot(demos):
    from mcap.reader import make_reader

    art = ArtifactStore(demos).resolve("dataset")
    assert art.manifest["demos"] is True and art.manifest["robot_state_layout"] == ROBOT_LAYOUT.version
    for shard in json.loads(art.file("info.json").read_text())["shards"]:
        path = art.file(shard["file"])
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        assert "decoup.RobotAction" in {s.name for s in summary.schemas.values()}
        counts = {c.topic: summary.statistics.channel_message_counts[i] for i, c in summary.channels.items()}
        assert counts["/action"] == counts["/object_state"] == shard["frames"]
        frames = list(read_frames(path))
        assert [f["step"] for f in frames] == list(range(len(frames)))  # o_0 (the reset observation) comes first
        for fr in frames:
            a = fr["action"]
            assert a["action"].shape == (13,) and np.abs(a["action"]).max() <= 1
            assert a["robot_state"].shape == (ROBOT_LAYOUT.dim,) and np.isfinite(a["reward"])
        ends = [f["action"]["terminated"] or f["action"]["truncated"] for f in frames]
        assert ends == [False] * (len(frames) - 1) + [True]
        meta = shard_metadata(path)
        assert all(m["success"] in ("True", "False") for k, m in meta.items() if k.startswith("episode-"))


def test_bc_and_bcq_train_and_drive_the_robot_in_eval(demos):
    store = ArtifactStore(demos)
    ids = {}
    for algo in ("bc", "bcq"):
        proc = run_cli("train-il", "preset=smoke", f"--algo={algo}", f"outputs_dir={demos}")
        assert proc.returncode == 0, proc.stderr[-3000:]
        art = store.resolve("il-policy")
        m = art.manifest
        assert m["algo"] == algo and m["state_layout"] == ROBOT_LAYOUT.version and m["points"] == 1200
        assert m["parents"]["dataset"] == store.resolve("dataset").id and m["metrics"]["steps"] == 6
        assert art.file("loss_curve.png").stat().st_size > 0 and art.file("metrics.csv").read_text().count("\n") >= 3
        pol = il_policy.load(store, art.id)
        cloud = dict(xyz=torch.rand(2, 1200, 3), rgb=torch.rand(2, 1200, 3), mask=torch.rand(2, 1200, 3) > 0.5)
        act = pol.act(cloud, torch.zeros(2, ROBOT_LAYOUT.dim))
        assert act.shape == (2, 13) and bool((act.abs() <= 1).all())
        ids[algo] = art.id
    for algo, ref in (("bc", ids["bc"]), ("bcq", "latest")):
        proc = run_cli("eval", "preset=smoke", f"eval.il_policy={ref}", "sim.max_episode_steps=10",
                       f"outputs_dir={demos}")
        assert proc.returncode == 0, proc.stderr[-3000:]
        res = store.resolve("results")
        info = json.loads(res.file("eval_info.json").read_text())
        assert info["variant"] == f"{algo}-robot" and info["controller"] is None
        assert res.manifest["parents"] == {"il-policy": ids[algo]}
        assert info["aggregated"]["episodes"] == 1 and info["aggregated"]["mean_length"] == 10


def test_a_dataset_without_actions_and_other_misuse_are_refused(demos, tmp_path):
    assert_user_error(run_main("train-il", "preset=smoke", f"outputs_dir={tmp_path}"), "decoup collect")
    src = ArtifactStore(demos).resolve("dataset")  # the same shards, published as a plain (vision) dataset
    plain = tmp_path / "dataset" / "plain"
    shutil.copytree(src.path, plain)
    m = json.loads((plain / "manifest.json").read_text())
    for key in ("demos", "robot_state_layout"):
        m.pop(key)
    write_manifest(plain, m | {"id": "plain"})
    assert_user_error(run_main("train-il", "preset=smoke", "il.dataset=plain", f"outputs_dir={tmp_path}"),
                      "no actions", "--demos true")
    assert_user_error(run_main("eval", "preset=smoke", "--agent", "ee", "eval.il_policy=latest",
                              f"outputs_dir={demos}"), "eval.agent=robot")
    assert_user_error(run_main("config", "show", "il.algo=cql"), "il.algo")
    helped = run_cli("train-il", "--help")
    assert helped.returncode == 0 and "il.algo" in helped.stdout and "key=value" in helped.stdout


def test_resume_continues_a_checkpoint_exactly(demos, capsys):
    args = ["preset=smoke", f"outputs_dir={demos}", "il.algo=bcq", "il.checkpoint_every=4"]
    store = ArtifactStore(demos)

    def train(*extra):
        assert train_il.run(config.load([*args, *extra])) == 0
        art = store.resolve("il-policy")
        return art, torch.load(art.file(il_policy.FILE), weights_only=False)["state_dict"]

    first, _ = train("il.steps=4")  # stops at its checkpoint, as a killed run would
    capsys.readouterr()
    resumed, w_resumed = train("il.steps=8", "resume=true")
    assert "resumed from ckpt-000000000004: 4 steps" in capsys.readouterr().err
    straight, w_straight = train("il.steps=8")  # without resume=true: starts over
    assert first.manifest["run_key"] == resumed.manifest["run_key"] == straight.manifest["run_key"]
    assert resumed.manifest["metrics"]["steps"] == straight.manifest["metrics"]["steps"] == 8
    assert all(torch.equal(w_resumed[k], w_straight[k]) for k in w_straight)
    # resume=true on a finished run publishes nothing twice.
    published = len(store.list("il-policy"))
    again, _ = train("il.steps=8", "resume=true")
    assert "this run finished and published il-policy" in capsys.readouterr().err
    assert again.id == straight.id and len(store.list("il-policy")) == published
