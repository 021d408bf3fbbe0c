"""A disk that fills in the middle of a training: whatever the library writing raises (torch's RuntimeError for a
checkpoint, a model or a cache), the stage ends with the one disk line and exit 2, publishes nothing, and the same
command (with resume=true where the stage checkpoints) finishes."""

import pytest
import torch

from decoup.artifacts import ArtifactStore
from tests.conftest import run_cli, run_main

pytestmark = pytest.mark.sim

TORCH_FULL = "[enforce fail at inline_container.cc:595] . unexpected pos 64 vs 0"  # torch.save on a full disk


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """A smoke demonstration dataset: actions for train-il, clouds and object states for train-vision."""
    out = tmp_path_factory.mktemp("full")
    proc = run_cli("collect", "preset=smoke", "--demos", "true", f"outputs_dir={out}")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _fill_at(monkeypatch, name: str, after: int = 0) -> None:
    """torch.save fails as on a full disk when it writes a file called `name`, after `after` such writes."""
    real, seen = torch.save, []

    def save(obj, f, *a, **k):
        if str(f).endswith(name):
            seen.append(f)
            if len(seen) > after:
                raise RuntimeError(TORCH_FULL)
        return real(obj, f, *a, **k)

    monkeypatch.setattr(torch, "save", save)


def _one_disk_line(proc) -> None:
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("decoup: error: No space left on device"), last


def test_train_rl_disk_full_mid_checkpoint(tmp_path, monkeypatch):
    args = ["train-rl", "preset=smoke", f"outputs_dir={tmp_path}", "rl.total_steps=300", "rl.checkpoint_every=100",
            "rl.workers=1"]
    with monkeypatch.context() as m:
        _fill_at(m, "state.pt", after=1)  # the second checkpoint
        _one_disk_line(run_main(*args))
    store = ArtifactStore(tmp_path)
    assert store.list("policy") == []
    proc = run_main(*args, "resume=true")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resumed from ckpt-" in proc.stderr
    assert store.resolve("policy").manifest["metrics"]["env_steps"] >= 300
    again = run_main(*args, "resume=true")  # a finished run: nothing to do, nothing published twice
    assert again.returncode == 0 and "this run finished and published policy" in again.stderr, again.stderr
    assert len(store.list("policy")) == 1


def test_train_il_disk_full_mid_checkpoint(demos, monkeypatch):
    args = ["train-il", "preset=smoke", f"outputs_dir={demos}", "il.steps=6", "il.checkpoint_every=3"]
    store = ArtifactStore(demos)
    before = len(store.list("il-policy"))
    with monkeypatch.context() as m:
        _fill_at(m, "state.pt", after=1)
        _one_disk_line(run_main(*args))
    assert len(store.list("il-policy")) == before
    proc = run_main(*args, "resume=true")
    assert proc.returncode == 0 and "resumed from ckpt-000000000003" in proc.stderr, proc.stderr[-3000:]
    assert store.resolve("il-policy").manifest["metrics"]["steps"] == 6


@pytest.mark.parametrize("name", [".tmp", "dynamic.pt"], ids=["cache", "model"])
def test_train_vision_disk_full_writing_its_cache_or_its_model(demos, monkeypatch, name):
    args = ["train-vision", "preset=smoke", f"outputs_dir={demos}"]
    for cache in (demos / "cache").glob("vision-*"):
        cache.unlink()
    store = ArtifactStore(demos)
    before = len(store.list("vision"))
    with monkeypatch.context() as m:
        _fill_at(m, name)
        _one_disk_line(run_main(*args))
    assert len(store.list("vision")) == before and not list((demos / "cache").glob("*.tmp"))
    proc = run_main(*args)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(store.list("vision")) == before + 1
