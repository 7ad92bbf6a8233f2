"""The tuning's held-out validation in closed loop and its verdict (``toknet-bench tune``,
docs/design.md §7).

The suite's closed-loop runs of the changed solvers are run with the default and the tuned
profile side by side (:func:`rejected_in_closed_loop`); the verdict
(:func:`closed_loop_verdict`): a setting that completes fewer runs, fails more steps, or has
fewer runs ``solver_valid`` or ``meets_task`` is rejected (the profile keeps that solver's
defaults); one whose only loss is a median solve time slower beyond :data:`TIME_FLOOR` is
adopted with a warning if it gained accuracy (snapshots or closed loop), else rejected. The
terminal table and ``FILE.tuning.json`` say which, and what got worse.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from ..solvers.profiles import Profile
from .tune_study import TIME_FLOOR, SolverTuning

if TYPE_CHECKING:  # the suite module loads the solvers: imported where used
    from ..suite.load import Suite

#: The closed-loop figures compared, default → tuned (:func:`closed_loop_verdict`), per solver.
LOOP_FIGURES = ("completed", "failures", "solver_valid", "meets_task", "solve_time_median_s")


def _closed_loop_figures(suite: Suite, profile: Profile, solvers: list[str], out: Path,
                         jobs: int, bar, resume: bool) -> dict[str, dict]:
    """The suite's runs of ``solvers`` with ``profile`` into ``out`` (``resume``: runs already
    there are kept), each run ticking ``bar``: per solver, ``runs`` and the
    :data:`LOOP_FIGURES` (counts over runs; the median over runs of ``solve_time_median_s``)."""
    from ..results.store import ResultsStore
    from ..suite.runs import SnapshotSpec
    from .runner import run_suite

    run = replace(suite, profile=profile, snapshots=SnapshotSpec())
    planned = sum(cfg.solver in solvers for cfg in run.runs)
    bar.grow(planned)
    summary = run_suite(run, out, solvers=solvers, jobs=jobs, report=False, progress=False,
                        resume=resume, overwrite=True,  # tune's own folders
                        on_result=lambda task, outcome: bar.update(
                            task.label, outcome[0].get("status", ""),
                            float(outcome[0].get("wall_s") or 0.0)))
    bar.grow(-summary.skipped)  # kept from an earlier run: nothing to wait for
    ids = {cfg.run_id for cfg in run.runs if cfg.solver in solvers}
    table = ResultsStore(out).run_table()
    table = table[table["run_id"].isin(ids)]
    figures: dict[str, dict] = {}
    for s in solvers:
        rows = table[table["solver"] == s]
        times = pd.to_numeric(rows["solve_time_median_s"], errors="coerce").dropna()
        figures[s] = {
            "runs": len(rows),
            "completed": int((rows["status"] == "completed").sum()),
            "failures": int(pd.to_numeric(rows["failures"], errors="coerce").fillna(0).sum()),
            "solver_valid": int((rows["solver_valid"] == True).sum()),  # noqa: E712 (NaN, bool)
            "meets_task": int((rows["meets_task"] == True).sum()),  # noqa: E712
            "solve_time_median_s": float(times.median()) if len(times) else math.nan,
        }
    return figures


def _reuse_runs(suite: Suite, solvers: list[str], results: Path, out: Path) -> int:
    """Copy into ``out`` the records (and traces) of the suite's runs of ``solvers`` that the
    results folder ``results`` already holds with the suite's profile (same run_id: same
    configuration); returns how many."""
    from ..results.store import ResultsStore

    src, dst = ResultsStore(results), ResultsStore(out)
    n = 0
    for cfg in suite.runs:
        if cfg.solver not in solvers or not src.has_run(cfg.run_id):
            continue
        for folder_src, folder_dst, ext in ((src.trace_dir, dst.trace_dir, "parquet"),
                                            (src.run_dir, dst.run_dir, "json")):
            path = folder_src / f"{cfg.run_id}.{ext}"
            if path.is_file():
                folder_dst.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, folder_dst / path.name)
        n += 1
    return n


def rejected_in_closed_loop(suite: Suite, profile: Profile, outcomes: list[SolverTuning],
                            files: dict[str, Path] | None, jobs: int | None,
                            results: str | Path | None, resume: bool, bar) -> bool:
    """Whether the held-out work rejected any changed solver's settings: the suite's
    closed-loop runs of the changed solvers, with the default and the tuned profile; fills
    each outcome's ``closed_loop``, ``verdict`` and ``worse``, and undoes a rejected solver's
    change."""
    changed = [o.solver for o in outcomes if o.changed]
    with_runs = [s for s in changed if any(r.solver == s for r in suite.runs)]
    if not with_runs:
        return False
    tmp = None
    if files is None:
        tmp = tempfile.mkdtemp(prefix="toknet-tune-")
        folders = {"default": Path(tmp) / "default", "tuned": Path(tmp) / "tuned"}
    else:
        folders = {k: files[k] for k in ("default", "tuned")}
    try:
        jobs = jobs or os.cpu_count() or 1
        reused = 0 if results is None else _reuse_runs(suite, with_runs, Path(results),
                                                       folders["default"])
        before = _closed_loop_figures(suite, suite.profile, with_runs, folders["default"],
                                      jobs, bar, resume or reused > 0)
        after = _closed_loop_figures(suite, profile, with_runs, folders["tuned"], jobs, bar,
                                     False)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    rejected = False
    for o in outcomes:
        if o.solver not in before:
            continue
        b, a = before[o.solver], after[o.solver]
        o.closed_loop = {"runs": b["runs"], **{f"default_{k}": b[k] for k in LOOP_FIGURES},
                         **{f"tuned_{k}": a[k] for k in LOOP_FIGURES}}
        o.verdict, o.worse = closed_loop_verdict(o)
        if o.verdict == "rejected":
            rejected = True
            o.changed, o.settings = False, {}
            o.note = (f"keeps defaults: trial {o.trial}'s settings were rejected in closed "
                      "loop")
    return rejected


def closed_loop_verdict(o: SolverTuning) -> tuple[str, list[str]]:
    """The verdict on a changed solver's closed-loop validation (``o.closed_loop``) and what
    got worse: ``rejected`` when completed runs, runs ``solver_valid`` or ``meets_task``
    fell or failed steps rose; when only the median solve time rose beyond
    :data:`TIME_FLOOR`, ``adopted with warning`` if the settings gained accuracy (more
    snapshots solved, or a closed-loop count better), else ``rejected``; else ``adopted``."""
    c = o.closed_loop or {}
    worse, better = [], False
    for key, label, lower_is_better in (("completed", "completed runs", False),
                                        ("failures", "failed steps", True),
                                        ("solver_valid", "runs solver_valid", False),
                                        ("meets_task", "runs meeting the task", False)):
        d, t = c[f"default_{key}"], c[f"tuned_{key}"]
        if (t > d) if lower_is_better else (t < d):
            worse.append(f"{label} {d} → {t}")
        better |= (t < d) if lower_is_better else (t > d)
    d, t = c["default_solve_time_median_s"], c["tuned_solve_time_median_s"]
    slower = d > 0 and t > TIME_FLOOR * d
    if slower:
        worse.append(f"median solve time {d:.3g} → {t:.3g} s ({t / d:.1f}×)")
    if len(worse) > slower:  # a count got worse
        return "rejected", worse
    if slower:
        gained = better or (o.tuned is not None and o.default is not None
                            and o.tuned.successes > o.default.successes)
        return ("adopted with warning" if gained else "rejected"), worse
    return "adopted", worse
