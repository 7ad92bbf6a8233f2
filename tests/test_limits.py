"""Real-controller limits (docs/design.md §1, §5, §6): acceleration and position limits, the k
rate limit and smoothing, k bounds in the exact reference, the TOPP-RA reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import Robot, load_robot
from toknet_bench.reference.kstar import fast_optimal_k, solve_reference
from toknet_bench.reference.toppra import toppra_time
from toknet_bench.suite.load import load_suite

DT = 1e-3
#: The QP solvers of the limits suite, and cvxpy (Clarabel through cvxpy's Parameters). ProxQP
#: and qpsolvers' cold OSQP fail from rest under a = 2 rad/s² (the ±2e-3 rad/s box of the first
#: steps: PROXQP_PRIMAL_INFEASIBLE / maximum iterations), a finding, not tested here.
QP_SOLVERS = ["exact", "daqp", "osqp-native", "clarabel-native",
              pytest.param("cvxpy", marks=pytest.mark.slow)]
#: The box violation a solver's own default tolerances allow [rad/s] (OSQP: eps 1e-3).
SLACK = {"osqp": 2e-3, "osqp-native": 2e-3, "proxqp-native": 2e-5}
SQUARE_PLANE = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]]


@pytest.fixture(scope="module")
def arm():
    return load_robot("paper-arm")


def _with_limits(robot: Robot, lo: np.ndarray, hi: np.ndarray) -> Robot:
    """``robot`` with the position limits ``lo``, ``hi`` [rad]."""
    return Robot(robot.name, robot.model, robot.frame, robot.velocity_limit, robot.q0,
                 lower_position=lo, upper_position=hi)


def _thetadot(trace, n):
    return trace[[f"thetadot_{j}" for j in range(n)]].to_numpy(float)


def _linprog_k(J, rdot, lower, upper, k_lo, k_hi):
    """max k s.t. Jθ̇ − kṙ = 0, box, k ∈ [k_lo, k_hi], by scipy's HiGHS (independent)."""
    m, n = J.shape
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A = np.hstack([J, -rdot[:, None]])
    res = linprog(c, A_eq=A, b_eq=np.zeros(m),
                  bounds=[*zip(lower, upper, strict=True), (k_lo, k_hi)], method="highs")
    return -res.fun if res.status == 0 else math.nan


def test_fast_k_with_k_bounds_matches_linprog():
    rng = np.random.default_rng(3)
    checked = infeasible = 0
    for _ in range(300):
        J = rng.normal(size=(3, 7))
        rdot = rng.normal(size=3)
        upper = rng.uniform(0.1, 1.0, 7)
        lower = -rng.uniform(0.1, 1.0, 7)
        free = _linprog_k(J, rdot, lower, upper, 0.0, 1e6)
        k_lo = rng.uniform(0, 1.5) * free
        k_hi = k_lo + rng.uniform(0, 1.0) * free
        want = _linprog_k(J, rdot, lower, upper, k_lo, k_hi)
        k, status, fell_back = fast_optimal_k(J, rdot, lower, upper, np.zeros(3), k_hi, k_lo)
        assert not fell_back
        if math.isnan(want):
            infeasible += 1
            assert status == "infeasible"
        else:
            checked += 1
            assert status == "optimal" and k == pytest.approx(want, rel=1e-8, abs=1e-10)
            ref = solve_reference(KinematicQP(J, rdot, lower, upper, k_max=k_hi, k_min=k_lo))
            assert ref.k == pytest.approx(want, rel=1e-8, abs=1e-10)
    assert checked > 50 and infeasible > 20


def test_smoothing_enters_p_and_q():
    J = np.eye(3, 4)
    qp = KinematicQP(J, np.ones(3), -np.ones(4), np.ones(4), sigma=2.0, k_prev=0.5)
    U = np.hstack([J, -np.ones((3, 1))])
    P = U.T @ U
    P[-1, -1] += 2.0
    np.testing.assert_allclose(qp.hessian, P)
    np.testing.assert_allclose(qp.linear, [0, 0, 0, 0, -1.0 - 2.0 * 0.5])
    prob = qp.to_problem()
    np.testing.assert_allclose(prob.P, P)


@pytest.fixture(scope="module")
def short_circle(arm):
    return make_path("circle", arm.position(arm.q0), size=0.05, S=2.0)


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_acceleration_box_respected_by_qp_solvers(arm, short_circle, solver):
    a = 2.0
    st = RolloutSettings(t_max=6.0, acceleration_limit=a)
    res = simulate(arm, short_circle, make_controller(solver), st, velocity_limit=0.3)
    th = _thetadot(res.trace, arm.nq)
    steps = np.vstack([np.zeros(arm.nq), th])  # from rest
    rate = np.abs(np.diff(steps, axis=0)) / DT
    ok = ~res.trace["hard_stop"].to_numpy(bool)
    assert res.metrics["status"] == "completed"
    # every step but the counted hard stops: |Δθ̇| ≤ a·dt + the solver's tolerance
    assert rate[ok].max() <= a + SLACK.get(solver, 1e-6) / DT, solver
    assert res.metrics["hard_stops"] == int((~ok).sum())
    if solver in ("exact", "daqp", "clarabel-native"):
        assert res.metrics["hard_stops"] == 0


def test_acceleration_box_respected_approximately_by_rnn_nt(arm, short_circle):
    a = 2.0
    st = RolloutSettings(t_max=6.0, acceleration_limit=a)
    res = simulate(arm, short_circle, make_controller("rnn-nt"), st, velocity_limit=0.3)
    th = _thetadot(res.trace, arm.nq)
    rate = np.abs(np.diff(np.vstack([np.zeros(arm.nq), th]), axis=0)) / DT
    assert res.metrics["status"] == "completed"
    assert rate.max() <= 1.05 * a  # the network's projection set is the step's box


def test_empty_box_is_counted_and_clipped():
    """A joint started 0.01 rad beyond its upper limit: the damper asks θ̇ ≤ γ(θ_max − θ)/dt
    = −5 rad/s (outside the ±0.3 box: kept at −0.3), but from rest the acceleration box is
    [−a·dt, a·dt]: empty, counted, clipped to −a·dt (decelerate at a)."""
    robot = load_robot("paper-arm")
    lo, hi = robot.lower_position.copy(), robot.upper_position.copy()
    q0 = robot.q0.copy()
    hi[0] = q0[0] - 0.01  # joint 0 starts 0.01 rad beyond its upper limit
    lo[0] = q0[0] - 1.0
    limited = _with_limits(robot, lo, hi)
    path = make_path("circle", limited.position(q0), size=0.02, S=1.0)
    a = 0.5
    st = RolloutSettings(t_max=0.05, acceleration_limit=a, position_limits=True)
    res = simulate(limited, path, make_controller("exact"), st, q0=q0, velocity_limit=0.3)
    tr = res.trace
    assert res.metrics["hard_stops"] >= 1 and tr["hard_stop"].iloc[0]
    th0 = _thetadot(tr, limited.nq)[:, 0]
    # the joint never moves further out, nor faster than a·dt per step from rest
    steps = np.diff(np.concatenate([[0.0], th0]))
    assert (th0 <= 1e-12).all() and (np.abs(steps) <= a * DT + 1e-12).all()


def test_position_damper_keeps_theta_inside(arm):
    """A limit 0.02 rad ahead of joint 1 in the direction the circle drives it."""
    path = make_path("circle", arm.position(arm.q0), size=0.05, S=2.0)
    free = simulate(arm, path, make_controller("exact"), RolloutSettings(t_max=6.0),
                    velocity_limit=0.3)
    th = free.trace[[f"theta_{j}" for j in range(arm.nq)]].to_numpy(float)
    j = int(np.argmax(np.ptp(th, axis=0)))
    q0 = arm.q0
    lo, hi = np.full(arm.nq, -np.inf), np.full(arm.nq, np.inf)
    if th[:, j].max() - q0[j] > q0[j] - th[:, j].min():
        hi[j] = q0[j] + 0.02
    else:
        lo[j] = q0[j] - 0.02
    limited = _with_limits(arm, lo, hi)
    st = RolloutSettings(t_max=6.0, position_limits=True)
    res = simulate(limited, path, make_controller("exact"), st, velocity_limit=0.3)
    th = res.trace[[f"theta_{k}" for k in range(arm.nq)]].to_numpy(float)
    assert (th[:, j] <= hi[j] + 1e-12).all() and (th[:, j] >= lo[j] - 1e-12).all()
    assert min(hi[j] - th[:, j].max(), th[:, j].min() - lo[j]) < 1e-3  # pushed against it


@pytest.fixture(scope="module")
def square(arm):
    return make_path("square", arm.position(arm.q0), size=0.28, S=12.0, plane=SQUARE_PLANE)


def _corner_jump(trace, corners, S):
    k, s = trace["k"].to_numpy(float), trace["s"].to_numpy(float)
    dk = np.abs(np.diff(k))
    near = np.zeros(dk.size, dtype=bool)
    for c in corners:
        near |= np.abs(s[1:] - c) < 0.01 * S
    return dk[near].max()


@pytest.mark.slow
def test_k_rate_limit_and_smoothing_on_the_square(arm, square):
    base = simulate(arm, square, make_controller("exact"), RolloutSettings(), velocity_limit=0.3)
    r = 5.0
    rate = simulate(arm, square, make_controller("exact"), RolloutSettings(k_rate_limit=r),
                    velocity_limit=0.3)
    k = rate.trace["k"].to_numpy(float)
    ok = ~rate.trace["hard_stop"].to_numpy(bool)
    dk = np.abs(np.diff(np.concatenate([[0.0], k])))
    assert dk[ok].max() <= r * DT * (1 + 1e-9)
    smooth = simulate(arm, square, make_controller("exact"), RolloutSettings(k_smoothing=50.0),
                      velocity_limit=0.3)
    corners = np.array([3.0, 6.0, 9.0])
    assert _corner_jump(smooth.trace, corners, 12.0) < 0.7 * _corner_jump(base.trace, corners,
                                                                            12.0)
    # the price: slower, and k below the (unsmoothed) k*
    assert smooth.metrics["task_time_s"] > base.metrics["task_time_s"]
    assert smooth.metrics["k_opt_mean"] < 1.0


def test_k_rate_limit_respected_short(arm, short_circle):
    r = 2.0
    st = RolloutSettings(t_max=6.0, k_rate_limit=r)
    for solver in ("exact", "osqp-native", "clarabel-native"):
        res = simulate(arm, short_circle, make_controller(solver), st, velocity_limit=0.3)
        k = res.trace["k_cmd"].to_numpy(float)
        ok = ~res.trace["hard_stop"].to_numpy(bool)
        dk = np.abs(np.diff(np.concatenate([[0.0], k])))
        assert dk[ok].max() <= r * DT + SLACK.get(solver, 1e-6), solver


def test_smoothed_exact_is_the_smoothed_optimum(arm, short_circle):
    """exact with σ > 0: k = min(k*, k_prev + 1/σ) every step (hand-derived optimum)."""
    sigma = 100.0
    st = RolloutSettings(t_max=6.0, k_smoothing=sigma)
    res = simulate(arm, short_circle, make_controller("exact"), st, velocity_limit=0.3)
    k, ks = res.trace["k_cmd"].to_numpy(float), res.trace["k_star"].to_numpy(float)
    prev = np.concatenate([[0.0], k[:-1]])
    np.testing.assert_allclose(k, np.minimum(ks, prev + 1 / sigma), rtol=1e-7, atol=1e-9)
    osqp = simulate(arm, short_circle, make_controller("osqp-native"), st, velocity_limit=0.3)
    assert osqp.metrics["task_time_s"] == pytest.approx(res.metrics["task_time_s"], rel=2e-3)


def test_toppra_ratio_short_circle(arm, short_circle):
    """The exact solver with velocity limits only is time-optimal on its own joint path,
    whichever vertex path it takes (its null-space motion moves with rounding): ratio 1 within
    the reference's 5e-5 (reference/toppra.py's docstring)."""
    res = simulate(arm, short_circle, make_controller("exact"), RolloutSettings(t_max=6.0),
                   velocity_limit=0.3)
    t = toppra_time(res.trace, np.full(arm.nq, 0.3), task_time=res.metrics["task_time_s"])
    assert res.metrics["task_time_s"] / t == pytest.approx(1.0, abs=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["circle", "square"])
def test_toppra_ratio_paper_paths(arm, square, kind):
    path = square if kind == "square" else make_path("circle", arm.position(arm.q0), size=0.15,
                                                     S=12.0)
    res = simulate(arm, path, make_controller("exact"), RolloutSettings(), velocity_limit=0.3)
    t = toppra_time(res.trace, np.full(arm.nq, 0.3), task_time=res.metrics["task_time_s"])
    assert res.metrics["task_time_s"] / t == pytest.approx(1.0, abs=1e-4)


def test_limits_suite_keys_and_ids():
    suite = load_suite("limits")
    by_case = {r.noise.name: r for r in suite.runs}
    assert by_case["velocity"].settings.acceleration_limit is None
    assert by_case["accel"].settings.acceleration_limit == 2.0
    assert by_case["smoothed"].settings.k_smoothing == 50.0
    assert by_case["k-rate"].settings.k_rate_limit == 5.0
    assert "acceleration_limit" not in by_case["velocity"].canonical()
    assert by_case["accel"].canonical()["acceleration_limit"] == 2.0
    assert len({r.run_id for r in suite.runs}) == len(suite.runs)
