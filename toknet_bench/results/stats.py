"""Aggregates over the results tables (docs/design.md §6): shifted geometric means, dominant
failure causes, the cases shared by solvers, the runs faster than the exact optimum, and the
network error identity and bound read off a trace. The results folder itself is
:mod:`toknet_bench.results.store`; breakdown points are :mod:`toknet_bench.results.breakdown`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pandas as pd

from ..columns import CAUSES
from .breakdown import solver_valid_mask, sweep_axes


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


def dominant(counts: dict[str, float]) -> str:
    """The cause with the largest count ("" when none; ties: the first in ``CAUSES``)."""
    best, top = "", 0.0
    for cause in CAUSES:
        v = counts.get(cause, 0.0)
        if v == v and v > top:  # NaN-safe
            best, top = cause, v
    return best


# -- validity across runs, and the networks' error identity (docs/design.md §6) --------------


#: The run keys that name a run's *case*, apart from its solver and profile.
CASE_KEYS = ("robot", "path", "noise", "channel", "seed")


def case_keys(runs: pd.DataFrame) -> pd.Series:
    """Per run (same index): its case, ``(robot, path, noise, channel, seed, sweep axis, the
    swept value)`` as a tuple of texts, the keys a table lacks left out. Runs of different
    solvers on one case compare; a swept run is a case of its own (docs/design.md §6)."""
    cols = [c for c in CASE_KEYS if c in runs.columns]
    axes = sweep_axes(runs)
    keys = runs[cols].astype(object).where(runs[cols].notna(), "").astype(str)
    swept = [repr(float(pd.to_numeric(runs.at[i, a], errors="coerce"))) if a else ""
             for i, a in zip(runs.index, axes, strict=True)]
    rows = zip(*(keys[c] for c in cols), axes, swept, strict=True)
    return pd.Series(list(rows), index=runs.index, dtype=object)


def shared_cases(cases: dict[str, set], order: list[str]) -> tuple[list[str], set, list[str]]:
    """Which of the solvers ``order`` (each with its set of ``cases``) compare, and on what:
    ``(compared, shared, left_out)``. Solvers are taken by how many cases they have (most
    first, ties in ``order``); each prefix of that ranking compares its solvers on the cases
    they all share. The prefix kept is the one comparing the most (solver, case) pairs, the
    later (more solvers) on a tie, so that a few solvers run on a subset of the cases (e.g.
    the cold paths on two noise levels) do not shrink everyone's comparison to that subset:
    they get no mark instead. ``compared`` and ``left_out`` keep ``order``. A solver without
    cases, or sharing none with the solvers ranked before it, is left out."""
    ranked = sorted((s for s in order if cases.get(s)),
                    key=lambda s: (-len(cases[s]), order.index(s)))
    best: tuple[int, list[str], set] = (0, [], set())
    shared: set | None = None
    for i, s in enumerate(ranked):
        shared = set(cases[s]) if shared is None else shared & set(cases[s])
        if not shared:
            break
        if (i + 1) * len(shared) >= best[0]:
            best = ((i + 1) * len(shared), ranked[: i + 1], shared)
    joined = set(best[1])
    return ([s for s in order if s in joined], best[2],
            [s for s in order if s not in joined])


def faster_than_exact(runs: pd.DataFrame, dt: float | pd.Series = 1e-3) -> pd.Series:
    """Per run: completed with a task time below that of the ``exact`` run on the same suite
    and case (:func:`case_keys`: robot, path, noise, channel, seed and swept value) by more
    than the control period ``dt`` [s] (a scalar or per run). On the exact run's own path that is
    impossible within the constraints. The exact run bounds the time only when it was at k* on
    every step: one with hard stops or fallback steps (an acceleration box that (5) could not
    meet: the greedy optimum gave on the path, and a planner may be faster) sets no bound. A
    run without such an exact run on its case is not flagged, nor is one recorded
    ``solver_valid``: every command it applied met (5) within the solver tolerance, so it did
    not leave the constraints; under noise and feedback it took another path, on which the
    greedy per-step optimum (k* at each step, not the run's time optimum) bounds nothing."""
    suite = runs["suite"].astype(str) if "suite" in runs.columns else pd.Series("", runs.index)
    key = pd.Series(list(zip(suite, case_keys(runs), strict=True)), index=runs.index,
                    dtype=object)
    t = pd.to_numeric(runs["task_time_s"], errors="coerce")
    done = runs["status"] == "completed"
    ex = (runs["solver"] == "exact") & done
    for col in ("hard_stops", "fallback_steps"):
        if col in runs.columns:
            ex &= pd.to_numeric(runs[col], errors="coerce").fillna(0) == 0
    ref = dict(zip(key[ex][::-1], t[ex][::-1], strict=True))  # the first exact run per case
    t_ex = pd.Series([ref.get(k, math.nan) for k in key], index=runs.index, dtype=float)
    out = done & (runs["solver"] != "exact") & (t < t_ex - dt)
    if "solver_valid" in runs.columns:
        out &= ~solver_valid_mask(runs)
    return out.fillna(False).astype(bool)


#: The two axes of the time-accuracy front (both minimised).
FRONT_AXES = ("task_time_s", "pos_err_max_m")
#: Relative difference [-] below which two runs' values on an axis of the front are equal: the
#: same optimum reached by different exact solvers differs in the last digits (8.680616 s,
#: 1.06e-4 m to ~1e-10 relative on the paper circle), which must not push one off the front.
FRONT_RTOL = 1e-6


def pareto(runs: pd.DataFrame) -> pd.Series:
    """Per run (same index): on the time-accuracy front of its suite and case
    (:func:`case_keys`): completed, with a finite ``task_time_s`` [s] and ``pos_err_max_m``
    [m], and no other such run of the case has both at most its own and one below. Values
    within ``FRONT_RTOL`` (relative) of each other are equal: runs equal in both are on the
    front together. A run with a NaN on either axis is not on it and dominates none
    (docs/design.md §6)."""
    out = pd.Series(False, index=runs.index, dtype=bool)
    if not len(runs):
        return out
    suite = runs["suite"].astype(str) if "suite" in runs.columns else pd.Series("", runs.index)
    key = pd.Series(list(zip(suite, case_keys(runs), strict=True)), index=runs.index)
    pts = np.column_stack([pd.to_numeric(runs[c], errors="coerce").to_numpy(float)
                           for c in FRONT_AXES])
    ok = (runs["status"].astype(str) == "completed").to_numpy() & np.isfinite(pts).all(axis=1)
    for _, idx in key[ok].groupby(key[ok], sort=False).groups.items():
        p = pts[runs.index.get_indexer(idx)]
        tol = FRONT_RTOL * np.maximum(np.abs(p[None, :, :]), np.abs(p[:, None, :]))
        diff = p[None, :, :] - p[:, None, :]  # [i, j, axis]: j's value minus i's
        le = (diff <= tol).all(axis=2)  # j at most i on both (within the tolerance)
        lt = (diff < -tol).any(axis=2)  # and below it on one
        out.loc[idx] = ~(le & lt).any(axis=1)
    return out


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


@numba.njit(cache=True)
def _farthest_pair(pts: np.ndarray) -> tuple[int, int, float]:  # pragma: no cover - compiled
    """``(i, j, d)``: the pair of rows of ``pts`` (k, 3) farthest apart, d = ‖pts[i] − pts[j]‖
    = √((Δx² + Δy²) + Δz²) [the units of pts], the first such pair in row-major order (i < j),
    as ``argmax`` over the full pairwise matrix finds it (each pair once: the matrix is
    symmetric bit for bit); (0, 0, 0.0) when all rows are equal."""
    bi, bj, best = 0, 0, 0.0
    for i in range(pts.shape[0]):
        x, y, z = pts[i, 0], pts[i, 1], pts[i, 2]
        for j in range(i + 1, pts.shape[0]):
            a, b, c = x - pts[j, 0], y - pts[j, 1], z - pts[j, 2]
            d = math.sqrt(a * a + b * b + c * c)
            if d > best:
                bi, bj, best = i, j, d
    return bi, bj, best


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
    pts = np.ascontiguousarray(lam[pick])
    i, j, dij = _farthest_pair(pts)
    if dij == 0:
        return 0.0, np.full(3, np.nan)
    u = (pts[i] - pts[j]) / dij
    proj = lam @ u
    return float(epsilon * (proj.max() - proj.min()) / 2), u


def time_sources(trace: pd.DataFrame, t_from: float = BOUND_FROM_S) -> dict[str, float]:
    """Where a run's time came from (docs/design.md §6), from its trace: ``k_ratio_mean``
    (mean of k_applied/k* over the steps from ``t_from`` [s] on with k* > 0 [-]),
    ``eq_residual_median`` (median over those steps of the command's ‖Jθ̇ − kṙ_d − b‖_∞
    before noise [m/s]), ``path_length_ratio`` (length of the realized end-effector path
    Σ‖Δr‖ over that of the desired one Σ‖Δr_d‖ on the same steps [-]) and ``pos_err_max``
    (max ‖r_d − r‖ over the trace [m]). NaN where the trace lacks the columns."""
    nan = math.nan
    after = trace["t"].to_numpy(float) >= t_from if "t" in trace.columns else None
    out = {"k_ratio_mean": nan, "eq_residual_median": nan, "path_length_ratio": nan,
           "pos_err_max": nan}
    if after is None or not len(trace):
        return out
    k, k_star = trace["k"].to_numpy(float), trace["k_star"].to_numpy(float)
    use = after & np.isfinite(k_star) & (k_star > 0)
    if use.any():
        out["k_ratio_mean"] = float(np.mean(k[use] / k_star[use]))
    res = trace["cmd_eq_residual" if "cmd_eq_residual" in trace.columns else "eq_residual"]
    res = res.to_numpy(float)[after]
    if np.isfinite(res).any():
        out["eq_residual_median"] = float(np.nanmedian(res))
    if {"r_x", "rd_x"} <= set(trace.columns):
        r = trace[["r_x", "r_y", "r_z"]].to_numpy(float)
        rd = trace[["rd_x", "rd_y", "rd_z"]].to_numpy(float)
        desired = float(np.linalg.norm(np.diff(rd, axis=0), axis=1).sum())
        if desired > 0:
            out["path_length_ratio"] = float(
                np.linalg.norm(np.diff(r, axis=0), axis=1).sum() / desired)
        out["pos_err_max"] = float(np.max(np.linalg.norm(rd - r, axis=1)))
    return out


def time_sources_text(trace: pd.DataFrame) -> str:
    """:func:`time_sources` of a trace as one line of text (the run page's and the claims'
    "where the time came from")."""
    f = time_sources(trace)
    return (f"mean k/k* after start-up (t ≥ {BOUND_FROM_S:g} s) {f['k_ratio_mean']:.4f}, "
            f"median equality residual {f['eq_residual_median']:.1e} m/s, realized path "
            f"length / desired {f['path_length_ratio']:.4f}, max path error "
            f"{f['pos_err_max'] * 1e3:.3g} mm")
