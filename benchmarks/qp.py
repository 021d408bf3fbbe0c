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
from decoup.control.sync import OracleDriver, RobotTracker
from decoup.sim.env import make_env
from decoup.sim.oracle import Oracle


def record(steps: int) -> list[tuple]:
    cfg = config.load(["preset=smoke"])
    fe, re = make_env(cfg), make_env(cfg, agent="mobile_panda")
    tracker = RobotTracker(fe, re, OracleDriver(Oracle(fe)), controller="qp")
    problems, orig = [], tracker.ctrl.solve

    def spy(J, xdot, z=None, q=None):
        problems.append((J.copy(), xdot.copy(), z, None if q is None else q.copy()))
        return orig(J, xdot, z, q)

    tracker.ctrl.solve = spy
    seed = 0
    while len(problems) < steps:
        tracker.reset(seed, dict(reconfigure=True))
        for _ in range(200):
            *_, term, trunc, _ = tracker.step()
            if bool(term[0]) or bool(trunc[0]) or len(problems) >= steps:
                break
        seed += 1
    fe.close()
    re.close()
    return problems, tracker.limit, tracker.ctrl.position_limits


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
