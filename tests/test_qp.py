"""The whole-body QP: the equality when feasible, bounds always, look-ahead weighting, best effort when
infeasible, locked joints; the kinematics model against the simulator."""

import numpy as np
import pytest

from decoup import config
from decoup.control.kinematics import RobotKinematics
from decoup.control.qp import N_BASE, WholeBodyController, base_motion_share
from decoup.sim.robots import model_of

MODEL = model_of(config.load([]))
REST = dict(MODEL.rest)

LIMIT = np.r_[1.0, 1.0, 1.5, 0.5, np.full(7, np.pi)]


@pytest.fixture(scope="module")
def kin():
    return RobotKinematics(MODEL)


@pytest.fixture(scope="module")
def q_rest():
    return np.r_[-1.7, 0.1, 0.05, [REST[j] for j in MODEL.lift_and_arm]]


def _random_twists(n, scale, seed=0):
    rng = np.random.default_rng(seed)
    return [np.r_[rng.normal(0, scale, 3), rng.normal(0, scale, 3)] for _ in range(n)]


def test_equality_holds_when_feasible_and_bounds_always(kin, q_rest):
    J = kin.jacobian(q_rest)
    ctrl = WholeBodyController(LIMIT)
    for z in (True, False, None):
        for xdot in _random_twists(20, 0.15, seed=int(bool(z))):
            r = ctrl.solve(J, xdot, z)
            assert r.feasible
            assert np.allclose(J @ r.qdot, xdot, atol=1e-5)
            assert np.all(np.abs(r.qdot) <= LIMIT + 1e-9)


def test_infeasible_target_gives_bounded_best_effort(kin, q_rest):
    J = kin.jacobian(q_rest)
    ctrl = WholeBodyController(LIMIT)
    xdot = np.r_[8.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # 8 m/s: beyond every joint's bound
    r = ctrl.solve(J, xdot, True)
    assert not r.feasible
    assert np.all(np.abs(r.qdot) <= LIMIT + 1e-9)
    achieved = J @ r.qdot
    assert achieved[0] > 0.5  # moves the right way, as far as it can
    assert np.linalg.norm(achieved - xdot) < np.linalg.norm(xdot)


def _reachable_edge(J, d, lo, hi) -> float:
    """The largest s for which J q̇ = s d holds within the bounds (a linear programme)."""
    from scipy.optimize import linprog

    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.c_[J, -d], b_eq=np.zeros(6),
                  bounds=[*zip(lo, hi), (0, None)], method="highs")
    assert res.status == 0
    return float(res.x[-1])


@pytest.mark.parametrize("z", [True, False, None])
def test_just_past_the_reachable_edge_the_fallback_is_the_closest_motion(kin, q_rest, z):
    """A twist 0.1% beyond what the bounds allow: the closest feasible motion misses it by about 0.1%; then, among
    the motions that come that close, the cheapest one."""
    J = kin.jacobian(q_rest)
    ctrl = WholeBodyController(LIMIT)
    lo, hi = ctrl.bounds()
    for d in _random_twists(6, 1.0, seed=7):
        edge = _reachable_edge(J, d, lo, hi)
        xdot = 1.001 * edge * d
        r = ctrl.solve(J, xdot, z)
        assert not r.feasible and np.all(r.qdot >= lo - 1e-9) and np.all(r.qdot <= hi + 1e-9)
        assert np.linalg.norm(J @ r.qdot - xdot) <= 2e-3 * edge * np.linalg.norm(d)  # the edge itself misses by 1e-3
        # No motion producing the same twist is cheaper: the solution of the equality at that twist costs the same.
        same = ctrl.solve(J, J @ r.qdot, z)
        cost = np.r_[np.full(N_BASE, r.c_base), np.full(7, r.c_arm)]
        assert r.qdot @ (cost * r.qdot) <= same.qdot @ (cost * same.qdot) * (1 + 1e-3) + 1e-9


def test_failed_look_ahead_moves_the_base_more(kin, q_rest):
    J = kin.jacobian(q_rest)
    ctrl = WholeBodyController(LIMIT)
    shares = {z: np.mean([base_motion_share(J, ctrl.solve(J, x, z).qdot) for x in _random_twists(30, 0.1)])
              for z in (True, False)}
    assert shares[False] > shares[True] + 0.3
    assert ctrl.weights(True) == (20.0, 0.1) and ctrl.weights(False) == (0.1, 20.0)


def test_locked_joints_never_move(kin, q_rest):
    J = kin.jacobian(q_rest)
    for locked in ([N_BASE + 0], [N_BASE + 3], [0, 1, 2]):
        ctrl = WholeBodyController(LIMIT, locked=locked)
        for xdot in _random_twists(10, 0.1, seed=3):
            r = ctrl.solve(J, xdot, True)
            assert np.all(r.qdot[locked] == 0.0)


def test_position_limits_stop_a_joint_at_its_limit(kin, q_rest):
    """A joint at its upper limit never moves past it; the others still produce the hand twist."""
    lower, upper = kin.lower.copy(), kin.upper.copy()
    j = N_BASE + 4  # panda_joint5
    q = q_rest.copy()
    q[j] = upper[j]
    J = kin.jacobian(q)
    free = WholeBodyController(LIMIT)
    limited = WholeBodyController(LIMIT, position_limits=(lower, upper), dt=0.05)
    pushed_up = 0
    for xdot in _random_twists(20, 0.15, seed=5):
        pushed_up += free.solve(J, xdot, True).qdot[j] > 1e-3
        r = limited.solve(J, xdot, True, q)
        assert r.qdot[j] <= 1e-9
        assert np.all(q + r.qdot * 0.05 <= upper + 1e-9) and np.all(q + r.qdot * 0.05 >= lower - 1e-9)
        assert r.feasible and np.allclose(J @ r.qdot, xdot, atol=1e-5)
    assert pushed_up > 0  # without the limits the QP would have driven it past
    near = q.copy()
    near[j] = upper[j] - 0.01  # 1 cm-rad short: at most 0.01 / dt this step
    assert limited.bounds(near)[1][j] == pytest.approx(0.2)
    assert limited.bounds(near)[0][j] == -LIMIT[j]


def test_uniform_and_ik_variants(kin, q_rest):
    J = kin.jacobian(q_rest)
    xdot = np.r_[0.1, -0.05, 0.02, 0.0, 0.2, 0.0]
    uni = WholeBodyController(LIMIT, kind="qp_uniform")
    assert uni.weights(True) == (1.0, 1.0)
    assert np.allclose(J @ uni.solve(J, xdot).qdot, xdot, atol=1e-5)
    ik = WholeBodyController(LIMIT, kind="ik").solve(J, xdot)
    assert np.allclose(J @ ik.qdot, xdot, atol=1e-3) and np.all(np.abs(ik.qdot) <= LIMIT)


def test_kinematics_jacobian_matches_finite_differences(kin, q_rest):
    T0 = kin.hand_pose(q_rest)
    J = kin.jacobian(q_rest)
    eps = 1e-6
    for i in range(11):
        dq = q_rest.copy()
        dq[i] += eps
        assert np.allclose((kin.hand_pose(dq)[:3, 3] - T0[:3, 3]) / eps, J[:3, i], atol=1e-4)


def test_fixed_base_ik_reaches_near_and_refuses_far(kin, q_rest):
    T = kin.hand_pose(q_rest)
    near = T.copy()
    near[:3, 3] += [0.1, 0.05, -0.05]
    ok, q = kin.fixed_base_ik(q_rest, near)
    assert ok and np.allclose(q[:N_BASE], q_rest[:N_BASE])
    far = T.copy()
    far[0, 3] += 1.5
    assert not kin.fixed_base_ik(q_rest, far)[0]


def test_a_differential_drive_base_never_slides_sideways():
    """robot.base=diff_drive: the base moves along its heading (yaw q[2]) and turns; the arm takes the rest."""
    rng = np.random.default_rng(3)
    limit = np.r_[1.0, 1.0, 1.5, 0.5, np.full(7, np.pi)]
    holo, diff = WholeBodyController(limit, "qp"), WholeBodyController(limit, "qp", base="diff_drive")
    slid = []
    for _ in range(20):
        J = rng.normal(size=(6, 11))
        q = np.r_[0.0, 0.0, rng.uniform(-np.pi, np.pi), np.zeros(8)]
        xdot = 0.05 * rng.normal(size=6)
        across = diff.sideways(q)
        for z in (True, False):
            res = diff.solve(J, xdot, z, q)
            assert abs(across @ res.qdot) < 1e-6
            assert res.feasible and np.allclose(J @ res.qdot, xdot, atol=1e-5)  # 10 joints still reach a twist
            slid.append(abs(across @ holo.solve(J, xdot, z, q).qdot))
    assert max(slid) > 1e-3  # the holonomic base does slide: the constraint is what holds the other one
