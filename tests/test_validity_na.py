"""solver_valid is n/a (NA) for a controller that does not solve (5) (toppra-track): in its
record, in runs.csv (an empty cell, a null of a bool column in Parquet), in columns.csv and in
the report's summary, where it takes no best mark (docs/design.md §6)."""

from __future__ import annotations

import math

import pandas as pd
import pyarrow as pa

from toknet_bench.report.build import _validity_text
from toknet_bench.report.data import Results, run_flags, summary_rows
from toknet_bench.results.store import ResultsStore
from toknet_bench.run.execution import RunTask, execute, failure_outcome
from toknet_bench.suite.load import parse_suite

SUITE = {"name": "na", "solvers": ["exact", "toppra-track"], "t_max": 3.0,
         "paths": [{"name": "c", "kind": "circle", "size": 0.025, "duration": 2.0}],
         "noise": [{"name": "none", "velocity_limit": 0.3}]}
NA_REASON = "n/a: toppra-track does not solve (5)"


def test_a_planner_run_has_no_solver_verdict(tmp_path):
    """toppra-track's completed run (its least-squares step leaves J θ̇ = k ṙ_d by more than
    the tolerance) and its crashed run: solver_valid None with the reason; the exact run
    keeps True. Through the store: runs.csv's cell is empty and reads back as a null bool."""
    runs = parse_suite(SUITE).runs
    rec = {c.solver: execute(RunTask(c))[0] for c in runs}
    assert rec["exact"]["solver_valid"] is True and rec["exact"]["solver_invalid_reason"] == ""
    track = rec["toppra-track"]
    assert track["status"] == "completed" and track["cmd_eq_residual_max"] > 1e-6
    assert track["solver_valid"] is None and track["solver_invalid_reason"] == NA_REASON
    crashed = failure_outcome(RunTask(runs[1]), "worker crashed")
    assert runs[1].solver == "toppra-track"
    assert crashed["solver_valid"] is None and crashed["solver_invalid_reason"] == NA_REASON
    assert failure_outcome(RunTask(runs[0]), "x")["solver_valid"] is False  # exact's
    store = ResultsStore(tmp_path)
    for r in rec.values():
        store.save_run(r, None)
    store.rebuild_tables()
    csv = pd.read_csv(tmp_path / "runs.csv").set_index("solver")
    assert math.isnan(csv.at["toppra-track", "solver_valid"])
    table = pa.Table.from_pandas(csv[["solver_valid"]], preserve_index=False)
    assert table.schema.field("solver_valid").type == pa.bool_()
    assert table.column("solver_valid").to_pylist() == [
        True if s == "exact" else None for s in csv.index]
    doc = pd.read_csv(tmp_path / "columns.csv").set_index("column")
    assert "toppra-track" in doc.at["solver_valid", "meaning"]


def test_the_summary_says_n_a_and_marks_no_best():
    """Hand-made: exact valid, daqp invalid, toppra-track n/a on one case each: the counts
    read 1/1, 0/1 and n/a; only exact's is best; toppra-track's reason is the n/a one."""
    base = {"suite": "s", "robot": "r", "path": "circle", "noise": "none", "channel": "state",
            "seed": 0, "profile": "default", "status": "completed", "vel_violation_max": 0.0,
            "pos_err_max_m": 1e-9, "accel_excess_max": 0.0, "task_time_s": 1.0}
    rows = [
        {**base, "run_id": "a", "solver": "exact", "solver_valid": True,
         "solver_invalid_reason": ""},
        {**base, "run_id": "b", "solver": "daqp", "solver_valid": False,
         "solver_invalid_reason": "eq residual 2.0e-06 m/s > tol 1e-06"},
        {**base, "run_id": "c", "solver": "toppra-track", "solver_valid": None,
         "solver_invalid_reason": NA_REASON},
    ]
    res = Results(root=None, runs=pd.DataFrame(rows), snaps=pd.DataFrame(), meta={})
    by = {r["solver"]: r for r in summary_rows(res, "s")}
    cells = {s: by[s]["cells"]["solver_valid"] for s in by}
    assert [cells[s]["text"] for s in ("exact", "daqp", "toppra-track")] == ["1/1", "0/1", "n/a"]
    assert math.isnan(cells["toppra-track"]["value"])
    assert [cells[s]["best"] for s in ("exact", "daqp", "toppra-track")] == [True, False, False]
    assert by["toppra-track"]["reasons"]["solver_valid"] == NA_REASON
    assert by["daqp"]["reasons"]["solver_valid"] == (
        "circle/none: eq residual 2.0e-06 m/s > tol 1e-06")
    # the run page: the solver check reads n/a, not "(5) met" nor "(5) not met"
    flags = run_flags(res, res.runs)
    assert list(flags["solver_valid"]) == [True, False, False]
    assert _validity_text(flags.iloc[2]) == (
        "meets the task; solver check n/a: toppra-track does not solve (5)")
    assert _validity_text(flags.iloc[1]).endswith("(5) not met: eq residual 2.0e-06 m/s > tol "
                                                  "1e-06")
