"""The task's judgement (meets_task, task_reason), the time-accuracy front (pareto) and the
claims' verdict wording, on hand-made runs whose expected values are written by hand
(docs/design.md §4, §6)."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from tests.paper_setup import write_records
from toknet_bench.report.claims import claims_table
from toknet_bench.report.data import Results, summary_rows
from toknet_bench.results.breakdown import task_mask
from toknet_bench.results.judge import TaskTolerances, judge_task
from toknet_bench.results.stats import pareto, time_sources
from toknet_bench.results.store import ResultsStore

BASE = {"suite": "s", "robot": "r", "path": "circle", "noise": "none", "channel": "state",
        "seed": 0, "profile": "default", "status": "completed", "vel_violation_max": 0.0}


def test_task_judgement_names_the_first_failing_test():
    tol = TaskTolerances(position=1e-3, velocity_excess=1e-3, acceleration_excess=1e-2)
    runs = pd.DataFrame([
        {**BASE, "pos_err_max_m": 9e-4, "vel_violation_max": 1e-3, "accel_excess_max": 0.0},
        {**BASE, "pos_err_max_m": 2.55e-3, "vel_violation_max": 0.5, "accel_excess_max": 0.0},
        {**BASE, "pos_err_max_m": 1e-4, "vel_violation_max": 6.3e-3, "accel_excess_max": 0.0},
        {**BASE, "pos_err_max_m": 1e-4, "vel_violation_max": 0.0, "accel_excess_max": 798.0},
        {**BASE, "pos_err_max_m": 1e-4, "accel_excess_max": math.nan},  # no acceleration limit
        {**BASE, "status": "t_max_reached", "pos_err_max_m": 1e-4, "accel_excess_max": 0.0},
        {**BASE, "pos_err_max_m": math.nan, "accel_excess_max": 0.0},  # never measured
    ])
    meets, reasons = judge_task(runs, tol)
    assert list(meets) == [True, False, False, False, True, False, False]
    assert reasons == [
        "",
        "position error 2.55e-03 m > 0.001 m",
        "velocity excess 6.30e-03 rad/s > 0.001 rad/s",
        "acceleration excess 7.98e+02 rad/s² > 0.01 rad/s²",
        "",
        "not completed (t_max_reached)",
        "position error nan m > 0.001 m",
    ]
    # a table without accel_excess_max: no acceleration limit, 0 excess
    no_acc = runs.drop(columns="accel_excess_max").iloc[[3]]
    assert list(judge_task(no_acc, tol)[0]) == [True]


def test_a_pose_task_is_judged_on_its_orientation_too():
    """orient_err_max_rad against the orientation tolerance; an empty cell (a position task,
    or a table without the column) passes that test."""
    tol = TaskTolerances(orientation=1e-2)
    ok = {**BASE, "pos_err_max_m": 1e-4, "accel_excess_max": 0.0}
    runs = pd.DataFrame([{**ok, "orient_err_max_rad": 9e-3}, {**ok, "orient_err_max_rad": 0.5},
                         {**ok, "orient_err_max_rad": math.nan}])
    meets, reasons = judge_task(runs, tol)
    assert list(meets) == [True, False, True]
    assert reasons == ["", "orientation error 5.00e-01 rad > 0.01 rad", ""]
    assert list(judge_task(runs.drop(columns="orient_err_max_rad"), tol)[0]) == [True] * 3
    assert TaskTolerances().orientation == 1e-2


def _record(run_id: str, solver: str, t: float, err: float) -> dict:
    return {**BASE, "run_id": run_id, "solver": solver, "task_time_s": t, "pos_err_max_m": err,
            "solver_valid": solver == "exact", "accel_excess_max": 0.0}


def test_editing_a_tolerance_rejudges_without_a_rerun(tmp_path):
    """runs.csv's meets_task comes from the records and meta.json's [task] per suite: an edit
    of the tolerance in meta.json and a rebuild of the tables change the judgement."""
    store = ResultsStore(tmp_path)
    store.run_dir.mkdir(parents=True, exist_ok=True)
    for rec in (_record("a", "exact", 8.68, 1e-9), _record("b", "rnn-nt", 8.58, 2.55e-3)):
        (store.run_dir / f"{rec['run_id']}.json").write_text(json.dumps(rec))
    (tmp_path / "meta.json").write_text(json.dumps({"suites": {"s": {"task": {
        "position": 1e-3, "velocity_excess": 1e-3, "acceleration_excess": 1e-2}}}}))
    runs, _ = store.rebuild_tables()
    csv = pd.read_csv(tmp_path / "runs.csv").set_index("run_id")
    assert csv["meets_task"].to_dict() == {"a": True, "b": False}
    assert csv.at["b", "task_reason"] == "position error 2.55e-03 m > 0.001 m"
    assert csv["pareto"].to_dict() == {"a": True, "b": True}
    meta = json.loads((tmp_path / "meta.json").read_text())
    meta["suites"]["s"]["task"]["position"] = 3e-3
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    store.rebuild_tables()
    csv = pd.read_csv(tmp_path / "runs.csv").set_index("run_id")
    assert csv["meets_task"].to_dict() == {"a": True, "b": True}
    assert task_mask(csv.reset_index()).tolist() == [True, True]


def test_front_on_a_hand_made_table():
    """Per case: the completed runs no other run beats on both task time and position error;
    ties (to 1e-6 relative) are on the front together, NaN and unfinished runs are not, and
    a case of its own (another seed) has its own front."""
    rows = [
        ("exact", 0, "completed", 8.68, 1e-9),
        ("daqp", 0, "completed", 8.68, 1e-9),  # equal to exact on both: both on it
        ("rnn-nt", 0, "completed", 8.58, 2.55e-3),  # faster, less accurate: on it
        ("pdnn-minnorm", 0, "completed", 12.0, 5e-4),  # exact beats it on both
        ("osqp", 0, "completed", 8.68, 2e-9),  # as fast as exact, less accurate
        ("piqp", 0, "completed", 8.68 * (1 + 1e-9), 1e-9),  # exact's in the last digits: on it
        ("rnn", 0, "completed", math.nan, 1e-4),  # no task time: not on it
        ("quadprog", 0, "failed", 0.001, 0.0),  # never moved: not on it
        ("pdnn-feedback", 1, "completed", 12.0, 5e-4),  # alone on seed 1
    ]
    runs = pd.DataFrame([{**BASE, "solver": s, "seed": seed, "status": st, "task_time_s": t,
                          "pos_err_max_m": e} for s, seed, st, t, e in rows])
    got = dict(zip(runs.solver, pareto(runs), strict=True))
    assert got == {"exact": True, "daqp": True, "rnn-nt": True, "pdnn-minnorm": False,
                   "osqp": False, "piqp": True, "rnn": False, "quadprog": False,
                   "pdnn-feedback": True}


def test_best_marks_rank_runs_that_meet_the_task():
    """rnn-nt is faster than exact but leaves the path by 2.55 mm (task: 1 mm): no best
    mark, its row greyed and naming the failed test; daqp meets the task although its command
    missed (5)'s tolerance once, so it competes."""
    rows = [
        {**_record("a", "exact", 8.68, 1e-9), "solver_invalid_reason": ""},
        {**_record("b", "rnn-nt", 8.58, 2.55e-3),
         "solver_invalid_reason": "eq residual 8.6e-01 m/s > tol 1e-06"},
        {**_record("c", "daqp", 8.6795, 1e-9),
         "solver_invalid_reason": "eq residual 2.0e-06 m/s > tol 1e-06"},
    ]
    res = Results(root=None, runs=pd.DataFrame(rows), snaps=pd.DataFrame(), meta={})
    by = {r["solver"]: r for r in summary_rows(res, "s")}
    assert not by["rnn-nt"]["cells"]["task_time_s"]["best"]
    assert by["daqp"]["cells"]["task_time_s"]["best"]  # 8.6795 s < 8.68 s, not flagged (< 1 ms)
    assert not by["exact"]["cells"]["task_time_s"]["best"]
    assert by["rnn-nt"]["invalid"] and not by["daqp"]["invalid"]
    assert by["rnn-nt"]["fails"] == "fails: position error ×1"
    assert by["rnn-nt"]["reasons"]["meets_task"] == (
        "circle/none: position error 2.55e-03 m > 0.001 m")
    assert by["daqp"]["cells"]["meets_task"]["text"] == "1/1"
    assert by["daqp"]["cells"]["solver_valid"]["text"] == "0/1"


def _paper_runs(exact_time: float = 8.68, pdnn_time: float = 12.0) -> list[dict]:
    base = {**BASE, "suite": "paper", "robot": "paper-arm", "vel_violation_max": 0.0,
            "velocity_limit": 0.3, "solver_valid": True, "pos_err_max_m": 1e-9}
    net = {"solver_valid": False, "solver_invalid_reason": "eq residual 8.6e-01 m/s > tol 1e-06"}
    rows = []
    for noise in ("none", "base"):
        rows += [
            {**base, "run_id": f"e-{noise}", "solver": "exact", "noise": noise,
             "task_time_s": exact_time},
            {**base, **net, "run_id": f"n-{noise}", "solver": "rnn-nt", "noise": noise,
             "task_time_s": 8.584, "pos_err_max_m": 2.55e-3,
             "vel_violation_max": 6.3e-4 if noise == "base" else 0.0},
            {**base, **net, "run_id": f"m-{noise}", "solver": "pdnn-minnorm", "noise": noise,
             "task_time_s": pdnn_time, "pos_err_max_m": 4e-4},
        ]
    return rows


def _verdicts(tmp_path, rows) -> dict[str, str]:
    """The claims' verdicts on hand-made runs ``rows``, each recorded with the paper suite's
    configuration of its case (the paper's set-up: every claim applies)."""
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    write_records(tmp_path, rows)
    table = claims_table(tmp_path)
    return dict(zip(table.claim, table.verdict, strict=True))


def test_verdicts_on_hand_made_runs(tmp_path):
    v = _verdicts(tmp_path, _paper_runs())
    assert v["circle: done in 8.8 s of 12 s (base noise, ±0.3 rad/s)"] == (
        "holds at the exact optimum's 8.68 s; rnn-nt's 8.58 s includes 1.1 % gained by "
        "leaving the path by up to 2.55 mm")
    assert v["circle: position error within 0.0005 m"] == (
        "does not hold: 2.55 mm is 5.1× the claim")
    assert v["circle: joint velocities within ±0.3 rad/s under base noise"] == (
        "does not hold as stated; the limit is exceeded by 6.3e-04 rad/s (0.2 %), within the "
        "task's velocity excess 0.001 rad/s (noise's, applied after the command)")
    assert v["circle/none: (31), (32) slower than rnn-nt"] == (
        "holds, and would hold at the exact optimum's 8.68 s")
    assert not any(x.startswith(("not judged", "n/a")) for x in v.values())


def test_verdicts_when_the_flaw_changes_them(tmp_path):
    """At an exact optimum of 8.90 s the 8.8 s claim fails within the constraints; a
    pdnn time between rnn-nt's and the exact optimum's leaves "slower" holding only by
    rnn-nt's gain off its constraints."""
    v = _verdicts(tmp_path, _paper_runs(exact_time=8.9))
    assert v["circle: done in 8.8 s of 12 s (base noise, ±0.3 rad/s)"] == (
        "does not hold within the constraints: the exact optimum takes 8.90 s; rnn-nt's "
        "8.58 s includes 3.6 % gained by leaving the path by up to 2.55 mm")
    v = _verdicts(tmp_path, _paper_runs(pdnn_time=8.62))
    assert v["circle/none: (31), (32) slower than rnn-nt"] == (
        "holds only by rnn-nt's time gained off its constraints: not at the exact "
        "optimum's 8.68 s")
    v = _verdicts(tmp_path, _paper_runs(pdnn_time=8.5))
    assert v["circle/none: (31), (32) slower than rnn-nt"] == (
        "does not hold: pdnn-minnorm 8.50 s not slower")


def test_time_sources_on_a_hand_made_trace():
    """k = 1.01 k* after 0.1 s (2 k* before), a residual of 4e-4 m/s after 0.1 s, the realized
    path a straight line 0.998 times the desired one's length."""
    t = np.arange(400) * 1e-3
    k_star = np.full(t.size, 0.5)
    k = np.where(t >= 0.1, 1.01 * k_star, 2.0 * k_star)
    x = np.arange(t.size) * 1e-4
    trace = pd.DataFrame({
        "t": t, "k": k, "k_star": k_star,
        "cmd_eq_residual": np.where(t >= 0.1, 4e-4, 0.8),
        "r_x": 0.998 * x, "r_y": 1e-3, "r_z": 0.0, "rd_x": x, "rd_y": 0.0, "rd_z": 0.0,
    })
    f = time_sources(trace)
    assert f["k_ratio_mean"] == pytest.approx(1.01, rel=1e-12)
    assert f["eq_residual_median"] == pytest.approx(4e-4, rel=1e-12)
    assert f["path_length_ratio"] == pytest.approx(0.998, rel=1e-12)
    assert f["pos_err_max"] == pytest.approx(math.hypot(0.002 * x[-1], 1e-3), rel=1e-12)


def test_front_figure_draws_the_front_and_the_exact_point():
    from toknet_bench.report.figures import front_figure

    rows = [("exact", 8.68, 1e-9), ("rnn-nt", 8.58, 2.55e-3), ("pdnn-minnorm", 12.0, 5e-4)]
    case = pd.DataFrame([{**BASE, "solver": s, "task_time_s": t, "pos_err_max_m": e,
                          "vel_violation_max": 6.3e-4 if s == "rnn-nt" else 0.0}
                         for s, t, e in rows])
    case["pareto"] = pareto(case)
    fig = front_figure(case, {}, "front")
    line = [t for t in fig["data"] if t["name"] == "front"]
    assert len(line) == 1 and line[0]["x"] == [8.58, 8.68] and line[0]["y"] == [2.55e-3, 1e-9]
    left = {t["name"]: t for t in fig["data"] if t.get("xaxis") == "x" and t["mode"] == "markers"}
    assert left["exact"]["marker"]["symbol"] == "diamond"
    assert left["rnn-nt"]["marker"]["symbol"] == "circle"
    assert left["pdnn-minnorm"]["marker"]["symbol"] == "circle-open"  # exact beats it on both
    right = {t["name"]: t for t in fig["data"] if t.get("xaxis") == "x2"}
    # exact's 0 at the floor, a decade below the smallest value (6.3e-4) rounded down: 1e-5,
    # on the labelled floor line of the right panel; its hover says 0
    assert right["rnn-nt"]["y"] == [6.3e-4] and right["exact"]["y"] == [pytest.approx(1e-5)]
    assert right["exact"]["text"] == ["0"]
    assert [(s["yref"], s["y0"]) for s in fig["layout"]["shapes"]] == [("y2", pytest.approx(1e-5))]


def test_a_bad_tolerance_in_meta_is_a_one_line_error():
    from toknet_bench import ToknetError

    with pytest.raises(ToknetError, match=r"^task.position must be a finite number >= 0, "
                                          r"got 'abc'$"):
        TaskTolerances.from_meta({"task": {"position": "abc"}})
    assert TaskTolerances.from_meta({}) == TaskTolerances()
    assert TaskTolerances.from_meta({"task": {"position": 5e-4}}).position == 5e-4
