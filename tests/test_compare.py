"""``toknet-bench compare`` reports only real changes (issue 30 item 8, issue 31 items 6, 7b):
a float result changed at the edge of its tolerance, a solver known not to be
bit-reproducible compared to its stated tolerance, timings normalized only by stable machine
speed figures, a terminal table that cuts no cell, compare.html on the report's base template
whose links all resolve.

Every expected value is made here: folders copied from one tiny run and edited by hand (a
record's float scaled by a chosen factor, meta.json's figure set), never read back from the
code under test."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from toknet_bench.cli import main
from toknet_bench.report.compare import compare, render_text
from toknet_bench.run.runner import run_suite
from toknet_bench.suite.load import parse_suite

SPEC = {
    "name": "cmp", "solvers": ["exact", "daqp", "proxqp-native"], "t_max": 0.3,
    "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.05}],
    "noise": [{"name": "none", "velocity_limit": 0.3}], "seeds": [0],
}


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    """One run of SPEC (with its report: compare.html links to it)."""
    root = tmp_path_factory.mktemp("cmp") / "a"
    assert run_suite(parse_suite(SPEC), root, progress=False, jobs=1).failed == 0
    return root


def _copy(base: Path, to: Path) -> Path:
    shutil.copytree(base, to)
    return to


def _scale(folder: Path, solver: str, column: str, factor: float) -> float:
    """Multiply ``column`` of ``solver``'s record in ``folder`` by ``factor``; its new value."""
    for p in (folder / "records" / "runs").glob("*.json"):
        rec = json.loads(p.read_text())
        if rec["solver"] == solver:
            rec[column] = rec[column] * factor
            p.write_text(json.dumps(rec))
            return rec[column]
    raise AssertionError(f"no {solver} record")


def _add(folder: Path, solver: str, column: str, count: int) -> None:
    """Add ``count`` to the count ``column`` of ``solver``'s record in ``folder``."""
    for p in (folder / "records" / "runs").glob("*.json"):
        rec = json.loads(p.read_text())
        if rec["solver"] == solver:
            rec[column] = rec[column] + count
            p.write_text(json.dumps(rec))


def _set_speed(folder: Path, speed_s: float, spreads: tuple[float, ...]) -> None:
    """meta.json's machine speed figure: ``speed_s`` [s], measurements ``speed_s·(1+x)``."""
    meta = json.loads((folder / "meta.json").read_text())
    ms = [{"speed_s": speed_s * (1 + x), "at": "start"} for x in spreads]
    spread = max(spreads) - min(spreads)
    meta["machine_speed"] = {"speed_s": speed_s, "spread": spread, "measurements": ms,
                             "single": int(len(ms) == 1),
                             "stable": len(ms) >= 2 and spread <= 0.05}
    (folder / "meta.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("factor, changed", [
    (1 + 5e-10, False),  # just inside the float tolerance (1e-9 relative)
    (1 + 2e-9, True),  # just outside it
    (1 + 1e-3, True),  # a result changed by 0.1 %
])
def test_a_float_result_is_reported_beyond_its_tolerance_only(base, tmp_path, factor, changed):
    b = _copy(base, tmp_path / "b")
    _scale(b, "daqp", "k_opt_mean", factor)
    cells = compare(base, b).changed
    assert cells[["solver", "column"]].values.tolist() == (
        [["daqp", "k_opt_mean"]] if changed else [])
    assert main(["compare", str(base), str(b), "--out", str(tmp_path / "o")]) == int(changed)


def test_proxqp_is_compared_to_its_stated_tolerance_and_said_so(base, tmp_path, capsys):
    """A 1 % change of ProxQP's position error and one failed step more compare as unchanged
    (exit 0), and the output names proxqp-native as compared loosely, to 5 %; a 0.1 % change
    of daqp's mean k ratio is a change, and so are a 20 % change of ProxQP's and two failed
    steps more."""
    b = _copy(base, tmp_path / "b")
    _scale(b, "proxqp-native", "pos_err_max_m", 1.01)
    _add(b, "proxqp-native", "failures", 1)
    assert main(["compare", str(base), str(b), "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"compared loosely, not bit-reproducible .*: proxqp-native to 0\.05 "
                     r"relative \(1e-08 absolute, counts ±1\)", out)
    assert "daqp to" not in out and "exact to" not in out
    assert "proxqp-native to 0.05 relative" in (tmp_path / "o" / "compare.html").read_text()
    _scale(b, "daqp", "k_opt_mean", 1 + 1e-3)
    _scale(b, "proxqp-native", "k_opt_mean", 1.2)
    _add(b, "proxqp-native", "failures", 1)
    changed = compare(base, b).changed
    assert sorted(changed[["solver", "column"]].values.tolist()) == [
        ["daqp", "k_opt_mean"], ["proxqp-native", "failures"], ["proxqp-native", "k_opt_mean"]]


def test_timings_are_normalized_only_by_two_stable_figures(base, tmp_path):
    """B's figure is twice A's and so are B's daqp timings: both stable, the normalized ratio
    is 1 and nothing is flagged; B's figure spread 12 % over its measurements: the raw
    ratio 2 is judged (flagged) and a note says why."""
    a, b = _copy(base, tmp_path / "a"), _copy(base, tmp_path / "b")
    _set_speed(a, 1e-5, (0.0, 0.01))
    _set_speed(b, 2e-5, (0.0, 0.02))
    _scale(b, "daqp", "solve_time_median_s", 2.0)
    cmp = compare(a, b)
    cell = cmp.cells[(cmp.cells["solver"] == "daqp")
                     & (cmp.cells["column"] == "solve_time_median_s")].iloc[0]
    assert cmp.normalized and cell["ratio"] == pytest.approx(2.0, rel=1e-12)
    assert cell["ratio_normalized"] == pytest.approx(1.0, rel=1e-12) and not cell["flagged"]
    assert not any("not normalized" in n for n in cmp.notes)
    _set_speed(b, 2e-5, (0.0, 0.12))
    cmp = compare(a, b)
    cell = cmp.cells[(cmp.cells["solver"] == "daqp")
                     & (cmp.cells["column"] == "solve_time_median_s")].iloc[0]
    assert not cmp.normalized and cell["ratio_normalized"] != cell["ratio_normalized"]  # NaN
    assert cell["flagged"]
    (note,) = [n for n in cmp.notes if "not normalized" in n]
    assert "B: its 2 measurements confirm the figure to 12.0 % only" in note
    assert "A:" not in note
    _set_speed(b, 2e-5, (0.0,))  # one measurement (an interrupted run): no spread, not used
    note = next(n for n in compare(a, b).notes if "not normalized" in n)
    assert "B: 1 of its runs measured the figure once only" in note


def test_the_terminal_table_cuts_no_cell(base, tmp_path):
    """With the position tolerance set to 0 every run's task_reason changes to a long text:
    each changed cell's full A and B value, case and column stand in the terminal output."""
    b = _copy(base, tmp_path / "b")
    meta = json.loads((b / "meta.json").read_text())
    meta["suites"]["cmp"]["task"]["position"] = 0.0
    (b / "meta.json").write_text(json.dumps(meta))
    cmp = compare(base, b)
    text = render_text(cmp)
    assert len(cmp.changed) >= 3
    for _, row in cmp.changed.iterrows():
        line = next(ln for ln in text.splitlines()
                    if ln.startswith(row["solver"] + " ") and row["column"] in ln)
        assert row["case"] in line
        for v in (row["a"], row["b"]):
            if isinstance(v, str | bool):  # (a missing text is NaN: an empty cell)
                assert str(v) in line, (v, line)
    assert any(len(str(v)) > 30 for v in cmp.changed["b"])  # cells wider than any old width


def test_compare_html_uses_the_base_template_and_links_only_what_exists(base, tmp_path):
    """compare.html has the report's head once (as base.html renders it), no script of the
    report (none is beside it), and every link resolves: an anchor to an id on the page, or
    a file (A's report, compare.csv); B without a report gets no link."""
    b = _copy(base, tmp_path / "b")
    (b / "index.html").unlink()
    _scale(b, "daqp", "pos_err_max_m", 2.0)
    out = tmp_path / "out"
    assert main(["compare", str(base), str(b), "--out", str(out)]) == 1
    html = (out / "compare.html").read_text()
    assert html.count("<head>") == 1 and html.count('name="generator" content="toknet-bench"') == 1
    assert '<link rel="stylesheet" href="report.css">' in html and "<script" not in html
    ids = set(re.findall(r'id="([^"]+)"', html))
    hrefs = re.findall(r'href="([^"]+)"', html)
    assert "#changed" in hrefs and "compare.csv" in hrefs
    for href in hrefs:
        if href.startswith("#"):
            assert href[1:] in ids, href
        elif not href.startswith("data:"):
            assert (out / href).is_file(), href
    assert any(h.endswith("a/index.html") for h in hrefs)
    assert not any(h.endswith("b/index.html") for h in hrefs)


def test_a_text_is_unchanged_but_for_its_numbers_within_the_tolerance():
    """A reason's figure 9.02e-06 → 9.03e-06 (1.1e-3 relative): unchanged at 1e-2, changed
    at the strict 1e-9; another word, or another count of numbers, is always a change; a
    count 39 → 38 within ±1, not 39 → 37, and exactly at the strict tolerance."""
    from toknet_bench.report.compare import Tolerance, same

    loose = Tolerance(1e-2, 1e-8, 1.0)
    a = "duality_gap 9.02e-06 > tol 1e-06"
    assert same("reason", a, "duality_gap 9.03e-06 > tol 1e-06", loose)
    assert not same("reason", a, "duality_gap 9.03e-06 > tol 1e-06")
    assert not same("reason", a, "duality_gap 9.2e-06 > tol 1e-06", loose)  # 2 %
    assert not same("reason", a, "primal_residual 9.02e-06 > tol 1e-06", loose)
    assert not same("reason", a, "duality_gap 9.02e-06 > tol 1e-06 1", loose)
    assert same("reason", a, a) and not same("reason", a, "")
    assert same("failures", 39, 38, loose) and not same("failures", 39, 37, loose)
    assert not same("failures", 39, 38) and same("failures", 39, 39.0)
