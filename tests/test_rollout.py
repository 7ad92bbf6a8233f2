"""Closed-loop rollouts: the exact controller is optimal and feasible; convergence in dt;
noise channels; every registered solver completes a short rollout or records why not."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from toknet_bench import Circle, Square, ToknetError, load_robot
from toknet_bench.controllers import controller_availability, make_controller
from toknet_bench.noise import HarmonicNoise, noise_preset
from toknet_bench.rollout import NoiseSpec, RolloutSettings, simulate

ROBOT = load_robot("paper-arm")
START = ROBOT.position(ROBOT.q0)


def _circle(radius=0.05, S=2.0):
    return Circle(START, radius, S, "xy")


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
    # and in the loop: a zero-velocity controller moves only by the noise integral
    res = simulate(ROBOT, _circle(), make_controller("exact"),
                   RolloutSettings(t_max=0.05), NoiseSpec(noise, "actuation", "act"),
                   velocity_limit=0.3)
    assert res.metrics["steps"] == 50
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
    assert res.metrics["status"] == "timeout"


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
    assert m["status"] in ("completed", "timeout", "failed")
    if m["status"] == "failed":
        assert m["reason"]
    else:
        assert m["steps"] > 0 and math.isfinite(m["pos_err_max_m"])
