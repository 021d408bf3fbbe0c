"""Whole-body QP solve time on this CPU: (J, ẋ, z, q) recorded along an oracle-driven robot episode, then every
problem solved `--repeat` times by each controller; p50 / p99 in milliseconds.

    .venv/bin/python benchmarks/qp.py [--steps 150] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from decoup import config
from decoup.control.qp import WholeBodyController
from decoup.rollout import Hook, Rollout
from decoup.sim import catalog


class Problems(Hook):
    """A rollout hook: the (J, twist, z, q) the controller solved at every step."""

    def __init__(self):
        self.problems = []

    def after_step(self, rollout, t, out):
        J, xdot, z, q = rollout.tracker.last_problem
        self.problems.append((J.copy(), xdot.copy(), z, q.copy()))


def record(steps: int) -> tuple[list[tuple], np.ndarray, tuple]:
    cfg = config.load(["preset=smoke", "controller.kind=qp"])
    rollout = Rollout(cfg, catalog.select(cfg.cabinets), None, "robot")
    hook, seed = Problems(), 0
    try:
        while len(hook.problems) < steps:
            rollout.episode(seed, dict(reconfigure=True), hooks=[hook])
            seed += 1
    finally:
        rollout.close()
    tracker = rollout.tracker
    return hook.problems[:steps], tracker.limit, tracker.ctrl.position_limits


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    problems, limit, position_limits = record(args.steps)
    print(f"{len(problems)} problems from oracle-driven robot episodes")
    print("| controller | solves | p50 (ms) | p99 (ms) | max (ms) | hard equality feasible |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind in ("qp", "qp_uniform", "ik"):
        ctrl = WholeBodyController(limit, kind, position_limits=position_limits)
        times, feasible = [], []
        for _ in range(args.repeat):
            for J, xdot, z, q in problems:
                t = time.perf_counter()
                r = ctrl.solve(J, xdot, z, q)
                times.append(time.perf_counter() - t)
                feasible.append(r.feasible)
        t = np.asarray(times) * 1e3
        print(f"| {kind} | {len(t)} | {np.percentile(t, 50):.3f} | {np.percentile(t, 99):.3f} | {t.max():.3f} | "
              f"{np.mean(feasible):.3f} |")


if __name__ == "__main__":
    main()
