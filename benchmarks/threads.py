"""Simulation steps/s with 2 vs 1 torch threads, alternating blocks in one process (state obs, random actions).
Run it once on an idle machine and once next to another busy process (e.g. a train-rl run).

    .venv/bin/python benchmarks/threads.py [--steps 300] [--rounds 3]
"""

from __future__ import annotations

import argparse
import time

import torch

from decoup import config
from decoup.sim.env import make_env


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    env = make_env(config.load([]))
    env.reset(seed=0)
    for _ in range(args.rounds):
        for threads in (2, 1):
            torch.set_num_threads(threads)
            t = time.perf_counter()
            for _ in range(args.steps):
                env.step(env.action_space.sample())
            print(f"{threads} threads: {args.steps / (time.perf_counter() - t):.1f} steps/s", flush=True)
    env.close()


if __name__ == "__main__":
    main()
