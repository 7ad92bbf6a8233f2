"""Tests that protect the headline numbers (issue 16): every figure users read — k*, k_opt,
pos_err, vel_violation, eq_residual, task_time_s, failures — and the behaviours behind them
(each noise channel, hold versus stop, warm starts, verification, resume), each against an
expected value computed here independently of the code under test: by hand, by
``scipy.integrate`` or by an LP built directly from J, ṙ_d, b and the bounds."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import linprog

from toknet_bench import Circle, load_robot
from toknet_bench.loop.controllers import (
    Controller,
    StepOutput,
    make_controller,
    register_controller,
)
from toknet_bench.loop.metrics import run_metrics
from toknet_bench.loop.rollout import KStarTracker, RolloutSettings, simulate
from toknet_bench.problem.noise import HarmonicNoise, NoiseSpec
from toknet_bench.solvers import QPSolver, make_solver, register_solver, verify
from toknet_bench.solvers.base import failure
from toknet_bench.solvers.qpsolvers_backend import QpsolversSolver

ROBOT = load_robot("paper-arm")
N = ROBOT.nq
START = ROBOT.position(ROBOT.q0)
LIMIT = 0.3
DT = 1e-3


def circle(radius: float = 0.02, S: float = 0.1) -> Circle:
    return Circle(START, radius, S, "xy")


def lp_w(J: np.ndarray, rdot: np.ndarray, b: np.ndarray, limit: float) -> np.ndarray:
    """argmax k s.t. Jθ̇ − kṙ_d = b, |θ̇| ≤ limit, k ≥ 0: the LP of (5) built here."""
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([J, -rdot[:, None]]), b_eq=b,
                  bounds=[(-limit, limit)] * n + [(0, None)], method="highs")
    assert res.status == 0
    return res.x


def phi_by_hand(noise: HarmonicNoise):
    """φ(t) written out here from the noise's parameters (not ``HarmonicNoise.value``)."""
    def f(t: float) -> float:
        return noise.bias + sum(a * math.sin(2 * math.pi * fr * t + p) for a, fr, p in
                                zip(noise.amplitudes, noise.frequencies, noise.phases,
                                    strict=True))
    return f


def thetas(trace: pd.DataFrame) -> np.ndarray:
    return trace[[f"theta_{j}" for j in range(N)]].to_numpy()


def thetadots(trace: pd.DataFrame) -> np.ndarray:
    return trace[[f"thetadot_{j}" for j in range(N)]].to_numpy()


class ConstantCommand(Controller):
    """Applies the same command ``[θ̇; k]`` every period (zero-order hold, no solve)."""

    name = "test-constant"

    def __init__(self, thetadot: np.ndarray, k: float) -> None:
        self.w = np.r_[np.asarray(thetadot, float), float(k)]

    def reset(self, n, m, rng):
        pass

    def step(self, qp, t, dt, state_noise):
        v = self.w[:-1]
        return StepOutput(v * dt, self.w[-1] * dt, self.w.copy(), v.copy(), v.copy(), None,
                          True, "ok", "", 0.0, 0.0, None)


class SeenJacobians(ConstantCommand):
    """A zero command that records the Jacobian and position error it is given each period."""

    name = "test-seen"

    def __init__(self) -> None:
        super().__init__(np.zeros(N), 0.0)
        self.J: list[np.ndarray] = []

    def step(self, qp, t, dt, state_noise):
        self.J.append(qp.J.copy())
        return super().step(qp, t, dt, state_noise)


class HalfSpeed(Controller):
    """Applies half of the LP optimum it computes itself (linprog): k = k*/2, feasible."""

    name = "test-half-speed"

    def reset(self, n, m, rng):
        pass

    def step(self, qp, t, dt, state_noise):
        w = 0.5 * lp_w(qp.J, qp.rdot_d, qp.b, LIMIT)
        v = w[:-1]
        return StepOutput(v * dt, w[-1] * dt, w, v, v, None, True, "ok", "", 0.0, 0.0, None)


# -- k_opt, pos_err, vel_violation, eq_residual, failures, task_time_s -------------------------


def test_run_metrics_on_a_hand_made_trace():
    trace = pd.DataFrame({
        "k": [1.0, 2.0, 3.0, 4.0, 5.0],
        "k_star": [2.0, 4.0, math.nan, 0.0, 10.0],  # NaN and 0 are left out of k_opt
        "pos_err": [0.0, 3.0, 4.0, 0.0, 1.0],
        "bound_violation": [0.0, 0.25, 0.0, 0.5, 0.0],
        "eq_residual": [1e-3, 0.0, 2e-3, 0.0, 0.0],
        "solve_time_s": [1.0, 2.0, 3.0, 4.0, 100.0],
        "build_time_s": [0.5, 0.5, 0.25, 0.5, 0.5],
        "ok": [True, False, True, False, False],
    })
    m = run_metrics(trace, "completed", 0.123, 2.0, 7.0)
    assert m["status"] == "completed" and m["task_time_s"] == 0.123 and m["wall_s"] == 7.0
    assert m["k_opt_mean"] == pytest.approx(0.5)  # k/k*: 1/2, 2/4, 5/10 (not k*/k = 2)
    assert m["k_opt_min"] == pytest.approx(0.5)
    assert m["pos_err_max_m"] == 4.0
    errs = np.array([0.0, 3.0, 4.0, 0.0, 1.0, 2.0])  # the final error counts too
    assert m["pos_err_rms_m"] == pytest.approx(math.sqrt((errs ** 2).mean()))
    assert m["vel_violation_max"] == 0.5 and m["eq_residual_max"] == 2e-3
    assert m["solve_time_median_s"] == 3.0
    assert m["solve_time_p95_s"] == pytest.approx(4.0 + 0.8 * 96.0)  # linear interpolation
    assert m["build_time_median_s"] == 0.5
    assert m["failures"] == 3 and m["steps"] == 5
    # distinct ratios: mean and min differ, and a final error larger than all steps wins
    trace["k_star"] = [4.0, 4.0, 1.0, 8.0, 5.0]
    m = run_metrics(trace, "t_max_reached", math.nan, 9.0, 0.0)
    assert m["k_opt_mean"] == pytest.approx(np.mean([0.25, 0.5, 3.0, 0.5, 1.0]))
    assert m["k_opt_min"] == pytest.approx(0.25)
    assert m["pos_err_max_m"] == 9.0
    assert math.isnan(m["task_time_s"])
    # a negative k* (infeasible-looking row) is left out too, not counted as a negative ratio
    trace["k_star"] = [4.0, -2.0, 1.0, 8.0, 5.0]
    m = run_metrics(trace, "t_max_reached", math.nan, 9.0, 0.0)
    assert m["k_opt_mean"] == pytest.approx(np.mean([0.25, 3.0, 0.5, 1.0]))
    assert m["k_opt_min"] == pytest.approx(0.25)
    # the same trace with object-dtype columns (as from a concat with missing values)
    again = run_metrics(trace.astype(object), "t_max_reached", math.nan, 9.0, 0.0)
    for key, value in m.items():
        assert again[key] == pytest.approx(value, nan_ok=True), key
    assert again["failures"] == 3
    empty = run_metrics(trace.iloc[:0], "failed", math.nan, math.nan, 0.0)
    assert math.isnan(empty["k_opt_mean"]) and math.isnan(empty["pos_err_max_m"])
    assert empty["failures"] == 0 and empty["steps"] == 0


def test_k_opt_is_applied_over_optimal_in_the_loop():
    """A controller applying exactly half of its own LP optimum: k_opt = 0.5 every step (an
    inverted ratio would give 2), and k* in the trace is the LP optimum at each state."""
    path = circle()
    res = simulate(ROBOT, path, HalfSpeed(), RolloutSettings(t_max=0.03), velocity_limit=LIMIT)
    m, tr = res.metrics, res.trace
    assert m["k_opt_mean"] == pytest.approx(0.5, abs=1e-7)
    assert m["k_opt_min"] == pytest.approx(0.5, abs=1e-7)
    th = thetas(tr)
    for i in (0, 11, len(tr) - 1):
        k_lp = lp_w(ROBOT.jacobian(th[i]), path.velocity(tr["s"].iat[i]), np.zeros(3), LIMIT)[-1]
        assert tr["k_star"].iat[i] == pytest.approx(k_lp, rel=1e-7)
        assert tr["k"].iat[i] == pytest.approx(0.5 * k_lp, rel=1e-7)


def test_task_time_is_interpolated_within_the_last_step():
    """Constant k = 0.7 on a path of S = 0.1 s: the task takes S/k = 0.142857… s exactly, not
    the 0.143 s of the step in which s crosses S."""
    res = simulate(ROBOT, circle(S=0.1), ConstantCommand(np.zeros(N), 0.7),
                   RolloutSettings(t_max=1.0), velocity_limit=LIMIT)
    m = res.metrics
    assert m["status"] == "completed"
    assert m["task_time_s"] == pytest.approx(0.1 / 0.7, abs=1e-12)
    assert m["steps"] == 143


def test_pos_err_of_a_robot_that_stands_still():
    """θ̇ = 0 and k = 0.5: the hand stays at r(q0) while r_d(s) moves, s = 0.5·t; pos_err is
    |r_d(s_i) − r(q0)| and the final state (after the last period) counts in the maximum."""
    path = circle(0.02, 0.1)
    res = simulate(ROBOT, path, ConstantCommand(np.zeros(N), 0.5), RolloutSettings(t_max=0.05),
                   velocity_limit=LIMIT)
    tr, m = res.trace, res.metrics
    s = 0.5 * DT * np.arange(50)
    np.testing.assert_allclose(tr["s"], s, atol=1e-15)
    err = np.array([np.linalg.norm(path.position(x) - START) for x in s])
    np.testing.assert_allclose(tr["pos_err"], err, atol=1e-12)
    final = np.linalg.norm(path.position(0.025) - START)  # after the 50th period
    assert final > err.max()
    assert m["pos_err_max_m"] == pytest.approx(final, abs=1e-12)
    assert m["pos_err_rms_m"] == pytest.approx(math.sqrt(np.mean(np.r_[err, final] ** 2)),
                                               abs=1e-12)
    assert m["status"] == "t_max_reached" and m["steps"] == 50


def test_vel_violation_and_eq_residual_of_a_known_command():
    """A command 0.1 rad/s over joint 2's limit and not solving Jθ̇ = kṙ_d: the violation is 0.1
    and the residual ‖Jθ̇ − kṙ_d‖∞ at each state, both computed here."""
    v = np.zeros(N)
    v[2], v[4] = LIMIT + 0.1, -0.05
    path = circle()
    res = simulate(ROBOT, path, ConstantCommand(v, 0.4), RolloutSettings(t_max=0.02),
                   velocity_limit=LIMIT)
    tr, m = res.trace, res.metrics
    np.testing.assert_allclose(tr["bound_violation"], 0.1, atol=1e-15)
    assert m["vel_violation_max"] == pytest.approx(0.1, abs=1e-15)
    th = thetas(tr)
    np.testing.assert_allclose(th, ROBOT.q0 + np.outer(np.arange(len(tr)) * DT, v), atol=1e-14)
    res_hand = [np.abs(ROBOT.jacobian(th[i]) @ v - 0.4 * path.velocity(tr["s"].iat[i])).max()
                for i in range(len(tr))]
    np.testing.assert_allclose(tr["eq_residual"], res_hand, rtol=1e-10)
    assert m["eq_residual_max"] == pytest.approx(max(res_hand), rel=1e-10)
    assert m["failures"] == 0


# -- the noise channels -------------------------------------------------------------------------

NOISE = HarmonicNoise(0.02, (0.05, 0.03), (37.0, 413.0), (0.3, 1.1),
                      weights=tuple(np.linspace(0.5, 2.0, N)))


def test_actuation_noise_moves_theta_by_its_integral():
    """A zero command under actuation noise: θ(t) = q0 + w·∫₀ᵗ φ exactly (quad of φ written
    out here); the same constant command with and without noise differs by that integral."""
    register_controller("test-zero", lambda **kw: ConstantCommand(np.zeros(N), 0.0))
    spec = NoiseSpec(NOISE, "actuation", "act")
    res = simulate(ROBOT, circle(), make_controller("test-zero"), RolloutSettings(t_max=0.04),
                   spec, velocity_limit=LIMIT)
    phi, wts = phi_by_hand(NOISE), np.linspace(0.5, 2.0, N)
    ints = np.array([quad(phi, 0.0, i * DT, epsabs=1e-14, limit=200)[0] for i in range(40)])
    np.testing.assert_allclose(thetas(res.trace), ROBOT.q0 + np.outer(ints, wts), atol=1e-13)
    assert np.abs(ints).max() > 1e-4  # the noise moved the robot
    v = np.full(N, 0.2)
    clean = simulate(ROBOT, circle(), ConstantCommand(v, 0.5), RolloutSettings(t_max=0.04),
                     velocity_limit=LIMIT)
    noisy = simulate(ROBOT, circle(), ConstantCommand(v, 0.5), RolloutSettings(t_max=0.04),
                     spec, velocity_limit=LIMIT)
    np.testing.assert_allclose(thetas(noisy.trace) - thetas(clean.trace), np.outer(ints, wts),
                               atol=1e-13)
    # the applied θ̇ = v + w·φ(t): its largest excursion past ±LIMIT, sampled densely here
    ts = np.linspace(0.0, 0.04, 40001)
    applied = 0.2 + np.multiply.outer([phi(t) for t in ts], wts)
    expected = max(0.0, (applied - LIMIT).max(), (-LIMIT - applied).max())
    assert expected > 0.01
    # (the loop samples φ at ≥ 9 points a period: within 1 % of the dense maximum, never above)
    assert expected * 0.99 <= noisy.metrics["vel_violation_max"] <= expected + 1e-12
    assert clean.metrics["vel_violation_max"] == 0.0


def test_measurement_noise_distorts_only_the_controller_view():
    """The controller's J is the Jacobian at q + w·φ(t); the robot itself does not move."""
    ctrl = SeenJacobians()
    res = simulate(ROBOT, circle(), ctrl, RolloutSettings(t_max=0.01),
                   NoiseSpec(NOISE, "measurement", "meas"), velocity_limit=LIMIT)
    phi, wts = phi_by_hand(NOISE), np.linspace(0.5, 2.0, N)
    assert len(ctrl.J) == 10
    for i, J in enumerate(ctrl.J):
        np.testing.assert_allclose(J, ROBOT.jacobian(ROBOT.q0 + wts * phi(i * DT)), atol=1e-13)
    assert (thetas(res.trace) == ROBOT.q0).all()
    assert np.abs(ctrl.J[3] - ROBOT.jacobian(ROBOT.q0)).max() > 1e-4


class Recording(QPSolver):
    """DAQP through its qpsolvers adapter, recording every answer; fails on chosen calls
    (0-based) with a reason, as a real solver failure would be reported."""

    name = "test-recording"

    def __init__(self, settings=None, fail_on: tuple[int, ...] = ()) -> None:
        super().__init__(settings)
        self.inner = make_solver("daqp")
        self.fail_on = set(fail_on)
        self.calls = 0
        self.answers: list[np.ndarray] = []

    def _solve(self, qp, warm_start):
        i, self.calls = self.calls, self.calls + 1
        if i in self.fail_on:
            return failure("forced", f"forced failure on call {i}")
        sol = self.inner.solve(qp, warm_start)
        self.answers.append(sol.w.copy())
        return sol


def test_state_noise_is_continuous_across_periods():
    """A QP solver under state noise: its applied command w obeys ẇ = (w_QP − w)/ε + φ(t) with
    w_QP held over each period and φ running on in absolute time (solve_ivp, period by period,
    from w = w_QP at t = 0). A noise restarted at t = 0 every period is off by ~ε·A."""
    noise = HarmonicNoise(0.5, (30.0, 20.0), (137.0, 911.0), (0.3, 1.2))
    register_solver("test-recording", Recording)
    ctrl = make_controller("test-recording", epsilon=1e-4)
    res = simulate(ROBOT, circle(), ctrl, RolloutSettings(t_max=0.008, epsilon=1e-4),
                   NoiseSpec(noise, "state", "st"), velocity_limit=LIMIT)
    tr, answers = res.trace, ctrl.solver.answers
    assert len(answers) == len(tr) == 8
    phi, eps = phi_by_hand(noise), 1e-4
    w = answers[0].copy()
    s = 0.0
    for i, target in enumerate(answers):
        t0 = i * DT
        sol = solve_ivp(lambda t, x, tg=target: np.r_[(tg - x[:N + 1]) / eps + phi(t), x[N]],
                        (t0, t0 + DT), np.r_[w, 0.0], method="Radau", rtol=1e-11, atol=1e-13)
        w, ds = sol.y[:N + 1, -1], sol.y[N + 1, -1]
        np.testing.assert_allclose(thetadots(tr)[i], w[:N], atol=1e-8)
        assert tr["k_cmd"].iat[i] == pytest.approx(w[N], abs=1e-8)
        assert tr["s"].iat[i] == pytest.approx(s, abs=1e-9)
        assert tr["k"].iat[i] == pytest.approx(ds / DT, abs=1e-7)
        s += ds
    # phase continuity matters here: φ at a period's end differs from φ(dt)
    assert abs(phi(5 * DT) - phi(DT)) > 1.0


# -- hold versus stop, failures -----------------------------------------------------------------


@pytest.mark.parametrize("policy", ["hold", "stop"])
def test_hold_reapplies_the_last_command_and_stop_stands_still(policy):
    register_solver("test-fail-5-6", lambda settings=None: Recording(settings, (5, 6)))
    ctrl = make_controller("test-fail-5-6", failure_policy=policy)
    res = simulate(ROBOT, circle(), ctrl, RolloutSettings(t_max=0.012), velocity_limit=LIMIT)
    tr, m = res.trace, res.metrics
    assert m["failures"] == 2 and list(np.flatnonzero(~tr["ok"].to_numpy())) == [5, 6]
    assert tr["status"].iat[5] == "forced"
    th, vd = thetas(tr), thetadots(tr)
    last = ctrl.solver.answers[4]  # the answer of the step before the failures
    np.testing.assert_array_equal(vd[4], last[:N])
    for i in (5, 6):
        if policy == "hold":
            np.testing.assert_array_equal(vd[i], last[:N])
            assert tr["k"].iat[i] == pytest.approx(last[N], rel=1e-12)
            np.testing.assert_allclose(th[i + 1] - th[i], last[:N] * DT, atol=1e-15)
            assert tr["s"].iat[i + 1] - tr["s"].iat[i] == pytest.approx(last[N] * DT, rel=1e-9)
        else:
            np.testing.assert_array_equal(vd[i], 0.0)
            assert tr["k"].iat[i] == 0.0
            np.testing.assert_array_equal(th[i + 1], th[i])
            assert tr["s"].iat[i + 1] == tr["s"].iat[i]
    # after the failures the solver's own answers are applied again
    np.testing.assert_array_equal(vd[7], ctrl.solver.answers[5][:N])
    assert m["status"] == "t_max_reached"


# -- warm starts, verification of a lying backend ------------------------------------------------


def test_osqp_native_warm_start_cuts_iterations():
    """On the same 300-step circle sequence, the kept, warm-started OSQP needs far fewer
    iterations (median) than OSQP set up cold every step (measured: 25 vs 450)."""
    from toknet_bench.solvers.osqp_native import OsqpNative
    from toknet_bench.solvers.timing import circle_sequence

    seq = list(circle_sequence(300))
    medians = {}
    for warm in (True, False):
        solver = OsqpNative(make_solver("osqp-native").settings, warm=warm)
        iters, prev = [], None
        for qp in seq:
            sol = solver.solve(qp, warm_start=prev)
            assert sol.found, sol.reason
            iters.append(sol.iterations)
            prev = sol.w
        medians[warm] = float(np.median(iters))
    assert medians[True] < 0.3 * medians[False], medians


class HalfAnswer(QpsolversSolver):
    """The qpsolvers OSQP backend, but returning half its answer while claiming success."""

    backend = "osqp"

    def _call(self, problem):
        res = super()._call(problem)
        res.x = 0.5 * res.x
        return res


class TruncatedAnswer(QpsolversSolver):
    backend = "osqp"

    def _call(self, problem):
        res = super()._call(problem)
        res.x = res.x[: len(res.x) // 2]
        return res


def test_verification_catches_a_backend_returning_half_its_answer():
    from toknet_bench.problem.formulation import KinematicQP

    J = ROBOT.jacobian(ROBOT.q0)
    rdot, b = np.array([0.05, -0.02, 0.01]), np.array([0.002, 0.0, -0.001])
    qp = KinematicQP(J, rdot, -LIMIT * np.ones(N), LIMIT * np.ones(N), b)
    w_lp = lp_w(J, rdot, b, LIMIT)
    sol = HalfAnswer(make_solver("osqp", "high-accuracy").settings).solve(qp)
    assert sol.found  # it claims success
    v = verify(qp, sol, w_lp[-1], 1e-3)
    assert not v.success
    assert v.k_gap == pytest.approx(0.5, abs=1e-3)
    assert v.primal_residual >= 0.5 * np.abs(b).max() - 1e-6  # Υ(w/2) − b = −b/2
    assert "k_gap" in v.reason and "primal_residual" in v.reason
    honest = make_solver("osqp", "high-accuracy").solve(qp)
    assert verify(qp, honest, w_lp[-1], 1e-3).success
    cut = TruncatedAnswer(make_solver("osqp", "high-accuracy").settings).solve(qp)
    assert not cut.found and "shape" in cut.reason


# -- k* tracker, resume ------------------------------------------------------------------------


def test_kstar_tracker_checks_every_nth_step_and_matches_the_lp():
    from toknet_bench.problem.formulation import KinematicQP

    tracker = KStarTracker(check_every=3)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = ROBOT.q0 + 0.05 * rng.normal(size=N)
        J = ROBOT.jacobian(q)
        rdot, b = np.array([0.04, 0.01, -0.02]), 1e-3 * rng.normal(size=3)
        k = tracker.k_star(KinematicQP(J, rdot, -LIMIT * np.ones(N), LIMIT * np.ones(N), b))
        assert k == pytest.approx(lp_w(J, rdot, b, LIMIT)[-1], rel=1e-7)
    s = tracker.summary()
    assert s["kstar_checks"] == 4 and s["kstar_disagreements"] == 0  # steps 0, 3, 6, 9
    assert 0.0 <= s["kstar_check_max_rel_diff"] <= 1e-9


def test_kstar_checks_are_of_the_scheduled_steps_qps_even_when_their_arrays_are_reused():
    """The checks run when the loop ends (KStarTracker.finish), on the QPs of the scheduled
    steps as they were then: a caller that reuses its J buffer after a step does not change
    what is checked. Expected: the same LPs checked one by one, built here."""
    from toknet_bench.problem.formulation import KinematicQP
    from toknet_bench.reference.kstar import check_reference

    tracker = KStarTracker(check_every=2)
    rng = np.random.default_rng(5)
    J_buf = np.empty((3, N))
    expected = []
    for i in range(6):
        J_buf[:] = ROBOT.jacobian(ROBOT.q0 + 0.05 * rng.normal(size=N))
        qp = KinematicQP.trusted(J_buf, np.array([0.04, 0.01, -0.02]), -LIMIT * np.ones(N),
                                 LIMIT * np.ones(N), np.zeros(3), math.inf, 0.0, np.zeros(3))
        if i % 2 == 0:
            expected.append(check_reference(qp.copy()).rel_diff)
        tracker.k_star(qp)
    J_buf[:] = 0.0  # the buffer's last use: a QP of it has no feasible k > 0 left to check
    s = tracker.summary()
    assert s["kstar_checks"] == 3 and s["kstar_disagreements"] == 0
    assert s["kstar_check_max_rel_diff"] == max(expected)
    assert tracker.summary()["kstar_checks"] == 3  # finish() runs each check once


def test_resume_reruns_nothing(tmp_path):
    from toknet_bench.run.runner import run_suite
    from toknet_bench.suite.load import parse_suite

    suite = parse_suite({
        "name": "resume", "solvers": ["exact", "daqp"], "t_max": 0.05,
        "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.05}],
        "noise": [{"name": "none", "velocity_limit": 0.3}], "seeds": [0],
    })
    executed: list[str] = []
    kw = dict(report=False, progress=False, on_result=lambda task, out: executed.append(task))
    first = run_suite(suite, tmp_path, **kw)
    assert len(executed) == 2 and first.skipped == 0
    files = sorted((tmp_path / "records" / "runs").glob("*.json")) + \
        sorted((tmp_path / "traces").glob("*.parquet"))
    assert len(files) == 4
    mtimes = {f: f.stat().st_mtime_ns for f in files}
    executed.clear()
    again = run_suite(suite, tmp_path, resume=True, **kw)
    assert executed == [] and again.skipped == 2
    assert {f: f.stat().st_mtime_ns for f in files} == mtimes
    run_suite(suite, tmp_path, resume=False, **kw)  # without --resume everything runs again
    assert len(executed) == 2


def test_shifted_geometric_means_by_hand():
    from toknet_bench.results.stats import normalized_sgm, shifted_geometric_mean

    # exp(mean(log(t + 1))) − 1 of [1, 3]: √(2·4) − 1; NaN ignored; nothing left → NaN
    assert shifted_geometric_mean(np.array([1.0, 3.0, math.nan]), 1.0) == \
        pytest.approx(math.sqrt(8.0) - 1.0)
    assert shifted_geometric_mean(np.array([2.0]), 0.5) == pytest.approx(2.0)
    assert math.isnan(shifted_geometric_mean(np.array([math.nan]), 1.0))
    # a missing time (None, as in an object column) is NaN, ignored
    assert shifted_geometric_mean([1.0, None, 3.0], 1.0) == pytest.approx(math.sqrt(8.0) - 1.0)
    table = pd.DataFrame({"solver": ["a", "a", "b", "b", "c"],
                          "t": [1.0, 3.0, 1.0, 1.0, 7.0]})
    # shifted means: a √8, b 2, c 8 → divided by the best (b), not shifted back
    best = {"a": math.sqrt(8.0) / 2.0, "b": 1.0, "c": 4.0}
    assert normalized_sgm(table, "solver", "t", 1.0).to_dict() == pytest.approx(best)
    table["t"] = table["t"].astype(object)  # the same times in an object column
    assert normalized_sgm(table, "solver", "t", 1.0).to_dict() == pytest.approx(best)


def test_noise_value_and_integral_by_hand():
    """φ and ∫φ of harmonics written out here, including a zero-frequency harmonic (a constant
    A·sin ψ) and a 1-Hz one; bad parameters are named in the error."""
    from toknet_bench.errors import ToknetError

    dc = HarmonicNoise(0.7, (2.0,), (0.0,), (0.5,))
    assert dc.value(0.3) == pytest.approx(0.7 + 2.0 * math.sin(0.5))
    assert dc.integral(0.1, 0.4) == pytest.approx((0.7 + 2.0 * math.sin(0.5)) * 0.3, rel=1e-12)
    assert HarmonicNoise(0.0, (1.0,), (3.0,), (0.0,)).frequencies == (3.0,)
    listed = HarmonicNoise(1, [2], [3], [0], weights=[1, 2])  # lists of ints → float tuples
    assert (listed.bias, listed.amplitudes, listed.frequencies, listed.phases, listed.weights) \
        == (1.0, (2.0,), (3.0,), (0.0,), (1.0, 2.0))
    assert all(type(x) is float for x in (listed.bias, *listed.amplitudes, *listed.phases))
    assert HarmonicNoise(0.0, (1.0,), (0.5,), (0.0,)).frequencies == (0.5,)  # f < 1 Hz is fine
    one = HarmonicNoise(0.25, (1.5,), (1.0,), (0.2,))
    expected = 0.25 * 0.3 + 1.5 / (2 * math.pi) * (math.cos(2 * math.pi * 0.1 + 0.2)
                                                     - math.cos(2 * math.pi * 0.4 + 0.2))
    assert one.integral(0.1, 0.4) == pytest.approx(expected, rel=1e-12)
    ts = np.array([0.0, 0.1, 0.37])
    np.testing.assert_allclose(one.value(ts), 0.25 + 1.5 * np.sin(2 * math.pi * ts + 0.2),
                               rtol=1e-14)
    assert isinstance(one.value(1), float)
    assert one.weight_vector(3).tolist() == [1.0, 1.0, 1.0]
    w = HarmonicNoise(0.0, (1.0,), (5.0,), (0.0,), weights=(1, 2, 3)).weight_vector(3)
    assert w.dtype == float and w.tolist() == [1.0, 2.0, 3.0]
    for kwargs, word in (({"amplitudes": (1.0, math.nan), "frequencies": (1.0, 2.0),
                           "phases": (0.0, 0.0)}, "amplitudes"),
                         ({"amplitudes": (1.0,), "frequencies": (math.inf,),
                           "phases": (0.0,)}, "frequencies"),
                         ({"amplitudes": (1.0,), "frequencies": (1.0,),
                           "phases": ("x",)}, "phases"),
                         ({"amplitudes": (1.0,), "frequencies": (1.0,), "phases": (0.0,),
                           "weights": ((1.0, 2.0),)}, "weights")):
        with pytest.raises(ToknetError, match=f"^{word} "):
            HarmonicNoise(**kwargs)


def test_closed_form_route_and_its_fallback_at_m6():
    """m = 3: the closed form answers; m = 6 (and b left out): DAQP answers, says so, and both
    equal the LP built here — finite k_max included."""
    import inspect

    from toknet_bench.problem.formulation import KinematicQP
    from toknet_bench.reference.kstar import check_reference, fast_optimal_k, solve_reference

    rng = np.random.default_rng(8)
    q = ROBOT.q0 + 0.1 * rng.normal(size=N)
    J3, J6 = ROBOT.jacobian(q), ROBOT.jacobian(q, True)
    v3 = np.array([0.05, -0.02, 0.01])
    v6 = np.r_[v3, 0.0, 0.0, 0.0]
    lo, hi = -LIMIT * np.ones(N), LIMIT * np.ones(N)
    for J, v, fell in ((J3, v3, False), (J6, v6, True)):
        k_lp = lp_w(J, v, np.zeros(len(v)), LIMIT)[-1]
        k, status, fell_back = fast_optimal_k(J, v, lo, hi)  # b = None
        assert (status, fell_back) == ("optimal", fell) and k == pytest.approx(k_lp, rel=1e-8)
        capped, _, _ = fast_optimal_k(J, v, lo, hi, None, 0.5 * k_lp)
        assert capped == pytest.approx(0.5 * k_lp, rel=1e-12)
        sol = solve_reference(KinematicQP(J, v, lo, hi), "closed-form")
        assert sol.method == ("daqp" if fell else "closed-form") and sol.fell_back == fell
        assert sol.message == ("optimal (closed form fell back to DAQP)" if fell else "optimal")
        assert 0.0 <= sol.time_s < 1.0
    # the loop's cross-check compares k* at 1e-9 relative (docs/design.md §8)
    assert inspect.signature(check_reference).parameters["rtol"].default == 1e-9


def test_highs_reports_infeasible_and_the_comparison_edges():
    """HiGHS on an LP with b outside Z = {Jθ̇}: infeasible, said by HiGHS; the relative
    difference of a NaN or an infinite k* is inf; agreement includes rel = rtol."""
    from toknet_bench.problem.formulation import KinematicQP
    from toknet_bench.reference.kstar import (
        ReferenceSolution,
        compare_solutions,
        relative_difference,
        solve_reference,
    )

    J = ROBOT.jacobian(ROBOT.q0)
    lo, hi = -LIMIT * np.ones(N), LIMIT * np.ones(N)
    far = KinematicQP(J, np.array([0.05, 0.0, 0.0]), lo, hi, np.array([10.0, 0.0, 0.0]))
    sol = solve_reference(far, "highs")
    assert (sol.status, sol.method) == ("infeasible", "highs") and math.isnan(sol.k)
    assert "nfeasible" in sol.message
    ok = solve_reference(KinematicQP(J, np.array([0.05, 0.0, 0.0]), lo, hi), "highs")
    assert ok.status == "optimal" and ok.message == "Optimal" and ok.w.dtype == float
    for a, b in ((math.inf, 1.0), (1.0, math.inf), (math.nan, 1.0), (1.0, math.nan)):
        assert relative_difference(a, b) == math.inf, (a, b)
    assert relative_difference(math.inf, math.inf) == 0.0
    assert relative_difference(2.0, -2.0) == 2.0
    s1 = ReferenceSolution(1.0, None, "optimal", "daqp", "", 0.0)
    s2 = ReferenceSolution(1.0 - 3e-10, None, "optimal", "highs", "", 0.0)
    rel = relative_difference(1.0, 1.0 - 3e-10)
    assert compare_solutions(s1, s2, rtol=rel) == (rel, True)
