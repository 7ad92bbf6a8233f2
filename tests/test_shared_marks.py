"""Best marks compare solvers on the runs they share (docs/design.md §6).

A real suite where the solvers ran different noise cases: ``clarabel-native`` only noise-free,
``exact`` noise-free and under level-3 noise, ``daqp`` only under level-3 noise. Over all its
runs exact's max joint velocity violation (level 3: the noise pushes the joints past their
limits) is far above clarabel-native's; on the one case both ran (noise-free) exact's is the
lower one (0: the simplex lands on the bound, the interior point crosses it by ~3e-9 rad/s,
within the tolerance). The mark goes to exact; daqp shares no case with both and gets no
mark.
"""

from __future__ import annotations

import html as htmllib
import re

import pandas as pd
import pytest

from toknet_bench.report import build_report
from toknet_bench.report.data import fmt, load_results, summary_rows
from toknet_bench.results.stats import faster_than_exact
from toknet_bench.run.runner import run_suite
from toknet_bench.suite.load import parse_suite

A, B, C = "clarabel-native", "exact", "daqp"
SUITE = {
    "name": "unequal",
    "solvers": [A, B, C],
    "t_max": 3.0,
    "paths": [{"name": "circle", "kind": "circle", "size": 0.01, "duration": 1.0}],
    "noise": [
        {"name": "none", "velocity_limit": 0.3, "solvers": [A, B]},
        {"name": "level3", "preset": "level3", "velocity_limit": 0.3, "solvers": [B, C]},
    ],
}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("unequal")
    run_suite(parse_suite(SUITE), out, jobs=2, report=False, progress=False)
    build_report(out)
    return out


def test_marks_compare_the_shared_runs(folder):
    runs = pd.read_csv(folder / "runs.csv")
    assert runs["solver_valid"].all()  # every command met (5) within the tolerance
    col = "vel_violation_max"
    vio = {(s, n): v for s, n, v in runs[["solver", "noise", col]].itertuples(index=False)}
    # the scenario, from runs.csv alone: A is worse than B on the case both ran ...
    assert vio[(A, "none")] > 1e-10 and vio[(B, "none")] < 1e-12
    # ... but B's max over all its runs (cmax: the column's aggregate) is worse than A's
    over_all = runs.groupby("solver")[col].max()
    assert over_all[B] > 1e3 * over_all[A] > 0
    # the marks: by all runs (the old rule) A would be best; on the shared case, B
    assert over_all[[A, B]].idxmin() == A
    rows = {r["solver"]: r for r in summary_rows(load_results(folder), "unequal")}
    cell = rows[B]["cells"][col]
    assert cell["best"] and not rows[A]["cells"][col]["best"]
    assert cell["value"] == pytest.approx(over_all[B])  # the cell still shows all its runs
    assert cell["shared"] == fmt(vio[(B, "none")])
    assert rows[A]["cells"][col]["shared"] == ""  # all its runs are shared
    # daqp ran only level3, which A did not: no mark anywhere, and the row says why
    assert not any(c.get("best") for c in rows[C]["cells"].values())
    assert rows[C]["no_mark"] == (
        "no best mark: none of its runs is on a case the other solvers all ran")
    assert rows[A]["no_mark"] == rows[B]["no_mark"] == ""


def test_report_states_the_shared_runs(folder):
    html = (folder / "index.html").read_text()
    note = re.search(r'<p class="note marks-note" id="marks-unequal">(.*?)</p>', html, re.S)
    assert note, "footnote on the marks"
    text = " ".join(htmllib.unescape(note.group(1)).split())
    # 2 cases in the suite (circle/none, circle/level3); A and B share 1
    assert "the 1 case (of the suite's 2) that the 2 solvers all ran" in text
    assert "No mark for daqp" in text
    row = re.search(r'<tr data-solver="exact"[^>]*>(.*?)</tr>', html, re.S).group(1)
    assert "over the shared runs: " in row and "†" in row


def test_shared_cases_keeps_the_most_solver_case_pairs():
    from toknet_bench.results.stats import shared_cases

    cases = {"a": {1}, "b": {1, 2}, "c": {2}, "d": set()}
    assert shared_cases(cases, ["a", "b", "c", "d"]) == (["a", "b"], {1}, ["c", "d"])
    assert shared_cases({"x": {1, 2}, "y": {1, 2}}, ["y", "x"]) == (["y", "x"], {1, 2}, [])
    # pairwise overlapping, no case common to all three: the first two in order compare
    cases = {"p": {1, 2}, "q": {2, 3}, "r": {3, 1}}
    assert shared_cases(cases, ["p", "q", "r"]) == (["p", "q"], {2}, ["r"])
    # two solvers on ten cases, two on three of them: 2 x 10 pairs beat 4 x 3, so the two on
    # the subset get no mark rather than shrink everyone's comparison to three cases
    wide, narrow = set(range(10)), {0, 1, 2}
    cases = {"w1": wide, "n1": narrow, "w2": wide, "n2": narrow}
    assert shared_cases(cases, ["w1", "n1", "w2", "n2"]) == (["w1", "w2"], wide, ["n1", "n2"])
    # three solvers on eight of the ten cases: 5 x 8 = 40 pairs beat 2 x 10, so everyone
    # compares on the eight
    cases = {"w1": wide, "w2": wide, **{f"n{i}": set(range(8)) for i in range(3)}}
    assert shared_cases(cases, ["w1", "w2", "n0", "n1", "n2"])[1] == set(range(8))


def test_faster_than_exact_compares_the_same_swept_value():
    """An exact run swept to a looser velocity limit is faster than the nominal one; a network's
    nominal run is compared with exact's nominal run, not with the swept one."""
    base = {"suite": "s", "robot": "r", "path": "circle", "noise": "none", "channel": "state",
            "seed": "0", "status": "completed"}
    runs = pd.DataFrame([
        {**base, "solver": "exact", "sweep_axis": "velocity_limit", "velocity_limit": 0.6,
         "task_time_s": 4.4},
        {**base, "solver": "exact", "sweep_axis": "", "velocity_limit": 0.3, "task_time_s": 8.68},
        {**base, "solver": "rnn-nt", "sweep_axis": "", "velocity_limit": 0.3,
         "task_time_s": 8.58},
        {**base, "solver": "rnn-nt", "sweep_axis": "velocity_limit", "velocity_limit": 0.6,
         "task_time_s": 4.5},
    ])
    assert list(faster_than_exact(runs, 1e-3)) == [False, False, True, False]
    from toknet_bench.results.stats import case_keys

    keys = case_keys(runs)
    assert keys[0] == keys[3] and keys[1] == keys[2] and keys[0] != keys[1]
