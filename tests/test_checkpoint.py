"""Checkpoints: a kill between a checkpoint's rename and its pointer's write, or a pointer naming a checkpoint that
is gone, resumes from the newest checkpoint that verifies; damaged checkpoints are refused, never overwritten."""

import pytest

from decoup.checkpoint import Checkpointer
from decoup.errors import UserError


def _saved(tmp_path, steps=(10,)):
    ckpt = Checkpointer(tmp_path / "checkpoints")
    for step in steps:
        ckpt.save(step, dict(step=step))
    return ckpt


def test_resume_finds_the_newest_verified_checkpoint_without_its_pointer(tmp_path):
    ckpt = _saved(tmp_path, (10, 20))
    (ckpt.root / "LATEST").unlink()  # killed before the pointer was written
    said = []
    path = ckpt.start(True, tmp_path, said.append)
    assert path.name == "ckpt-000000000020" and ckpt.load()[0] == dict(step=20) and not said


def test_a_pointer_to_a_checkpoint_that_is_gone_falls_back_to_the_newest_verified(tmp_path):
    ckpt = _saved(tmp_path)
    (ckpt.root / "LATEST").write_text("ckpt-000000000999")
    assert ckpt.start(True, tmp_path, print).name == "ckpt-000000000010"


def test_checkpoints_none_of_which_verifies_are_refused_and_kept(tmp_path):
    ckpt = _saved(tmp_path)
    (ckpt.root / "LATEST").unlink()
    state = ckpt.root / "ckpt-000000000010" / "state.pt"
    state.write_bytes(state.read_bytes()[:-3])  # truncated
    with pytest.raises(UserError, match="no checkpoint .* verifies"):
        ckpt.start(True, tmp_path, print)
    assert state.is_file()


def test_resume_says_when_there_is_nothing_to_resume_and_a_fresh_run_clears_an_old_one(tmp_path):
    said = []
    assert Checkpointer(tmp_path / "none").start(True, tmp_path, said.append) is None
    assert said and "nothing to resume" in said[0]
    ckpt = _saved(tmp_path)
    said.clear()
    assert ckpt.start(False, tmp_path, said.append) is None
    assert "starting over" in said[0] and not any(ckpt.root.glob("ckpt-*"))


DISK_FULL = ("unable to write to file </torch_1>: No space left on device (28)", "basic_ios::clear: iostream error",
             "[enforce fail at inline_container.cc:783] . PytorchStreamWriter failed writing file data/0: "
             "unexpected pos 64 vs 0")


@pytest.mark.parametrize("message", DISK_FULL)
def test_a_disk_that_fills_under_torch_is_one_disk_error_and_leaves_no_half_file(tmp_path, monkeypatch, message):
    import errno

    import torch

    from decoup.artifacts import ArtifactStore, torch_save_atomic
    from decoup.cli.guard import guarded

    def full(*args, **kwargs):
        raise RuntimeError(message)

    ckpt = _saved(tmp_path)
    monkeypatch.setattr(torch, "save", full)
    for write in (lambda: ckpt.save(20, dict(step=20)), lambda: torch_save_atomic({}, tmp_path / "cache.pt")):
        with pytest.raises(OSError) as exc:
            write()
        assert exc.value.errno == errno.ENOSPC
    assert ckpt.latest().name == "ckpt-000000000010"  # the finished checkpoint stays in charge
    assert not list(tmp_path.glob("cache.pt*"))
    store = ArtifactStore(tmp_path / "out")
    with pytest.raises(OSError):
        with store.write("policy", schema_version=1, config={}) as w:
            torch.save({}, w.dir / "policy.pt")
    assert not list((tmp_path / "out" / "policy").iterdir())  # no half artifact, no temporary folder

    def stage():
        ckpt.save(30, dict(step=30))

    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert guarded("train-rl", stage) == 2
    assert err.getvalue().count("\n") == 1 and "No space left on device" in err.getvalue()
    assert "resume=true" in err.getvalue()


def test_a_truncated_tensor_cache_is_rebuilt_not_trusted(tmp_path):
    import torch

    from decoup.artifacts import cached

    path = tmp_path / "cache" / "vision-x.pt"
    built = []
    data = cached(path, lambda: built.append(1) or dict(pts=torch.ones(3)))
    path.write_bytes(path.read_bytes()[:20])
    again = cached(path, lambda: built.append(1) or dict(pts=torch.ones(3)))
    assert built == [1, 1] and torch.equal(again["pts"], data["pts"])
    assert torch.equal(cached(path, lambda: 1 / 0)["pts"], data["pts"])  # whole now: read, not rebuilt


def test_weights_that_are_not_finite_are_never_published():
    import torch

    from decoup.artifacts import require_finite

    good = {"w": torch.ones(3), "steps": torch.tensor(4)}
    require_finite("train-il", {"model": good}, "lower il.lr")
    with pytest.raises(UserError, match=r"train-il: weights are not finite \(model.b\); nothing published"):
        require_finite("train-il", {"model": {**good, "b": torch.tensor([0.0, float("nan")])}}, "lower il.lr")
