"""Closed-loop rollouts: the exact controller is optimal and feasible; convergence in dt;
noise channels; k* independent of the controller; the trace's columns; the controllers'
open-loop snapshot mode; every registered solver completes a short rollout or says why not."""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import linprog

from toknet_bench import Circle, KinematicQP, Square, ToknetError, load_robot
from toknet_bench.loop.controllers import (
    Controller,
    StepOutput,
    controller_availability,
    make_controller,
)
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.noise import (
    ActuationNoise,
    HarmonicNoise,
    MeasurementNoise,
    NoiseChannel,
    NoiseSpec,
    StateNoise,
    make_channel,
    noise_preset,
)

ROBOT = load_robot("paper-arm")
START = ROBOT.position(ROBOT.q0)


def _circle(radius=0.05, S=2.0):
    return Circle(START, radius, S, "xy")


def _linprog_k(J, rdot, b, limit):
    """max k s.t. Jθ̇ − kṙ_d = b, |θ̇| ≤ limit (a scalar or one per joint), k ≥ 0: the LP of
    (5), built here directly."""
    m, n = J.shape
    lim = np.broadcast_to(np.asarray(limit, dtype=float), (n,))
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([J, -rdot[:, None]]), b_eq=b,
                  bounds=[(-v, v) for v in lim] + [(0, None)], method="highs")
    assert res.status == 0
    return res.x[-1]


def test_exact_rollout_is_optimal_and_feasible():
    res = simulate(ROBOT, Square(START, 0.06, 3.0, "xy"), make_controller("exact"),
                   RolloutSettings(t_max=3.0), velocity_limit=0.3)
    m = res.metrics
    assert m["status"] == "completed"
    assert m["k_opt_mean"] == pytest.approx(1.0, abs=1e-9)
    assert m["k_opt_min"] == pytest.approx(1.0, abs=1e-9)
    assert m["vel_violation_max"] == 0.0
    assert m["eq_residual_max"] < 1e-12
    assert m["kstar_disagreements"] == 0 and m["kstar_checks"] >= m["steps"] // 100
    tr = res.trace
    assert len(tr) == m["steps"] and (tr["k"] > 1.0).all()  # faster than nominal
    # k jumps at the square's corners: the largest step-to-step changes sit at the corners
    jumps = np.abs(np.diff(tr["k"].to_numpy()))
    s_at = tr["s"].to_numpy()[1:][np.argsort(jumps)[-3:]]
    assert np.allclose(np.sort(s_at), [0.75, 1.5, 2.25], atol=0.02)


def test_position_error_falls_with_control_dt():
    errs = []
    dts = [4e-3, 2e-3, 1e-3]
    for dt in dts:
        res = simulate(ROBOT, _circle(0.05, 1.0), make_controller("exact"),
                       RolloutSettings(control_dt=dt, t_max=1.0), velocity_limit=0.3)
        errs.append(res.metrics["pos_err_max_m"])
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert (np.diff(errs) < 0).all(), errs
    assert np.all((orders > 0.8) & (orders < 1.2)), orders  # first order in dt


def test_actuation_noise_integral_matches_numerical():
    noise = HarmonicNoise(0.01, (0.02, 0.01), (37.0, 410.0), (0.3, 1.1))
    for t0 in (0.0, 0.0137, 1.5):
        num, _ = quad(noise.value, t0, t0 + 1e-3, epsabs=1e-15, epsrel=1e-12)
        assert noise.integral(t0, t0 + 1e-3) == pytest.approx(num, rel=1e-10, abs=1e-16)
    # and in the loop: the noisy run of the same controller moves θ by the noise integral on
    # top of its commands (θ_{i+1} − θ_i − θ̇_i·dt = ∫φ over step i); the θ-by-∫φ check with a
    # zero command is tests/test_headline.py::test_actuation_noise_moves_theta_by_its_integral
    res = simulate(ROBOT, _circle(), make_controller("exact"),
                   RolloutSettings(t_max=0.05), NoiseSpec(noise, "actuation", "act"),
                   velocity_limit=0.3)
    assert res.metrics["steps"] == 50
    tr = res.trace
    th = tr[[f"theta_{j}" for j in range(ROBOT.nq)]].to_numpy()
    cmd = tr[[f"thetadot_{j}" for j in range(ROBOT.nq)]].to_numpy()
    for i in (0, 17, 48):
        num, _ = quad(noise.value, i * 1e-3, (i + 1) * 1e-3, epsabs=1e-15, epsrel=1e-12)
        np.testing.assert_allclose(th[i + 1] - th[i] - cmd[i] * 1e-3, num, rtol=0, atol=1e-14)
    assert res.metrics["vel_violation_max"] > 0  # noise pushes the applied velocity out


def test_measurement_noise_changes_the_controller_view_only():
    noise = HarmonicNoise(0.0, (1e-3,), (50.0,), (0.0,))
    clean = simulate(ROBOT, _circle(), make_controller("exact"), RolloutSettings(t_max=0.3),
                     velocity_limit=0.3)
    noisy = simulate(ROBOT, _circle(), make_controller("exact"), RolloutSettings(t_max=0.3),
                     NoiseSpec(noise, "measurement", "meas"), velocity_limit=0.3)
    # k* is judged at the true state: the exact solver at a wrong state is no longer optimal
    assert clean.metrics["k_opt_mean"] == pytest.approx(1.0, abs=1e-9)
    assert abs(noisy.metrics["k_opt_mean"] - 1.0) > 1e-6
    th = [f"theta_{j}" for j in range(ROBOT.nq)]
    n = min(len(clean.trace), len(noisy.trace))
    diff = np.abs(clean.trace[th].to_numpy()[:n] - noisy.trace[th].to_numpy()[:n]).max()
    assert diff > 1e-6  # the commands, built from the noisy view, moved the robot differently


def test_state_noise_reaches_qp_solvers_through_the_lag():
    res = simulate(ROBOT, _circle(), make_controller("daqp"), RolloutSettings(t_max=0.2),
                   NoiseSpec(noise_preset("base"), "state", "base"), velocity_limit=0.3)
    assert res.metrics["vel_violation_max"] > 1e-4  # the noise is felt
    # t_max = 0.2 s < S = 2 s makes "t_max_reached" certain; what matters is that the run went on
    assert res.metrics["steps"] == 200 and res.metrics["failures"] == 0
    clean = simulate(ROBOT, _circle(), make_controller("daqp"), RolloutSettings(t_max=0.2),
                     velocity_limit=0.3)
    assert clean.metrics["vel_violation_max"] < 1e-8  # DAQP's own tolerance
    # the ε-lag with noise changes the progress a little, not the run
    assert res.metrics["s_final"] == pytest.approx(clean.metrics["s_final"], rel=0.05)
    assert res.metrics["s_final"] != clean.metrics["s_final"]


def test_failing_solver_is_a_failed_run_with_a_reason():
    res = simulate(ROBOT, _circle(), make_controller("quadprog"), RolloutSettings(t_max=1.0),
                   velocity_limit=0.3)
    assert res.metrics["status"] == "failed"
    assert "positive definite" in res.metrics["reason"]


def test_infeasible_limits_are_a_clear_error():
    with pytest.raises(ToknetError, match="path infeasible"):
        simulate(ROBOT, _circle(), make_controller("exact"), velocity_limit=1e-12 * 0 + 1e-300)


@pytest.mark.parametrize("bad", [{"control_dt": -1.0}, {"control_dt": math.nan}, {"t_max": 0.0}])
def test_bad_settings(bad):
    with pytest.raises(ToknetError, match=next(iter(bad))):
        RolloutSettings(**bad)


@pytest.mark.parametrize("name", [n for n, (ok, _, fam) in controller_availability().items()
                                  if ok and fam != "user"])
def test_every_solver_completes_a_short_rollout_or_says_why(name):
    res = simulate(ROBOT, _circle(0.01, 0.1), make_controller(name), RolloutSettings(t_max=0.1),
                   velocity_limit=0.3, seed=1)
    m = res.metrics
    if name == "quadprog":  # P = ΥᵀΥ is singular: quadprog refuses every step, with a reason
        assert m["status"] == "failed" and "positive definite" in m["reason"]
        assert m["failures"] == m["steps"] == RolloutSettings().max_consecutive_failures
        return
    # every other solver runs the whole 0.1 s (or completes the pdnn's k ≡ 1 path) and tracks
    assert m["status"] in ("completed", "t_max_reached") and not m["reason"], (name, m["reason"])
    assert m["steps"] == 100 and m["failures"] <= 10, (name, m["failures"])
    if name.startswith("pdnn"):  # k ≡ 1: no k_opt claim; the nominal-speed path is tracked
        assert m["status"] == "completed" and m["pos_err_max_m"] < 0.05
    elif name == "null":  # the harness's floor: solves nothing, stands still at θ(0)
        assert m["status"] == "t_max_reached" and m["k_opt_mean"] == 0.0
        assert m["s_final"] == 0.0 and m["vel_violation_max"] == 0.0
    elif name == "toppra-track":  # its plan's minimum-norm path is slower than k* (measured
        # 0.86 k*), never faster; the path is tracked
        assert m["status"] == "t_max_reached" and 0.5 < m["k_opt_mean"] <= 1.0 + 1e-3
        assert m["pos_err_max_m"] < 1e-3
    else:  # measured: within 0.1 % of k* (QP solvers), 2.2 % above (rnn, rnn-nt)
        assert m["status"] == "t_max_reached"
        assert abs(m["k_opt_mean"] - 1.0) < 0.05 and m["pos_err_max_m"] < 1e-3, (name, m)


def test_noise_channels_from_the_spec():
    n, dt = ROBOT.nq, 1e-3
    phi = HarmonicNoise(0.002, (0.01,), (40.0,), (0.5,), weights=tuple(np.linspace(0.5, 2, n)))
    assert type(make_channel(NoiseSpec(HarmonicNoise(), "actuation"), n, dt)) is NoiseChannel
    state = make_channel(NoiseSpec(phi, "state"), n, dt)
    assert isinstance(state, StateNoise) and state.state_noise is phi
    q = np.linspace(-1, 1, n)
    assert state.measure(q, 0.3) is q  # only the measurement channel distorts the view
    meas = make_channel(NoiseSpec(phi, "measurement"), n, dt)
    assert isinstance(meas, MeasurementNoise) and meas.state_noise is None
    t = 0.0123
    by_hand = q + np.linspace(0.5, 2, n) * (0.002 + 0.01 * math.sin(2 * math.pi * 40 * t + 0.5))
    np.testing.assert_allclose(meas.measure(q, t), by_hand, rtol=0, atol=1e-15)
    act = make_channel(NoiseSpec(phi, "actuation"), n, dt)
    assert isinstance(act, ActuationNoise) and act.state_noise is None
    v = np.full(n, 0.1)  # a controller holding θ̇ = 0.1 rad/s over the period
    out = StepOutput(v * dt, dt, np.r_[v, 1.0], v, v, None, True, "ok", "", 0.0, 0.0, None)
    dtheta, lo, hi = act.actuate(out, t, dt)
    num, _ = quad(phi.value, t, t + dt, epsabs=1e-15)
    np.testing.assert_allclose(dtheta, v * dt + np.linspace(0.5, 2, n) * num, rtol=1e-12)
    ts = np.linspace(t, t + dt, 2001)  # the applied θ̇'s extremes over the period
    vals = np.multiply.outer(phi.value(ts), np.linspace(0.5, 2, n)) + v
    np.testing.assert_allclose(lo, vals.min(axis=0), atol=1e-9)
    np.testing.assert_allclose(hi, vals.max(axis=0), atol=1e-9)


def test_kstar_is_judged_at_the_true_state_whatever_the_controller():
    """Under state noise the exact solver's applied command lags its answer: the trace's k* is
    still the LP optimum at the true state, not the controller's k."""
    res = simulate(ROBOT, _circle(), make_controller("exact"), RolloutSettings(t_max=0.05),
                   NoiseSpec(noise_preset("base"), "state", "base"), velocity_limit=0.3)
    tr, path = res.trace, _circle()
    theta = tr[[f"theta_{j}" for j in range(ROBOT.nq)]].to_numpy()
    for i in (0, 7, 23, 49):
        k = _linprog_k(ROBOT.jacobian(theta[i]), path.velocity(tr["s"].iat[i]), np.zeros(3), 0.3)
        assert tr["k_star"].iat[i] == pytest.approx(k, rel=1e-8)
    assert np.abs(tr["k_cmd"] - tr["k_star"]).max() > 1e-3  # the lagged command is not k*


def test_trace_columns_in_order():
    res = simulate(ROBOT, _circle(), make_controller("daqp"),
                   RolloutSettings(t_max=0.01, orientation=True), velocity_limit=0.3)
    n = ROBOT.nq
    assert list(res.trace.columns) == [
        "t", "s", "k", "k_cmd", "k_star",
        *[f"theta_{j}" for j in range(n)], *[f"thetadot_{j}" for j in range(n)],
        "r_x", "r_y", "r_z", "rd_x", "rd_y", "rd_z", "pos_err", "bound_violation",
        "eq_residual", "solve_time_s", "build_time_s", "iterations", "ok", "status",
        "failure_cause", "cmd_k", "cmd_eq_residual", "cmd_bound_violation", "hard_stop",
        *[f"lam_{j}" for j in range(6)],
    ]
    assert len(res.trace) == 10
    assert list(res.metrics)[-15:] == [
        "reason", "kstar_checks", "kstar_disagreements", "kstar_check_max_rel_diff",
        "kstar_fallbacks", "harness_overhead_us_median", "step_time_median_s", "s_final",
        "t_final",
        "torque_ratio_max", "torque_excess_max", "torque_reason", "vel_tracking_err_max",
        "torque_saturated_share", "plant",
    ]


SNAPSHOT_FIELDS = [
    "k", "k_star", "k_gap", "primal_residual", "dual_residual", "duality_gap", "success",
    "failure_cause", "solve_time_s", "build_time_s", "iterations", "status", "reason",
    "settle_time_eps", "settle_time_s",
]


def _snapshot_qps():
    rng = np.random.default_rng(5)
    qps = []
    q = ROBOT.q0.copy()
    for _ in range(3):  # nearby states, as along a rollout
        q = q + 0.01 * rng.normal(size=ROBOT.nq)
        qps.append(KinematicQP(ROBOT.jacobian(q), np.array([0.05, 0.02, 0.0]), -0.3 * np.ones(7),
                               0.3 * np.ones(7)))
    return qps


@pytest.mark.parametrize("name", ["daqp", "clarabel", "rnn"])
def test_controller_snapshot_cold_and_warm(name):
    ctrl = make_controller(name)
    for j, qp in enumerate(_snapshot_qps()):
        k_star = _linprog_k(qp.J, qp.rdot_d, qp.b, 0.3)
        row = ctrl.snapshot(qp, k_star, 1e-6, cold=j == 0, budget_eps=5e4)
        assert list(row) == SNAPSHOT_FIELDS
        assert row["success"], row
        assert row["failure_cause"] == ""
        assert row["k"] == pytest.approx(k_star, rel=1e-5) and row["k_star"] == k_star
        assert row["primal_residual"] <= 1e-6 and row["solve_time_s"] > 0
        assert math.isnan(row["settle_time_s"]) == (name != "rnn")


def test_snapshot_warm_start_follows_the_previous_answer():
    qps = _snapshot_qps()
    ks = [_linprog_k(qp.J, qp.rdot_d, qp.b, 0.3) for qp in qps]
    ctrl = make_controller("rnn")
    ctrl.snapshot(qps[0], ks[0], 1e-6, cold=True, budget_eps=5e4)
    warm = ctrl.snapshot(qps[1], ks[1], 1e-6, cold=False, budget_eps=5e4)
    cold = ctrl.snapshot(qps[1], ks[1], 1e-6, cold=True, budget_eps=5e4)
    assert warm["success"] and cold["success"]
    assert warm["settle_time_s"] < cold["settle_time_s"]  # started near the answer
    osqp = make_controller("osqp-native")  # ADMM: fewer iterations from the previous answer
    osqp.snapshot(qps[0], ks[0], 1e-6, cold=True, budget_eps=1)
    warm = osqp.snapshot(qps[1], ks[1], 1e-6, cold=False, budget_eps=1)
    cold = osqp.snapshot(qps[1], ks[1], 1e-6, cold=True, budget_eps=1)
    assert warm["iterations"] < cold["iterations"] / 2
    assert math.isnan(warm["settle_time_eps"]) and math.isnan(cold["settle_time_eps"])


def test_a_controller_without_snapshot_mode_says_so():
    class Still(Controller):
        name = "still"

        def reset(self, n, m, rng):
            pass

        def step(self, qp, t, dt, state_noise):
            raise AssertionError("not called")

    with pytest.raises(ToknetError, match="solver 'still' has no snapshot mode"):
        Still().snapshot(_snapshot_qps()[0], 1.0, 1e-6, cold=True, budget_eps=10)


# -- the k* tracker in the loop: closed form, fallbacks ----------------------------------------


def test_trace_k_star_is_the_lp_of_the_true_state_on_closed_form_steps():
    """On the paper arm every step's k* comes from the closed form (no fallback); it equals the
    LP of (5) built here from J(θᵢ), ṙ_d(sᵢ), b = K_p(r_d − r(θᵢ)) and the box, by linprog."""
    path, kp = _circle(), 20.0
    res = simulate(ROBOT, path, make_controller("daqp"),
                   RolloutSettings(t_max=0.06, feedback_gain=kp), velocity_limit=0.3)
    assert res.metrics["kstar_fallbacks"] == 0 and res.metrics["steps"] == 60
    assert res.metrics["kstar_disagreements"] == 0
    tr = res.trace
    for i in range(0, len(tr), 6):
        q = tr.loc[i, [f"theta_{j}" for j in range(ROBOT.nq)]].to_numpy(dtype=float)
        sc = min(float(tr.loc[i, "s"]), path.S)
        b = kp * (path.position(sc) - ROBOT.position(q))
        k_lp = _linprog_k(ROBOT.jacobian(q), path.velocity(sc), b, 0.3)
        assert tr.loc[i, "k_star"] == pytest.approx(k_lp, rel=1e-8)


def test_kstar_fallbacks_count_the_m6_steps_and_none_on_the_paper_arm():
    """m = 6 has no closed form: every step's k* is DAQP's (counted, and still the LP's
    optimum, by linprog here); the paper arm's m = 3 steps never fall back."""
    panda = load_robot("panda")
    path = Circle(panda.position(panda.q0), 0.05, 2.0, "xy")
    res = simulate(panda, path, make_controller("daqp"),
                   RolloutSettings(t_max=0.02, orientation=True))
    m6 = res.metrics
    assert m6["steps"] == 20 and m6["kstar_fallbacks"] == 20
    tr = res.trace
    for i in (0, 10, 19):
        q = tr.loc[i, [f"theta_{j}" for j in range(panda.nq)]].to_numpy(dtype=float)
        rdot = np.r_[path.velocity(min(float(tr.loc[i, "s"]), path.S)), np.zeros(3)]
        k_lp = _linprog_k(panda.jacobian(q, orientation=True), rdot, np.zeros(6),
                          panda.velocity_limit)
        assert tr.loc[i, "k_star"] == pytest.approx(k_lp, rel=1e-8)
    res3 = simulate(ROBOT, _circle(), make_controller("daqp"), RolloutSettings(t_max=0.02),
                    velocity_limit=0.3)
    assert res3.metrics["steps"] == 20 and res3.metrics["kstar_fallbacks"] == 0


def test_step_timings_add_up():
    """The per-step wall times: the harness is the step minus the controller's call, k*
    inside it (on the compiled route, loop/fast.py, k* is part of the build: 0); every
    step's time is positive and they sum to about the loop's wall time."""
    res = simulate(ROBOT, _circle(), make_controller("daqp"), RolloutSettings(t_max=0.05),
                   velocity_limit=0.3)
    t = res.timings
    assert set(t) == {"step", "kstar", "controller", "harness"}
    assert all(len(v) == res.metrics["steps"] == 50 for v in t.values())
    assert (t["step"] > 0).all() and (t["kstar"] >= 0).all() and (t["harness"] > 0).all()
    assert (t["harness"] >= t["kstar"]).all()
    assert (t["harness"] + t["controller"] <= t["step"] + 1e-9).all()
    assert t["step"].sum() <= res.metrics["wall_s"] + 1e-9
    assert res.metrics["harness_overhead_us_median"] == pytest.approx(
        np.median(t["harness"]) * 1e6)


# -- the loop's box under acceleration/position limits and the k rate limit, actuation samples --

N = ROBOT.nq
LIMIT = 0.3


class Scripted(Controller):
    """Applies the commands ``[θ̇; k]`` it is given, one per step (the last one repeated), and
    records the box of (5) the loop hands it each step: (θ̇⁻, θ̇⁺, k_min, k_max)."""

    name = "test-scripted"

    def __init__(self, commands, tolerates_infeasible: bool = False) -> None:
        self.commands = [np.asarray(c, dtype=float) for c in commands]
        self.tolerates_infeasible = tolerates_infeasible
        self.boxes: list[tuple] = []
        self.fallback: list[bool] = []  # whether the step's QP was the box-keeping fallback

    def reset(self, n, m, rng):
        self.boxes.clear()
        self.fallback.clear()

    def step(self, qp, t, dt, state_noise):
        self.boxes.append((qp.lower.copy(), qp.upper.copy(), qp.k_min, qp.k_max))
        self.fallback.append(qp.least_squares)
        w = self.commands[min(len(self.boxes), len(self.commands)) - 1].copy()
        v = w[:-1]
        return StepOutput(v * dt, w[-1] * dt, w, v.copy(), v.copy(), None, True, "ok", "",
                          0.0, 0.0, None)


def _feasible(J, rdot, lo, hi, k_lo, k_hi) -> bool:
    """Whether Jθ̇ = kṙ_d has a solution in the box (scipy's HiGHS, independent of the loop)."""
    res = linprog(np.zeros(J.shape[1] + 1), A_eq=np.hstack([J, -rdot[:, None]]),
                  b_eq=np.zeros(J.shape[0]), bounds=[*zip(lo, hi, strict=True), (k_lo, k_hi)],
                  method="highs")
    return res.status == 0


def _theta(trace):
    return trace[[f"theta_{j}" for j in range(N)]].to_numpy()


def _box_is(box, lo, hi, k_lo, k_hi):
    np.testing.assert_allclose(box[0], lo, rtol=0, atol=1e-15)
    np.testing.assert_allclose(box[1], hi, rtol=0, atol=1e-15)
    assert box[2] == pytest.approx(k_lo, abs=1e-15) and box[3] == pytest.approx(k_hi, abs=1e-15)


def test_acceleration_box_and_k_rate_box_by_hand():
    """a·dt = 0.1 rad/s, r·dt = 0.05, k_max = 1: each step's box is [θ̇_prev ∓ a·dt] ∩ ±0.3 and
    k ∈ [max(0, k_prev − r·dt), min(k_max, k_prev + r·dt)], from the previous applied command.
    A joint commanded to 0.5 rad/s (outside ±0.3) leaves an empty interval next step: clipped to
    the acceleration box's nearer end 0.4, a hard stop. A k_prev of 2 above k_max = 1 gives
    k ∈ [1, 1]."""
    path = Circle(START, 0.005, 1.0, "xy")  # slow: every tight box here is feasible
    c0 = np.r_[0.05, np.zeros(N - 3), -0.5, 0.5, 0.02]  # joints 5, 6: zero position columns
    c1 = np.r_[np.zeros(N), 2.0]
    c2 = np.r_[np.zeros(N), 0.5]
    ctrl = Scripted([c0, c1, c2])
    st = RolloutSettings(t_max=0.004, acceleration_limit=100.0, k_rate_limit=50.0, k_max=1.0)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    b = ctrl.boxes
    assert len(b) == 4
    full = np.full(N, 0.1)
    _box_is(b[0], -full, full, 0.0, 0.05)
    lo1, hi1 = -full.copy(), full.copy()
    lo1[0], hi1[0] = -0.05, 0.15
    lo1[N - 1] = hi1[N - 1] = 0.4  # [0.4, 0.6] ∩ [−0.3, 0.3] is empty: the nearer end
    lo1[N - 2] = hi1[N - 2] = -0.4  # [−0.6, −0.4]: likewise
    _box_is(b[1], lo1, hi1, 0.0, 0.07)
    _box_is(b[2], -full, full, 1.0, 1.0)  # k_prev = 2 above k_max: [min(1.95, 1), 1]
    _box_is(b[3], -full, full, 0.45, 0.55)
    th, tr = _theta(res.trace), res.trace
    for i, box in enumerate(b):  # each tight box was feasible: no fallback
        J = ROBOT.jacobian(th[i])
        assert _feasible(J, path.velocity(tr["s"].iat[i]), *box), i
    assert tr["hard_stop"].tolist() == [False, True, False, False]
    assert res.metrics["hard_stops"] == 1


def test_a_box_touching_the_velocity_limit_is_not_empty():
    """θ̇_prev = 0.375, a·dt = 0.125 (dt = 2⁻¹⁰ s, exact in binary) and the limit 0.25: the
    acceleration box [0.25, 0.5] meets the velocity box in the one point 0.25 — not empty,
    no hard stop."""
    dt = 2.0 ** -10
    c0 = np.r_[np.zeros(N - 1), 0.375, 0.0]
    ctrl = Scripted([c0, np.zeros(N + 1)])
    st = RolloutSettings(control_dt=dt, t_max=2 * dt, acceleration_limit=128.0)
    res = simulate(ROBOT, Circle(START, 0.005, 1.0, "xy"), ctrl, st, velocity_limit=0.25)
    lo, hi, _, _ = ctrl.boxes[1]
    assert lo[N - 1] == hi[N - 1] == 0.25
    assert res.trace["hard_stop"].tolist() == [False, False]


@pytest.mark.parametrize("tolerates", [False, True])
def test_an_infeasible_box_is_kept_and_qp_solvers_get_the_fallback(tolerates):
    """a·dt = 1e-3 around θ̇_prev = 0.2 on five joints: Jθ̇ = kṙ_d has no solution in that box
    (checked here by an LP), a hard stop and a fallback step. Every controller keeps the tight
    box (k ∈ [k_prev ∓ r·dt]); a QP solver gets it as the least-squares fallback, a network
    (tolerates_infeasible) as (5)."""
    path = _circle(0.02, 0.1)
    c = np.r_[np.full(5, 0.2), 0.0, 0.0, 0.3]
    ctrl = Scripted([c], tolerates_infeasible=tolerates)
    st = RolloutSettings(t_max=0.003, acceleration_limit=1.0, k_rate_limit=100.0)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    tr, th = res.trace, _theta(res.trace)
    tight_lo = np.r_[np.full(5, 0.199), -1e-3, -1e-3]
    tight_hi = np.r_[np.full(5, 0.201), 1e-3, 1e-3]
    J = ROBOT.jacobian(th[1])
    assert not _feasible(J, path.velocity(tr["s"].iat[1]), tight_lo, tight_hi, 0.2, 0.4)
    _box_is(ctrl.boxes[1], tight_lo, tight_hi, 0.2, 0.4)
    assert ctrl.fallback == [False, not tolerates, not tolerates]
    assert tr["hard_stop"].tolist() == [False, True, True]
    assert res.metrics["fallback_steps"] == 2
    # the acceleration limit alone (no k rate limit) is checked too
    ctrl = Scripted([c], tolerates_infeasible=tolerates)
    st = RolloutSettings(t_max=0.002, acceleration_limit=1.0)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    _box_is(ctrl.boxes[1], tight_lo, tight_hi, 0.0, math.inf)
    assert ctrl.fallback == [False, not tolerates]
    assert res.trace["hard_stop"].tolist() == [False, True]
    # and the k rate limit alone: k_prev = 2.4 with r·dt = 0.1 asks k ≥ 2.3, out of reach
    ctrl = Scripted([np.r_[np.zeros(N), 2.4]], tolerates_infeasible=tolerates)
    st = RolloutSettings(t_max=0.002, k_rate_limit=100.0)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    vel = np.full(N, LIMIT)
    J = ROBOT.jacobian(_theta(res.trace)[1])
    assert not _feasible(J, path.velocity(res.trace["s"].iat[1]), -vel, vel, 2.3, 2.5)
    _box_is(ctrl.boxes[1], -vel, vel, 2.3, 2.5)
    assert ctrl.fallback == [False, not tolerates]
    assert res.trace["hard_stop"].tolist() == [False, True]


def test_position_damper_box_by_hand():
    """θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] ∩ ±0.3 with γ = 0.5: a lower limit 1e-4 rad
    behind joint 1 gives θ̇₁ ≥ −0.05, an upper one 2e-4 rad ahead of joint 3 gives θ̇₃ ≤ 0.1,
    and joint 2, 0.01 rad beyond its upper limit (γ(θ_max − θ)/dt = −5), is held at −0.3."""
    from toknet_bench.problem.robots import Robot

    q0 = ROBOT.q0
    lo = np.full(N, -np.inf)
    hi = np.full(N, np.inf)
    lo[1], hi[3], hi[2] = q0[1] - 1e-4, q0[3] + 2e-4, q0[2] - 0.01
    robot = Robot(ROBOT.name, ROBOT.model, ROBOT.frame, ROBOT.velocity_limit, q0,
                  lower_position=lo, upper_position=hi)
    ctrl = Scripted([np.zeros(N + 1)])
    st = RolloutSettings(t_max=0.002, position_limits=True)
    res = simulate(robot, _circle(0.02, 0.1), ctrl, st, velocity_limit=LIMIT)
    want_lo, want_hi = np.full(N, -LIMIT), np.full(N, LIMIT)
    want_lo[1], want_hi[3] = -0.05, 0.1
    want_lo[2] = want_hi[2] = -LIMIT
    for box in ctrl.boxes:  # θ stays at q0 under a zero command
        np.testing.assert_allclose(box[0], want_lo, rtol=0, atol=1e-12)
        np.testing.assert_allclose(box[1], want_hi, rtol=0, atol=1e-12)
        assert (box[2], box[3]) == (0.0, math.inf)
    assert not res.trace["hard_stop"].any()


@pytest.mark.parametrize("freqs", [(37.3, 413.7), (37.3, 2600.9)])  # not periodic in 1 s
def test_actuation_noise_extremes_are_sampled_as_documented(freqs):
    """The applied θ̇'s extremes under actuation noise: v + min/max of w·φ over the
    max(9, ⌈16·dt·f_max⌉ + 1) evenly spaced times of the period, ends included
    (docs/design.md §3); one weight negative. bound_violation follows from them exactly."""
    weights = (-1.0, *np.linspace(0.5, 2.0, N - 1))
    noise = HarmonicNoise(0.01, (0.05, 0.04), freqs, (0.3, 1.1), weights=weights)
    dt, v = 1e-3, 0.25
    ctrl = Scripted([np.r_[np.full(N, v), 0.5]])
    res = simulate(ROBOT, _circle(0.02, 0.1), ctrl, RolloutSettings(t_max=0.012),
                   NoiseSpec(noise, "actuation", "act"), velocity_limit=LIMIT)
    w = np.array(weights)

    def phi(t):
        return 0.01 + sum(a * np.sin(2 * np.pi * f * t + p)
                          for a, f, p in zip((0.05, 0.04), freqs, (0.3, 1.1), strict=True))

    def violation(count: int) -> np.ndarray:
        out = []
        for i in range(12):
            vals = np.multiply.outer(phi(i * dt + np.linspace(0.0, dt, count)), w)
            lo, hi = v + vals.min(axis=0), v + vals.max(axis=0)
            out.append(max(0.0, (-LIMIT - lo).max(), (hi - LIMIT).max()))
        return np.array(out)

    count = max(9, math.ceil(16 * dt * freqs[1]) + 1)
    assert count == (9 if freqs[1] < 500 else 43)
    expected = violation(count)
    np.testing.assert_allclose(res.trace["bound_violation"], expected, rtol=0, atol=1e-14)
    # one sample more or less would show
    assert np.abs(violation(count + 1) - expected).max() > 1e-9
    assert np.abs(violation(count - 1) - expected).max() > 1e-9


class Outputs(Controller):
    """Returns ``outputs(i, qp)`` (a :class:`StepOutput`) at step i; records each step's QP."""

    name = "test-outputs"

    def __init__(self, outputs) -> None:
        self.outputs = outputs
        self.qps: list = []

    def reset(self, n, m, rng):
        self.qps.clear()

    def step(self, qp, t, dt, state_noise):
        self.qps.append(qp)
        return self.outputs(len(self.qps) - 1, qp)


def _out(v, k, dt=1e-3, **kw) -> StepOutput:
    """The zero-order-hold output of the command [v; k] over a period ``dt`` [s]."""
    v = np.asarray(v, dtype=float)
    fields = dict(lam=None, ok=True, status="ok", reason="", solve_time_s=0.0, build_time_s=0.0,
                  iterations=None)
    fields.update(kw)
    return StepOutput(v * dt, k * dt, np.r_[v, k], v.copy(), v.copy(), **fields)


def test_the_trace_records_each_step_by_hand():
    """Commands chosen per step (applied ≠ pre-noise command, failures with and without a
    cause, λ, iterations, times) under feedback and k_max = 0.9: every column of the
    trace against the values given and the residuals computed here from θ, J and b (K_p =
    0.5 [1/s])."""
    kp, kmax, dt = 0.5, 0.9, 1e-3  # 0 < K_p < 1 [1/s]
    rng = np.random.default_rng(4)
    V = 0.1 * rng.normal(size=(6, N))
    K = [0.5, 0.7, 1.2, -0.1, 0.3, 0.6]
    V[1, 3], V[4, 2] = 0.45, -0.4  # beyond the ±0.3 box, above and below

    def outputs(i, qp):
        cmd = np.r_[V[i] + 0.01, K[i] + 0.05]
        return _out(V[i], K[i], lam=np.array([i, -i, 0.5 * i]), ok=i not in (2, 3),
                    status=f"st{i}", reason="no" if i in (2, 3) else "",
                    cause="max_iter" if i == 3 else "", solve_time_s=2e-3 if i == 5 else 1e-5 * i,
                    build_time_s=2e-6 * i, iterations=None if i == 4 else 10 + i, command=cmd)

    path = _circle(0.02, 1.0)
    ctrl = Outputs(outputs)
    st = RolloutSettings(t_max=0.006, feedback_gain=kp, k_max=kmax)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    tr, m = res.trace, res.metrics
    th = _theta(tr)
    s = np.r_[0.0, np.cumsum(K) * dt][:6]
    np.testing.assert_allclose(th, ROBOT.q0 + np.r_[np.zeros((1, N)), np.cumsum(V, 0)[:5]] * dt,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr["s"], s, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tr["t"], np.arange(6) * dt, rtol=0, atol=0)
    np.testing.assert_allclose(tr["k"], K, rtol=1e-12)
    np.testing.assert_allclose(tr["k_cmd"], K, rtol=0, atol=0)
    np.testing.assert_allclose(tr["cmd_k"], np.array(K) + 0.05, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(tr[[f"thetadot_{j}" for j in range(N)]].to_numpy(), V)
    for i in range(6):
        qp = ctrl.qps[i]
        r = ROBOT.position(th[i])
        b = kp * (path.position(s[i]) - r)
        np.testing.assert_allclose(qp.b, b, rtol=0, atol=1e-14)
        np.testing.assert_allclose(qp.pos_error, path.position(s[i]) - r, rtol=0, atol=1e-14)
        assert qp.k_max == kmax
        J, vd = ROBOT.jacobian(th[i]), path.velocity(s[i])
        np.testing.assert_allclose(qp.J, J, rtol=0, atol=1e-14)
        np.testing.assert_allclose(qp.rdot_d, vd, rtol=0, atol=1e-15)
        eq = np.abs(J @ V[i] - K[i] * vd - b).max()
        assert tr["eq_residual"].iat[i] == pytest.approx(eq, rel=1e-9, abs=1e-15)
        c, kc = V[i] + 0.01, K[i] + 0.05
        assert tr["cmd_eq_residual"].iat[i] == pytest.approx(
            np.abs(J @ c - kc * vd - b).max(), rel=1e-9, abs=1e-15)
        viol = max(0.0, (-LIMIT - c).max(), (c - LIMIT).max(), -kc, kc - kmax)
        assert tr["cmd_bound_violation"].iat[i] == pytest.approx(viol, abs=1e-15)
        applied = max(0.0, (-LIMIT - V[i]).max(), (V[i] - LIMIT).max())
        assert tr["bound_violation"].iat[i] == pytest.approx(applied, abs=1e-15)
        np.testing.assert_allclose(tr[["r_x", "r_y", "r_z"]].iloc[i], r, rtol=0, atol=1e-15)
        np.testing.assert_allclose(tr[["rd_x", "rd_y", "rd_z"]].iloc[i], path.position(s[i]),
                                   rtol=0, atol=1e-15)
        assert tr["pos_err"].iat[i] == pytest.approx(np.linalg.norm(path.position(s[i]) - r))
        assert [tr[f"lam_{j}"].iat[i] for j in range(3)] == [i, -i, 0.5 * i]
    assert tr["bound_violation"].iat[1] == pytest.approx(0.15)
    assert tr["bound_violation"].iat[4] == pytest.approx(0.1)
    assert tr["cmd_bound_violation"].iat[4] == pytest.approx(0.09)
    assert (tr["bound_violation"].iloc[[0, 2, 3, 5]] == 0.0).all()
    assert tr["cmd_bound_violation"].iat[2] == pytest.approx(0.35)  # k 1.25 > k_max 0.9
    assert tr["cmd_bound_violation"].iat[3] == pytest.approx(max(
        0.0, (-LIMIT - V[3] - 0.01).max(), (V[3] + 0.01 - LIMIT).max(), 0.05))  # k −0.05 < 0
    assert tr["status"].tolist() == [f"st{i}" for i in range(6)]
    assert tr["ok"].tolist() == [True, True, False, False, True, True]
    assert tr["failure_cause"].tolist() == ["", "", "error", "max_iter", "", ""]
    np.testing.assert_array_equal(tr["iterations"], [10, 11, 12, 13, np.nan, 15])
    np.testing.assert_array_equal(tr["solve_time_s"], [1e-5 * i for i in range(5)] + [2e-3])
    assert m["deadline_misses"] == 1  # solve + build > dt at step 5 only
    assert 0.0 < m["wall_s"] < 60.0
    np.testing.assert_allclose(tr["build_time_s"], 2e-6 * np.arange(6), rtol=0, atol=0)
    assert not tr["hard_stop"].any()
    assert (m["failures"], m["fail_error"], m["fail_max_iter"], m["steps"]) == (2, 1, 1, 6)
    assert m["s_final"] == pytest.approx(sum(K) * dt, abs=1e-15)
    assert m["t_final"] == pytest.approx(0.006, abs=1e-15) and m["status"] == "t_max_reached"
    assert m["reason"] == "" and m["hard_stops"] == 0
    assert math.isfinite(m["harness_overhead_us_median"]) and m["harness_overhead_us_median"] > 0
    final = np.linalg.norm(path.position(sum(K) * dt) - ROBOT.position(th[5] + V[5] * dt))
    assert m["pos_err_max_m"] == pytest.approx(max(final, tr["pos_err"].max()), rel=1e-12)


def test_orientation_rows_and_six_multipliers():
    """m = 6: J is the 6×n Jacobian, ṙ_d and b have zero angular rows (b = K_p(r_d − r) on the
    position rows), and the six λ are recorded."""
    path = _circle(0.02, 1.0)
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), 0.5, lam=np.arange(6.0) + i))
    st = RolloutSettings(t_max=0.003, orientation=True, feedback_gain=3.0)
    res = simulate(ROBOT, path, ctrl, st, velocity_limit=LIMIT)
    tr = res.trace
    for i, qp in enumerate(ctrl.qps):
        s = 0.5e-3 * i
        np.testing.assert_allclose(qp.J, ROBOT.jacobian(ROBOT.q0, True), rtol=0, atol=1e-14)
        np.testing.assert_allclose(qp.rdot_d, np.r_[path.velocity(s), 0, 0, 0], atol=1e-15)
        e = path.position(s) - START
        np.testing.assert_allclose(qp.b, np.r_[3.0 * e, 0, 0, 0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(qp.pos_error, np.r_[e, 0, 0, 0], rtol=0, atol=1e-14)
        np.testing.assert_array_equal(tr[[f"lam_{j}" for j in range(6)]].iloc[i],
                                      np.arange(6.0) + i)
        # the residual includes the angular rows: ‖(J v − k ṙ_d − b)‖∞ with v = 0
        assert tr["eq_residual"].iat[i] == pytest.approx(
            np.abs(0.5 * qp.rdot_d + qp.b).max(), rel=1e-12)
    # without feedback b = 0 (and the residual is k‖ṙ_d‖∞ for a zero command)
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), 0.5))
    res = simulate(ROBOT, path, ctrl, RolloutSettings(t_max=0.003), velocity_limit=LIMIT)
    for i, qp in enumerate(ctrl.qps):
        np.testing.assert_array_equal(qp.b, np.zeros(3))
        assert res.trace["eq_residual"].iat[i] == pytest.approx(
            0.5 * np.abs(path.velocity(0.5e-3 * i)).max(), rel=1e-12)
    assert res.trace["lam_0"].isna().all() and res.trace["lam_0"].dtype == np.float64
    assert res.trace["hard_stop"].dtype == bool and res.trace["ok"].dtype == bool
    # a controller giving no separate pre-noise command: the command columns are the applied
    np.testing.assert_array_equal(res.trace["cmd_k"], 0.5)
    np.testing.assert_array_equal(res.trace["cmd_eq_residual"], res.trace["eq_residual"])
    assert 0.1 < res.metrics["harness_overhead_us_median"] < 1e5  # microseconds


def test_verdicts_divergence_nan_and_consecutive_failures():
    path = _circle(0.02, 1.0)
    # joint 0 at 1000 rad/s passes |θ| = 5 at step 4; |θ| is checked every 10 steps
    fast = Outputs(lambda i, qp: _out(np.r_[1000.0, np.zeros(N - 1)], 0.1))
    m = simulate(ROBOT, path, fast, RolloutSettings(t_max=1.0, divergence_limit=5.0),
                 velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"], m["reason"]) == ("failed", 11, "diverged: |theta| > 5 rad")
    # a NaN progress ends the run at once
    nan_k = Outputs(lambda i, qp: _out(np.zeros(N), math.nan if i == 2 else 0.1))
    m = simulate(ROBOT, path, nan_k, RolloutSettings(t_max=1.0), velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"], m["reason"]) == ("failed", 3, "state became NaN/inf")
    assert math.isnan(m["s_final"]) and math.isnan(m["pos_err_max_m"]) is False
    # a NaN θ from a failed step (a network whose state left the floats, k ≡ 1 finite) ends
    # the run at that step, with the trace, not in an error of the next step's k*
    nan_q = Outputs(lambda i, qp: _out(np.full(N, math.nan if i == 3 else 0.0), 1.0,
                                       ok=i != 3, reason="network state not finite"))
    res = simulate(ROBOT, path, nan_q, RolloutSettings(t_max=1.0), velocity_limit=LIMIT)
    m = res.metrics
    assert (m["status"], m["steps"], m["reason"]) == ("failed", 4, "state became NaN/inf")
    assert len(res.trace) == 4 and math.isnan(m["pos_err_max_m"]) is False
    # three failures in a row end it; failures broken by a success do not
    def failing(pattern):
        return Outputs(lambda i, qp: _out(np.zeros(N), 0.1, ok=pattern(i), reason=f"r{i}"))
    st = RolloutSettings(t_max=0.012, max_consecutive_failures=3)
    m = simulate(ROBOT, path, failing(lambda i: i < 2), st, velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"], m["reason"]) == (
        "failed", 5, "3 consecutive solver failures; last: r4")
    m = simulate(ROBOT, path, failing(lambda i: i % 3 == 2), st, velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"], m["failures"]) == ("t_max_reached", 12, 8)


def test_start_and_limit_validation():
    path = _circle(0.02, 1.0)
    ctrl = Scripted([np.zeros(N + 1)])
    for q0 in (np.zeros(N - 1), np.r_[np.zeros(N - 1), math.nan]):
        with pytest.raises(ToknetError, match=f"^q0 must be a finite vector of length {N}$"):
            simulate(ROBOT, path, ctrl, q0=q0)
    for vmax in (0.0, -0.3, math.inf, math.nan, np.r_[np.full(N - 1, 0.3), 0.0]):
        with pytest.raises(ToknetError, match="^velocity_limit must be finite and > 0"):
            simulate(ROBOT, path, ctrl, velocity_limit=vmax)
    per_joint = np.linspace(0.2, 0.5, N)
    simulate(ROBOT, path, ctrl, RolloutSettings(t_max=0.001), velocity_limit=per_joint)
    lo, hi, _, _ = ctrl.boxes[0]
    np.testing.assert_array_equal(hi, per_joint)
    np.testing.assert_array_equal(lo, -per_joint)
    simulate(ROBOT, path, ctrl, RolloutSettings(t_max=0.001))  # the robot's own limits
    np.testing.assert_array_equal(ctrl.boxes[0][1], ROBOT.velocity_limit)
    q0 = ROBOT.q0 + 0.01
    res = simulate(ROBOT, Circle(ROBOT.position(q0), 0.02, 1.0, "xy"), ctrl,
                   RolloutSettings(t_max=0.001), q0=q0)
    np.testing.assert_array_equal(_theta(res.trace)[0], q0)
    ints = [0, -2, 1, 0, -2, 0, 0]  # integers are taken as floats: θ [rad], limit 1 rad/s
    res = simulate(ROBOT, Circle(ROBOT.position(np.array(ints, float)), 0.02, 1.0, "xy"),
                   Scripted([np.r_[np.full(N, 0.5), 0.1]]), RolloutSettings(t_max=0.002),
                   q0=ints, velocity_limit=1)
    np.testing.assert_allclose(_theta(res.trace)[1], np.array(ints) + 0.5e-3, rtol=0, atol=1e-15)
    assert res.trace["theta_0"].dtype == np.float64 and res.metrics["vel_violation_max"] == 0
    with pytest.raises(ToknetError, match="^unknown noise channel 'joint'; known: state, "
                                          "actuation, measurement$"):
        NoiseSpec(HarmonicNoise(1.0), "joint")


def test_kstar_is_nan_where_the_true_lp_is_infeasible_and_checks_follow_the_schedule():
    """Feedback K_p = 1000 towards a path 5 cm away: b = K_p(r_d − r) is out of reach of
    |θ̇| ≤ 0.3, so the LP has no solution — k* is NaN and k_opt undefined. Every 3rd step is
    cross-checked (steps 0, 3, 6, 9)."""
    far = Circle(START + np.array([0.05, 0.0, 0.0]), 0.02, 1.0, "xy")
    ctrl = Scripted([np.zeros(N + 1)])
    res = simulate(ROBOT, far, ctrl, RolloutSettings(t_max=0.01, feedback_gain=1000.0),
                   velocity_limit=LIMIT)
    assert res.trace["k_star"].isna().all() and math.isnan(res.metrics["k_opt_mean"])
    path = _circle(0.02, 1.0)
    res = simulate(ROBOT, path, Scripted([np.r_[np.zeros(N), 0.5]]),
                   RolloutSettings(t_max=0.01, check_every=3), velocity_limit=LIMIT)
    m = res.metrics
    assert (m["kstar_checks"], m["kstar_disagreements"]) == (4, 0)
    assert 0.0 <= m["kstar_check_max_rel_diff"] <= 1e-9
    k_lp = _linprog_k(ROBOT.jacobian(ROBOT.q0), path.velocity(0.0), np.zeros(3), LIMIT)
    assert res.trace["k_star"].iat[0] == pytest.approx(k_lp, rel=1e-9)
    assert m["k_opt_mean"] == pytest.approx(np.mean(0.5 / res.trace["k_star"]), rel=1e-12)
    m = simulate(ROBOT, path, Scripted([np.r_[np.zeros(N), 0.5]]),
                 RolloutSettings(t_max=0.01, check_every=4), velocity_limit=LIMIT).metrics
    assert m["kstar_checks"] == 3  # steps 0, 4, 8


def test_measurement_noise_judges_k_at_the_true_state_without_the_k_criterion():
    """The exact solver on a noisy view: k* in the trace is the LP at the true θ (not at the
    view), its k exceeds that k* by more than the tolerance, and the run is still valid — under
    measurement noise k ≤ k*(1 + tol) is no criterion (docs/design.md §6). Without noise the
    same run is valid with k = k*."""
    noise = HarmonicNoise(0.0, (5e-3,), (50.0,), (0.3,))
    path = _circle(0.003, 0.05)
    res = simulate(ROBOT, path, make_controller("exact"), RolloutSettings(t_max=0.5),
                   NoiseSpec(noise, "measurement", "meas"), velocity_limit=LIMIT)
    m, tr = res.metrics, res.trace
    assert m["status"] == "completed"
    th = _theta(tr)
    for i in (0, 5, 11):
        true_k = _linprog_k(ROBOT.jacobian(th[i]), path.velocity(tr["s"].iat[i]), np.zeros(3),
                            LIMIT)
        seen = th[i] + 5e-3 * math.sin(2 * math.pi * 50 * i * 1e-3 + 0.3)
        seen_k = _linprog_k(ROBOT.jacobian(seen), path.velocity(tr["s"].iat[i]), np.zeros(3),
                            LIMIT)
        assert tr["k_star"].iat[i] == pytest.approx(true_k, rel=1e-8)
        assert tr["k_cmd"].iat[i] == pytest.approx(seen_k, rel=1e-6)
        assert abs(seen_k - true_k) > 1e-4 * true_k
    assert m["k_excess_max"] > 1e-4 and m["solver_valid"] and m["solver_invalid_reason"] == ""
    clean = simulate(ROBOT, path, make_controller("exact"), RolloutSettings(t_max=0.5),
                     velocity_limit=LIMIT).metrics
    assert clean["solver_valid"] and abs(clean["k_excess_max"]) < 1e-9


def test_smoothing_anchors_k_at_the_previous_command():
    """k_smoothing σ = 0.5: each step's QP carries σ and k_prev = the previous applied k."""
    ks = [0.3, 0.6, 0.2, 0.8]
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), ks[i]))
    simulate(ROBOT, _circle(0.02, 1.0), ctrl, RolloutSettings(t_max=0.004, k_smoothing=0.5),
             velocity_limit=LIMIT)
    assert [qp.sigma for qp in ctrl.qps] == [0.5] * 4
    assert [qp.k_prev for qp in ctrl.qps] == [0.0, 0.3, 0.6, 0.2]
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), ks[i]))
    simulate(ROBOT, _circle(0.02, 1.0), ctrl, RolloutSettings(t_max=0.002), velocity_limit=LIMIT)
    assert [(qp.sigma, qp.k_prev) for qp in ctrl.qps] == [(0.0, 0.0)] * 2


def test_feasibility_counts_the_feedback_term():
    """Feedback towards a path 5 cm away (b = K_p(r_d − r) = 50 m/s) under a·dt = 0.1: from
    rest θ̇ = 0, k = 0 would meet Jθ̇ = kṙ_d but not Jθ̇ = kṙ_d + b — the step is infeasible
    (checked here by an LP), a hard stop, and a QP solver gets the fallback over that box."""
    far = Circle(START + np.array([0.05, 0.0, 0.0]), 0.02, 1.0, "xy")
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), 0.0))
    st = RolloutSettings(t_max=0.002, feedback_gain=1000.0, acceleration_limit=100.0)
    res = simulate(ROBOT, far, ctrl, st, velocity_limit=LIMIT)
    qp = ctrl.qps[0]
    A = np.hstack([qp.J, -qp.rdot_d[:, None]])
    lp = linprog(np.zeros(N + 1), A_eq=A, b_eq=qp.b, bounds=[(-0.1, 0.1)] * N + [(0, None)],
                 method="highs")
    assert lp.status == 2  # infeasible with the tight box
    np.testing.assert_array_equal(qp.lower, np.full(N, -0.1))
    np.testing.assert_array_equal(qp.upper, np.full(N, 0.1))
    assert qp.least_squares and res.trace["hard_stop"].all()


def test_a_stationary_stretch_is_feasible_not_a_hard_stop():
    """Where ṙ_d = 0 (a path that stops after s = 1 ms) with k_max = inf, (5) is unbounded in
    k, not infeasible: the step keeps its box and is no hard stop; k* is undefined there."""
    from toknet_bench.problem.paths import CallablePath

    v0 = np.array([0.01, 0.0, 0.0])
    path = CallablePath(lambda s: START + v0 * min(s, 1e-3),
                        lambda s: v0 if s < 1e-3 else np.zeros(3), 1.0)
    ctrl = Scripted([np.r_[np.zeros(N), 2.0]])
    res = simulate(ROBOT, path, ctrl, RolloutSettings(t_max=0.003, acceleration_limit=100.0),
                   velocity_limit=LIMIT)
    tr = res.trace
    assert tr["s"].tolist()[:2] == [0.0, 0.002]
    for box in ctrl.boxes:
        np.testing.assert_allclose(box[1], np.full(N, 0.1), rtol=0, atol=1e-15)
    assert not tr["hard_stop"].any()
    assert math.isfinite(tr["k_star"].iat[0]) and tr["k_star"].iloc[1:].isna().all()


def test_the_fallback_box_keeps_the_position_damper():
    """An infeasible step (a·dt = 1e-3 around θ̇_prev = 0.2) with position limits: the
    fallback's box is the step's own, the velocity box ∩ the damper (with its braking bound
    √(2a·distance)) ∩ the acceleration box, an empty joint at the acceleration box's nearer
    end — by hand here."""
    from toknet_bench.problem.robots import Robot

    q0 = ROBOT.q0
    lo, hi = np.full(N, -np.inf), np.full(N, np.inf)
    lo[1], hi[3] = q0[1] - 1e-4, q0[3] + 2e-4
    robot = Robot(ROBOT.name, ROBOT.model, ROBOT.frame, ROBOT.velocity_limit, q0,
                  lower_position=lo, upper_position=hi)
    c = np.r_[np.full(5, 0.2), 0.0, 0.0, 0.3]
    ctrl = Scripted([np.zeros(N + 1), c, c])
    st = RolloutSettings(t_max=0.003, position_limits=True, acceleration_limit=1.0)
    res = simulate(robot, _circle(0.02, 0.1), ctrl, st, velocity_limit=LIMIT)
    assert res.trace["hard_stop"].tolist() == [False, False, True]
    assert ctrl.fallback == [False, False, True]
    th = _theta(res.trace)[2]
    want_lo, want_hi = np.full(N, -LIMIT), np.full(N, LIMIT)
    want_lo[1] = max(-LIMIT, 0.5 * (lo[1] - th[1]) / 1e-3, -math.sqrt(2 * max(th[1] - lo[1], 0)))
    want_hi[3] = min(LIMIT, 0.5 * (hi[3] - th[3]) / 1e-3, math.sqrt(2 * max(hi[3] - th[3], 0)))
    assert want_lo[1] > -LIMIT and want_hi[3] < LIMIT
    prev = c[:N]
    alo, ahi = prev - 1e-3, prev + 1e-3
    box_lo, box_hi = np.maximum(want_lo, alo), np.minimum(want_hi, ahi)
    empty = box_lo > box_hi
    near = np.where(alo > want_hi, alo, ahi)
    box_lo, box_hi = np.where(empty, near, box_lo), np.where(empty, near, box_hi)
    _box_is(ctrl.boxes[2], box_lo, box_hi, 0.0, math.inf)


def test_divergence_limit_edges():
    """|θ| = the limit exactly is diverged (checked at step 0); between the checks nothing is
    judged, so |θ| below a limit under 1 rad runs on."""
    q0 = ROBOT.q0.copy()
    q0[0] = 2.0
    ctrl = Scripted([np.zeros(N + 1)])
    m = simulate(ROBOT, Circle(ROBOT.position(q0), 0.02, 1.0, "xy"), ctrl,
                 RolloutSettings(t_max=0.01, divergence_limit=2.0), q0=q0,
                 velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"], m["reason"]) == ("failed", 1, "diverged: |theta| > 2 rad")
    small = 0.2 * ROBOT.q0  # |θ| ≤ 0.38 rad
    m = simulate(ROBOT, Circle(ROBOT.position(small), 0.02, 1.0, "xy"), ctrl,
                 RolloutSettings(t_max=0.012, divergence_limit=0.9), q0=small,
                 velocity_limit=LIMIT).metrics
    assert (m["status"], m["steps"]) == ("t_max_reached", 12)


class Seeded(Scripted):
    """Records the first draw of the random generator the loop gives it."""

    def reset(self, n, m, rng):
        super().reset(n, m, rng)
        self.draw = rng.random()


def test_default_seed_and_tolerance():
    """Without ``seed`` the controller's generator is seeded with 0; without ``tolerance`` a run
    is judged at 1e-6: a completed run whose command breaks Jθ̇ = kṙ_d by ~0.9 m/s is
    invalid."""
    ctrl = Seeded([np.r_[np.zeros(N), 0.7]])
    res = simulate(ROBOT, _circle(0.002, 0.01), ctrl, RolloutSettings(t_max=0.1),
                   velocity_limit=LIMIT)
    assert ctrl.draw == np.random.default_rng(0).random()
    m = res.metrics
    assert m["status"] == "completed" and 0.5 < m["cmd_eq_residual_max"] < 1.0
    assert not m["solver_valid"] and m["solver_invalid_reason"].startswith("eq residual")
    assert m["solver_invalid_reason"].endswith("> tol 1e-06")
    simulate(ROBOT, _circle(0.02, 0.01), ctrl, RolloutSettings(t_max=0.002), seed=7,
             velocity_limit=LIMIT)
    assert ctrl.draw == np.random.default_rng(7).random()


def test_settings_validation_boundaries():
    ok = [{"k_max": math.inf}, {"k_max": 1e-3}, {"rho": 0.0}, {"feedback_gain": 0.0},
          {"check_every": 1}, {"max_consecutive_failures": 1}, {"acceleration_limit": 2},
          {"acceleration_limit": (1.0,) * 7}, {"position_gain": 1.0}, {"position_gain": 1e-3},
          {"k_rate_limit": math.inf}, {"k_rate_limit": 0.5}, {"k_smoothing": 0.0}]
    for kw in ok:
        RolloutSettings(**kw)
    bad = [
        ({"k_max": math.nan}, "k_max must be > 0 (inf allowed), got nan"),
        ({"k_max": 0.0}, "k_max must be > 0 (inf allowed), got 0.0"),
        ({"rho": -1.0}, "rho must be a finite number >= 0, got -1.0"),
        ({"rho": math.inf}, "rho must be a finite number >= 0, got inf"),
        ({"feedback_gain": math.nan}, "feedback_gain must be a finite number >= 0, got nan"),
        ({"check_every": 0}, "check_every must be an integer >= 1"),
        ({"max_consecutive_failures": 0}, "max_consecutive_failures must be an integer >= 1"),
        ({"acceleration_limit": 0.0}, "acceleration_limit must be finite and > 0, got 0.0"),
        ({"acceleration_limit": math.inf}, "acceleration_limit must be finite and > 0, got inf"),
        ({"acceleration_limit": (1.0, -1.0)}, "acceleration_limit must be finite and > 0"),
        ({"acceleration_limit": ((1.0, 2.0),)}, "acceleration_limit must be finite and > 0"),
        ({"position_gain": 0.0}, "position_gain must be in (0, 1], got 0.0"),
        ({"position_gain": 1.5}, "position_gain must be in (0, 1], got 1.5"),
        ({"position_gain": math.inf}, "position_gain must be in (0, 1], got inf"),
        ({"k_rate_limit": math.nan}, "k_rate_limit must be > 0 (inf allowed), got nan"),
        ({"k_rate_limit": 0.0}, "k_rate_limit must be > 0 (inf allowed), got 0.0"),
        ({"k_smoothing": -0.5}, "k_smoothing must be a finite number >= 0, got -0.5"),
        ({"k_smoothing": math.inf}, "k_smoothing must be a finite number >= 0, got inf"),
    ]
    for kw, message in bad:
        with pytest.raises(ToknetError) as err:
            RolloutSettings(**kw)
        assert str(err.value).startswith(message), (kw, str(err.value))


def test_measurement_noise_with_orientation_rows():
    """m = 6 under measurement noise: the controller's J is the 6×n Jacobian at its view."""
    noise = HarmonicNoise(0.0, (1e-3,), (50.3,), (0.3,))
    ctrl = Outputs(lambda i, qp: _out(np.zeros(N), 0.5))
    simulate(ROBOT, _circle(0.02, 1.0), ctrl, RolloutSettings(t_max=0.002, orientation=True),
             NoiseSpec(noise, "measurement", "meas"), velocity_limit=LIMIT)
    for i, qp in enumerate(ctrl.qps):
        seen = ROBOT.q0 + 1e-3 * math.sin(2 * math.pi * 50.3 * i * 1e-3 + 0.3)
        np.testing.assert_allclose(qp.J, ROBOT.jacobian(seen, True), rtol=0, atol=1e-13)


def test_completion_within_the_float_tolerance_of_s():
    """k = 1 with S 5e-10 beyond the progress of ten steps: within 1e-9 of S counts as done,
    after ten steps; the last step's fraction (1 + 5e-7 by the numbers) is capped at one
    period, so the task time is 10 periods."""
    s = 0.0
    for _ in range(10):
        s += 1e-3  # as the loop accumulates ds
    res = simulate(ROBOT, Circle(START, 0.002, s + 5e-10, "xy"),
                   Scripted([np.r_[np.zeros(N), 1.0]]), RolloutSettings(t_max=1.0),
                   velocity_limit=LIMIT)
    m = res.metrics
    assert (m["status"], m["steps"]) == ("completed", 10)
    assert m["task_time_s"] == pytest.approx(9e-3 + 1e-3, abs=1e-15)


class Scaled(Controller):
    """Applies ``factor`` × the LP optimum it computes itself (linprog, at its own QP)."""

    name = "test-scaled"

    def __init__(self, factor: float) -> None:
        self.factor = factor

    def reset(self, n, m, rng):
        pass

    def step(self, qp, t, dt, state_noise):
        n = qp.J.shape[1]
        res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([qp.J, -qp.rdot_d[:, None]]),
                      b_eq=qp.b, bounds=[*zip(qp.lower, qp.upper, strict=True), (0, None)],
                      method="highs")
        w = self.factor * res.x
        return _out(w[:n], w[n], dt)


def test_k_above_k_star_makes_a_run_invalid():
    """1.2 × the LP optimum meets Jθ̇ = kṙ_d and exceeds the box by at most 0.2·0.3 = 0.06
    rad/s, within a tolerance of 0.1, but k/k* − 1 = 0.2 is not: invalid, for that reason."""
    res = simulate(ROBOT, _circle(0.002, 0.01), Scaled(1.2), RolloutSettings(t_max=1.0),
                   velocity_limit=LIMIT, tolerance=0.1)
    m = res.metrics
    assert m["status"] == "completed" and m["cmd_eq_residual_max"] < 1e-9
    assert 0.0 < m["cmd_bound_violation_max"] <= 0.06 + 1e-9
    assert m["k_excess_max"] == pytest.approx(0.2, rel=1e-6)
    assert not m["solver_valid"] and m["solver_invalid_reason"] == "k/k* - 1 2.0e-01 > tol 0.1"
    ok = simulate(ROBOT, _circle(0.002, 0.01), Scaled(1.05), RolloutSettings(t_max=1.0),
                  velocity_limit=LIMIT, tolerance=0.1).metrics
    assert ok["solver_valid"] and ok["k_excess_max"] == pytest.approx(0.05, rel=1e-6)


@pytest.mark.parametrize("solver, noise, channel, kp", [
    ("daqp", "none", "state", 10.0),
    ("rnn-nt", "base", "state", 0.0),
    ("daqp", "base", "measurement", 5.0),  # two QPs a step: the view's and the true state's
    ("osqp-native", "base", "actuation", 0.0),
])
def test_a_formula_path_rolls_out_as_the_same_path_given_by_callables(solver, noise, channel,
                                                                      kp):
    """The loop's compiled route for a circle or square (path sample, QP vectors and k* in one
    call, the trace row and the next θ written by compiled code) gives the rollout that the
    numpy route gives for the same path handed over as plain callables (a ``CallablePath``,
    which has no compiled sample): every trace column and metric bit for bit, timings aside,
    past a square's corners and the path's end."""
    from toknet_bench.columns import TIMING_COLUMNS
    from toknet_bench.problem.paths import CallablePath

    phi = noise_preset(noise)
    st = RolloutSettings(t_max=0.8, feedback_gain=kp)
    for path in (Circle(START, 0.01, 0.6, "xy"), Square(START, 0.01, 0.6, "xz")):
        same = CallablePath(path.position, path.velocity, path.S)
        runs = [simulate(ROBOT, p, make_controller(solver, "default", 1e-4,
                                                   phi.frequencies or None),
                         st, NoiseSpec(phi, channel, noise), velocity_limit=0.3)
                for p in (path, same)]
        if channel == "state":  # (the others may fail on these limits: the same way)
            assert runs[0].metrics["status"] == "completed"
        timing = {"solve_time_s", "build_time_s"}
        a, b = (r.trace.drop(columns=list(timing)) for r in runs)
        assert list(a.columns) == list(b.columns)
        for col in a.columns:
            x, y = a[col].to_numpy(), b[col].to_numpy()
            assert x.tobytes() == y.tobytes() if x.dtype.kind in "fb" else list(x) == list(y), col
        for key, value in runs[0].metrics.items():
            if key not in TIMING_COLUMNS and key != "harness_overhead_us_median":
                other = runs[1].metrics[key]
                assert value == other or (value != value and other != other), key


def test_the_end_error_is_taken_where_the_path_ends_not_after_the_overshoot():
    """Ten steps at k = 1, then one at k = 4 with S a quarter period past the tenth: the last
    step overshoots S (s_final = S + 3.75e-3). The run ends at the fraction 1/16 of its last
    period (task_time_s), so the end error is r_d(S) against θ moved by 1/16 of that period's
    θ̇·dt, computed here from the commands and the forward kinematics; the state after the
    full step, farther from r_d(S), is not the end."""
    dt, v = 1e-3, np.full(N, 3.0)  # θ moves away from the small circle: the error grows
    S = 10.25e-3
    ctrl = Scripted([np.r_[v, 1.0]] * 10 + [np.r_[v, 4.0]])
    path = _circle(1e-4, S)
    res = simulate(ROBOT, path, ctrl, RolloutSettings(t_max=1.0), velocity_limit=LIMIT)
    m, tr = res.metrics, res.trace
    assert (m["status"], m["steps"]) == ("completed", 11)
    assert m["s_final"] == pytest.approx(S + 3.75e-3, abs=1e-15)
    assert m["task_time_s"] == pytest.approx(10e-3 + dt / 16, abs=1e-15)
    steps = np.arange(11) * dt  # s and t at each step's start (k = 1), θ = q0 + v·t
    errs = [np.linalg.norm(path.position(t) - ROBOT.position(ROBOT.q0 + v * t)) for t in steps]
    end = np.linalg.norm(path.position(S) - ROBOT.position(ROBOT.q0 + v * (10e-3 + dt / 16)))
    after = np.linalg.norm(path.position(S) - ROBOT.position(ROBOT.q0 + v * 11e-3))
    assert after > 1.05 * max(*errs, end)  # the post-step error would decide the maximum
    assert m["pos_err_max_m"] == pytest.approx(max(*errs, end), rel=1e-9)
    assert m["pos_err_rms_m"] == pytest.approx(np.sqrt(np.mean(np.square([*errs, end]))),
                                               rel=1e-9)
    np.testing.assert_allclose(tr["pos_err"], errs, rtol=1e-9)


def test_an_exact_run_ends_its_error_at_the_interpolated_instant():
    """The exact optimum on the xArm7 (URDF limits), a 1 s circle of 0.15 m: its last step, at
    k ≈ 3, overshoots S by 2.8e-3; the error after that step (2.69 mm) is more than twice
    the trace's largest (1.13 mm). The end error is r_d(S) − r(θ) at θ = θ_last +
    frac·dt·θ̇_last, frac = (S − s_last)/(k_last·dt) (the held command, from the trace)."""
    robot = load_robot("xarm7")
    path, dt = Circle(robot.position(robot.q0), 0.15, 1.0, "xy"), 1e-3
    res = simulate(robot, path, make_controller("exact"), RolloutSettings(t_max=1.0))
    m, tr = res.metrics, res.trace
    assert m["status"] == "completed" and m["s_final"] > 1.0 + 1e-3
    last, n = tr.iloc[-1], robot.nq
    frac = (1.0 - last["s"]) / (last["k"] * dt)
    assert m["task_time_s"] == pytest.approx(last["t"] + frac * dt, abs=1e-12)
    q = np.array([last[f"theta_{j}"] for j in range(n)])
    v = np.array([last[f"thetadot_{j}"] for j in range(n)])
    end = np.linalg.norm(path.position(1.0) - robot.position(q + frac * dt * v))
    after = np.linalg.norm(path.position(1.0) - robot.position(q + dt * v))
    assert after > 2 * max(end, tr["pos_err"].max())
    assert m["pos_err_max_m"] == pytest.approx(max(end, tr["pos_err"].max()), rel=1e-9)
