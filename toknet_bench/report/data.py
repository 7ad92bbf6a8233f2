"""Tables behind the report: loading a results folder and the aggregates of docs/design.md §6.

Everything here is plain pandas on ``runs.csv`` / ``snapshots.csv`` / ``meta.json`` and the run
records, so the report is built from the results folder alone: display order, suite
descriptions, the profile as it ran and per-joint limits come from ``meta.json`` and the
records, never from suite or profile files. Rows and columns come out sorted so the generated
HTML diffs cleanly between builds.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..columns import CAUSES, COUNT_COLUMNS, RUN_STRING_COLUMNS, SNAPSHOT_STRING_COLUMNS
from ..results.breakdown import solver_check_applies, solver_valid_mask, task_mask
from ..results.judge import TESTS
from ..results.stats import (
    case_keys,
    dominant,
    faster_than_exact,
    normalized_sgm,
    shared_cases,
    shifted_geometric_mean,
)
from ..results.store import ResultsStore, read_table

#: Solver names that are recurrent networks (their traces carry the network state λ).
NETWORK_PREFIXES = ("rnn", "pdnn")

#: Shift [s] of the shifted geometric mean of snapshot solve times (stated in the report).
SGM_SHIFT_S = 1e-5
#: Penalty time [s] of a failed snapshot solve when the profile states no time limit.
DEFAULT_PENALTY_S = 1.0


def is_network(solver: str) -> bool:
    return solver.startswith(NETWORK_PREFIXES)


@dataclass
class SuiteInfo:
    """What meta.json says of a suite (``meta["suites"][name]``); empty for a folder written
    before these entries were recorded (then names sort alphabetically)."""

    digest: str = ""
    description: str = ""
    profile: dict = field(default_factory=dict)  # name, tolerance, time_limit_s, ...
    order: dict = field(default_factory=dict)  # robots, paths, noise, solvers: [names]

    @classmethod
    def from_meta(cls, entry: dict) -> SuiteInfo:
        return cls(
            str(entry.get("digest", "")),
            str(entry.get("description", "")),
            dict(entry.get("profile") or {}),
            dict(entry.get("order") or {}),
        )


@dataclass
class Results:
    root: Path
    runs: pd.DataFrame
    snaps: pd.DataFrame
    meta: dict
    suites: dict[str, SuiteInfo] = field(default_factory=dict)
    store: ResultsStore | None = None
    _records: dict[str, dict | None] = field(default_factory=dict)
    #: breakdown.csv (empty when the folder has no swept runs)
    breakdown: pd.DataFrame = field(default_factory=pd.DataFrame)
    #: tuning.json by solver (empty without one)
    tuning: dict[str, dict] = field(default_factory=dict)

    def suite(self, name: str) -> SuiteInfo:
        return self.suites.get(name) or SuiteInfo()

    def record(self, run_id: str) -> dict | None:
        """The run's record (cached), ``None`` when the folder has none."""
        if run_id not in self._records:
            self._records[run_id] = self.store.run_record(run_id) if self.store else None
        return self._records[run_id]


def _read_csv(path: Path) -> pd.DataFrame:
    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        return read_table(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def _strings(df: pd.DataFrame, cols) -> pd.DataFrame:
    for c in cols:
        if c in df.columns:
            df[c] = df[c].astype(object).where(df[c].notna(), "").astype(str)
    return df


def _seed_str(df: pd.DataFrame) -> pd.DataFrame:
    if "seed" in df.columns:
        df["seed"] = df["seed"].map(
            lambda v: (
                ""
                if (isinstance(v, float) and math.isnan(v))
                else str(int(v))
                if isinstance(v, float) and v.is_integer()
                else str(v)
            )
        )
    return df


def load_results(root: Path) -> Results:
    """Read runs.csv, snapshots.csv and meta.json (each may be missing or empty)."""
    store = ResultsStore(root)
    runs = _seed_str(_strings(_read_csv(store.root / "runs.csv"), RUN_STRING_COLUMNS))
    snaps = _strings(_read_csv(store.root / "snapshots.csv"), SNAPSHOT_STRING_COLUMNS)
    if "success" in snaps.columns:
        snaps["success"] = snaps["success"].map(
            lambda v: str(v).strip().lower() in ("true", "1", "1.0")
        )
    meta = store.meta()
    suites = {name: SuiteInfo.from_meta(e) for name, e in meta["suites"].items()}
    bd = _strings(_read_csv(store.root / "breakdown.csv"), ("suite", "robot", "path", "noise",
                                                            "solver", "axis"))
    return Results(store.root, runs, snaps, meta, suites, store, breakdown=bd,
                   tuning=store.tuning())


def tuning_rows(res: Results) -> list[dict]:
    """The solvers whose settings ``toknet-bench tune`` changed (tuning.json): the settings,
    snapshot success and closed-loop completions and failures, default → tuned."""
    rows = []
    for solver, e in res.tuning.items():
        if not e.get("changed"):
            continue
        d, t, cl = e.get("default") or {}, e.get("tuned") or {}, e.get("closed_loop") or {}

        def rate(x: dict) -> str:
            n = x.get("instances") or 0
            return f"{x.get('successes', 0)}/{n}" if n else "–"

        rows.append({
            "solver": solver,
            "settings": ", ".join(f"{k} = {fmt(v) if isinstance(v, float) else v}"
                                  for k, v in sorted((e.get("settings") or {}).items())),
            "snapshots": f"{rate(d)} → {rate(t)}",
            "completed": (f"{cl.get('default_completed', '–')}/{cl.get('runs', '–')} → "
                          f"{cl.get('tuned_completed', '–')}/{cl.get('runs', '–')}") if cl else "–",
            "failures": (f"{fmt_int(cl.get('default_failures'))} → "
                         f"{fmt_int(cl.get('tuned_failures'))}") if cl else "–",
        })
    return rows


def tuned_fix(res: Results, solver: str) -> bool:
    """Whether tuning.json has settings for ``solver`` that removed failures: fewer failed
    snapshots, or fewer closed-loop failures, than its default settings."""
    e = res.tuning.get(solver) or {}
    if not e.get("changed"):
        return False
    d, t, cl = e.get("default") or {}, e.get("tuned") or {}, e.get("closed_loop") or {}
    fewer_snap = (t.get("successes") or 0) > (d.get("successes") or 0)
    fewer_loop = bool(cl) and (cl.get("tuned_failures") or 0) < (cl.get("default_failures") or 0)
    return fewer_snap or fewer_loop


def ordered(res: Results, suite: str, kind: str, names) -> list[str]:
    """``names`` (deduplicated) in the suite's order of ``kind`` (robots, paths, noise,
    solvers) as meta.json records it; names it does not list follow, sorted."""
    names = list(dict.fromkeys(names))
    ref = [n for n in res.suite(suite).order.get(kind, []) if n in names]
    return ref + sorted(n for n in names if n not in ref)


def solver_order(res: Results, suite: str, names) -> list[str]:
    return ordered(res, suite, "solvers", names)


def noise_order(res: Results, suite: str, names) -> list[str]:
    out = ordered(res, suite, "noise", names)
    if not res.suite(suite).order.get("noise") and "none" in out:  # noise-free first
        out.remove("none")
        out.insert(0, "none")
    return out


def _number(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and x > 0 else None


def velocity_limits(res: Results, run: pd.Series) -> tuple[np.ndarray | None, str]:
    """Joint velocity limits [rad/s] of a run (symmetric ±) and where they come from.

    The per-joint ``velocity_limits`` of the run's record when it has them; otherwise the
    ``velocity_limit`` column of runs.csv (the largest limit); else ``(None, "")``.
    """
    rec = res.record(str(run.get("run_id", ""))) or {}
    per_joint = [_number(v) for v in rec.get("velocity_limits") or []]
    if per_joint and all(v is not None for v in per_joint):
        return np.array(per_joint), "run record (per joint)"
    v = _number(run.get("velocity_limit"))
    if v is not None:
        return np.array([v]), "runs.csv velocity_limit (largest joint limit)"
    return None, ""


def acceleration_limits(res: Results, run: pd.Series) -> np.ndarray | None:
    """The run's joint acceleration limits [rad/s²] (per joint, or one for all) from its
    record's ``acceleration_limits`` (or ``acceleration_limit``); ``None`` when the record
    states none (no acceleration limit, or a record that does not say)."""
    rec = res.record(str(run.get("run_id", ""))) or {}
    v = rec.get("acceleration_limits", rec.get("acceleration_limit"))
    vals = [_number(x) for x in (v if isinstance(v, list | tuple) else [v])]
    return np.array(vals) if vals and all(x is not None for x in vals) else None


def control_period(res: Results, run_id: str) -> float:
    """The run's control period [s] from its record (1 ms when the record does not say)."""
    v = _number((res.record(str(run_id)) or {}).get("control_dt"))
    return v if v is not None else 1e-3


def limits_text(limits: np.ndarray) -> str:
    """``±0.3 rad/s`` when every joint has the same limit, else ``±0.3/0.5/… rad/s``."""
    uniq = np.unique(limits)
    vals = uniq if len(uniq) == 1 else limits
    return "±" + "/".join(f"{float(x):g}" for x in vals) + " rad/s"


# -- summary table (runs) ----------------------------------------------------------------------

#: (column, aggregate over a suite's runs of one solver, better: low | high | one).
#: Tracking-quality columns aggregate over *completed* runs only: a run that failed at once
#: (quadprog refuses (5)) never moved, and its zero error must not rank best.
SUMMARY_SPEC = (
    ("completed", "count", "high"),
    ("meets_task", "count", "high"),
    ("solver_valid", "count", "high"),
    ("task_time_s", "median", "low"),
    ("k_opt_mean", "cmedian", "one"),
    ("time_ratio_toppra", "cmedian", "one"),
    ("time_ratio_toppra_torque", "cmedian", "one"),
    ("k_opt_min", "cmin", "one"),
    ("pos_err_max_m", "cmax", "low"),
    ("pos_err_rms_m", "cmedian", "low"),
    ("vel_violation_max", "cmax", "low"),
    ("accel_max", "cmax", "low"),
    ("torque_ratio_max", "cmax", "low"),
    ("eq_residual_max", "cmax", "low"),
    ("solve_time_median_s", "median", "low"),
    ("solve_time_p95_s", "median", "low"),
    ("solve_time_p99_s", "max", "low"),
    ("solve_time_max_s", "max", "low"),
    ("deadline_misses", "sum", "low"),
    ("failures", "sum", "low"),
    ("fallback_steps", "sum", "low"),
)
#: Summary columns whose best mark every solver may take; the others only solvers whose
#: every run meets the task (docs/design.md §6): leaving the task's tolerances must not rank
#: best.
ANY_SOLVER_BEST = ("completed", "meets_task", "solver_valid")
#: The summary columns a run faster than the exact optimum makes look good: a solver with such a
#: run is not ranked on them (its speed came from leaving the constraints; the task time cell
#: carries the flag instead of a mark).
SPEED_COLUMNS = ("task_time_s", "k_opt_mean", "time_ratio_toppra", "time_ratio_toppra_torque")
#: The flag of a run faster than the exact optimum.
FASTER_TEXT = "faster than the exact optimum: leaves the constraints"

AGG_TEXT = {
    "count": "runs / runs",
    "median": "median over runs",
    "max": "max over runs",
    "min": "min over runs",
    "sum": "sum over runs",
    "cmedian": "median over completed runs",
    "cmax": "max over completed runs",
    "cmin": "min over completed runs",
}


def _agg(values: pd.Series, how: str) -> float:
    v = pd.to_numeric(values, errors="coerce").to_numpy(float)
    v = v[~np.isnan(v)]
    if how == "sum":
        return float(v.sum()) if v.size else math.nan
    if not v.size:
        return math.nan
    return float({"median": np.median, "max": np.max, "min": np.min}[how](v))


def can_be_best(value: float, better: str) -> bool:
    """Whether ``value`` may take a best mark by its column's own rule: finite, and for the
    k ratios (``one``) not below 0 (the path run backwards: worse than a stop, k = 0, so
    never best however far the others are from 1), for the counts (``high``) above 0 (no run
    completed, met the task or was valid)."""
    if not math.isfinite(value):
        return False
    return value >= 0 if better == "one" else value > 0 if better == "high" else True


def mark_best(values: list[float], better: str) -> list[bool]:
    """Flags of the best entries of a column (ties all marked); an entry that
    :func:`can_be_best` rejects (NaN, a negative k ratio, a zero count) is never best."""
    arr = np.asarray(values, dtype=float)
    score = {"low": arr, "high": -arr, "one": np.abs(arr - 1.0)}[better]
    ok = np.array([can_be_best(v, better) for v in arr], dtype=bool)
    if not ok.any():
        return [False] * len(values)
    best = score[ok].min()
    tol = 1e-12 * max(1.0, abs(best))
    return [bool(o and s <= best + tol) for o, s in zip(ok, score, strict=True)]


def cause_text(counts: dict[str, float], failures: float) -> str:
    """``"412 (false_infeasible)"``: the failure count and the dominant cause of the failed
    steps; the applied steps found inaccurate (Σ counts − failures, not in ``failures``) are
    added as ``"+N inaccurate"``."""
    applied = sum(counts.values()) - failures if counts and failures == failures else 0.0
    failed = dict(counts)
    if "inaccurate" in failed:
        failed["inaccurate"] -= applied
    dom = dominant(failed)
    text = fmt_int(failures) + (f" ({dom})" if dom and failures else "")
    return text + (f" +{fmt_int(applied)} inaccurate" if applied > 0 else "")


def run_cause_counts(runs: pd.DataFrame) -> dict[str, float]:
    """Cause → summed ``fail_<cause>`` over ``runs`` (results written before the cause columns
    existed: empty)."""
    return {
        c: float(pd.to_numeric(runs[col], errors="coerce").sum())
        for c, col in zip(CAUSES, COUNT_COLUMNS, strict=True)
        if col in runs.columns
    }


def snapshot_cause_counts(snaps: pd.DataFrame) -> dict[str, float]:
    """Cause → number of snapshot rows with that ``failure_cause``."""
    if "failure_cause" not in snaps.columns:
        return {}
    return {str(k): float(v) for k, v in snaps["failure_cause"].fillna("").value_counts().items()
            if k}


def run_flags(res: Results, runs: pd.DataFrame) -> pd.DataFrame:
    """Per run (same index): ``meets_task`` (bool), ``task_reason``, ``solver_valid`` (bool),
    ``solver_applies`` (False: the controller does not solve (5), ``solver_valid`` is n/a),
    ``solver_invalid_reason`` and ``faster`` (completed faster than the exact optimum by more
    than the run's control period, from its record)."""
    def text(col: str) -> pd.Series | str:
        if col not in runs.columns:
            return ""
        return runs[col].astype(object).where(runs[col].notna(), "").astype(str)

    periods = pd.Series([control_period(res, r) for r in runs["run_id"]], index=runs.index,
                        dtype=float)
    meets = task_mask(runs)
    reason = text("task_reason")
    if "task_reason" not in runs.columns:  # judged here with the defaults (task_mask)
        from ..results.judge import TaskTolerances, judge_task

        reason = pd.Series(judge_task(runs, TaskTolerances())[1], index=runs.index)
    return pd.DataFrame(
        {
            "meets_task": meets,
            "task_reason": reason,
            "solver_valid": solver_valid_mask(runs),
            "solver_applies": solver_check_applies(runs),
            "solver_invalid_reason": text("solver_invalid_reason"),
            "faster": faster_than_exact(runs, periods) if len(runs) else False,
        },
        index=runs.index,
    )


def _cells(g: pd.DataFrame, flags: pd.DataFrame) -> dict[str, dict]:
    """The SUMMARY_SPEC cells {value, text} of one solver's runs ``g`` (``flags``: their
    :func:`run_flags`)."""
    cells = {}
    for col, how, _ in SUMMARY_SPEC:
        if how == "count":
            ok = flags[col] if col in flags.columns else g["status"] == "completed"
            # solver_valid counts the runs it applies to; "n/a" when none (toppra-track)
            n = int(flags["solver_applies"].sum()) if col == "solver_valid" else len(g)
            n_ok = int(ok.sum())
            cells[col] = ({"value": n_ok / n, "text": f"{n_ok}/{n}"} if n else
                          {"value": math.nan, "text": "n/a" if len(g) else "0/0"})
            continue
        src = g[g["status"] == "completed"] if how.startswith("c") else g
        val = _agg(src[col], how.removeprefix("c")) if col in g.columns else math.nan
        text = (
            cause_text(run_cause_counts(g), val)
            if col == "failures"
            else fmt_int(val)
            if col == "deadline_misses"
            else fmt(val, 6)
            if col.startswith("k_opt") or col.startswith("time_ratio_toppra")
            else fmt(val)
        )
        cells[col] = {"value": val, "text": text}
    return cells


def fails_text(reasons: pd.Series) -> str:
    """"fails: position error ×2, not completed ×1": the task tests
    (:data:`~toknet_bench.results.judge.TESTS`) named by the failing runs' ``task_reason``,
    with how many runs fail each ('' when none fails)."""
    labels = ("not completed", *(label for _, _, label, _ in TESTS))
    tests: dict[str, int] = {}
    for r in map(str, reasons):
        label = next((x for x in labels if r.startswith(x)), r or "not met")
        tests[label] = tests.get(label, 0) + 1
    return ("fails: " + ", ".join(f"{k} ×{n}" for k, n in tests.items())) if tests else ""


def summary_rows(res: Results, suite: str) -> list[dict]:
    """The rows of :func:`summary_table`."""
    return summary_table(res, suite)[0]


def summary_table(res: Results, suite: str) -> tuple[list[dict], list[dict]]:
    """The summary of ``suite``: its rows and the comparisons behind their best marks
    (:func:`summary_comparisons`). One row per solver: cells {value, text, best, shared} in
    SUMMARY_SPEC order, and ``invalid`` (no run meets the task: the row is greyed), ``reasons`` (per
    judgement column, ``meets_task`` and ``solver_valid``: each failing run's reason),
    ``fails`` (the task tests its runs fail, with counts: :func:`fails_text`), ``faster``
    (runs faster than the exact optimum), ``no_mark`` (why the solver
    cannot take a best mark; '' when it can). Cells show the aggregate over all the
    solver's runs; best marks compare the solvers on their shared cases only
    (:func:`summary_comparisons`): ``shared`` is the cell's text over those ('' when they are all
    its runs or it is not compared)."""
    runs = res.runs[res.runs["suite"] == suite]
    flags = run_flags(res, runs)
    solvers = solver_order(res, suite, runs["solver"])
    rows = []
    for solver in solvers:
        g = runs[runs["solver"] == solver]
        f = flags.loc[g.index]
        reasons = {
            col: "; ".join(
                f"{r.get('path', '')}/{r.get('noise', '')}: {f.at[i, why] or 'not met'}"
                for i, r in g[~f[col] & (f["solver_applies"] | (col != "solver_valid"))]
                .iterrows())
            for col, why in (("meets_task", "task_reason"),
                             ("solver_valid", "solver_invalid_reason"))
        }
        # where the check does not apply, its reason once ("n/a: toppra-track does not …")
        na = dict.fromkeys(f.loc[~f["solver_applies"], "solver_invalid_reason"])
        reasons["solver_valid"] = "; ".join(x for x in (*na, reasons["solver_valid"]) if x)
        rows.append(
            {
                "solver": solver,
                "runs": len(g),
                "cells": _cells(g, f),
                "all_meet": bool(len(g)) and bool(f["meets_task"].all()),
                "invalid": not f["meets_task"].any(),
                "reasons": reasons,
                "fails": fails_text(f.loc[~f["meets_task"], "task_reason"]),
                "faster": int(f["faster"].sum()),
                "tuned": tuned_fix(res, solver),
                "no_mark": "",
            }
        )
    return rows, summary_comparisons(runs, flags, rows)


def summary_comparisons(runs: pd.DataFrame, flags: pd.DataFrame,
                        rows: list[dict]) -> list[dict]:
    """The two comparisons behind the best marks of the summary ``rows`` (one per solver of
    ``runs``), whose marks it sets (docs/design.md §6), each {columns, compared, left_out, shared,
    cases, solvers, meeting}: the completed and judgement counts (ANY_SOLVER_BEST) compare
    every solver on the cases they all ran; the other columns rank runs that meet the task
    only, each solver taking the cases where its run meets it. Each comparison is made on the
    cases (:func:`~toknet_bench.results.stats.case_keys`) that every compared solver has
    (:func:`~toknet_bench.results.stats.shared_cases`), the aggregates recomputed over those runs.

    A mark needs a contest: ``meeting`` (the compared solvers with a run that meets the task
    on the shared cases) at least 2. It goes to the best value of the column
    (:func:`mark_best`: a negative k ratio or a zero count never), with two exceptions:
    a solver with a run that did not complete takes no mark in any column (its aggregates
    leave that run out), and a solver flagged faster than the exact optimum
    (:data:`SPEED_COLUMNS`) is not ranked on the speed columns (its speed came from leaving the
    constraints: the flag, not a mark, is the truth of those cells; the fastest of the others
    takes the mark). ``no_mark`` says why a solver takes no mark at all."""
    case = case_keys(runs)
    order = [r["solver"] for r in rows]
    by = {r["solver"]: r for r in rows}
    undone = {s: int((runs.loc[runs["solver"] == s, "status"] != "completed").sum())
              for s in order}
    groups = []
    for counts in (True, False):
        cols = [c for c, _, _ in SUMMARY_SPEC if (c in ANY_SOLVER_BEST) == counts]
        # the other columns: each solver on the cases where its runs meet the task
        met = pd.Series(True, index=runs.index) if counts else flags["meets_task"]
        eligible = [s for s in order if counts or (met[runs["solver"] == s]).any()]
        own = {s: set(case[(runs["solver"] == s) & met]) for s in eligible}
        compared, shared, left_out = shared_cases(own, eligible)
        values: dict[str, dict] = {}
        partial: set[str] = set()
        meeting = 0
        for s in compared:
            g = runs[(runs["solver"] == s) & case.map(shared.__contains__) & met]
            values[s] = _cells(g, flags.loc[g.index])
            partial |= {s} if len(g) < by[s]["runs"] else set()
            meeting += bool(flags.loc[g.index, "meets_task"].any())
        for col, _, better in SUMMARY_SPEC:
            if col not in cols:
                continue
            vals = [values[s][col]["value"] if s in values
                    and not (col in SPEED_COLUMNS and by[s]["faster"]) else math.nan
                    for s in order]
            marks = mark_best(vals, better) if meeting >= 2 else [False] * len(order)
            for s, best in zip(order, marks, strict=True):
                cell = by[s]["cells"][col]
                cell["best"] = best and not undone[s]
                cell["shared"] = values[s][col]["text"] if s in partial else ""
        for s in left_out:
            by[s]["no_mark"] = by[s]["no_mark"] or (
                "no best mark: none of its runs is on a case the other solvers all ran"
                if counts else "no best mark outside the counts: none of its runs is on a case "
                "the other solvers all met the task on")
        groups.append({
            "columns": cols, "compared": compared, "left_out": left_out,
            "shared": len(shared), "cases": len(set(case)), "solvers": len(order),
            "meeting": meeting, "unfinished": [x for x in order if undone[x]],
            "flagged": [x for x in order if by[x]["faster"]],
        })
    for s in order:
        if undone[s] and s not in groups[0]["left_out"]:  # no mark in the counts either
            by[s]["no_mark"] = (f"no best mark: {undone[s]} of its {by[s]['runs']} runs did not "
                                "complete, and its aggregates leave them out")
    return groups


#: What a case of the summary's marks is (docs/design.md §6).
CASE_TEXT = "one robot, path, noise case, channel and seed (a swept value is a case of its own)"


def marks_note(groups: list[dict]) -> str:
    """The summary's footnote on its best marks: on how many shared cases each comparison of
    :func:`summary_comparisons` was made, whether it had a contest (two solvers meeting the task on
    the shared cases), and which solvers take no mark and why."""
    counts, others = groups
    if counts["solvers"] < 2:
        return ""
    parts = []
    for g, what, verb in ((counts, "the completed and judgement counts", "all ran"),
                          (others, "the other columns", "all met the task on")):
        k = len(g["compared"])
        if g["meeting"] < 2:
            who = (f"{g['compared'][0]} alone" if k == 1 else f"{g['meeting']} of the "
                   f"{k} solvers" if k else "no solver")
            parts.append(f"{what}: no mark, no contest: {who} with a run that meets the task "
                         "on a shared case (a mark needs two)")
            continue
        n, m = g["shared"], g["cases"]
        every = f"all {m} cases" if m > 1 else "the one case"
        parts.append(f"{what} on {every}, which the {k} solvers {verb}" if n == m else
                     f"{what} on the {n} {'case' if n == 1 else 'cases'} (of the suite's {m}) "
                     f"that the {k} solvers {verb}")
    text = ("Best marks compare the solvers on the runs they share only: "
            + "; ".join(parts) + f". A case is {CASE_TEXT}.")
    if any(g["shared"] < g["cases"] for g in groups if g["meeting"] > 1):
        text += (" † marks a cell aggregated over more runs than the shared ones: its value on "
                 "the shared runs shows on hover, and below it where it is the best.")
    left = counts["left_out"]
    if left:
        text += (f" No mark for {', '.join(left)}: none of {'its' if len(left) == 1 else 'their'}"
                 f" runs is on a case the compared solvers all ran.")
    left_q = [s for s in others["left_out"] if s not in left]
    if left_q and others["meeting"] > 1:
        text += (f" No mark outside the counts for {', '.join(left_q)}: none of "
                 f"{'its' if len(left_q) == 1 else 'their'} runs is on a case the compared "
                 "solvers all met the task on.")
    undone = [s for s in counts["unfinished"] if s not in left]
    if undone:
        text += (f" No mark for {', '.join(undone)}: {'it has' if len(undone) == 1 else 'each has'}"
                 " a run that did not complete, which its aggregates leave out.")
    if counts["flagged"]:
        text += (f" {', '.join(counts['flagged'])}: not ranked on {', '.join(SPEED_COLUMNS)}, "
                 f"flagged instead: a run faster than the exact optimum left the constraints, "
                 f"so the flag, not a mark, is the truth of its speed.")
    return text


# -- sweeps: error against the swept value, breakdown points -----------------------------------


def sweep_groups(res: Results, suite: str) -> list[dict]:
    """Per (robot, path, noise case, swept axis) of ``suite``: the axis, the thresholds
    (``pos_err_max_m`` [m], ``vel_violation_max`` [rad/s]; inf: none) and per solver (suite
    order) its curve (rows with ``value`` and ``held``) and breakdown value (NaN: none), as
    breakdown.py defines them."""
    from ..results.breakdown import breakdown_point, curves, holds

    runs = res.runs[res.runs["suite"] == suite] if len(res.runs) else res.runs
    if "sweep_axis" not in runs.columns:
        return []
    thresholds = res.meta["suites"].get(suite, {}).get("breakdown") or {}
    limits = {
        k: math.inf if thresholds.get(k) in (None, "inf") else float(thresholds[k])
        for k in ("pos_err_max_m", "vel_violation_max")
    }
    groups: dict[tuple, dict] = {}
    for (_, robot, path, noise, solver), axis, c in curves(runs):
        c = c.assign(held=holds(c, thresholds))
        point, _ = breakdown_point(axis, c, c["held"].to_numpy())
        g = groups.setdefault(
            (robot, path, noise, axis),
            {"robot": robot, "path": path, "noise": noise, "axis": axis, "thresholds": limits,
             "curves": {}},
        )
        g["curves"][solver] = (c, point)
    out = []
    robots = ordered(res, suite, "robots", [k[0] for k in groups])
    paths = ordered(res, suite, "paths", [k[1] for k in groups])
    noises = noise_order(res, suite, [k[2] for k in groups])
    for key in sorted(groups, key=lambda k: (robots.index(k[0]), paths.index(k[1]),
                                             noises.index(k[2]), k[3])):
        g = groups[key]
        g["curves"] = [(s, *g["curves"][s]) for s in solver_order(res, suite, g["curves"])]
        out.append(g)
    return out


def breakdown_rows(res: Results, suite: str) -> list[dict]:
    """breakdown.csv's rows of ``suite`` in the suite's order (robots, paths, noise, axis,
    solvers)."""
    bd = res.breakdown
    if not len(bd) or "suite" not in bd.columns:
        return []
    bd = bd[bd["suite"] == suite]
    rows = [r._asdict() for r in bd.itertuples(index=False)]
    solvers = solver_order(res, suite, bd["solver"])
    noises = noise_order(res, suite, bd["noise"])
    rows.sort(key=lambda r: (r["robot"], r["path"], noises.index(r["noise"]), r["axis"],
                             solvers.index(r["solver"])))
    for r in rows:
        r["held_all"] = str(r["held_all"]).strip().lower() in ("true", "1", "1.0")
    return rows


# -- snapshots: shifted geometric means --------------------------------------------------------


def sgm_rows(res: Results, suite: str, penalty_s: float, shift_s: float = SGM_SHIFT_S):
    """Per mode: per solver, instances, success rate, SGM of solve times (failures at
    ``penalty_s``) and of raw times, each over all its instances, and the same SGMs
    normalized so the best solver of the mode is 1.0. The normalized SGMs and the best marks
    compare the solvers on the instances they all solved (:func:`~toknet_bench.results.store.
    shared_cases`; raw: those with a measured time for every solver), ``notes`` says on how
    many when some solver has others, and why a solver left out gets no figure."""
    snaps = res.snaps[res.snaps["suite"] == suite] if len(res.snaps) else res.snaps
    out = []
    if not len(snaps):
        return out
    for mode in sorted(set(snaps["mode"])):
        m = snaps[snaps["mode"] == mode]
        t = pd.to_numeric(m["solve_time_s"], errors="coerce").to_numpy(float)
        ok = m["success"].to_numpy(bool)
        table = pd.DataFrame(
            {
                "solver": m["solver"].to_numpy(),
                "instance": m["instance_id"].astype(str).to_numpy(),
                "ok": ok,
                # a failure costs the time limit, or its own time when it took longer
                "pen": np.where(
                    ok & np.isfinite(t), t, np.fmax(np.nan_to_num(t, nan=0.0), penalty_s)
                ),
                "raw": t,
            }
        )
        solvers = solver_order(res, suite, m["solver"])
        shared, notes = {}, []
        for key, what in (("pen", "instances"), ("raw", "instances with a measured time")):
            rows_ = table if key == "pen" else table[np.isfinite(table["raw"])]
            own = {s: set(rows_.loc[rows_["solver"] == s, "instance"]) for s in solvers}
            compared, common, left_out = shared_cases(own, solvers)
            shared[key] = rows_[rows_["solver"].isin(compared) & rows_["instance"].isin(common)]
            if any(own[s] != common for s in compared) or left_out:
                notes.append(f"{'raw' if key == 'raw' else 'with failures'}: compared on the "
                             f"{len(common)} {what} shared by {len(compared)} solvers")
            notes += [f"{s}: no normalized {'raw' if key == 'raw' else 'with-failures'} figure "
                      f"and no mark, it shares none of them" for s in left_out]
        norm_pen = normalized_sgm(shared["pen"], "solver", "pen", shift_s)
        norm_raw = normalized_sgm(shared["raw"], "solver", "raw", shift_s)
        success = shared["pen"].groupby("solver")["ok"].mean()
        rows = []
        for solver in solvers:
            g = table[table["solver"] == solver]
            raw = g["raw"].to_numpy(float)
            raw = raw[np.isfinite(raw)]
            rows.append(
                {
                    "solver": solver,
                    "instances": len(g),
                    "success": float(g["ok"].mean()),
                    "cause": dominant(snapshot_cause_counts(m[m["solver"] == solver])),
                    "sgm_pen": shifted_geometric_mean(g["pen"].to_numpy(float), shift_s),
                    "sgm_raw": shifted_geometric_mean(raw, shift_s) if raw.size else math.nan,
                    "norm_pen": float(norm_pen.get(solver, math.nan)),
                    "norm_raw": float(norm_raw.get(solver, math.nan)),
                    "shared_success": float(success.get(solver, math.nan)),
                }
            )
        # a contest: two solvers solving some shared instance; the raw SGM of a solver that
        # failed shared instances holds its failed solves' times, not solve times: not ranked
        contest = sum(r["shared_success"] > 0 for r in rows) > 1
        raw_failed = set(shared["raw"].loc[~shared["raw"]["ok"], "solver"])
        for key, by, better in (("norm_pen", "norm_pen", "low"), ("norm_raw", "norm_raw", "low"),
                                ("success", "shared_success", "high")):
            vals = [math.nan if key == "norm_raw" and r["solver"] in raw_failed else r[by]
                    for r in rows]
            for r, f in zip(rows, mark_best(vals, better), strict=True):
                r[f"best_{key}"] = f and contest
        out.append({"mode": mode, "rows": rows, "notes": notes})
    return out


# -- formatting --------------------------------------------------------------------------------


def fmt(v, digits: int = 4) -> str:
    """Compact, deterministic number formatting for tables."""
    if v is None:
        return ""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e5:
        return f"{x:.{digits}g}"
    return f"{x:.{digits - 1}e}"


def fmt_int(v) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "–" if math.isnan(x) else str(int(round(x)))


def slug(text: str) -> str:
    """``text`` as an HTML id part: lower case, runs of other characters than letters and
    digits as ``-`` (a text with none: its SHA-1's first 8 hex digits)."""
    s = "".join(c if c.isalnum() else "-" for c in str(text).lower()).strip("-")
    return s or hashlib.sha1(str(text).encode()).hexdigest()[:8]


def sort_key(v) -> str:
    """``data-sort`` attribute value: numbers as repr floats, missing as empty."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return ""
    return "" if math.isnan(x) else repr(x)
