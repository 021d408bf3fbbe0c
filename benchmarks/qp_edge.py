"""The QP's fallback just past the reachable edge: a twist s x the largest one the bounds allow along a random
direction, at random arm configurations; the twist error of the controller's two-stage fallback (closest twist,
then cheapest motion) against one QP that weights the error against the cost (1e3·|J q̇ − ẋ|² + q̇ᵀCq̇), both
relative to the edge twist's size.

    .venv/bin/python benchmarks/qp_edge.py [--configs 20] [--directions 10] [--scale 1.001]
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.optimize import linprog

from decoup import config
from decoup.control.kinematics import RobotKinematics
from decoup.control.qp import N_ARM, N_BASE, WholeBodyController
from decoup.sim.robots import model_of


def edge(J, d, lo, hi) -> float:
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.c_[J, -d], b_eq=np.zeros(6), bounds=[*zip(lo, hi), (0, None)],
                  method="highs")
    return float(res.x[-1])


def weighted(ctrl, J, xdot, z, lo, hi, weight=1e3) -> np.ndarray:
    """One QP: the tracking error as a soft task of weight `weight` beside the cost."""
    c_base, c_arm = ctrl.weights(z)
    p = ctrl.placo.Problem()
    x = p.add_variable(N_BASE + N_ARM)
    p.add_constraint(x.expr().left_multiply(J) == xdot).configure("soft", weight)
    cost = np.sqrt(np.r_[np.full(N_BASE, c_base), np.full(N_ARM, c_arm)])
    p.add_constraint(x.expr().left_multiply(np.diag(cost)) == np.zeros(N_BASE + N_ARM)).configure("soft", 1.0)
    p.add_constraint(x.expr() <= hi)
    p.add_constraint(x.expr() >= lo)
    p.solve()
    return np.clip(np.array(x.value), lo, hi)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", type=int, default=20)
    ap.add_argument("--directions", type=int, default=10)
    ap.add_argument("--scale", type=float, default=1.001)
    a = ap.parse_args()
    model = model_of(config.load([]))
    kin = RobotKinematics(model)
    rest = np.array([dict(model.rest)[j] for j in model.arm_joints])
    lift = dict(model.rest)[model.base_joints[3]]
    limit = np.r_[1.0, 1.0, 1.5, 0.5, np.full(7, np.pi)] * 0.95
    ctrl = WholeBodyController(limit)
    lo, hi = ctrl.bounds()
    rng = np.random.default_rng(0)
    rows = {z: ([], []) for z in (True, False)}
    for _ in range(a.configs):
        q = np.r_[0.0, 0.0, rng.uniform(-np.pi, np.pi), lift, rest + rng.normal(0, 0.3, len(rest))]
        q[N_BASE:] = np.clip(q[N_BASE:], kin.lower[N_BASE:] + 0.05, kin.upper[N_BASE:] - 0.05)
        J = kin.jacobian(q)
        for _ in range(a.directions):
            d = rng.normal(size=6)
            s = edge(J, d, lo, hi)
            xdot, size = a.scale * s * d, s * np.linalg.norm(d)
            for z in (True, False):
                two = ctrl.solve(J, xdot, z)
                rows[z][0].append(np.linalg.norm(J @ two.qdot - xdot) / size)
                rows[z][1].append(np.linalg.norm(J @ weighted(ctrl, J, xdot, z, lo, hi) - xdot) / size)
    print(f"{a.configs} configurations x {a.directions} directions at {a.scale} x the reachable edge; twist error "
          "/ edge twist (the edge itself is off by", f"{a.scale - 1:.3g})\n")
    print("| look-ahead z (cost) | two-stage fallback: median / max | one weighted QP: median / max |\n|---|---:|---:|")
    for z, (two, one) in rows.items():
        name = "1 (arm cheap)" if z else "0 (arm expensive)"
        print(f"| {name} | {np.median(two):.4f} / {np.max(two):.4f} | {np.median(one):.4f} / {np.max(one):.4f} |")


if __name__ == "__main__":
    main()
