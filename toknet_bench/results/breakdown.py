"""Breakdown points of swept runs (docs/design.md §6), from a runs table alone.

A run *holds* when it meets the task (``meets_task``: completed, the applied motion within the
suite's ``[task]`` tolerances) with ``pos_err_max_m`` and ``vel_violation_max`` at most the
suite's ``[breakdown]`` thresholds. The *curve* of a swept axis, for one (suite, robot, path, noise
case, solver), is its nominal run(s) (``sweep_axis`` empty) and its runs along that axis
(``sweep_axis`` = the axis); a value holds when every run at it holds (seeds, channels).
The *breakdown point* is the hardest value up to which the solver held at every value, going
from the easiest: larger is harder for ``noise_scale``, ``epsilon``, ``control_dt`` and
``feedback_gain``; smaller for ``velocity_limit``; for ``frequency_scale`` the mismatch factor
``max(f, 1/f)`` is what grows harder (0.8 and 1.25 are both a mismatch of 1.25).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping

import numpy as np
import pandas as pd

from ..columns import BREAKDOWN_COLUMNS
from .judge import TaskTolerances, judge_task

#: Group of one curve (the breakdown.csv keys before ``axis``).
GROUP = ("suite", "robot", "path", "noise", "solver")
#: Thresholds when the suite gives none (only the task counts).
NO_THRESHOLDS = {"pos_err_max_m": math.inf, "vel_violation_max": math.inf}


def hardness(axis: str, value: float) -> float:
    """How hard ``value`` of ``axis`` is (larger: harder)."""
    if axis == "velocity_limit":
        return -value
    if axis == "frequency_scale":
        return round(abs(math.log(value)), 12)
    return value


def reported(axis: str, value: float) -> float:
    """The breakdown value written for ``value``: the value itself, or for
    ``frequency_scale`` the mismatch factor ``max(f, 1/f)``."""
    return max(value, 1.0 / value) if axis == "frequency_scale" else value


def _flag(runs: pd.DataFrame, col: str, default: pd.Series) -> pd.Series:
    """Boolean column ``col`` of ``runs`` (text "True"/"1" read as true); ``default`` where
    the cell is empty or the table lacks the column."""
    if col not in runs.columns:
        return default
    flag = runs[col].map(lambda v: str(v).strip().lower() in ("true", "1", "1.0"))
    known = runs[col].notna() & (runs[col].astype(str).str.strip() != "")
    return flag.where(known, default).astype(bool)


#: How ``solver_invalid_reason`` starts where ``solver_valid`` does not apply (NA): the
#: controller does not solve (5) (``toppra-track``).
NOT_APPLICABLE = "n/a"


def solver_check_applies(runs: pd.DataFrame) -> pd.Series:
    """Per run: whether ``solver_valid`` applies (False where its reason starts with
    :data:`NOT_APPLICABLE`: the controller does not solve (5))."""
    if "solver_invalid_reason" not in runs.columns:
        return pd.Series(True, index=runs.index)
    why = runs["solver_invalid_reason"].astype(object).where(
        runs["solver_invalid_reason"].notna(), "")
    return ~why.astype(str).str.startswith(NOT_APPLICABLE)


def solver_valid_mask(runs: pd.DataFrame) -> pd.Series:
    """The runs' ``solver_valid`` flags as booleans (the command met (5) within the solver
    tolerance; False where the check does not apply, :func:`solver_check_applies`); a
    results folder written before the rename reads its ``valid`` column, one written before
    either counts its completed runs (the only criterion it can check)."""
    completed = runs["status"].astype(str) == "completed"
    flag = _flag(runs, "solver_valid", _flag(runs, "valid", completed))
    return flag & solver_check_applies(runs)


def task_mask(runs: pd.DataFrame) -> pd.Series:
    """The runs' ``meets_task`` flags as booleans; a table without the column (or a run
    without the flag) is judged here with the default task tolerances
    (:func:`toknet_bench.results.judge.judge_task`)."""
    meets, _ = judge_task(runs, TaskTolerances())
    return _flag(runs, "meets_task", pd.Series(meets, index=runs.index, dtype=bool))


def _threshold(thresholds: Mapping, key: str) -> float:
    v = thresholds.get(key, math.inf)
    return math.inf if v in (None, "inf") else float(v)


def holds(runs: pd.DataFrame, thresholds: Mapping | None = None) -> np.ndarray:
    """Per run: it meets the task (:func:`task_mask`) with both metrics within
    ``thresholds``."""
    t = thresholds or NO_THRESHOLDS
    valid = task_mask(runs).to_numpy()
    err = pd.to_numeric(runs["pos_err_max_m"], errors="coerce").to_numpy(float)
    vel = pd.to_numeric(runs["vel_violation_max"], errors="coerce").to_numpy(float)
    # NaN compares False: a run without the metric does not hold
    err_ok = err <= _threshold(t, "pos_err_max_m")
    return valid & err_ok & (vel <= _threshold(t, "vel_violation_max"))


def sweep_axes(runs: pd.DataFrame) -> pd.Series:
    """Each run's ``sweep_axis`` as text ("" for the nominal run, and for every run of a table
    without the column)."""
    if "sweep_axis" not in runs.columns:
        return pd.Series([""] * len(runs), index=runs.index, dtype=object)
    col = runs["sweep_axis"].astype(object)
    return col.where(col.notna(), "").astype(str)


def curves(runs: pd.DataFrame) -> Iterator[tuple[tuple, str, pd.DataFrame]]:
    """(group keys, axis, curve rows with a float ``value`` column) of every swept axis, the
    rows sorted by value; groups in order of appearance."""
    if not len(runs):
        return
    axis_col = sweep_axes(runs)
    runs = runs.assign(_axis=axis_col)
    for keys, g in runs.groupby(list(GROUP), sort=False):
        for axis in sorted(set(g["_axis"]) - {""}):
            c = g[g["_axis"].isin(("", axis))]
            c = c.assign(value=pd.to_numeric(c[axis], errors="coerce")).dropna(subset=["value"])
            yield keys, axis, c.sort_values("value", kind="stable").drop(columns="_axis")


def breakdown_point(axis: str, curve: pd.DataFrame, held: np.ndarray) -> tuple[float, bool]:
    """(breakdown value, NaN when it did not hold at the easiest; held at every value)."""
    levels: dict[float, list[tuple[float, bool]]] = {}
    for v, h in zip(curve["value"].to_numpy(float), held, strict=True):
        levels.setdefault(hardness(axis, v), []).append((v, bool(h)))
    point, ok_all = math.nan, True
    for level in sorted(levels):
        entries = levels[level]
        if all(h for _, h in entries) and ok_all:
            point = max(reported(axis, v) for v, _ in entries)
        else:
            ok_all = False
    return point, ok_all


def breakdown_table(runs: pd.DataFrame, thresholds: Mapping[str, Mapping]) -> pd.DataFrame:
    """breakdown.csv: one row per (suite, robot, path, noise, solver, axis) of the swept runs
    of ``runs``; ``thresholds`` maps a suite to its ``[breakdown]`` (meta.json)."""
    rows = []
    for keys, axis, curve in curves(runs):
        held = holds(curve, thresholds.get(keys[0]))
        point, ok_all = breakdown_point(axis, curve, held)
        rows.append((*keys, axis, point, ok_all))
    return pd.DataFrame(rows, columns=[c for c, _, _ in BREAKDOWN_COLUMNS])
