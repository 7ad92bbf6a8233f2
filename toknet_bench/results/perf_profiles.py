"""Performance profiles (Dolan & Moré 2002) of the snapshot instances and of the closed-loop
cases (docs/design.md §6).

On a set P of problems (snapshot instances; closed-loop cases) and the solvers S compared on
it, with t_{p,s} the time solver s took on p when it solved p (∞ when it did not):

    r_{p,s} = t_{p,s} / min_{s'} t_{p,s'},        ρ_s(τ) = |{p ∈ P : r_{p,s} ≤ τ}| / |P|,

so ρ_s(1) is the share of problems on which s was the fastest (ties: each of them), ρ_s(τ)
the share it solved within τ × the fastest solver's time, and ρ_s(∞) its share solved. A
problem no solver solved counts in |P| and for no one.

* Snapshots: per suite, instance set (``source``: rollout, random, and ``all``) and mode
  (cold, warm); t = ``solve_time_s``; solved = ``success`` (residuals and |k_gap| within the
  profile's tolerance, and the solver claims success).
* Closed loop: per suite, over its cases (:func:`~toknet_bench.results.stats.case_keys`:
  robot, path, noise, channel, seed, swept value); t = the run's ``solve_time_median_s``
  (median solver time per control step); solved = ``solver_valid`` (completed, and the
  command met (5) within the profile's tolerance: the snapshots' criterion, on every step).
  Controllers that do not solve (5) (``solver_valid`` n/a: toppra-track) are not profiled.
  The networks track (5) only asymptotically: their commands rarely meet it within the
  tolerance, so they rarely count as solving a case (the task's judgement is the summary's).

The solvers compared and the problems they are compared on are those of
:func:`~toknet_bench.results.stats.shared_cases` (the problems every compared solver has a
row for); a solver sharing none is left out, and said so. A measured time of 0 s (below the
timer's resolution) counts as :data:`TIME_FLOOR_S`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .breakdown import _flag, solver_check_applies, solver_valid_mask
from .stats import case_keys, shared_cases

#: The ``set`` of the rows over every instance of a mode.
ALL_SET = "all"
#: The ``set`` and ``mode`` of the closed-loop profiles' rows; where that profile leaves
#: solvers out (they ran fewer cases), ``LOOP_EVERY_SET``: every solver on the cases they
#: all ran.
LOOP_SET, LOOP_MODE, LOOP_EVERY_SET = "cases", "closed-loop", "cases-of-every-solver"
#: A solved problem's time below this [s] counts as this (perf_counter's resolution, 1 ns).
TIME_FLOOR_S = 1e-9
#: Points of :func:`tau_grid` per doubling of τ.
GRID_PER_OCTAVE = 8
#: τ at which the report tabulates ρ (and the closing notes quote it).
READ_TAUS = (1.0, 2.0, 10.0)


@dataclass
class Profile:
    """The performance profile of one problem set: ``ratios`` (problems × solvers, the
    performance ratios r_{p,s}, ∞ where s did not solve p), the solvers ``left_out`` (no
    problem in common with the compared ones) and what the set is."""

    suite: str
    set: str
    mode: str
    ratios: pd.DataFrame
    left_out: list[str] = field(default_factory=list)

    @property
    def solvers(self) -> list[str]:
        return list(self.ratios.columns)

    @property
    def problems(self) -> int:
        return len(self.ratios)

    @property
    def max_ratio(self) -> float:
        """The largest finite ratio (1.0 when none is finite)."""
        r = self.ratios.to_numpy(float)
        r = r[np.isfinite(r)]
        return float(r.max()) if r.size else 1.0

    def rho(self, solver: str, tau: float | np.ndarray) -> np.ndarray:
        """ρ_solver(τ) [-] at each ``tau`` (≥ 1)."""
        return rho(self.ratios[solver].to_numpy(float), tau)


def performance_ratios(times: pd.DataFrame, solved: pd.DataFrame) -> pd.DataFrame:
    """r_{p,s} = t_{p,s} / min over the solvers that solved p of their t (rows: problems,
    columns: solvers; ``times`` [s] and the boolean ``solved`` of the same shape). ∞ where s
    did not solve p, or has no finite time there; a solved time below :data:`TIME_FLOOR_S`
    counts as it."""
    t = times.to_numpy(float)
    ok = solved.to_numpy(bool) & np.isfinite(t)
    t = np.where(ok, np.maximum(t, TIME_FLOOR_S), math.inf)
    best = t.min(axis=1, initial=math.inf, keepdims=True)
    with np.errstate(invalid="ignore"):  # inf / inf on a problem nobody solved
        r = np.where(ok, t / best, math.inf)
    return pd.DataFrame(r, index=times.index, columns=times.columns)


def rho(ratios: np.ndarray, tau: float | np.ndarray) -> np.ndarray:
    """The share of ``ratios`` (one per problem; ∞: not solved) at most each ``tau`` [-]."""
    r = np.asarray(ratios, dtype=float)
    taus = np.asarray(tau, dtype=float)
    if not r.size:
        return np.full(taus.shape, math.nan)
    solved = np.sort(r[np.isfinite(r)])  # an unsolved problem is within no τ, not even ∞
    return np.searchsorted(solved, taus, side="right") / r.size


def tau_grid(max_ratio: float) -> np.ndarray:
    """τ at which performance_profiles.csv lists ρ: 1, then 2^(j/GRID_PER_OCTAVE) and the
    powers of ten below ``max_ratio``, and ``max_ratio`` itself (the largest finite ratio,
    beyond which no ρ changes)."""
    top = max(float(max_ratio), 1.0)
    j = np.arange(0, math.floor(GRID_PER_OCTAVE * math.log2(top) + 1e-9) + 1)
    decades = 10.0 ** np.arange(1, math.floor(math.log10(top) + 1e-12) + 1)
    return np.unique(np.concatenate([2.0 ** (j / GRID_PER_OCTAVE), decades, [1.0, top]]))


def _profile(suite: str, set_: str, mode: str, rows: pd.DataFrame, order: list[str]) -> Profile:
    """The profile of ``rows`` (columns problem, solver, time, solved; one problem and solver
    may repeat: solved when every row is, at their largest time), solvers in ``order``."""
    own = {s: set(rows.loc[rows["solver"] == s, "problem"]) for s in order}
    compared, shared, left_out = shared_cases(own, order)
    use = rows[rows["solver"].isin(compared) & rows["problem"].isin(shared)]
    agg = use.assign(time=np.where(use["solved"], use["time"], math.inf)).groupby(
        ["problem", "solver"], sort=True).agg(time=("time", "max"), solved=("solved", "all"))
    times = agg["time"].unstack("solver").reindex(columns=compared)
    solved = agg["solved"].unstack("solver").reindex(columns=compared).fillna(False)
    return Profile(suite, set_, mode, performance_ratios(times, solved.astype(bool)), left_out)


def _order(solvers: pd.Series, order: list[str] | None) -> list[str]:
    names = list(dict.fromkeys(solvers))
    ref = [s for s in (order or []) if s in names]
    return ref + sorted(s for s in names if s not in ref)


def snapshot_profiles(snaps: pd.DataFrame, orders: dict[str, list[str]] | None = None
                      ) -> list[Profile]:
    """The snapshot profiles of ``snaps`` (snapshots.csv's rows): per suite, mode (cold,
    warm) and instance set (each ``source``, then ``all``; a set without instances in the
    mode has none). ``orders``: per suite, the solvers' display order."""
    out: list[Profile] = []
    if not len(snaps):
        return out
    solved = _flag(snaps, "success", pd.Series(False, index=snaps.index))
    rows = pd.DataFrame({
        "suite": snaps["suite"].astype(str), "mode": snaps["mode"].astype(str),
        "source": snaps["source"].astype(object).where(snaps["source"].notna(), "").astype(str),
        "problem": snaps["instance_id"].astype(str),
        "solver": snaps["solver"].astype(str),
        "time": pd.to_numeric(snaps["solve_time_s"], errors="coerce"), "solved": solved,
    })
    for suite in sorted(set(rows["suite"])):
        s_rows = rows[rows["suite"] == suite]
        order = _order(s_rows["solver"], (orders or {}).get(suite))
        for mode in sorted(set(s_rows["mode"])):
            m = s_rows[s_rows["mode"] == mode]
            for set_ in [*sorted(set(m["source"]) - {""}), ALL_SET]:  # no source: all only
                part = m if set_ == ALL_SET else m[m["source"] == set_]
                out.append(_profile(suite, set_, mode, part, order))
    return out


def run_profiles(runs: pd.DataFrame, orders: dict[str, list[str]] | None = None
                 ) -> list[Profile]:
    """The closed-loop profiles of ``runs`` (runs.csv's rows), one per suite over its cases,
    of the solvers of (5) (:func:`~toknet_bench.results.breakdown.solver_check_applies`).
    ``orders``: per suite, the solvers' display order."""
    out: list[Profile] = []
    if not len(runs):
        return out
    applies = solver_check_applies(runs)
    rows = pd.DataFrame({
        "suite": runs["suite"].astype(str), "problem": case_keys(runs).map(repr),
        "solver": runs["solver"].astype(str),
        "time": pd.to_numeric(runs["solve_time_median_s"], errors="coerce"),
        "solved": solver_valid_mask(runs),
    })[applies.to_numpy()]
    for suite in sorted(set(rows["suite"])):
        s_rows = rows[rows["suite"] == suite]
        order = _order(s_rows["solver"], (orders or {}).get(suite))
        out.append(_profile(suite, LOOP_SET, LOOP_MODE, s_rows, order))
        if out[-1].left_out:  # and every solver, on the cases they all ran
            common = set.intersection(*(set(s_rows.loc[s_rows["solver"] == s, "problem"])
                                        for s in order))
            if common:
                out.append(_profile(suite, LOOP_EVERY_SET, LOOP_MODE,
                                    s_rows[s_rows["problem"].isin(common)], order))
    return out


def profile_table(profiles: list[Profile]) -> pd.DataFrame:
    """performance_profiles.csv's rows (columns ``PROFILE_COLUMNS``): per profile and
    solver, ρ at every τ of :func:`tau_grid` of the profile's largest finite ratio."""
    from ..columns import PROFILE_COLUMNS

    parts = []
    for p in profiles:
        if not p.problems:
            continue
        taus = tau_grid(p.max_ratio)
        for s in p.solvers:
            parts.append(pd.DataFrame({"suite": p.suite, "set": p.set, "mode": p.mode,
                                       "solver": s, "tau": taus, "rho": p.rho(s, taus)}))
    names = [n for n, _, _ in PROFILE_COLUMNS]
    return pd.concat(parts, ignore_index=True)[names] if parts else pd.DataFrame(columns=names)
