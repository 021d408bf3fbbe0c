"""Worker processes, and the work directories runs resume from.

A work directory (checkpoints, finished shards) belongs to one run at a time: two runs of the same settings would
write the same files. `claim` holds an exclusive lock beside it for the life of the run; the OS drops the lock when
the process dies, so a killed run never blocks the next one. `die_with_parent` makes a pool worker end with the
process that started it, so that killing a stage does not leave workers finishing shards behind it.
"""

from __future__ import annotations

import contextlib
import ctypes
import fcntl
import signal
import sys
from pathlib import Path

from decoup.errors import UserError

_PR_SET_PDEATHSIG = 1


@contextlib.contextmanager
def claim(work: Path, stage: str):
    work.parent.mkdir(parents=True, exist_ok=True)
    with open(work.with_name(work.name + ".lock"), "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UserError(f"another {stage} with the same settings is running (it holds {work})",
                            "wait for it to finish or stop it; a rerun then continues where it left off") from None
        yield work


STOP: list[int] = []  # the signals that asked this process to stop (decoup.cli.main's handler appends)


def raise_if_stopped() -> None:
    """In long loops: a stop whose KeyboardInterrupt landed where it was swallowed (an object's finalizer) still
    ends the run at the next step."""
    if STOP:
        raise KeyboardInterrupt


def die_with_parent() -> None:
    """A pool worker: Ctrl-C is its parent's to handle (no traceback per worker), and on Linux it is SIGKILLed
    when its parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def env_worker() -> None:
    """A TorchRL ParallelEnv worker: a stop sent to the whole process group (a scheduler's SIGTERM, Ctrl-C) is
    the learner's to handle; it closes its workers through their pipes, where a worker killed by the signal
    would make TorchRL raise at shutdown. A multiprocessing pool worker must keep SIGTERM: `Pool.terminate`
    stops workers with it."""
    die_with_parent()
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
