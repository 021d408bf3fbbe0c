"""Torch intra-op threads, chosen per kind of work from `benchmarks/threads.py` (BENCHMARKS.md "Speed").

Simulation's tensors are tiny: extra threads only add synchronization, and beside another busy process every small
op gets several times slower. Learning uses one thread too: the SAC update runs as fast on one thread as on two
when the machine is idle, and two threads beside one busy core fall to 0.30x (one thread: 1.0x); PointNet and IL
updates gain 1.3-1.6x from a second thread on an idle machine but lose more than their fair share beside a busy
core (0.54x and 0.43x of idle, against 0.71x and 0.65x on one thread). One fixed count, not one chosen from the
load, because the thread count changes a training's floating-point results: a seeded run repeats only under the
same count. `DECOUP_LEARNER_THREADS=2` buys the idle speed-up back on a machine known to be free.
"""

from __future__ import annotations

import contextlib
import os

import torch

LEARNER_THREADS = int(os.environ.get("DECOUP_LEARNER_THREADS", "1"))
SIM_THREADS = int(os.environ.get("DECOUP_SIM_THREADS", "1"))


@contextlib.contextmanager
def torch_threads(n: int):
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def for_simulation() -> None:
    """For stages that only simulate (oracle, eval, preview)."""
    torch.set_num_threads(SIM_THREADS)


def for_learning() -> None:
    """For stages that only learn from recorded data (train-vision, train-il)."""
    torch.set_num_threads(LEARNER_THREADS)
