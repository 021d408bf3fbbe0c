"""The paper's whole-body QP (placo.Problem), and the two ablation controllers.

    minimize  q̇ᵀ C q̇   subject to  J(q) q̇ = ẋ_ee,d   and   q̇_min <= q̇ <= q̇_max      (base group, arm)

C = diag(c_base I4, c_arm I), the base group being x, y, yaw and lift. With the look-ahead flag z (can the arm
alone reach the gripper's pose k steps ahead?): z = 1 -> c_base = ω1, c_arm = ω2 (keep the base still); z = 0 ->
c_base = ω2, c_arm = ω1 (move the base).
When the equality cannot hold within the bounds, the step is the closest feasible motion, in two stages: the
least-squares tracking error within the bounds, min |J q̇ − ẋ|², fixes the nearest reachable twist ẋ* = J q̇₁;
then the paper's QP with ẋ* as its equality picks the cheapest motion (min q̇ᵀ C q̇) among those reaching it.
Weighting the error against the cost in one QP instead would trade tracking for cost wherever the arm is the
expensive side. Never an exception.

Joint position limits (given the joint positions q and the control step dt) tighten the velocity bounds so that
one step cannot carry a joint past its limit: (lower - q)/dt <= q̇ <= (upper - q)/dt, never excluding q̇ = 0. A
joint at its limit then stops there by the QP's choice, and the other joints (or the base) take over its share,
instead of the simulator's limit stopping it while the QP believes it moves.

Controllers: `qp` (the paper), `qp_uniform` (C = I, no look-ahead), `ik` (damped least-squares velocity IK over
all joints toward the gripper pose, no weighting, clipped to the bounds afterwards).

Bases: `holonomic` (the base joints x, y, yaw move freely) or `diff_drive` (a base on two wheels moves along its
heading and turns: with yaw θ = q[2], −sin θ ẋ + cos θ ẏ = 0, a hard equality in every QP stage; `ik` projects its
base velocity onto the heading).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

N_BASE, N_ARM = 4, 7  # the base group (x, y, yaw, lift: every robot file has it) and the usual arm; the
# controller sizes itself from its velocity limits
CONTROLLERS = ("qp", "qp_uniform", "ik")
BASES = ("holonomic", "diff_drive")
YAW = 2  # the base group's joint that turns it (x, y, yaw, lift)


@dataclass
class QPResult:
    qdot: np.ndarray  # (n,): the base group, then the arm
    feasible: bool  # the hard equality held
    solve_s: float
    c_base: float
    c_arm: float


class WholeBodyController:
    def __init__(self, vel_limit: np.ndarray, kind: str = "qp", omega1: float = 20.0, omega2: float = 0.1,
                 locked: list[int] | tuple[int, ...] = (),
                 position_limits: tuple[np.ndarray, np.ndarray] | None = None, dt: float = 0.05,
                 base: str = "holonomic"):
        import placo

        if kind not in CONTROLLERS or base not in BASES:
            raise ValueError((kind, base))
        self.base = base
        self.placo = placo
        self.kind = kind
        self.limit = np.array(vel_limit, dtype=float).copy()
        self.limit[list(locked)] = 0.0  # a locked joint has zero velocity bounds
        self.omega1, self.omega2 = omega1, omega2
        self.position_limits, self.dt = position_limits, dt

    def bounds(self, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Velocity bounds (lo, hi) this step: the velocity limits, tightened near a position limit when q is given."""
        lo, hi = -self.limit, self.limit.copy()
        if q is not None and self.position_limits is not None:
            lower, upper = self.position_limits
            hi = np.minimum(hi, np.maximum(0.0, (upper - q) / self.dt))
            lo = np.maximum(lo, np.minimum(0.0, (lower - q) / self.dt))
        return lo, hi

    def weights(self, z: bool | None) -> tuple[float, float]:
        if self.kind != "qp" or z is None:
            return 1.0, 1.0
        return (self.omega1, self.omega2) if z else (self.omega2, self.omega1)

    def solve(self, J: np.ndarray, xdot: np.ndarray, z: bool | None = None, q: np.ndarray | None = None) -> QPResult:
        """Joint velocities (n) for the hand twist xdot (6) at Jacobian J; q: joint positions, for position limits."""
        t0 = time.perf_counter()
        c_base, c_arm = self.weights(z)
        lo, hi = self.bounds(q)
        sideways = self.sideways(q)
        if self.kind == "ik":
            qdot = J.T @ np.linalg.solve(J @ J.T + 1e-4 * np.eye(6), xdot)
            if sideways is not None:  # keep the base velocity's component along the heading
                qdot[:2] -= (sideways[:2] @ qdot[:2]) * sideways[:2]
            qdot = np.clip(qdot, lo, hi)
            feasible = bool(np.allclose(J @ qdot, xdot, atol=1e-4))
            return QPResult(qdot, feasible, time.perf_counter() - t0, c_base, c_arm)
        cost = np.sqrt(np.r_[np.full(N_BASE, c_base), np.full(len(self.limit) - N_BASE, c_arm)])
        feasible = True
        try:
            qdot = self._qp(J, xdot, cost, lo, hi, sideways)
        except RuntimeError:  # placo's QPError: the equality cannot hold within the bounds
            feasible = False
            nearest = np.clip(self._qp(J, xdot, None, lo, hi, sideways), lo, hi)  # stage 1: the closest reachable twist
            try:
                qdot = self._qp(J, J @ nearest, cost, lo, hi, sideways)  # stage 2: the cheapest motion reaching it
            except RuntimeError:  # within solver tolerance of the bounds: stage 1's motion reaches it too
                qdot = nearest
        return QPResult(np.clip(qdot, lo, hi), feasible, time.perf_counter() - t0, c_base, c_arm)

    def sideways(self, q: np.ndarray | None) -> np.ndarray | None:
        """The row a whose a·q̇ is the base's sideways velocity (diff_drive, given q), else None."""
        if self.base != "diff_drive" or q is None:
            return None
        a = np.zeros(len(self.limit))
        a[:2] = -np.sin(q[YAW]), np.cos(q[YAW])
        return a

    def _qp(self, J, xdot, cost, lo, hi, sideways=None) -> np.ndarray:
        """min q̇ᵀ diag(cost²) q̇ s.t. J q̇ = xdot, within the bounds; cost None: min |J q̇ − xdot|² instead.
        sideways: a row whose product with q̇ must be 0 (a base that cannot slide)."""
        problem = self.placo.Problem()
        n = len(self.limit)
        x = problem.add_variable(n)
        if sideways is not None:
            problem.add_constraint(x.expr().left_multiply(sideways[None]) == np.zeros(1)).configure("hard")
        track = problem.add_constraint(x.expr().left_multiply(J) == xdot)
        if cost is None:
            track.configure("soft", 1.0)
        else:
            track.configure("hard")
            problem.add_constraint(x.expr().left_multiply(np.diag(cost)) == np.zeros(n)).configure(
                "soft", 1.0)
        problem.add_constraint(x.expr() <= hi)
        problem.add_constraint(x.expr() >= lo)
        problem.solve()
        return np.array(x.value)


def base_motion_share(J: np.ndarray, qdot: np.ndarray) -> float:
    """Share of the hand's linear velocity produced by the base joints (0: arm only, 1: base only)."""
    vb = np.linalg.norm(J[:3, :N_BASE] @ qdot[:N_BASE])
    va = np.linalg.norm(J[:3, N_BASE:] @ qdot[N_BASE:])
    return float(vb / (vb + va)) if vb + va > 1e-9 else 0.0
