"""``toppra-track`` (docs/design.md §5): its plan is toppra's time-optimal parameterization of the
minimum-norm IK path, it completes the task in that time, and its applied motion keeps the
acceleration box of every step."""

from __future__ import annotations

import math

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint as constraint

from toknet_bench.loop.controllers import controller_names, make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.loop.toppra_track import MARGIN, ToppraTrack, ik_path
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot
from toknet_bench.suite.load import load_suite

V, A, DT = 0.3, 2.0, 1e-3  # joint velocity [rad/s], acceleration [rad/s²] limits; period [s]


@pytest.fixture(scope="module")
def arm():
    return load_robot("paper-arm")


@pytest.fixture(scope="module")
def circle_run(arm):
    """toppra-track on a 5 cm circle (S = 1.5 s) under ±0.3 rad/s and 2 rad/s²."""
    path = make_path("circle", arm.position(arm.q0), size=0.05, S=1.5)
    ctrl = make_controller("toppra-track")
    res = simulate(arm, path, ctrl, RolloutSettings(t_max=6.0, acceleration_limit=A), None,
                   velocity_limit=V)
    return path, ctrl, res


def _stock_time(ss: np.ndarray, th: np.ndarray, n: int, sd_end: float) -> float:
    """toppra's own TOPPRA (stock class, cubic spline through the IK samples, the limits
    lowered by the planner's margin) from rest to the path speed ``sd_end``: its duration [s],
    or NaN when that end speed is not reachable."""
    path = toppra.SplineInterpolator(ss, th)
    v, a = np.full(n, (1 - MARGIN) * V), np.full(n, (1 - MARGIN) * A)
    cons = [constraint.JointVelocityConstraint(np.column_stack([-v, v])),
            constraint.JointAccelerationConstraint(np.column_stack([-a, a]))]
    algo = toppra.algorithm.TOPPRA(cons, path, gridpoints=ss,
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, sd_end)
    return math.nan if traj is None else float(traj.duration)


def test_registered_and_in_the_limits_suite():
    assert "toppra-track" in controller_names()
    assert isinstance(make_controller("toppra-track"), ToppraTrack)
    assert "toppra-track" in load_suite("limits").solvers


def test_ik_path_follows_the_task_path(arm, circle_run):
    """The nominal joint path's end-effector is on the task path (forward kinematics, not the
    planner's own figures): within 10 µm at every sample."""
    path = circle_run[0]
    ss, th, _ = ik_path(arm, path, arm.q0, 400)
    err = max(np.linalg.norm(arm.position(q) - path.position(s))
              for s, q in zip(ss, th, strict=True))
    assert err < 1e-5


def test_task_time_is_toppras_time_of_the_ik_path(arm, circle_run):
    """The run's task time against stock toppra on the same IK samples (a cubic spline, not
    the planner's Hermite interpolant), from rest to the best of a scan of end speeds, 0 to 1
    by 0.025 (the plan's end is free): within 2e-3 + 2 dt — the two interpolants of one path
    (1e-10 apart measured), the scan's resolution (the time is flat near the best end speed)
    and the tracker's lag of a few periods behind its plan (1e-5 s measured)."""
    path, ctrl, res = circle_run
    assert res.metrics["status"] == "completed"
    ss, th, _ = ik_path(arm, path, arm.q0, ctrl.samples)
    ends = np.linspace(0.0, 1.0, 41)
    times = [_stock_time(ss, th, arm.nq, e) for e in ends]
    best = np.nanmin(times)
    assert math.isfinite(best) and best < times[0]  # ending at rest is slower
    assert res.metrics["task_time_s"] == pytest.approx(best, rel=2e-3, abs=2 * DT)


@pytest.mark.parametrize("kind", ["circle", "square"])
def test_applied_motion_keeps_the_limits(arm, circle_run, kind):
    """Every step's applied |Δθ̇| ≤ a·dt (from rest) and |θ̇| ≤ v, the square's corners
    included; the square's task path is met within 1 mm."""
    if kind == "circle":
        res = circle_run[2]
    else:
        path = make_path("square", arm.position(arm.q0), size=0.05, S=2.0)
        res = simulate(arm, path, make_controller("toppra-track"),
                       RolloutSettings(t_max=8.0, acceleration_limit=A), None, velocity_limit=V)
    assert res.metrics["status"] == "completed"
    td = res.trace[[f"thetadot_{j}" for j in range(arm.nq)]].to_numpy()
    steps = np.abs(np.diff(np.vstack([np.zeros(arm.nq), td]), axis=0))
    assert steps.max() <= A * DT * (1 + 1e-9)
    assert np.abs(td).max() <= V * (1 + 1e-9)
    assert res.metrics["pos_err_max_m"] < 1e-3
