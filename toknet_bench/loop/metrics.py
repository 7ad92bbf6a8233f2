"""Metrics whose definitions are part of the contract (docs/design.md §6)."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pandas as pd

from ..columns import CAUSES, COUNT_COLUMNS


def row_max(values: np.ndarray, initial: float | None = None) -> np.ndarray:
    """``values.max(axis=1)`` (with ``initial``: ``values.max(axis=1, initial=initial)``) of a
    (steps, k) array of few columns: the same maxima (NaN propagates), ~10x faster than
    NumPy's reduction along a short axis, by one elementwise ``maximum`` per column."""
    if values.shape[1] == 0 and initial is not None:
        return np.full(len(values), float(initial))
    first = values[:, 0]
    out = first.copy() if initial is None else np.maximum(initial, first)
    for j in range(1, values.shape[1]):
        np.maximum(out, values[:, j], out=out)
    return out


def _nan_stat(fn, values: np.ndarray) -> float:
    v = values[np.isfinite(values)]
    return float(fn(v)) if v.size else math.nan


def _cmd(trace: pd.DataFrame, name: str, fallback: str) -> np.ndarray:
    """Trace column ``name`` of the pre-noise command, or ``fallback`` (the applied command's)
    in a trace without it (a hand-made noise-free trace, where the two are one)."""
    return trace[name if name in trace.columns else fallback].to_numpy(float)


def validity(
    status: str, eq_residual_max: float, bound_violation_max: float, k_excess_max: float,
    tolerance: float,
) -> tuple[bool, str]:
    """``(solver_valid, solver_invalid_reason)`` of a run (docs/design.md §6): valid when it
    completed and its pre-noise command met (5)'s constraints within ``tolerance`` [-]:
    equality residual [m/s], bound violation (box [rad/s], 0 ≤ k ≤ k_max) and
    k ≤ k*(1 + tol); the reason names the first failing criterion with its value (NaN values
    count as met: no step measured them). The task's judgement is apart:
    :mod:`toknet_bench.results.judge`."""
    if status != "completed":
        return False, f"not completed ({status})"
    for label, value, unit_ in (
        ("eq residual", eq_residual_max, " m/s"),
        ("bound violation", bound_violation_max, ""),
        ("k/k* - 1", k_excess_max, ""),
    ):
        if value > tolerance:  # NaN compares False
            return False, f"{label} {value:.1e}{unit_} > tol {tolerance:.2g}"
    return True, ""


def smoothness(
    trace: pd.DataFrame, control_dt: float, acceleration_limit=None,
    final_theta: np.ndarray | None = None,
) -> tuple[float, float, float]:
    """(``accel_max``, ``accel_rms``, ``accel_excess_max``) [rad/s²] of the applied joint
    velocity over steps of ``control_dt`` [s], from rest (θ̇_{−1} = 0): |Δθ̇|/dt's max over
    steps and joints, the RMS over steps of its max over joints, and the max of
    (|Δθ̇_j|/dt − a_j)⁺ against ``acceleration_limit`` a [rad/s²] (scalar or per joint; None:
    0.0). The applied θ̇ of a period is the joint motion's own mean velocity Δθ/dt, from the
    trace's ``theta_<j>`` and ``final_theta`` [rad] (the state after the last period): a
    command held over the period (a QP solver's) gives its θ̇, a network's ODE the mean of
    what it did inside the period. Without ``final_theta`` the trace's period-end commands
    ``thetadot_<j>`` are read. NaN (excess: 0.0) without steps or a finite dt."""
    cols = [c for c in trace.columns if c.startswith("thetadot_")]
    if not len(trace) or not cols or not math.isfinite(control_dt):
        return math.nan, math.nan, 0.0
    if final_theta is not None:
        T = trace[[f"theta_{j}" for j in range(len(cols))]].to_numpy(float)
        W = np.diff(np.vstack([T, np.asarray(final_theta, float)]), axis=0) / control_dt
    else:
        W = trace[cols].to_numpy(float)
    acc = np.abs(np.diff(W, axis=0, prepend=0.0)) / control_dt
    per_step = row_max(acc)
    excess = 0.0
    if acceleration_limit is not None:
        excess = _nan_stat(np.max, np.maximum(acc - np.asarray(acceleration_limit, float), 0.0))
    return (_nan_stat(np.max, per_step), _nan_stat(lambda v: np.sqrt(np.mean(v * v)), per_step),
            excess)


def run_metrics(
    trace: pd.DataFrame, status: str, task_time_s: float, final_err: float, wall_s: float,
    *, control_dt: float = math.nan, tolerance: float = 1e-6, check_k: bool = True,
    acceleration_limit=None, final_theta: np.ndarray | None = None,
) -> dict:
    """The per-run metrics of docs/design.md §6 from a rollout trace (the columns flagged
    ``metric`` in :mod:`toknet_bench.columns`, in that order).

    ``k_opt`` is ``k_applied / k*(θ)`` per step, with ``k_applied = ∫k dt / dt`` over the
    period and k* the exact LP optimum at the true state (steps with k* ≤ 0 or undefined are
    left out). Position errors include ``final_err`` [m], the error at the run's end (a
    completed run's at ``task_time_s``, not after its overshooting last step: the rollout's).
    ``control_dt`` [s] is the deadline of ``deadline_misses`` (NaN: none counted);
    ``tolerance`` [-] the profile's, of ``solver_valid``; ``check_k=False`` leaves k ≤ k*(1 + tol)
    out of ``solver_valid`` (the controller's QP is not the true state's: measurement noise);
    ``acceleration_limit`` a [rad/s²] (None: none), of ``accel_excess_max``; ``final_theta``
    [rad] the state after the last period, for the applied mean velocities of the
    ``accel_*`` columns
    (:func:`smoothness`).
    """
    # (column by column: for these ten, cheaper than TraceColumns on the fresh frame)
    k_star = trace["k_star"].to_numpy(float)
    valid = np.isfinite(k_star) & (k_star > 0)
    ratio = trace["k"].to_numpy(float)[valid] / k_star[valid]
    err = trace["pos_err"].to_numpy(float)
    if math.isfinite(final_err):
        err = np.append(err, final_err)
    solve = trace["solve_time_s"].to_numpy(float)
    build = trace["build_time_s"].to_numpy(float)
    cmd_eq = _nan_stat(np.max, _cmd(trace, "cmd_eq_residual", "eq_residual"))
    cmd_viol = _nan_stat(np.max, _cmd(trace, "cmd_bound_violation", "bound_violation"))
    k_cmd = _cmd(trace, "cmd_k", "k")[valid]
    k_excess = _nan_stat(np.max, k_cmd / k_star[valid] - 1.0)
    ok, why = validity(status, cmd_eq, cmd_viol, k_excess if check_k else math.nan, tolerance)
    total = solve + build
    misses = float((total > control_dt).sum()) if math.isfinite(control_dt) else 0.0
    accel_max, accel_rms, accel_excess = smoothness(trace, control_dt, acceleration_limit,
                                                    final_theta)
    return {
        "status": status,
        "task_time_s": float(task_time_s),
        "k_opt_mean": _nan_stat(np.mean, ratio),
        "k_opt_min": _nan_stat(np.min, ratio),
        "pos_err_max_m": _nan_stat(np.max, err),
        "pos_err_rms_m": _nan_stat(lambda v: np.sqrt(np.mean(v * v)), err),
        "vel_violation_max": _nan_stat(np.max, trace["bound_violation"].to_numpy(float)),
        "accel_max": accel_max,
        "accel_rms": accel_rms,
        "accel_excess_max": accel_excess,
        "eq_residual_max": _nan_stat(np.max, trace["eq_residual"].to_numpy(float)),
        "solve_time_median_s": _nan_stat(np.median, solve),
        "solve_time_p95_s": _nan_stat(lambda v: np.percentile(v, 95), solve),
        "build_time_median_s": _nan_stat(np.median, build),
        "failures": int((~trace["ok"].to_numpy(bool)).sum()),
        **cause_counts(trace),
        "steps": len(trace),
        "solve_time_p99_s": _nan_stat(lambda v: np.percentile(v, 99), solve),
        "solve_time_max_s": _nan_stat(np.max, solve),
        "deadline_misses": misses,
        "cmd_eq_residual_max": cmd_eq,
        "cmd_bound_violation_max": cmd_viol,
        "k_excess_max": k_excess,
        "solver_valid": ok,
        "solver_invalid_reason": why,
        "wall_s": float(wall_s),
    }


def cause_counts(trace: pd.DataFrame) -> dict[str, int]:
    """``fail_<cause>``: control steps with each failure cause (docs/design.md §6). They sum to
    ``failures`` + the applied (ok) steps found inaccurate, which are not in ``failures``."""
    # (counted in Python: a third of pandas' ``value_counts`` on a trace's text column)
    counts = Counter(trace["failure_cause"].tolist() if "failure_cause" in trace else ())
    return {col: counts.get(c, 0) for c, col in zip(CAUSES, COUNT_COLUMNS, strict=True)}
