"""How every command ends: its exit code, and one line for what a user can fix (a bad input, a full disk) or for a
stop (Ctrl-C, SIGTERM: what of the run is kept and how to go on). `decoup.cli.main` runs each command through
`guarded`, and so does a pipeline step in its own process (`python -m decoup.stages.pipeline JOB`)."""

from __future__ import annotations

import errno
import os
import signal
import sys
from collections.abc import Callable

from decoup.errors import UserError

# What an interrupted command keeps, and how to go on.
RESUMABLE = "finished artifacts, checkpoints and shards are kept: the same command with resume=true continues"
INTERRUPTED = {"train-rl": RESUMABLE, "collect": RESUMABLE, "train-il": RESUMABLE, "pipeline": RESUMABLE,
               "sweep": RESUMABLE, None: "nothing of this run was published (earlier artifacts are untouched): run "
                                        "the same command again"}


_PROGRAM: list[bool] = []  # main runs as the program (not called by another Python program, the tests)
STOP_GRACE_S = 30  # after a stop, the most the cleanup (closing envs and workers) may take


def _interrupt(signum, frame):
    """SIGTERM (and Ctrl-C) end a run like a KeyboardInterrupt. Raised inside a finalizer (`__del__`) it would be
    swallowed, so there the handler only records the stop and the next loop step raises it
    (`processes.raise_if_stopped`). Raised at an arbitrary point it can surface as another exception from the
    library code it interrupted: `main` knows it was a stop. A cleanup that hangs is cut off after STOP_GRACE_S
    (checkpoints and shards are written atomically, so nothing finished is lost)."""
    from decoup.processes import STOP

    if not STOP and any(_PROGRAM):
        signal.signal(signal.SIGALRM, _give_up)
        signal.alarm(STOP_GRACE_S)
    STOP.append(signum)
    f = frame
    while f is not None:
        if f.f_code.co_name == "__del__":
            return
        f = f.f_back
    raise KeyboardInterrupt


def _give_up(signum, frame):
    sys.stderr.write(f"decoup: interrupted; {RESUMABLE} (cleanup cut off after {STOP_GRACE_S} s)\n")
    sys.stderr.flush()
    os._exit(130)


DISK_ERRORS = (errno.ENOSPC, errno.EDQUOT, errno.EROFS)  # the machine's fault, not the code's: one line


def guarded(command: str | None, work: Callable[[], int | None]) -> int:
    """Run a command's work with decoup's handling of stops and errors: its exit code (2 and one line for a user's
    error or a full disk, 130 for a stop)."""
    before = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    signal.signal(signal.SIGTERM, _interrupt)  # a scheduler's stop ends the run like Ctrl-C
    if before[signal.SIGINT] is signal.default_int_handler:  # not where the shell ignores it
        signal.signal(signal.SIGINT, _interrupt)
    from decoup.processes import STOP

    interrupted = f"decoup: interrupted; {INTERRUPTED.get(command, INTERRUPTED[None])}\n"
    try:
        code = work() or 0
    except UserError as exc:
        sys.stderr.write(f"decoup: error: {exc}\n")
        code = exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(interrupted)
        code = 130
    except OSError as exc:
        if exc.errno not in DISK_ERRORS:
            if not STOP:
                raise
            sys.stderr.write(interrupted)
            code = 130
        else:
            where = f" writing {exc.filename}" if exc.filename else ""
            again = "rerun with resume=true (finished shards and checkpoints are kept)" if \
                INTERRUPTED.get(command) == RESUMABLE else "run the same command again (nothing was published)"
            sys.stderr.write(f"decoup: error: {exc.strerror}{where}; free space or point outputs_dir= elsewhere, "
                             f"then {again}\n")
            code = 2
    except Exception:
        if not STOP:
            raise
        sys.stderr.write(interrupted)  # the stop, surfacing through the code it interrupted
        code = 130
    for sig, handler in before.items():  # a caller in this process (the tests) keeps its own handling
        signal.signal(sig, handler)
    return code
