"""Metrics whose definitions are part of the contract (docs/design.md §6)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd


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
    """``(valid, invalid_reason)`` of a run (docs/design.md §6): valid when it completed and its
    pre-noise command met (5)'s constraints within ``tolerance`` [-]: equality residual [m/s],
    bound violation (box [rad/s], 0 ≤ k ≤ k_max) and k ≤ k*(1 + tol); the reason names the
    first failing criterion with its value (NaN values count as met: no step measured them)."""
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


def run_metrics(
    trace: pd.DataFrame, status: str, task_time_s: float, final_err: float, wall_s: float,
    *, control_dt: float = math.nan, tolerance: float = 1e-6, check_k: bool = True,
) -> dict:
    """The per-run metrics of docs/design.md §6 from a rollout trace (the columns flagged
    ``metric`` in :mod:`toknet_bench.schema`, in that order).

    ``k_opt`` is ``k_applied / k*(θ)`` per step, with ``k_applied = ∫k dt / dt`` over the
    period and k* the exact LP optimum at the true state (steps with k* ≤ 0 or undefined are
    left out). Position errors include the final state after the last period.
    ``control_dt`` [s] is the deadline of ``deadline_misses`` (NaN: none counted);
    ``tolerance`` [-] the profile's, of ``valid``; ``check_k=False`` leaves k ≤ k*(1 + tol)
    out of ``valid`` (the controller's QP is not the true state's: measurement noise).
    """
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
        "solve_time_p99_s": _nan_stat(lambda v: np.percentile(v, 99), solve),
        "solve_time_max_s": _nan_stat(np.max, solve),
        "deadline_misses": misses,
        "cmd_eq_residual_max": cmd_eq,
        "cmd_bound_violation_max": cmd_viol,
        "k_excess_max": k_excess,
        "valid": ok,
        "invalid_reason": why,
        "wall_s": float(wall_s),
    }


def shifted_geometric_mean(times: np.ndarray, shift: float) -> float:
    """``exp(mean(log(t + shift))) − shift`` of solve times [s] (failures given as the time
    limit by the caller). ``shift`` [s] keeps near-zero times from dominating."""
    t = np.asarray(times, dtype=float)
    t = t[np.isfinite(t)]
    if t.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def normalized_sgm(table: pd.DataFrame, by: str, value: str, shift: float) -> pd.Series:
    """Shifted geometric mean of ``value`` per ``by`` group, normalized so the best is 1.0.

    Normalization divides the shifted means ``exp(mean(log(t + shift)))`` (always ≥ shift > 0)
    rather than the un-shifted ones, so no entry is negative or divided by a near-zero best
    (the defect of qpbenchmark's published tables).
    """
    shifted = table.groupby(by)[value].apply(
        lambda s: float(np.exp(np.mean(np.log(s.to_numpy(float) + shift))))
    )
    return shifted / shifted.min()


# -- validity across runs, and the networks' error identity (docs/design.md §6) --------------


def valid_mask(runs: pd.DataFrame) -> pd.Series:
    """The runs' ``valid`` flags as booleans; a results folder written before the column
    existed counts its completed runs as valid (the only criterion it can check)."""
    completed = runs["status"].astype(str) == "completed"
    if "valid" not in runs.columns:
        return completed
    flag = runs["valid"].map(lambda v: str(v).strip().lower() in ("true", "1", "1.0"))
    known = runs["valid"].notna() & (runs["valid"].astype(str).str.strip() != "")
    return flag.where(known, completed).astype(bool)


def faster_than_exact(runs: pd.DataFrame, dt: float | pd.Series = 1e-3) -> pd.Series:
    """Per run: completed with a task time below that of the ``exact`` run on the same suite,
    robot, path, noise, channel and seed by more than the control period ``dt`` [s] (a
    scalar or per run). Within the constraints that is impossible: such a run left them."""
    keys = [c for c in ("suite", "robot", "path", "noise", "channel", "seed") if c in runs]
    ex = runs[(runs["solver"] == "exact") & (runs["status"] == "completed")]
    ref = ex.drop_duplicates(keys).set_index(keys)["task_time_s"]
    idx = pd.MultiIndex.from_frame(runs[keys].astype(object)) if len(keys) > 1 else runs[keys[0]]
    t_ex = pd.Series(ref.reindex(idx).to_numpy(float), index=runs.index)
    t = pd.to_numeric(runs["task_time_s"], errors="coerce")
    out = (runs["status"] == "completed") & (runs["solver"] != "exact") & (t < t_ex - dt)
    return out.fillna(False).astype(bool)


def error_identity(trace: pd.DataFrame, epsilon: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e(t) − e(t₁), −ε(λ(t) − λ(t₁)))`` per step, each (steps − 1, 3) [m], for a network
    trace with b = 0, where e = r_d − r (position rows). Row i of the trace holds r at the
    period's start and λ at its end, so e of row i + 1 pairs with λ of row i; t₁ = dt is the
    first instant both are known. For the continuous network ε λ̇ = Jθ̇ − kṙ_d and
    ė = kṙ_d − Jθ̇ make the two equal; the loop holds J and ṙ_d over each period, which
    leaves a difference of second order per period (docs/design.md §6)."""
    e = trace[["rd_x", "rd_y", "rd_z"]].to_numpy(float) - trace[["r_x", "r_y", "r_z"]].to_numpy(
        float
    )
    lam = trace[["lam_0", "lam_1", "lam_2"]].to_numpy(float)
    return e[1:] - e[1], -epsilon * (lam[:-1] - lam[0])


#: Where the measured bound on the networks' error starts [s]: after the start-up transient
#: (λ leaves its random initial state within a few ms), so the bound is the path's own.
BOUND_FROM_S = 0.1


def lambda_error_bound(
    trace: pd.DataFrame, epsilon: float, t_from: float = BOUND_FROM_S
) -> tuple[float, np.ndarray]:
    """The lower bound ε·(max − min of λᵀu)/2 [m] on max‖e‖ of a b = 0 network run, whatever
    e(0), and its direction u (3,): u joins the two states λ(t₁), λ(t₂) farthest apart (the
    diameter of λ's trajectory, position rows; found on ≤ 1500 evenly spaced steps plus each
    axis's extremes, so it can only under-estimate), over the steps from ``t_from`` [s] on
    (after the start-up transient: then it does not depend on the initial state). By
    e(t) − e(0) = −ε(λ(t) − λ(0)), max‖e‖ ≥ ‖e(t₁) − e(t₂)‖/2 = ε‖λ(t₁) − λ(t₂)‖/2. NaN
    without a finite λ."""
    lam = trace.loc[trace["t"] >= t_from, ["lam_0", "lam_1", "lam_2"]].to_numpy(float)
    lam = lam[np.isfinite(lam).all(axis=1)]
    if len(lam) < 2:
        return math.nan, np.full(3, np.nan)
    pick = np.unique(np.concatenate([
        np.linspace(0, len(lam) - 1, min(len(lam), 1500)).astype(int),
        lam.argmin(axis=0), lam.argmax(axis=0),
    ]))
    pts = lam[pick]
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    if d[i, j] == 0:
        return 0.0, np.full(3, np.nan)
    u = (pts[i] - pts[j]) / d[i, j]
    proj = lam @ u
    return float(epsilon * (proj.max() - proj.min()) / 2), u
