"""train-vision on a smoke dataset: an artifact whose predictions have the declared layout; other layouts refused."""

import json

import pytest
import torch

from decoup.artifacts import ArtifactStore, write_manifest
from decoup.errors import UserError
from decoup.sim.state import DYNAMIC, LAYOUT, STATIC
from decoup.vision import artifact as vision_artifact
from tests.conftest import assert_user_error, run_cli, run_main

pytestmark = pytest.mark.sim


def test_smoke_vision_artifact_predicts_the_declared_layout(tmp_path):
    assert_user_error(run_main("train-vision", "preset=smoke", f"outputs_dir={tmp_path}"), "decoup collect")
    assert run_cli("collect", "preset=smoke", f"outputs_dir={tmp_path}").returncode == 0
    proc = run_cli("train-vision", "preset=smoke", f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    store = ArtifactStore(tmp_path)
    art = store.resolve("vision")
    assert art.manifest["state_layout"] == LAYOUT.version
    assert art.manifest["parents"]["dataset"] == store.resolve("dataset").id
    assert art.manifest["static_fields"] == list(STATIC) and art.manifest["dynamic_fields"] == list(DYNAMIC)
    assert art.manifest["ensembles"] == {"static": list(STATIC), "dynamic": list(DYNAMIC), "handle": ["handle_pose"]}
    metrics = json.loads(art.file("metrics.json").read_text())
    assert len(metrics["members"]) == 2 and "handle_pos_err_cm_median" in metrics["ensemble"]
    assert "handle_pos_err_cm_median" in metrics["dynamic_ensemble_alone"]
    sizes = dict(LAYOUT.fields)
    ens = vision_artifact.load(store)
    assert ens["handle"].crop == 128 and ens["dynamic"].points == 600 and ens["handle"].points == 0
    assert art.manifest["open_axis"] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-4)  # procedural drawers open along -x
    assert vision_artifact.estimator(store).open_axis.tolist() == pytest.approx([-1.0, 0.0, 0.0], abs=1e-4)
    pts = torch.rand(3, 1200, 9)
    mean, spread, members = ens["dynamic"].predict(pts)
    assert mean.shape == (3, sum(sizes[f] for f in DYNAMIC)) and members.shape[0] == 2
    assert ens["static"].predict(pts)[0].shape == (3, sum(sizes[f] for f in STATIC))
    assert ens["handle"].predict(pts)[0].shape == (3, 7)
    assert list((tmp_path / "cache").glob("vision-*.pt"))  # decoded once, cached
    # An artifact that predicts another layout is refused with one line.
    m = json.loads((art.path / "manifest.json").read_text())
    m["state_layout"] = "decoup-state-v0"
    write_manifest(art.path, m)
    with pytest.raises(UserError, match="state_layout"):
        vision_artifact.load(store)
