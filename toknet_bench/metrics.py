"""Metrics whose definitions are part of the contract (docs/design.md §6)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


def _nan_stat(fn, values: np.ndarray) -> float:
    v = values[np.isfinite(values)]
    return float(fn(v)) if v.size else math.nan


def run_metrics(
    trace: pd.DataFrame, status: str, task_time_s: float, final_err: float, wall_s: float
) -> dict:
    """The per-run metrics of docs/design.md §6 from a rollout trace (the columns flagged
    ``metric`` in :mod:`toknet_bench.schema`, in that order).

    ``k_opt`` is ``k_applied / k*(θ)`` per step, with ``k_applied = ∫k dt / dt`` over the
    period and k* the exact LP optimum at the true state (steps with k* ≤ 0 or undefined are
    left out). Position errors include the final state after the last period.
    """
    k_star = trace["k_star"].to_numpy(float)
    valid = np.isfinite(k_star) & (k_star > 0)
    ratio = trace["k"].to_numpy(float)[valid] / k_star[valid]
    err = trace["pos_err"].to_numpy(float)
    if math.isfinite(final_err):
        err = np.append(err, final_err)
    solve = trace["solve_time_s"].to_numpy(float)
    build = trace["build_time_s"].to_numpy(float)
    return {
        "status": status,
        "task_time_s": float(task_time_s),
        "k_opt_mean": _nan_stat(np.mean, ratio),
        "k_opt_min": _nan_stat(np.min, ratio),
        "pos_err_max_m": _nan_stat(np.max, err),
        "pos_err_rms_m": _nan_stat(lambda v: np.sqrt(np.mean(v * v)), err),
        "vel_violation_max": _nan_stat(np.max, trace["bound_violation"].to_numpy(float)),
        "eq_residual_max": _nan_stat(np.max, trace["eq_residual"].to_numpy(float)),
        "solve_time_median_s": _nan_stat(np.median, solve),
        "solve_time_p95_s": _nan_stat(lambda v: np.percentile(v, 95), solve),
        "build_time_median_s": _nan_stat(np.median, build),
        "failures": int((~trace["ok"].to_numpy(bool)).sum()),
        "steps": len(trace),
        "wall_s": float(wall_s),
    }
