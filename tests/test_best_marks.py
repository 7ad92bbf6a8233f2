"""Best marks only where there is a contest (docs/design.md §6), on hand-built run tables whose
expected marks are derived by hand in each test.

The rules: a mark needs at least two solvers meeting the task on the shared cases; a solver
with a run that did not complete takes no mark; a value worse by its column's own rule (a
negative k ratio, a zero count) is never best; a task time flagged "faster than the exact
optimum" is never marked best (the fastest of the others is).
"""

from __future__ import annotations

import pandas as pd
import pytest

from toknet_bench.report.data import (
    Results,
    can_be_best,
    mark_best,
    marks_note,
    summary_table,
)

#: A run that meets the task with the default tolerances (1 mm, 1e-3 rad/s, 1e-2 rad/s²).
BASE = {"suite": "s", "robot": "r", "path": "circle", "noise": "none", "channel": "state",
        "seed": "0", "profile": "default", "status": "completed", "vel_violation_max": 0.0,
        "accel_excess_max": 0.0, "solver_valid": True, "solver_invalid_reason": "",
        "k_opt_mean": 0.99, "k_opt_min": 0.9, "failures": 0}


def _run(run_id: str, solver: str, path: str = "circle", **kw) -> dict:
    return {**BASE, "run_id": run_id, "solver": solver, "path": path, **kw}


def _marks(rows: list[dict]) -> pd.DataFrame:
    """solver × column: the best flags of the summary rows."""
    return pd.DataFrame({r["solver"]: {c: bool(v.get("best")) for c, v in r["cells"].items()}
                         for r in rows}).T


def _table(runs: list[dict]):
    res = Results(root=None, runs=pd.DataFrame(runs), snaps=pd.DataFrame(), meta={})
    rows, groups = summary_table(res, "s")
    return {r["solver"]: r for r in rows}, _marks(rows), groups


def test_no_contest_no_mark():
    """Only exact meets the task (daqp leaves the path by 2 mm, osqp-native never completes):
    no column has a mark, not even the counts where exact leads; the footnote says why. Add a
    second solver meeting it and the marks appear, on the values ranked by hand."""
    runs = [
        _run("a", "exact", task_time_s=8.68, pos_err_max_m=1e-9),
        _run("b", "daqp", task_time_s=8.70, pos_err_max_m=2e-3),
        _run("c", "osqp-native", status="failed", task_time_s=float("nan"),
             pos_err_max_m=float("nan")),
    ]
    rows, marks, groups = _table(runs)
    assert not marks.to_numpy().any()
    assert groups[0]["meeting"] == groups[1]["meeting"] == 1
    note = marks_note(groups)
    assert ("the completed and judgement counts: no mark, no contest: 1 of the 3 solvers "
            "with a run that meets the task on a shared case (a mark needs two)") in note
    assert "the other columns: no mark, no contest: exact alone" in note
    # piqp meets the task too, 8.69 s and 5e-10 m: a contest of two
    rows, marks, _ = _table([*runs, _run("d", "piqp", task_time_s=8.69, pos_err_max_m=5e-10)])
    assert marks.at["exact", "task_time_s"]  # 8.68 s < piqp's 8.69 s
    assert not marks.at["piqp", "task_time_s"]
    assert marks.at["piqp", "pos_err_max_m"] and not marks.at["exact", "pos_err_max_m"]
    assert marks.at["exact", "meets_task"] and marks.at["piqp", "meets_task"]  # 1/1 each
    assert not marks.at["daqp", "meets_task"]  # 0/1: never best
    assert marks.at["daqp", "completed"] and marks.at["daqp", "solver_valid"]  # 1/1, as exact
    assert not marks.loc["daqp"].drop(["completed", "solver_valid"]).any()  # fails the task
    assert not marks.loc["osqp-native"].any()  # never completed


def test_a_solver_with_an_unfinished_run_takes_no_mark():
    """Three cases; A, B and C meet the task on circle and square, C stops at t_max on the
    line (A and B meet it there). The other columns compare all three on circle and square
    (3 × 2 = 6 pairs, as many as A and B on all three: the more solvers win the tie). C has the
    lowest error there (1e-10 m against A's 2e-10 and B's 3e-10 m): C takes no mark, and the
    mark is not handed down to A either (A's error is not the best shown). C is faster on
    nothing; A's 8.60 s is the best task time: marked."""
    runs = []
    for path in ("circle", "square"):
        runs += [_run(f"a-{path}", "A", path, task_time_s=8.60, pos_err_max_m=2e-10),
                 _run(f"b-{path}", "B", path, task_time_s=8.70, pos_err_max_m=3e-10),
                 _run(f"c-{path}", "C", path, task_time_s=8.65, pos_err_max_m=1e-10)]
    runs += [_run("a-line", "A", "line", task_time_s=8.60, pos_err_max_m=2e-10),
             _run("b-line", "B", "line", task_time_s=8.70, pos_err_max_m=3e-10),
             _run("c-line", "C", "line", status="timeout", task_time_s=float("nan"),
                  pos_err_max_m=5e-10)]
    rows, marks, groups = _table(runs)
    assert groups[1]["compared"] == ["A", "B", "C"] and groups[1]["shared"] == 2
    assert not marks.loc["C"].any()
    assert not marks["pos_err_max_m"].any()  # C's 1e-10 m is the best: no mark for anyone
    assert marks.at["A", "task_time_s"] and not marks.at["B", "task_time_s"]
    assert marks.at["A", "completed"] and marks.at["B", "completed"]  # 3/3 each; C 2/3
    assert rows["C"]["no_mark"] == ("no best mark: 1 of its 3 runs did not complete, and its "
                                    "aggregates leave them out")
    assert "No mark for C: it has a run that did not complete" in marks_note(groups)


def test_worse_by_the_columns_rule_is_never_best():
    """k_opt_min is ranked by |k/k* − 1|. Both solvers meet the task; A ran backwards at one
    step (k/k* = −2.43e-4), B at −0.1: by distance from 1 A would be best (1.000243 < 1.1), but
    a negative ratio is worse than a stop, so neither is marked. Both solver_valid counts are
    0/1: a zero count is not best either (by ties both would have been)."""
    runs = [_run("a", "A", task_time_s=8.6, pos_err_max_m=1e-9, k_opt_min=-2.43e-4,
                 solver_valid=False),
            _run("b", "B", task_time_s=8.7, pos_err_max_m=2e-9, k_opt_min=-0.1,
                 solver_valid=False)]
    _, marks, _ = _table(runs)
    assert not marks["k_opt_min"].any()
    assert not marks["solver_valid"].any()
    assert marks.at["A", "meets_task"] and marks.at["B", "meets_task"]  # 1/1 each
    runs[1]["k_opt_min"] = 0.5  # B at half of k*: the best (A's value cannot be)
    _, marks, _ = _table(runs)
    assert marks.at["B", "k_opt_min"] and not marks.at["A", "k_opt_min"]
    assert [can_be_best(v, "one") for v in (-2.43e-4, 0.0, 1.2)] == [False, True, True]
    assert [can_be_best(v, "high") for v in (0.0, 0.25)] == [False, True]
    assert mark_best([-2.43e-4, -0.1], "one") == [False, False]
    assert mark_best([-2.43e-4, 0.3], "one") == [False, True]


@pytest.mark.parametrize("daqp_time", [8.6805, 8.6795])
def test_a_flagged_time_is_not_marked_best(daqp_time):
    """rnn-nt meets the task (0.4 mm) in 8.585 s, 95 ms below exact's 8.68 s: flagged faster
    than the exact optimum. Its task time, k/k* mean (1.01, the closest to 1) and TOPP-RA ratio
    (0.999) are not ranked; the fastest of exact and daqp takes the task time mark (hand:
    exact at 8.6805 s for daqp, daqp at 8.6795 s: 0.5 ms below exact, within the 1 ms control
    period, so not flagged), the k mean mark goes to exact (0.99 against daqp's 0.98)."""
    runs = [
        _run("a", "exact", task_time_s=8.68, pos_err_max_m=1e-9, k_opt_mean=0.99,
             time_ratio_toppra=1.0005),
        _run("b", "daqp", task_time_s=daqp_time, pos_err_max_m=1e-9, k_opt_mean=0.98,
             time_ratio_toppra=1.002),
        _run("c", "rnn-nt", task_time_s=8.585, pos_err_max_m=4e-4, k_opt_mean=1.01,
             time_ratio_toppra=0.999, solver_valid=False),
    ]
    rows, marks, groups = _table(runs)
    assert rows["rnn-nt"]["faster"] == 1 and rows["daqp"]["faster"] == 0
    fastest = "exact" if daqp_time > 8.68 else "daqp"
    assert marks["task_time_s"].to_dict() == {"exact": fastest == "exact",
                                              "daqp": fastest == "daqp", "rnn-nt": False}
    assert marks["k_opt_mean"].to_dict() == {"exact": True, "daqp": False, "rnn-nt": False}
    assert marks["time_ratio_toppra"].to_dict() == {"exact": True, "daqp": False,
                                                    "rnn-nt": False}
    assert not marks.at["rnn-nt", "solver_valid"]  # 0/1
    assert marks.at["rnn-nt", "meets_task"]  # 1/1, like the others: not a speed column
    assert "rnn-nt: not ranked on task_time_s, k_opt_mean, time_ratio_toppra" in marks_note(
        groups)


def _snaps(times: dict[str, list[tuple[float, bool]]]) -> pd.DataFrame:
    return pd.DataFrame([
        {"suite": "s", "mode": "cold", "solver": s, "instance_id": f"i{i}", "solve_time_s": t,
         "success": ok, "failure_cause": "" if ok else "inaccurate", "profile": "default"}
        for s, rows in times.items() for i, (t, ok) in enumerate(rows)])


def test_snapshot_marks_need_a_contest():
    """Four instances. A solves all in 110 µs; B solves three in 200 µs and fails one in 1 µs;
    C fails all four in 50 µs. Success: A (100 %). With failures (a failure costs 1 s): A. Raw,
    shift 10 µs: C's 60 µs (shifted) and B's exp((3 ln 210 + ln 11)/4) = 100 µs are below A's
    120 µs, but both hold failed solves' times: not ranked, so A takes the mark. Without B only
    A solves anything: no contest, no mark."""
    ok = [(110e-6, True)] * 4
    snaps = _snaps({"A": ok, "B": [(200e-6, True)] * 3 + [(1e-6, False)],
                    "C": [(50e-6, False)] * 4})
    from toknet_bench.report.data import sgm_rows

    res = Results(root=None, runs=pd.DataFrame(), snaps=snaps, meta={})
    rows = {r["solver"]: r for r in sgm_rows(res, "s", 1.0, 1e-5)[0]["rows"]}
    assert rows["B"]["norm_raw"] < rows["A"]["norm_raw"] and rows["C"]["norm_raw"] < 1.0 + 1e-9
    best = {k: [s for s, r in rows.items() if r[f"best_{k}"]]
            for k in ("success", "norm_pen", "norm_raw")}
    assert best == {"success": ["A"], "norm_pen": ["A"], "norm_raw": ["A"]}
    res = Results(root=None, runs=pd.DataFrame(), snaps=snaps[snaps["solver"] != "B"], meta={})
    rows = sgm_rows(res, "s", 1.0, 1e-5)[0]["rows"]
    assert not any(r[f"best_{k}"] for r in rows for k in ("success", "norm_pen", "norm_raw"))


def test_left_out_of_the_quality_comparison_keeps_its_count_marks():
    """A and B meet the task on circle and square, C only on square (2.5 mm on circle): the
    other columns compare A and B on both (2 × 2 pairs against 3 × 1), C is left out of them
    but keeps its completed mark (2/2, as A and B); its row and the footnote say it takes no
    mark outside the counts."""
    runs = []
    for path in ("circle", "square"):
        runs += [_run(f"a-{path}", "A", path, task_time_s=8.6, pos_err_max_m=1e-9),
                 _run(f"b-{path}", "B", path, task_time_s=8.7, pos_err_max_m=2e-9),
                 _run(f"c-{path}", "C", path, task_time_s=8.65,
                      pos_err_max_m=2.5e-3 if path == "circle" else 1e-10)]
    rows, marks, groups = _table(runs)
    assert groups[1]["compared"] == ["A", "B"] and groups[1]["left_out"] == ["C"]
    assert marks.at["C", "completed"] and not marks.at["C", "pos_err_max_m"]
    assert marks.at["A", "pos_err_max_m"]  # 1e-9 m < B's 2e-9 (C's 1e-10 is not compared)
    assert rows["C"]["no_mark"].startswith("no best mark outside the counts")
    assert "No mark outside the counts for C" in marks_note(groups)
    assert "No mark for C" not in marks_note(groups)
