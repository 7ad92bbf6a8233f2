"""``metrics.row_max`` is NumPy's row maximum, ``metrics.TraceColumns`` a trace's columns as
pandas gives them, and the trace's residual and violation columns (``TraceRecorder.frame``)
are the NumPy formulas of docs/design.md §6, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import TraceColumns
from toknet_bench.loop import trace
from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.metrics import cause_counts, row_max
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.noise import HarmonicNoise, NoiseSpec
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values, NaN where NaN, and the same sign of every zero."""
    return (a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
            and np.array_equal(np.signbit(a), np.signbit(b)))


@pytest.mark.parametrize("cols", [1, 3, 7])
def test_row_max_is_numpys(cols):
    rng = np.random.default_rng(cols)
    x = rng.standard_normal((400, cols))
    x[rng.random(x.shape) < 0.05] = np.nan
    x[rng.random(x.shape) < 0.05] = np.inf
    x[rng.random(x.shape) < 0.05] = -np.inf
    x[rng.random(x.shape) < 0.1] = 0.0
    x[rng.random(x.shape) < 0.1] = -0.0
    x[:5] = -0.0  # whole rows of signed zeros
    for view in (x, x[::2], np.asfortranarray(x)):
        assert _same(row_max(view), view.max(axis=1))
        assert _same(row_max(view, initial=0.0), view.max(axis=1, initial=0.0))
        assert _same(row_max(view, initial=-1.0), view.max(axis=1, initial=-1.0))
    assert _same(row_max(np.empty((4, 0)), initial=0.0), np.zeros(4))


def test_frame_columns_are_the_numpy_formulas(monkeypatch):
    """A rollout under actuation noise (the applied θ̇ leaves the box) and a k_max: the trace's
    eq_residual, bound_violation, cmd_eq_residual and cmd_bound_violation equal the
    formulas written with NumPy's reductions, bit for bit."""
    recorders = []
    frame = trace.TraceRecorder.frame

    def keep(self, *args, **kw):
        recorders.append((self, args, kw))
        return frame(self, *args, **kw)

    monkeypatch.setattr(trace.TraceRecorder, "frame", keep)
    arm = load_robot("paper-arm")
    path = make_path("circle", arm.position(arm.q0), size=0.05, S=1.0)
    noise = NoiseSpec(HarmonicNoise(0.02, (0.05,), (3.0,), (0.0,)), "actuation")
    res = simulate(arm, path, make_controller("daqp"), RolloutSettings(t_max=2.0, k_max=1.2),
                   noise, velocity_limit=0.3)
    rec, args, kw = recorders[-1]
    lower, upper = args[0], args[1]
    k_max = args[2] if len(args) > 2 else kw.get("k_max", math.inf)
    sl, n = slice(0, rec.count), rec.n

    def eq(W):
        JW = np.einsum("tij,tj->ti", rec.J[sl], W[:, :n])
        return np.abs(JW - W[:, n:] * rec.V[sl] - rec.B[sl]).max(axis=1)

    W, CMD = rec.W[sl], rec.CMD[sl]
    viol = np.maximum(0.0, np.maximum((lower - rec.LO[sl]).max(axis=1),
                                      (rec.HI[sl] - upper).max(axis=1)))
    kc = CMD[:, n]
    cmd_viol = np.maximum.reduce([
        np.zeros(rec.count), (lower - CMD[:, :n]).max(axis=1, initial=0.0),
        (CMD[:, :n] - upper).max(axis=1, initial=0.0), -kc,
        kc - k_max if math.isfinite(k_max) else np.zeros(rec.count)])
    tr = res.trace
    assert (viol > 0).any()  # the noise pushed the applied θ̇ out of the box
    assert _same(tr["eq_residual"].to_numpy(), eq(W))
    assert _same(tr["cmd_eq_residual"].to_numpy(), eq(CMD))
    assert _same(tr["bound_violation"].to_numpy(), viol)
    assert _same(tr["cmd_bound_violation"].to_numpy(), cmd_viol)


def test_trace_columns_are_pandas_columns_as_floats():
    """Every column reads as ``trace[c].to_numpy(float)`` (NaN, ±inf, -0.0 kept; ints, bools and
    float32 converted), the float64 ones as views of the frame's own memory; a column the
    frame lacks is a KeyError, as in pandas."""
    rng = np.random.default_rng(5)
    x = rng.standard_normal(300)
    x[[1, 7]], x[2], x[3], x[4] = np.nan, np.inf, -np.inf, -0.0
    trace = pd.DataFrame({"t": np.arange(300) * 1e-3, "k": x, "n": np.arange(300),
                          "ok": np.arange(300) % 3 != 0, "f32": x.astype(np.float32),
                          "status": ["optimal", ""] * 150, "lam_0": np.full(300, np.nan)})
    cols = TraceColumns(trace)
    for name in ("t", "k", "n", "ok", "f32", "lam_0"):
        assert _same(cols[name], trace[name].to_numpy(float)), name
    for name in ("t", "k", "lam_0"):
        assert np.shares_memory(cols[name], trace[name].to_numpy())
    assert "status" in cols and "missing" not in cols
    with pytest.raises(KeyError):
        cols["missing"]


def test_cause_counts_count_each_cause():
    causes = ["", "max_iter", "max_iter", "time_limit", None, "inaccurate", ""]
    got = cause_counts(pd.DataFrame({"failure_cause": pd.Series(causes, dtype="str")}))
    assert got["fail_max_iter"] == 2 and got["fail_time_limit"] == 1
    assert got["fail_inaccurate"] == 1 and got["fail_false_infeasible"] == 0
    assert all(isinstance(v, int) for v in got.values())
    assert set(cause_counts(pd.DataFrame({"k": [1.0]})).values()) == {0}
