"""Provenance (issue 26): run ids that cover each solver's settings, versions per run,
``--resume`` after an edited profile or an upgraded solver, ``toknet-bench compare``.

Expected values are written out here (which solver's runs, how many) or read from the
installed packages' own metadata, never from the code under test."""

from __future__ import annotations

import json
import shutil
from importlib import metadata
from pathlib import Path

import pytest

from toknet_bench.cli import main
from toknet_bench.results.store import ResultsStore
from toknet_bench.run.execution import RunTask
from toknet_bench.run.runner import plan_tasks, run_suite
from toknet_bench.suite.load import parse_suite

SPEC = {
    "name": "prov", "solvers": ["exact", "daqp", "osqp-native"], "t_max": 0.05,
    "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.05}],
    "noise": [{"name": "none", "velocity_limit": 0.3}], "seeds": [0, 1],
}
PROFILE = 'name = "mine"\ntolerance = 1e-6\nmap_tolerance = false\ntime_limit_s = 1.0\n'
#: The edit of the issue: OSQP to 1e-9 (its defaults are eps_abs = eps_rel = 1e-3).
EDIT = "\n[solvers.osqp]\neps_abs = 1e-9\neps_rel = 0.0\n"


def _suite(profile: Path, **extra):
    return parse_suite({**SPEC, **extra}, profile=str(profile))


def _mtimes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (folder / "records" / "runs").glob("*.json")}


def _solver_of(folder: Path) -> dict[str, str]:
    return {p.name: json.loads(p.read_text())["solver"]
            for p in (folder / "records" / "runs").glob("*.json")}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """A: the suite under profile ``mine``; B: A's folder resumed after the edit."""
    root = tmp_path_factory.mktemp("prov")
    profile = root / "mine.toml"
    profile.write_text(PROFILE)
    a, b = root / "a", root / "b"
    assert run_suite(_suite(profile), a, progress=False, report=False).failed == 0
    shutil.copytree(a, b)
    before = _mtimes(b)
    profile.write_text(PROFILE + EDIT)
    edited = _suite(profile)
    tasks, skipped = plan_tasks(edited, ResultsStore(b), resume=True)
    summary = run_suite(edited, b, resume=True, progress=False, report=False, overwrite=True)
    return {"a": a, "b": b, "root": root, "before": before, "tasks": tasks,
            "skipped": skipped, "summary": summary, "edited": edited}


def test_edited_profile_reruns_exactly_the_affected_solvers_runs(folders):
    """The [solvers.osqp] edit reruns the two osqp-native runs (osqp-native takes its twin's
    section), keeps exact's and daqp's four, and the old osqp-native records are replaced."""
    assert folders["skipped"] == 4
    assert sorted(t.config.solver for t in folders["tasks"] if isinstance(t, RunTask)) == [
        "osqp-native", "osqp-native"]
    assert folders["summary"].done == 2
    b, before = folders["b"], folders["before"]
    after, solvers = _mtimes(b), _solver_of(b)
    assert len(after) == 6  # the two stale osqp-native records were pruned
    kept = {n for n in after if n in before and after[n] == before[n]}
    assert sorted(solvers[n] for n in kept) == ["daqp", "daqp", "exact", "exact"]
    assert sorted(solvers[n] for n in set(after) - kept) == ["osqp-native", "osqp-native"]


def test_each_run_records_the_version_of_the_package_that_solved_it(folders):
    want = {"osqp-native": f"osqp {metadata.version('osqp')}",
            "daqp": f"daqp {metadata.version('daqp')}",
            "exact": f"toknet-bench {metadata.version('toknet-bench')}"}
    for p in (folders["b"] / "records" / "runs").glob("*.json"):
        rec = json.loads(p.read_text())
        assert rec["solver_version"] == want[rec["solver"]]
        assert rec["numpy_version"] == metadata.version("numpy")
        assert rec["pinocchio_version"] == metadata.version("pin")
        assert rec["toknet_bench_version"] == metadata.version("toknet-bench")
    meta = json.loads((folders["b"] / "meta.json").read_text())
    assert meta["run_versions"]["solver_version"] == {k: [v] for k, v in want.items()}
    assert meta["run_versions"]["mixed"] == []
    speed = meta["machine_speed"]
    assert 0 < speed["daqp_solve_s"] < 0.1 and 0 < speed["python_loop_s"] < 10


def test_resume_reruns_a_run_made_with_another_solver_version(folders, tmp_path):
    """A record that names another osqp version is run again; the others are skipped."""
    c = tmp_path / "c"
    shutil.copytree(folders["b"], c)
    path = next(p for p, s in _solver_of(c).items() if s == "osqp-native")
    rec_path = c / "records" / "runs" / path
    rec = json.loads(rec_path.read_text())
    rec["solver_version"] = "osqp 0.0.1"
    rec_path.write_text(json.dumps(rec))
    tasks, skipped = plan_tasks(folders["edited"], ResultsStore(c), resume=True)
    assert [t.config.run_id for t in tasks] == [rec["run_id"]] and skipped == 5


def test_compare_of_a_folder_with_itself_flags_nothing(folders, tmp_path, capsys):
    assert main(["compare", str(folders["a"]), str(folders["a"]), "--out",
                 str(tmp_path / "cmp")]) == 0
    out = capsys.readouterr().out
    assert "result columns changed: 0 cells" in out
    text = (tmp_path / "cmp" / "compare.csv").read_text()
    rows = [ln for ln in text.splitlines()[1:] if ln.strip()]
    assert rows and all(",True" not in ln for ln in rows)  # timing rows, none flagged


def test_compare_flags_exactly_the_solver_whose_settings_changed(folders, tmp_path, capsys):
    from toknet_bench.report.compare import compare

    cmp = compare(folders["a"], folders["b"])
    changed = cmp.changed
    assert set(changed["solver"]) == {"osqp-native"}
    assert sorted(set(changed["case"])) == ["paper-arm/c/none/state/0", "paper-arm/c/none/state/1"]
    assert not cmp.only["A"] and not cmp.only["B"]  # matched on keys, not on run_id
    assert main(["compare", str(folders["a"]), str(folders["b"]), "--out",
                 str(tmp_path / "cmp")]) == 1
    html = (tmp_path / "cmp" / "compare.html").read_text()
    assert "osqp-native" in html and (tmp_path / "cmp" / "report.css").is_file()


def test_compare_of_two_suites_or_an_unreadable_folder_is_one_line_and_exit_2(
        folders, tmp_path, capsys):
    other = tmp_path / "other"
    spec = {**SPEC, "name": "other", "solvers": ["exact"], "seeds": [0]}
    run_suite(parse_suite(spec), other, progress=False, report=False)
    assert main(["compare", str(folders["a"]), str(other), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "prov" in err[0] and "other" in err[0]
    assert main(["compare", str(folders["a"]), str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nowhere" in err[0]
    broken = tmp_path / "broken"
    shutil.copytree(folders["a"], broken)
    next((broken / "records" / "runs").glob("*.json")).write_text("{not json")
    assert main(["compare", str(folders["a"]), str(broken), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "broken" in err[0]


def test_timings_are_flagged_outside_their_own_scatter_only():
    """Hand-made ratios: osqp 3x slower on every row is flagged on every row; daqp's rows
    within +-10 % of 1 are not; a row's ratio is judged after division by the machine ratio."""
    import pandas as pd

    from toknet_bench.report.compare import _judged_timings

    rows = [{"table": "runs", "solver": s, "column": "solve_time_median_s", "kind": "timing",
             "ratio": r * 2.0, "ratio_normalized": r, "flagged": None}
            for s, rs in (("osqp", (3.0, 3.1, 2.9, 3.05)), ("daqp", (1.1, 0.9, 1.0, 0.95)))
            for r in rs]
    cells = _judged_timings(pd.DataFrame(rows))
    assert cells.groupby("solver")["flagged"].sum().to_dict() == {"daqp": 0, "osqp": 4}


def test_snapshot_tables_record_versions_and_rerun_on_another(tmp_path):
    """A snapshot table carries its solver's version on every row; --resume reruns the table
    whose rows name another version, and only that one."""
    import pandas as pd

    from toknet_bench.run.execution import SnapshotTask

    spec = {**SPEC, "solvers": ["exact", "daqp"], "seeds": [0],
            "snapshots": {"solvers": ["daqp", "osqp-native"], "random_instances": 2}}
    suite = parse_suite(spec)
    run_suite(suite, tmp_path, progress=False, report=False)
    snaps = pd.read_csv(tmp_path / "snapshots.csv")
    assert set(zip(snaps.solver, snaps.solver_version, strict=True)) == {
        ("daqp", f"daqp {metadata.version('daqp')}"),
        ("osqp-native", f"osqp {metadata.version('osqp')}")}
    path = ResultsStore(tmp_path).snapshot_path("prov", "osqp-native")
    table = pd.read_parquet(path).assign(solver_version="osqp 0.0.1")
    table.to_parquet(path, index=False)
    tasks, skipped = plan_tasks(suite, ResultsStore(tmp_path), resume=True)
    assert [t.solver for t in tasks if isinstance(t, SnapshotTask)] == ["osqp-native"]
    assert not [t for t in tasks if isinstance(t, RunTask)] and skipped == 3


def test_compare_judges_the_task_as_runs_csv_does(tmp_path):
    """A completed exact run, and the same folder with its suite's position tolerance set to 0
    in meta.json: the run now fails the task (its position error is > 0), so compare flags
    its ``meets_task`` and ``task_reason`` and nothing else."""
    from toknet_bench.report.compare import compare

    a, b = tmp_path / "a", tmp_path / "b"
    spec = {**SPEC, "solvers": ["exact"], "seeds": [0], "t_max": 0.3}
    assert run_suite(parse_suite(spec), a, progress=False, report=False).failed == 0
    shutil.copytree(a, b)
    meta = json.loads((b / "meta.json").read_text())
    meta["suites"]["prov"]["task"]["position"] = 0.0
    (b / "meta.json").write_text(json.dumps(meta))
    assert compare(a, a).changed.empty
    changed = compare(a, b).changed
    assert sorted(changed["column"]) == ["meets_task", "task_reason"]
    assert changed.loc[changed["column"] == "meets_task", "a"].astype(str).tolist() == ["True"]


def test_definition_changes_name_each_edit():
    """Three edits of SPEC (t_max, the path renamed, a solver dropped) read as five changes,
    in the definition's order; the same suite, and its JSON round trip, as none."""
    from toknet_bench.results.provenance import definition_changes, suite_definition

    a = suite_definition(parse_suite(SPEC))
    assert definition_changes(a, json.loads(json.dumps(a))) == []
    b = suite_definition(parse_suite({**SPEC, "solvers": ["exact", "daqp"], "t_max": 0.06,
                                      "paths": [{**SPEC["paths"][0], "name": "d"}]}))
    assert definition_changes(a, b) == [
        "settings.t_max 0.05 → 0.06", "paths.c removed", "paths.d added",
        "solvers osqp-native removed", "snapshots.solvers osqp-native removed"]


def test_speed_figure_is_the_fastest_measurement_confirmed_within_5_percent():
    """Hand-made measurements [s] of runs 1 and 2: the figure is the fastest one's; a run's
    second fastest measurement must confirm its fastest, and the runs' figures each other,
    within 5 %; a slow spell that slowed one measurement twofold is passed over."""
    from toknet_bench.results.provenance import speed_figure

    def m(s: float, run: int, share: float = 1.0) -> dict:
        return {"speed_s": s, "daqp_solve_s": s / 3, "python_loop_s": 3 * s,
                "cpu_share": share, "run": run}

    fig = speed_figure([m(2.06e-5, 1, 0.5), m(2.0e-5, 1)])
    assert (fig["speed_s"], fig["daqp_solve_s"], fig["cpu_share"]) == (2.0e-5, 2.0e-5 / 3, 0.5)
    assert fig["spread"] == pytest.approx(0.03, rel=1e-12) and fig["stable"]
    spell = speed_figure([m(2.0e-5, 1), m(4.0e-5, 1), m(2.05e-5, 1)])
    assert spell["spread"] == pytest.approx(0.025, rel=1e-12) and spell["stable"]
    assert not speed_figure([m(2.0e-5, 1), m(2.2e-5, 1)])["stable"]  # 10 % apart
    two = speed_figure([m(2.0e-5, 1), m(2.02e-5, 1), m(2.2e-5, 2), m(2.21e-5, 2)])
    assert two["spread"] == pytest.approx(0.1, rel=1e-12) and not two["stable"]
    cut = speed_figure([m(2.0e-5, 1), m(2.01e-5, 1), m(2.0e-5, 2)])  # run 2 interrupted
    assert cut["single"] == 1 and not cut["stable"]
    one = speed_figure([m(2.0e-5, 1)])
    assert one["spread"] == 0.0 and one["single"] == 1 and not one["stable"]


def _measured(folder: Path) -> list[tuple[int, str]]:
    """(run, at) of meta.json's speed measurements, an end's retries as one."""
    speed = json.loads((folder / "meta.json").read_text())["machine_speed"]
    assert speed["speed_s"] == min(x["speed_s"] for x in speed["measurements"])
    pairs = [(x["run"], x["at"]) for x in speed["measurements"]]
    assert all(pairs.count(p) <= 3 for p in pairs)  # an end: at most 2 retries
    return list(dict.fromkeys(pairs))


def test_a_run_measures_the_speed_at_its_start_and_end_and_keeps_those_of_kept_results(
        tmp_path):
    """A fresh run: its start and end; --resume with one run to redo keeps them and adds its
    own; a run that redoes every result starts again from its own."""
    suite = parse_suite({**SPEC, "solvers": ["exact"], "seeds": [0, 1]})
    run_suite(suite, tmp_path, progress=False, report=False)
    assert _measured(tmp_path) == [(1, "start"), (1, "end")]
    run_suite(suite, tmp_path, progress=False, report=False, resume=True)  # nothing to do
    assert _measured(tmp_path) == [(1, "start"), (1, "end")]
    next((tmp_path / "records" / "runs").glob("*.json")).unlink()
    run_suite(suite, tmp_path, progress=False, report=False, resume=True)
    assert _measured(tmp_path) == [(1, "start"), (1, "end"), (2, "start"), (2, "end")]
    run_suite(suite, tmp_path, progress=False, report=False)
    assert _measured(tmp_path) == [(1, "start"), (1, "end")]


@pytest.mark.parametrize("figures, stable", [
    ((25e-6, 54e-6, 25.5e-6), True),  # a slow spell at the end: measured again, passed over
    ((25e-6, 54e-6, 54e-6, 54e-6), False),  # the machine slower at the end: 2 retries, no more
    ((25e-6, 25.2e-6), True),  # start and end agree: no retry
])
def test_a_disagreeing_end_is_measured_again_twice_at_most(tmp_path, monkeypatch, figures,
                                                           stable):
    """The measurements a run takes, scripted: the run's end is measured again while its
    measurements do not confirm each other, at most twice more; all are kept."""
    import toknet_bench.run.runner as runner

    todo = list(figures)
    monkeypatch.setattr(runner, "measure_speed", lambda: {"speed_s": todo.pop(0)})
    run_suite(parse_suite({**SPEC, "solvers": ["exact"], "seeds": [0]}), tmp_path,
              progress=False, report=False)
    speed = json.loads((tmp_path / "meta.json").read_text())["machine_speed"]
    assert [x["speed_s"] for x in speed["measurements"]] == list(figures) and not todo
    assert [x["at"] for x in speed["measurements"]] == ["start"] + ["end"] * (len(figures) - 1)
    assert speed["stable"] is stable and speed["speed_s"] == 25e-6
