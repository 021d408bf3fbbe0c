"""decoup sweep: a two-point grid of the pipeline whose artifacts one report gathers."""

import pytest

from decoup.artifacts import ArtifactStore
from tests.conftest import assert_user_error, run_cli


@pytest.mark.sim
def test_two_job_sweep_writes_artifacts_the_report_gathers(tmp_path):
    proc = run_cli("sweep", "preset=smoke", "cabinets.train_size=5,10", "eval.episodes=1", "eval.seeds=[0]",
                   "pipeline.columns=[test]", "pipeline.variants=[ee-s]",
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


def test_sweep_checks_every_combination_before_launching(tmp_path):
    assert_user_error(run_cli("sweep", "cabinets.train_size=5,7", f"outputs_dir={tmp_path}"), "cabinets.train_size")
    assert not (tmp_path / "pipeline").exists()


def test_a_sweep_is_the_pipeline_over_a_grid():
    from decoup.sweep import pipeline_overrides

    assert pipeline_overrides(["cabinets.train_size=5,10", "seed=0,1", "preset=smoke"]) == \
        ["+pipeline.grid.cabinets.train_size=[5,10]", "pipeline.trainings=[0,1]", "preset=smoke",
         "pipeline.variants=[ee-s]"]
