"""The TOPP-RA reference (docs/design.md §6): ``toppra_ref``'s leaner TOPPRA class and cached
constraints give toppra's own results, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint as constraint

from toknet_bench import toppra_ref
from toknet_bench.controllers import make_controller
from toknet_bench.noise import HarmonicNoise, NoiseSpec
from toknet_bench.paths import make_path
from toknet_bench.robots import load_robot
from toknet_bench.rollout import RolloutSettings, simulate
from toknet_bench.toppra_ref import toppra_time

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
