"""Torch intra-op threads. The simulator's tensors are tiny: extra threads only add synchronization, and on a
loaded 2-core machine they make every small op several times slower (`benchmarks/threads.py`). Simulation runs with one
thread; learning (matrix products) keeps the machine's threads.
"""

from __future__ import annotations

import contextlib
import os

import torch

LEARNER_THREADS = torch.get_num_threads()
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
