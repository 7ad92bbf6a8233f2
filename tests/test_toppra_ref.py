"""The TOPP-RA reference (docs/design.md §6): ``toppra_ref``'s leaner TOPPRA class and cached
constraints give toppra's own results, bit for bit."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint as constraint

from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.noise import HarmonicNoise, NoiseSpec
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot
from toknet_bench.reference import toppra as toppra_ref
from toknet_bench.reference.toppra import toppra_time

V = 0.3  # joint velocity limit [rad/s]


@pytest.fixture(scope="module")
def traces() -> dict:
    """Closed-loop traces of the paper's arm on a short circle: the exact solver (kinks in θ̇
    at the LP's vertices), DAQP under state noise, and DAQP under a 2 rad/s² limit."""
    arm = load_robot("paper-arm")
    path = make_path("circle", arm.position(arm.q0), size=0.05, S=1.5)
    noise = NoiseSpec(HarmonicNoise(0.02, (0.05,), (3.0,), (0.0,)), "state")
    out = {}
    for name, solver, st, nz in (
        ("exact", "exact", RolloutSettings(t_max=4.0), None),
        ("noisy", "daqp", RolloutSettings(t_max=4.0), noise),
        ("accel", "daqp", RolloutSettings(t_max=4.0, acceleration_limit=2.0), None),
    ):
        res = simulate(arm, path, make_controller(solver), st, nz, velocity_limit=V)
        assert res.metrics["status"] == "completed", name
        res.trace.attrs["task_time_s"] = res.metrics["task_time_s"]
        out[name] = (res.trace, st.acceleration_limit, arm.nq)
    return out


def _stock_time(monkeypatch, trace, n: int, accel) -> float:
    """``toppra_time`` with toppra's own ``TOPPRA`` class and fresh constraints."""
    with monkeypatch.context() as m:
        m.setattr(toppra_ref, "_toppra_class", lambda: toppra.algorithm.TOPPRA)
        m.setattr(toppra_ref, "_constraints", toppra_ref._constraints.__wrapped__)
        return toppra_time(trace, np.full(n, V), accel)


@pytest.mark.parametrize("name", ["exact", "noisy", "accel"])
def test_toppra_time_is_toppras_bit_for_bit(traces, monkeypatch, name):
    trace, accel, n = traces[name]
    ours = toppra_time(trace, np.full(n, V), accel)
    again = toppra_time(trace, np.full(n, V), accel)  # the cached constraints reused
    stock = _stock_time(monkeypatch, trace, n, accel)
    assert math.isfinite(stock) and stock > 0
    assert ours == stock and again == stock


@pytest.mark.parametrize("name", ["exact", "accel"])
def test_parameterization_is_toppras_bit_for_bit(traces, name):
    """The controllable sets, speeds, accelerations and return code of toppra's TOPPRA on one
    joint path, for feasible, uncontrollable (start far above the limits) and rest-to-rest
    boundary speeds."""
    trace, accel, n = traces[name]
    th = toppra_ref._joint_path(trace, n)[::4]
    ss = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(th, axis=0), axis=1))])
    path = toppra.SplineInterpolator(ss, th)
    v = np.full(n, V)
    cons = [constraint.JointVelocityConstraint(np.column_stack([-v, v]))]
    if accel is not None:
        a = np.full(n, accel)
        cons.append(constraint.JointAccelerationConstraint(np.column_stack([-a, a])))
    sd = float(np.linalg.norm(trace[[f"thetadot_{j}" for j in range(n)]].iloc[0]))
    for start, end in ((0.0, 0.0), (0.999 * sd, 0.0), (0.5 * sd, 0.1 * sd), (50.0, 0.0)):
        mine = toppra_ref._toppra_class()(cons, path, gridpoints=ss)
        stock = toppra.algorithm.TOPPRA(cons, path, gridpoints=ss)
        got = mine.compute_parameterization(start, end, return_data=True)
        want = stock.compute_parameterization(start, end, return_data=True)
        assert mine.problem_data.return_code == stock.problem_data.return_code, (start, end)
        for a_, b_ in zip(got, want, strict=True):
            if b_ is None:
                assert a_ is None
            else:
                assert np.array_equal(a_, b_, equal_nan=True), (start, end)
        if start == 50.0:
            assert stock.problem_data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok
        else:
            assert np.array_equal(mine.problem_data.sd_vec, stock.problem_data.sd_vec)


def test_joint_path_is_the_columns_stacked(traces):
    trace, _, n = traces["noisy"]
    th = toppra_ref._joint_path(trace, n, "thetadot")
    want = np.column_stack([trace[f"thetadot_{j}"].to_numpy(float) for j in range(n)])
    assert th.flags.c_contiguous and th.shape == (len(trace), n)
    assert np.array_equal(th, want)


def test_solver_lookup_is_answered_without_searching_the_path(traces, monkeypatch):
    """After the first reference, toppra's solver-wrapper availability is the cached answer
    (seidel first, as toppra's own lookup gives): no ``sys.path`` search per run."""
    import importlib.util

    import toppra.solverwrapper as wrappers

    trace, accel, n = traces["exact"]
    limits = np.full(n, V)
    toppra_time(trace, limits, accel)
    expected = [(name, ok) for name, ok in wrappers.available_solvers(output_msg=False)]
    assert expected[0] == ("seidel", True)

    def no_search(*args, **kwargs):
        raise AssertionError("find_spec called: the lookup is not cached")

    monkeypatch.setattr(importlib.util, "find_spec", no_search)
    assert list(wrappers.available_solvers(output_msg=False)) == expected
    assert math.isfinite(toppra_time(trace, limits, accel))


def test_controllable_sets_with_a_free_end_are_toppras(traces):
    """The backward pass from a free end (any squared speed in [0, x_max]) is toppra's own
    ``compute_controllable_sets(0, sd_max)``, bit for bit, on the reference's own path."""
    trace, accel, n = traces["accel"]
    th = toppra_ref._joint_path(trace, n)
    th = np.vstack([th, th[-1] + toppra_ref._joint_path(trace, n, "thetadot")[-1] * 1e-3])
    path, knots = toppra_ref._run_path(th, 1e-3)
    ss = np.concatenate([knots[:-1:5], knots[-1:]])
    cons = list(toppra_ref._constraints((V,) * n, (accel,) * n))
    sd_max = math.sqrt(toppra_ref._squared_speed_bound(cons[0], path, ss[-1]))
    mine = toppra_ref._toppra_class()(cons, path, gridpoints=ss).compute_controllable_sets(
        0.0, sd_max)
    stock = toppra.algorithm.TOPPRA(cons, path, gridpoints=ss).compute_controllable_sets(
        0.0, sd_max)
    assert np.isfinite(stock).all() and stock[0, 1] > 0
    assert np.array_equal(mine, stock)


def _duration_fixed_end(trace, n: int, accel, sd_end: float, sd_start: float) -> float:
    """toppra's own ``compute_parameterization`` (stock class) on the reference's path and
    grid, from ``sd_start`` to the fixed end speed ``sd_end`` [1/1]; NaN when it fails."""
    th = toppra_ref._joint_path(trace, n)
    th = np.vstack([th, th[-1] + toppra_ref._joint_path(trace, n, "thetadot")[-1] * 1e-3])
    path, knots = toppra_ref._run_path(th, 1e-3)
    cons = list(toppra_ref._constraints.__wrapped__((V,) * n, (accel,) * n))
    inst = toppra.algorithm.TOPPRA(cons, path, gridpoints=knots)
    inst.compute_parameterization(sd_start, sd_end)
    if inst.problem_data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok:
        return math.nan
    return toppra_ref._duration(knots, inst.problem_data.sd_vec)


def test_free_end_is_no_slower_than_any_fixed_end(traces):
    """The reference ends at any speed: it is at most stock toppra's time to each fixed end
    speed tried (the run's own ṡ = 1 among them), and within 1e-6 of the best of them."""
    trace, accel, n = traces["accel"]
    ours = toppra_time(trace, np.full(n, V), accel) - 0.5e-3  # every knot; less its dt/2
    fixed = [_duration_fixed_end(trace, n, accel, e, 1.0) for e in (0.0, 0.5, 0.9, 0.999)]
    assert all(math.isfinite(f) for f in fixed[1:])
    assert all(ours <= f * (1 + 1e-9) for f in fixed if math.isfinite(f))
    assert ours == pytest.approx(min(fixed), rel=1e-6)


def test_limit_respecting_run_is_not_faster_than_its_reference(traces):
    """DAQP under a 2 rad/s² limit on a path where (5) stays feasible: every step keeps
    |Δθ̇|/dt ≤ a (from the trace's positions) and the velocity box, so the run is a
    parameterization of its own path within the limits, and its time is at least the
    reference's within the bound derived by hand (toppra_ref's docstring): ṡ = 1 is feasible
    for TOPP-RA, so the reference (to where the run was at its task time) is at most the task
    time, within 5e-5 for toppra's forward pass; without the task time, at most the trace's
    duration (to the end of its last period)."""
    trace, accel, n = traces["accel"]
    dt = 1e-3
    th = toppra_ref._joint_path(trace, n)
    v = np.diff(th, axis=0) / dt
    assert np.abs(v).max() <= V * (1 + 1e-9)
    assert np.abs(np.diff(np.vstack([np.zeros(n), v]), axis=0)).max() / dt <= accel * (1 + 1e-6)
    task = trace.attrs["task_time_s"]
    ref = toppra_time(trace, np.full(n, V), accel, task_time=task)
    assert task / ref >= 1 - 5e-5
    assert task / ref <= 1 + 1e-3  # and DAQP, greedy on its own path, is near optimal
    t_run = float(trace["t"].iloc[-1]) + dt  # to the end of the last period: ≥ task time
    assert t_run / toppra_time(trace, np.full(n, V), accel) >= 1 - 5e-5


@pytest.mark.parametrize("name", ["exact", "accel"])
def test_reference_is_smooth_in_the_trace(traces, name):
    """Machine independence: a relative change of 1e-15 in the trace's θ (a BLAS or SIMD
    rounding difference) moves the reference by less than 1e-9 relative (the accelerations
    are second differences of θ over dt²: 1e-15 rad / (1e-3 s)² against 2 rad/s²): no
    decision in it flips on rounding."""
    trace, accel, n = traces[name]
    ref = toppra_time(trace, np.full(n, V), accel)
    cols = [f"theta_{j}" for j in range(n)]
    rng = np.random.default_rng(1)
    for _ in range(3):
        other = trace.copy()
        other[cols] = other[cols].to_numpy() * (1 + 1e-15 * rng.standard_normal((len(trace), n)))
        assert toppra_time(other, np.full(n, V), accel) == pytest.approx(ref, rel=1e-9)


def test_a_failed_reference_says_where_and_why():
    """Seven steps of the exact solver on Panda's circle under a 2 rad/s² limit (the `limits`
    suite, tests/data/toppra_degenerate_stage.csv; URDF velocity limits): five joints change
    their mean velocity by exactly a·dt between two periods. Every stage LP of velocity and
    acceleration limits is feasible (ṡ² = 0, s̈ = 0 meets each row, and the next stage's
    controllable set holds 0), so the failure is toppra's solver's on a degenerate stage:
    NaN, with where and the joints at the limit (counted here from θ by hand)."""
    import pandas as pd

    from toknet_bench.reference.toppra import toppra_reference

    trace = pd.read_csv(Path(__file__).parent / "data" / "toppra_degenerate_stage.csv")
    limits, a, dt = np.array([2.175] * 4 + [2.61] * 3), 2.0, 1e-3
    t, why = toppra_reference(trace, limits, a)
    assert math.isnan(t)
    assert why == ("TOPP-RA's backward pass found no solution at s = 0.0035 s (grid point 3 "
                   "of 8), 5 joints at their acceleration limit there")
    # grid point 3 is the midpoint of period 3 (every knot a grid point): the change of the
    # mean velocity from period 3 to 4 [rad/s per dt]
    th = trace[[f"theta_{j}" for j in range(7)]].to_numpy()
    th = np.vstack([th, th[-1] + dt * trace[[f"thetadot_{j}" for j in range(7)]].to_numpy()[-1]])
    v = np.diff(th, axis=0) / dt
    assert int((np.abs(v[4] - v[3]) / dt >= (1 - 1e-9) * a).sum()) == 5
    # without the acceleration limit the reference is made, and no slower than the run's own
    # 6.5 ms along its path (6 periods and the half period from rest)
    t_v, why_v = toppra_reference(trace, limits)
    assert why_v == "" and 0 < t_v <= 6.5e-3 * (1 + 5e-5)


def test_a_reference_that_cannot_be_made_says_why():
    """A trace of one step, one that does not move and one with a NaN angle: NaN with the
    reason; a run that did not complete gets none (execution._toppra_columns)."""
    import pandas as pd

    from toknet_bench.reference.toppra import toppra_reference
    from toknet_bench.run.execution import _toppra_columns

    cols = {"t": [0.0, 1e-3, 2e-3], "theta_0": [0.1, 0.1, 0.1], "thetadot_0": [0.0, 0.0, 0.0]}
    still = pd.DataFrame(cols)
    lim = np.array([V])
    assert toppra_reference(still.iloc[:1], lim) == (pytest.approx(math.nan, nan_ok=True),
                                                      "fewer than 2 steps")
    assert toppra_reference(still, lim)[1] == "the joint path does not move"
    assert toppra_reference(still.assign(theta_0=[0.1, math.nan, 0.1]), lim)[1] == (
        "the joint path is not finite")
    out = _toppra_columns({"status": "failed", "task_time_s": math.nan}, still, lim, None)
    assert math.isnan(out["toppra_time_s"]) and math.isnan(out["time_ratio_toppra"])
    assert out["toppra_reason"] == "not completed (failed)"
