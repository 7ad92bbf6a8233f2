"""Limits the robot cannot break (docs/design.md §5): a step whose box leaves (5) infeasible
keeps its box (a QP solver gets the least-squares fallback, a network keeps (5) under the box),
the braking-distance bound of the position damper, and ``exact``'s minimum-norm command. The
expected values come from scipy (linprog, lsq_linear), numpy (pinv) or a hand computation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog, lsq_linear

from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.limits import Box, PositionDamper, StepBounds
from toknet_bench.loop.metrics import smoothness
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot

DT, A, V = 1e-3, 2.0, 0.3  # control period [s], acceleration limit [rad/s²], velocity limit
ARM = load_robot("paper-arm")
#: The box violation a solver's own default tolerances allow [rad/s] (OSQP: eps 1e-3).
SLACK = {"osqp-native": 2e-3}


def _problems(J: np.ndarray, rdot: np.ndarray):
    """A hand-made problem builder (``problem_builder``'s call signature): (5) of ``J``,
    ``rdot`` (b = 0) under the box it is given."""
    def at(s, J_, r, J_true, r_true, box, out):
        qp = KinematicQP.trusted(J, rdot, box.lo, box.hi, np.zeros(3), box.k_hi, 0.0,
                                 np.zeros(3), box.k_lo, 0.0, box.k_prev)
        return np.zeros(3), qp, qp
    return at


def _reversal_step():
    """The arm moving at θ̇_prev (k_prev = 1 along ṙ_prev = Jθ̇_prev), asked to reverse:
    ṙ_d = −ṙ_prev. Within a·dt of θ̇_prev, Jθ̇ stays near ṙ_prev: no k ≥ 0 meets (5)."""
    r, J = ARM.kinematics(ARM.q0)
    prev = np.array([0.2, -0.15, 0.1, 0.2, -0.1, 0.0, 0.0])
    rdot = -(J @ prev)
    bounds = StepBounds.build(-np.full(7, V), np.full(7, V), DT, math.inf, A)
    bounds.applied(np.append(prev, 1.0))
    return J, rdot, prev, bounds


def test_reversal_step_is_infeasible_under_the_acceleration_box():
    """The hand-built step: scipy's LP of (5) under the box θ̇_prev ± a·dt is infeasible."""
    J, rdot, prev, _ = _reversal_step()
    res = linprog(np.r_[np.zeros(7), -1.0], A_eq=np.hstack([J, -rdot[:, None]]),
                  b_eq=np.zeros(3), bounds=[*zip(prev - A * DT, prev + A * DT, strict=True),
                                            (0, None)], method="highs")
    assert res.status == 2  # infeasible


@pytest.mark.parametrize("solver", ["daqp", "osqp-native", "exact", "clarabel-native"])
def test_a_qp_solver_keeps_the_acceleration_box_on_an_infeasible_step(solver):
    """The QP solver gets the box-keeping fallback: its command lies within a·dt of θ̇_prev
    and k ≥ 0, and its equality residual is the least one over the box (scipy's lsq_linear
    of ‖Jθ̇ − kṙ_d‖ over the same box, to the solver's accuracy)."""
    J, rdot, prev, bounds = _reversal_step()
    rd, qp, _, hard = bounds.step(_problems(J, rdot), False, ARM.q0, (0.0, J, None, J, None),
                                  None)
    assert hard and bounds.fallbacks == 1 and qp.least_squares
    ctrl = make_controller(solver)
    ctrl.reset(7, 3, np.random.default_rng(0))
    out = ctrl.step(qp, 0.0, DT, None)
    assert out.ok, out.reason
    slack = SLACK.get(solver, 1e-9)
    assert np.abs(out.w[:7] - prev).max() <= A * DT + slack
    assert out.w[7] >= -slack
    U = np.hstack([J, -rdot[:, None]])
    lsq = lsq_linear(U, np.zeros(3), bounds=(np.r_[prev - A * DT, 0.0],
                                             np.r_[prev + A * DT, np.inf]), tol=1e-12)
    best = np.linalg.norm(U @ lsq.x)
    assert best > 1e-4  # the equality cannot be met: the fallback gives on the path
    assert np.linalg.norm(U @ out.w) <= best * (1 + 1e-3) + 10 * slack


def test_a_network_keeps_the_acceleration_box_on_an_infeasible_step():
    """rnn-nt (settled first on the forward motion, ṙ_d = Jθ̇_prev, under the same box) gets
    (5) under the step's box (not the fallback's form): the applied θ̇ stays within a·dt of
    θ̇_prev over the whole period."""
    J, rdot, prev, bounds = _reversal_step()
    _, qp, _, hard = bounds.step(_problems(J, rdot), True, ARM.q0, (0.0, J, None, J, None),
                                 None)
    assert hard and bounds.fallbacks == 1 and not qp.least_squares
    ctrl = make_controller("rnn-nt")
    ctrl.reset(7, 3, np.random.default_rng(0))
    forward = KinematicQP(J, -rdot, qp.lower, qp.upper)
    for i in range(200):
        ctrl.step(forward, i * DT, DT, None)
    out = ctrl.step(qp, 200 * DT, DT, None)
    assert out.ok
    assert (out.thetadot_min >= prev - A * DT - 1e-12).all()
    assert (out.thetadot_max <= prev + A * DT + 1e-12).all()


@pytest.fixture(scope="module")
def corner_square():
    """A 5 cm square in 2 s: its first corner at 0.5 s, where a = 2 rad/s² cannot turn."""
    return make_path("square", ARM.position(ARM.q0), 0.05, 2.0, "xy")


@pytest.mark.parametrize("solver", ["daqp", "rnn-nt"])
def test_no_applied_step_breaks_the_acceleration_limit_at_a_corner(solver, corner_square):
    """Through the square's first corner every command keeps the box: its Δθ̇ stays within
    a·dt (the trace's period-end θ̇, from rest), and the corner's infeasible steps are
    counted. ``accel_max`` reads the applied motion itself, the mean velocity Δθ/dt of each
    period (from the trace's θ): for daqp's held command the same as its θ̇, and within a·dt;
    for rnn-nt's ODE at least the θ path's own differences, which keep a too (the network's
    θ̇ rate is bounded at every RK4 stage, design §2)."""
    st = RolloutSettings(t_max=0.7, acceleration_limit=A)
    res = simulate(ARM, corner_square, make_controller(solver), st, velocity_limit=V)
    n = ARM.nq
    W = res.trace[[f"thetadot_{j}" for j in range(n)]].to_numpy(float)
    dv = np.abs(np.diff(np.vstack([np.zeros(n), W]), axis=0))
    assert res.metrics["fallback_steps"] > 0
    assert dv.max() <= A * DT * (1 + 1e-6)
    T = res.trace[[f"theta_{j}" for j in range(n)]].to_numpy(float)
    mean_v = np.vstack([np.zeros(n), np.diff(T, axis=0) / DT])
    path_acc = np.abs(np.diff(mean_v, axis=0)).max() / DT
    assert res.metrics["accel_max"] >= path_acc * (1 - 1e-9)
    assert path_acc <= A * (1 + 1e-3)
    if solver == "daqp":
        assert res.metrics["accel_max"] == pytest.approx(dv.max() / DT, rel=1e-6)
        assert res.metrics["accel_excess_max"] <= A * 1e-6


def test_smoothness_metrics_by_hand():
    """θ̇ of two joints over three steps of 0.1 s, from rest: |Δθ̇|/dt = [1, 2], [3, 0], [0, 4]
    [rad/s²]; per-step max 2, 3, 4; RMS √(29/3); excess over a = (2.5, 3): 0.5 and 1."""
    import pandas as pd

    tr = pd.DataFrame({"thetadot_0": [0.1, 0.4, 0.4], "thetadot_1": [-0.2, -0.2, 0.2]})
    mx, rms, exc = smoothness(tr, 0.1, (2.5, 3.0))
    assert mx == pytest.approx(4.0)
    assert rms == pytest.approx(math.sqrt(29 / 3))
    assert exc == pytest.approx(1.0)
    assert smoothness(tr, 0.1, None)[2] == 0.0


def test_braking_bound_by_hand():
    """θ_max − θ = 0.01 rad, a = 2 rad/s²: θ̇ ≤ √(2·2·0.01) = 0.2 rad/s (the damper's own
    γ(θ_max − θ)/dt = 5 rad/s does not bind); past θ_max: the damper asks θ̇ ≤ −0.5 rad/s,
    kept inside the velocity box: −0.3;
    far from θ_min: −0.3 (the velocity box). Without an acceleration limit: 0.3."""
    lower, upper = np.full(2, -V), np.full(2, V)
    qmin, qmax = np.full(2, -2.0), np.full(2, 1.0)
    q = np.array([0.99, 1.001])
    for braking, want_hi in ((A, [0.2, -V]), (None, [V, -V])):
        damper = PositionDamper(qmin, qmax, 0.5, DT, lower, upper, braking=braking)
        box = Box(lower, upper, 0.0, math.inf)
        damper.narrow(box, q, np.zeros(2), 0.0)
        assert box.hi == pytest.approx(want_hi, abs=1e-12)
        assert box.lo == pytest.approx([-V, -V])


def test_exact_command_is_the_minimum_norm_point_of_the_optimal_face():
    """A redundant arm (7 joints, 3 rows, two zero columns) with k_max below the box's k*:
    the optimal face is {Jθ̇ = k_max ṙ_d} ∩ box, whose minimum-norm point is J⁺ k_max ṙ_d
    (numpy's pinv) when that lies in the box; exact's command is that point (zero on the
    zero columns), not a vertex."""
    r, J = ARM.kinematics(ARM.q0)
    rdot = np.array([0.03, 0.01, 0.0])
    k_max = 0.5
    want = np.linalg.pinv(J) @ (k_max * rdot)
    assert np.abs(want).max() < V  # the pinv point lies inside the box
    qp = KinematicQP(J, rdot, np.full(7, -V), np.full(7, V), k_max=k_max)
    out = make_controller("exact").step(qp, 0.0, DT, None)
    assert out.w[7] == pytest.approx(k_max, rel=1e-12)
    assert out.w[:7] == pytest.approx(want, abs=1e-9)


def test_exact_command_is_smooth_along_a_circle():
    """On the paper's circle (r = 0.15 m, S = 12 s; velocity limits only) exact's command
    moves little from step to step: the median over steps of max_j |Δθ̇_j| is far below the
    0.3 rad/s a vertex switch costs (the LP vertex: 0.3; measured 2.4e-4 rad/s, as DAQP's)."""
    path = make_path("circle", ARM.position(ARM.q0), 0.15, 12.0, "xy")
    res = simulate(ARM, path, make_controller("exact"), RolloutSettings(t_max=0.3),
                   velocity_limit=V)
    W = res.trace[[f"thetadot_{j}" for j in range(ARM.nq)]].to_numpy(float)
    assert np.median(np.abs(np.diff(W, axis=0)).max(axis=1)) < 0.01
