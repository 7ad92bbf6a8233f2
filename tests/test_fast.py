"""The compiled step (toknet_bench.loop.fast) against the general route: the same rollout
both ways gives the same trace and metrics, bit for bit, outside the wall times."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from toknet_bench.loop import rollout
from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.fast import FastStep
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot

#: Trace columns and metrics that are wall times (or derived from them).
TIMED = ("solve_time_s", "build_time_s")


def _run(fast: bool, robot, path, settings, monkeypatch, check_tol=None):
    monkeypatch.setattr(rollout, "FAST_ROUTE", fast)
    ctrl = make_controller("daqp")
    if check_tol is not None:
        ctrl.tolerance = check_tol
    return simulate(robot, path, ctrl, settings, None, robot.q0, 0), ctrl


def _same_metrics(a: dict, b: dict) -> list[str]:
    out = []
    for key in a:
        if "time" in key and key.endswith("_s") and key not in ("task_time_s",):
            continue  # wall times
        if key in ("wall_s", "harness_overhead_us_median", "deadline_misses") or "_us_" in key:
            continue
        x, y = a[key], b[key]
        if isinstance(x, float) and math.isnan(x) and isinstance(y, float) and math.isnan(y):
            continue
        if x != y:
            out.append(f"{key}: {x!r} != {y!r}")
    return out


@pytest.mark.parametrize("name, kp", [("paper-arm", 0.0), ("chain-28", 5.0)])
def test_the_compiled_step_gives_the_general_routes_bits(name, kp, monkeypatch):
    """paper-arm on a circle (completes), chain-28 with position feedback on a square
    (a polyline: its corners), 0.4 s each: every trace column and metric identical."""
    robot = load_robot(name)
    r0 = robot.position(robot.q0)
    kind = "circle" if name == "paper-arm" else "square"
    path = make_path(kind, r0, size=0.01, S=0.3)
    st = RolloutSettings(t_max=0.4, feedback_gain=kp, check_every=7)
    fast, ctrl = _run(True, robot, path, st, monkeypatch)
    box = (robot.q0, -robot.velocity_limit, robot.velocity_limit)
    assert FastStep.build(robot, path, ctrl, *box, st, _channel(robot, st), None, None,
                          _recorder(robot, st), rollout.KStarTracker(7)) is not None
    general, _ = _run(False, robot, path, st, monkeypatch)
    a, b = fast.trace.drop(columns=list(TIMED)), general.trace.drop(columns=list(TIMED))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert _same_metrics(fast.metrics, general.metrics) == []
    assert fast.metrics["kstar_checks"] == general.metrics["kstar_checks"] >= 2
    assert len(fast.trace) >= 50


def _channel(robot, st):
    from toknet_bench.problem.noise import NoiseSpec, make_channel

    return make_channel(NoiseSpec(), robot.nq, st.control_dt)


def _recorder(robot, st):
    from toknet_bench.loop.trace import TraceRecorder

    return TraceRecorder(10, robot.nq, 3, st.control_dt, feedback=st.feedback_gain > 0)


def test_an_inaccurate_answer_is_caught_on_the_compiled_route(monkeypatch):
    """With a tolerance far below DAQP's rounding, the per-step check marks answers
    ``inaccurate`` on both routes alike."""
    robot = load_robot("paper-arm")
    path = make_path("circle", robot.position(robot.q0), size=0.01, S=0.3)
    st = RolloutSettings(t_max=0.1)
    fast, _ = _run(True, robot, path, st, monkeypatch, check_tol=1e-18)
    general, _ = _run(False, robot, path, st, monkeypatch, check_tol=1e-18)
    causes = fast.trace["failure_cause"]
    assert (causes == "inaccurate").any()
    assert list(causes) == list(general.trace["failure_cause"])


def test_the_route_does_not_apply_outside_its_case(monkeypatch):
    """A pose task, a per-step limit or another solver: no compiled route."""
    robot = load_robot("paper-arm")
    path = make_path("circle", robot.position(robot.q0), size=0.01, S=0.3)
    args = (robot.q0, -robot.velocity_limit, robot.velocity_limit)
    for st, solver in ((RolloutSettings(orientation=True), "daqp"),
                       (RolloutSettings(), "osqp-native")):
        assert FastStep.build(robot, path, make_controller(solver), *args, st,
                              _channel(robot, st), None, None, _recorder(robot, st),
                              rollout.KStarTracker(1)) is None
    st = RolloutSettings()
    assert FastStep.build(robot, path, make_controller("daqp"), *args, st, _channel(robot, st),
                          None, object(), _recorder(robot, st), rollout.KStarTracker(1)) is None
    assert np.isfinite(robot.velocity_limit).all()
