"""Atomic, resumable checkpoints for long runs.

    <root>/ckpt-<step>/state.pt (+ any folders the caller writes, e.g. the replay buffer)
    <root>/LATEST          the name of the newest complete checkpoint

A checkpoint is written to a temporary folder, renamed into place, and only then named by LATEST (replaced
atomically), so a kill at any moment leaves the previous checkpoint in charge. Older checkpoints are deleted.
`files.json` holds the size and sha256 of every file of a checkpoint; resuming checks them, so a truncated or
altered file (a replay buffer cut short by a full disk) is refused instead of resuming with made-up data.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import torch

from decoup import config
from decoup.artifacts import disk_errors, sha256_file
from decoup.errors import UserError

FILES = "files.json"


def finished(store, kind: str, cfg, say: Callable[[str], None], parents: dict[str, str] | None = None,
             work: Path | None = None) -> bool:
    """resume=true on a run that already published: say so and do nothing, rather than publish it again. A run of
    the same configuration stopped since (`work`, its checkpoints or shards, holds files newer than the artifact) is
    resumed instead."""
    done = store.published_by(kind, config.to_dict(cfg), parents) if cfg.resume else None
    if done is not None and work is not None and work.is_dir():
        published = (done.path / "manifest.json").stat().st_mtime
        if any(p.stat().st_mtime > published for p in work.rglob("*") if p.is_file()):
            done = None
    if done is not None:
        say(f"resume=true: this run finished and published {kind} {done.id}; nothing to resume (run without "
            "resume=true to run it again)")
    return done is not None


class Checkpointer:
    def __init__(self, root: Path):
        self.root = Path(root)

    def latest(self) -> Path | None:
        """The checkpoint to resume: the one LATEST names; without a usable pointer (missing, or naming a checkpoint
        that is not there: a kill between a checkpoint's rename and the pointer's write), the newest checkpoint
        whose files verify."""
        pointer = self.root / "LATEST"
        if pointer.is_file():
            path = self.root / pointer.read_text().strip()
            if (path / "state.pt").is_file():
                return path
        for path in sorted(self.root.glob("ckpt-*"), reverse=True):
            try:
                self.verify(path)
            except UserError:
                continue
            return path
        return None

    def start(self, resume: bool, work: Path, say: Callable[[str], None]) -> Path | None:
        """Where a run begins: the checkpoint to resume from (resume=true), or None to start from step 0, saying
        which. Without resume=true an earlier run's checkpoints are cleared; with it, checkpoints none of which
        verifies are refused rather than overwritten."""
        path = self.latest()
        if resume and path is not None:
            return path
        if resume and any(self.root.glob("ckpt-*")):
            raise UserError(f"resume=true, but no checkpoint under {self.root} verifies",
                            f"delete {self.root} to start over, or run without resume=true")
        if resume:
            say(f"resume=true: nothing to resume under {work}; starting from step 0")
        elif path is not None:
            say(f"starting over (an earlier run of this configuration is in {work}; resume=true continues it)")
            self.clear()
        return None

    def save(self, step: int, state: dict, folders: dict[str, Callable[[Path], None]] | None = None) -> Path:
        self.root.mkdir(parents=True, exist_ok=True)
        name = f"ckpt-{step:012d}"
        tmp = self.root / f".tmp-{name}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        with disk_errors(tmp):
            for sub, write in (folders or {}).items():
                write(tmp / sub)
            torch.save(state, tmp / "state.pt")
        files = {str(p.relative_to(tmp)): [p.stat().st_size, sha256_file(p)] for p in sorted(tmp.rglob("*"))
                 if p.is_file()}
        (tmp / FILES).write_text(json.dumps(files))
        final = self.root / name
        shutil.rmtree(final, ignore_errors=True)
        os.rename(tmp, final)
        pointer_tmp = self.root / "LATEST.tmp"
        pointer_tmp.write_text(name)
        os.replace(pointer_tmp, self.root / "LATEST")
        for old in self.root.glob("ckpt-*"):
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
        return final

    def load(self) -> tuple[dict, Path]:
        path = self.latest()
        if path is None:
            raise UserError(f"no checkpoint under {self.root}", "start without resume=true")
        self.verify(path)
        try:
            return torch.load(path / "state.pt", weights_only=False), path
        except Exception as exc:  # noqa: BLE001 - a broken file is the user's to remove
            raise UserError(f"corrupted checkpoint {path / 'state.pt'} ({type(exc).__name__})",
                            f"delete {self.root} and start without resume=true") from None

    def verify(self, path: Path) -> None:
        fix = f"delete {self.root} and start again without resume=true"
        try:
            files = json.loads((path / FILES).read_text())
        except (OSError, ValueError):
            raise UserError(f"damaged checkpoint {path}: {FILES} is missing or unreadable", fix) from None
        for name, (size, digest) in files.items():
            p = path / name
            if not p.is_file() or p.stat().st_size != size or sha256_file(p) != digest:
                raise UserError(f"damaged checkpoint {path}: '{name}' is missing, truncated or altered", fix)

    def clear(self) -> None:
        shutil.rmtree(self.root, ignore_errors=True)
