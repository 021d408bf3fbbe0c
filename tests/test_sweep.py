"""decoup sweep: a two-job local multirun (hydra-joblib-launcher) whose artifacts one report gathers."""

import pytest

from decoup.artifacts import ArtifactStore
from tests.conftest import assert_user_error, run_cli


@pytest.mark.sim
def test_two_job_sweep_writes_artifacts_the_report_gathers(tmp_path):
    proc = run_cli("sweep", "preset=smoke", "cabinets.train_size=5,10", "eval.episodes=1", "eval.seeds=[0]",
                   "pipeline.splits=[test]", "pipeline.cabinet_sets=[]", "pipeline.variants=[ee-s]",
                   f"outputs_dir={tmp_path}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    store = ArtifactStore(tmp_path)
    sizes = sorted(a.manifest["config"]["cabinets"]["train_size"] for a in store.list("policy"))
    assert sizes == [5, 10]  # one training run per job
    assert sorted(a.manifest["config"]["cabinets"]["train_size"] for a in store.list("results")) == [5, 10]
    assert len(store.list("report")) == 1  # written once, after both jobs
    md = store.resolve("report").file("report.md").read_text()
    assert "| variant | 5 cabinets | 10 cabinets |" in md \
        and (store.resolve("report").path / "train_size.png").is_file()
    assert len(list((tmp_path / "sweeps").glob("*/job-*"))) == 2


def test_sweep_checks_every_combination_before_launching(tmp_path):
    assert_user_error(run_cli("sweep", "cabinets.train_size=5,7", f"outputs_dir={tmp_path}"), "cabinets.train_size")
    assert not (tmp_path / "sweeps").exists()
