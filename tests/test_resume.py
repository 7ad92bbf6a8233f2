"""Resume and the results folder (issue 16): what ``--resume`` skips and what it runs again,
what an interrupted run leaves behind, partial folders; the store's records, tables and meta;
the aggregates over runs.csv. Expected values are written out here (file names, counts, hand-made
tables), never read back from the code under test."""

from __future__ import annotations

import io
import json
import math
import os
import platform
import re
import signal
import subprocess
import sys
from datetime import datetime
from importlib import metadata
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import (
    DOC_COLUMNS,
    RUN_COLUMNS,
    SNAPSHOT_COLUMNS,
    TIMING_COLUMNS,
    TraceColumns,
)
from toknet_bench.errors import ToknetError
from toknet_bench.results import store as results_mod
from toknet_bench.results.stats import (
    dominant,
    error_identity,
    faster_than_exact,
    lambda_error_bound,
)
from toknet_bench.results.store import ResultsStore, atomic_write_bytes, collect_meta, parquet_bytes
from toknet_bench.run.execution import RunTask, SnapshotTask
from toknet_bench.run.runner import (
    RunSummary,
    _Progress,
    _save,
    check_results_folder,
    check_timeout,
    plan_tasks,
    run_suite,
    select,
)
from toknet_bench.suite.load import parse_suite

SPEC = {
    "name": "resume", "solvers": ["exact", "daqp"], "t_max": 0.02,
    "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.05}],
    "noise": [{"name": "none", "velocity_limit": 0.3}], "seeds": [0, 1],
}
SNAP = {"solvers": ["daqp"], "random_instances": 2}
#: The packages whose versions meta.json records (docs/design.md §7).
PACKAGES = ("toknet-bench", "numpy", "scipy", "pandas", "pyarrow", "pin", "example-robot-data",
            "qpsolvers", "osqp", "clarabel", "proxsuite", "cvxpy", "daqp", "highspy", "piqp",
            "scs", "quadprog", "numba", "jinja2", "dask", "distributed")


def _suite(**extra):
    return parse_suite({**SPEC, **extra})


def _record(run_id: str, **extra) -> dict:
    return {"run_id": run_id, "suite": "resume", "robot": "paper-arm", "path": "c",
            "noise": "none", "channel": "state", "seed": 0, "solver": "exact",
            "profile": "default", "status": "completed", **extra}


def _files(folder: Path) -> dict[str, int]:
    """Every record and trace file → its modification time [ns]."""
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns
            for sub in ("records", "traces") for p in (folder / sub).rglob("*") if p.is_file()}


# -- what --resume skips and re-runs ------------------------------------------------------------


def test_without_resume_every_task_is_planned_even_when_done(tmp_path):
    suite = _suite(snapshots=SNAP)
    store = ResultsStore(tmp_path)
    for cfg in suite.runs:
        store.save_run(_record(cfg.run_id), b"trace")
    store.save_snapshots("resume", "daqp", b"table")
    tasks, skipped = plan_tasks(suite, store, resume=False)
    assert skipped == 0
    assert len(tasks) == 5 and isinstance(tasks[0], SnapshotTask)  # snapshot tasks first
    assert tasks[0].solver == "daqp" and len(tasks[0].instances) == 2
    assert [t.config.run_id for t in tasks[1:]] == [r.run_id for r in suite.runs]
    assert all(isinstance(t, RunTask) for t in tasks[1:])


def test_resume_skips_complete_records_and_reruns_partial_ones(tmp_path):
    """A run is done when its record is on disk: a trace without its record (a run killed
    between the two writes) and an atomic write's temporary file are run again."""
    suite = _suite(snapshots=SNAP)
    ids = [r.run_id for r in suite.runs]
    store = ResultsStore(tmp_path)
    store.save_run(_record(ids[0]), b"trace")
    store.save_run(_record(ids[2], status="failed"), None)  # a failed run is a result too
    (tmp_path / "traces" / f"{ids[1]}.parquet").write_bytes(b"orphan trace")
    (tmp_path / "records" / "runs" / f".{ids[3]}.json.abc.tmp").write_text("{")
    tasks, skipped = plan_tasks(suite, store, resume=True)
    assert skipped == 2
    assert [t.config.run_id for t in tasks if isinstance(t, RunTask)] == [ids[1], ids[3]]
    assert [t.solver for t in tasks if isinstance(t, SnapshotTask)] == ["daqp"]
    store.save_snapshots("resume", "daqp", b"table")
    tasks, skipped = plan_tasks(suite, store, resume=True)
    assert skipped == 3 and len(tasks) == 2
    assert not any(isinstance(t, SnapshotTask) for t in tasks)
    # with --solvers, only that solver's tasks are planned (and skipped)
    daqp = [r.run_id for r in suite.runs if r.solver == "daqp"]
    assert daqp == [ids[1], ids[3]]
    tasks, skipped = plan_tasks(suite, store, resume=True, solvers=["exact"])
    assert (tasks, skipped) == ([], 2)
    tasks, skipped = plan_tasks(suite, store, resume=True, solvers=["daqp"])
    assert [t.config.run_id for t in tasks] == daqp and skipped == 1


def test_select_and_its_errors():
    suite = _suite(snapshots=SNAP)
    runs, snaps = select(suite)
    assert runs == suite.runs and snaps == ("daqp",)
    runs, snaps = select(suite, ["exact"])
    assert [r.solver for r in runs] == ["exact", "exact"] and snaps == ()
    runs, snaps = select(suite, ["daqp"])
    assert [r.solver for r in runs] == ["daqp", "daqp"] and snaps == ("daqp",)
    with pytest.raises(ToknetError, match=r"^unknown solver 'nope'; known solvers: .*exact"):
        select(suite, ["nope"])
    with pytest.raises(ToknetError, match=r"^--solvers osqp,piqp selects no task of suite "
                                          r"'resume' \(its solvers: exact, daqp\)$"):
        select(suite, ["osqp", "piqp"])
    assert select(_suite(), ["daqp"])[1] == ()  # no snapshot set: no snapshot task


def test_timeout_and_folder_checks(tmp_path):
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(ToknetError, match="^timeout must be > 0 s, got"):
            check_timeout(bad)
    check_timeout(1e-3)
    afile = tmp_path / "file"
    afile.write_text("x")
    with pytest.raises(ToknetError, match="is an existing file, not a folder"):
        check_results_folder(afile)
    under = f"^cannot create the results folder .*: {re.escape(str(afile))} is a file$"
    with pytest.raises(ToknetError, match=under):
        check_results_folder(afile / "a" / "b")
    assert check_results_folder(str(tmp_path / "new" / "deeper")) == tmp_path / "new" / "deeper"
    assert check_results_folder(tmp_path) == tmp_path
    assert check_results_folder("/") == Path("/")  # a folder without parents
    # run_suite refuses bad arguments before it writes anything
    out = tmp_path / "out"
    with pytest.raises(ToknetError, match=r"^unknown executor 'mpi'; known: local, dask$"):
        run_suite(_suite(), out, executor="mpi", report=False, progress=False)
    with pytest.raises(ToknetError, match="^timeout must be > 0 s"):
        run_suite(_suite(), out, timeout_s=0.0, report=False, progress=False)
    with pytest.raises(ToknetError, match="selects no task"):
        run_suite(_suite(), out, solvers=["osqp"], report=False, progress=False)
    assert not out.exists()
    with pytest.raises(ToknetError, match="^cannot create the results folder /proc/toknet/x: "):
        run_suite(_suite(), "/proc/toknet/x", report=False, progress=False)  # mkdir fails


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A suite of 4 short runs and one snapshot task, run once into a folder."""
    out = tmp_path_factory.mktemp("finished")
    suite = _suite(snapshots=SNAP)
    executed: list[str] = []
    def record(task, outcome):
        assert outcome[0]["status"] in ("t_max_reached", "completed") and outcome[1]
        executed.append(task.key)

    summary = run_suite(suite, out, report=False, progress=False, on_result=record)
    return suite, out, summary, executed


def test_a_finished_folder(finished):
    suite, out, summary, executed = finished
    ids = [r.run_id for r in suite.runs]
    assert executed == ["snapshots:resume:daqp", *ids]
    assert (summary.total, summary.skipped, summary.done, summary.failed) == (5, 0, 5, 0)
    assert summary.out == out and summary.report is None and summary.failures == []
    assert len(summary.overheads_s) == 4 and all(s > 0 for s in summary.overheads_s)
    assert 0 < summary.wall_s < 600
    assert sorted(p.stem for p in (out / "records" / "runs").glob("*.json")) == sorted(ids)
    assert sorted(p.stem for p in (out / "traces").glob("*.parquet")) == sorted(ids)
    runs = pd.read_csv(out / "runs.csv")
    # sorted by the keys: seed before solver ("daqp" < "exact")
    assert list(zip(runs.seed, runs.solver, strict=True)) == [
        (0, "daqp"), (0, "exact"), (1, "daqp"), (1, "exact")]
    assert (runs.status == "t_max_reached").all() and (runs.steps == 20).all()
    snaps = pd.read_csv(out / "snapshots.csv")
    assert len(snaps) == 2 and (snaps.solver == "daqp").all()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["suites"]["resume"]["order"]["solvers"] == ["exact", "daqp"]
    assert not list(out.rglob("*.tmp"))


def test_resume_runs_only_what_is_missing(finished, tmp_path):
    """Copy the finished folder, take away one run's record (killed before it was written) and
    the snapshot table: --resume runs exactly those two tasks and touches no other file."""
    suite, src, _, _ = finished
    out = tmp_path / "copy"
    subprocess.run(["cp", "-a", str(src), str(out)], check=True)
    victim = suite.runs[2].run_id
    (out / "records" / "runs" / f"{victim}.json").unlink()
    (out / "records" / "snapshots" / "resume__daqp.parquet").unlink()
    (out / "runs.csv").unlink()  # rebuilt from the records
    before = _files(out)
    executed: list[str] = []
    handler = signal.getsignal(signal.SIGTERM)
    summary = run_suite(suite, out, resume=True, report=False, progress=False,
                        on_result=lambda task, outcome: executed.append(task.key))
    assert signal.getsignal(signal.SIGTERM) is handler  # restored
    assert executed == ["snapshots:resume:daqp", victim]
    assert (summary.total, summary.skipped, summary.done) == (5, 3, 2)
    after = _files(out)
    changed = {f for f in after if before.get(f) != after[f]}
    assert changed == {f"records/runs/{victim}.json", f"traces/{victim}.parquet",
                       "records/snapshots/resume__daqp.parquet"}
    a, b = (pd.read_csv(f / "runs.csv") for f in (out, src))
    timing = [c for c in TIMING_COLUMNS if c in a.columns]
    a, b = a.drop(columns=timing), b.drop(columns=timing)
    pd.testing.assert_frame_equal(a, b)


def test_an_interrupted_run_keeps_what_was_written_and_resumes(tmp_path):
    """SIGTERM (like Ctrl-C) after the first result: that result is on disk and in runs.csv
    (the tables are rebuilt on the way out); --resume then runs only the rest."""
    suite = _suite(solvers=["exact"])
    seen: list[str] = []

    def stop(task, outcome):
        seen.append(task.key)
        os.kill(os.getpid(), signal.SIGTERM)  # the runner's handler turns it into Ctrl-C

    handler = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt):
        run_suite(suite, tmp_path, report=False, progress=False, on_result=stop)
    assert signal.getsignal(signal.SIGTERM) is handler
    first = suite.runs[0].run_id
    assert seen == [first]
    assert [p.stem for p in (tmp_path / "records" / "runs").glob("*.json")] == [first]
    assert pd.read_csv(tmp_path / "runs.csv").run_id.tolist() == [first]
    executed: list[str] = []
    summary = run_suite(suite, tmp_path, resume=True, report=False, progress=False,
                        on_result=lambda task, outcome: executed.append(task.key))
    assert executed == [suite.runs[1].run_id] and summary.skipped == 1
    assert len(pd.read_csv(tmp_path / "runs.csv")) == 2
    # without --resume (the default) everything runs again, and the report is built
    executed.clear()
    summary = run_suite(suite, tmp_path, progress=False,
                        on_result=lambda task, outcome: executed.append(task.key))
    assert executed == [r.run_id for r in suite.runs] and summary.skipped == 0
    assert summary.report == tmp_path / "index.html" and summary.report.is_file()


def test_a_failed_snapshot_task_writes_failed_rows(tmp_path):
    suite = _suite(snapshots=SNAP)
    store = ResultsStore(tmp_path)
    (task,) = [t for t in plan_tasks(suite, store, False)[0] if isinstance(t, SnapshotTask)]
    _save(store, task, ({"status": "failed", "reason": "killed by SIGSEGV"}, None))
    table = store.snapshot_records()
    assert len(table) == 2 and list(table.columns) == list(SNAPSHOT_COLUMNS)
    assert (table.reason == "killed by SIGSEGV").all() and not table.success.any()
    assert (table.failure_cause == "error").all()
    _save(store, task, ({"status": "completed"}, parquet_bytes(table.iloc[:1])))
    assert len(store.snapshot_records()) == 1  # a real table replaces it
    _save(store, task, ({"status": "failed"}, None))  # no reason given
    assert (store.snapshot_records().reason == "failed").all()


# -- the summary and the progress lines ---------------------------------------------------------


def test_run_summary_counts_and_overhead():
    suite = _suite(snapshots=SNAP)
    runs = [RunTask(c) for c in suite.runs]
    s = RunSummary(Path("x"))
    assert math.isnan(s.overhead_median_s)
    s.add(runs[0], {"status": "completed", "wall_s": 0.25}, 1.0)
    s.add(runs[1], {"status": "failed", "reason": "boom", "wall_s": math.nan}, 2.0)
    s.add(runs[2], {"status": "t_max_reached", "wall_s": 1}, 3.0)  # not a float: not counted
    s.add(SnapshotTask(suite, "daqp", ()), {"status": "completed", "wall_s": 0.5}, 4.0)
    s.add(runs[3], {"status": "failed"}, 5.0)  # no reason given
    assert (s.done, s.failed) == (5, 2)
    assert s.failures == [f"{runs[1].label}: boom", f"{runs[3].label}: "]
    assert s.overheads_s == [0.75]
    s.overheads_s = [5.0, 1.0, 4.0, 2.0, 3.0]
    assert s.overhead_median_s == 3.0


def test_progress_lines_without_a_terminal(capsys, monkeypatch):
    from tqdm import tqdm

    monkeypatch.setattr(tqdm, "monitor_interval", 0)  # no monitor thread in a forking process
    bar = _Progress(3, None)  # stderr is captured: no terminal, plain lines
    assert bar.bar is None
    bar.update("arm/c/none/daqp", "completed", 1.26)
    bar.update("arm/c/none/exact", "failed", 0.04)
    bar.close()
    assert capsys.readouterr().err == ("[1/3] arm/c/none/daqp: completed (1.3 s)\n"
                                       "[2/3] arm/c/none/exact: failed (0.0 s)\n")
    assert (bar.count, bar.failed) == (2, 1)
    quiet = _Progress(3, False)
    quiet.update("a", "completed", 1.0)
    assert capsys.readouterr().err == "" and quiet.count == 1
    assert _Progress(0, True).bar is None  # nothing to do: no bar
    tty = _Progress(2, True)
    tty.update("a", "failed", 1.0)
    assert tty.bar.n == 1 and "failed=1 last=a" in tty.bar.postfix
    assert (tty.bar.total, tty.bar.unit) == (2, "task") and callable(tty.bar.dynamic_ncols)
    tty.close()
    capsys.readouterr()

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr(sys, "stderr", Terminal())
    auto = _Progress(2, None)  # a terminal: the bar
    assert auto.bar is not None and not auto.quiet
    auto.close()


# -- the store: atomic writes, records, pruning, tables, meta -----------------------------------


def test_atomic_write_is_whole_or_nothing(tmp_path):
    target = tmp_path / "a" / "b" / "f.bin"
    atomic_write_bytes(target, b"one")
    assert target.read_bytes() == b"one"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    with pytest.raises(TypeError):
        atomic_write_bytes(target, "not bytes")  # fails mid-write
    assert target.read_bytes() == b"two"  # the old content stays
    assert [p.name for p in target.parent.iterdir()] == ["f.bin"]  # no temporary file left


def test_records_round_trip_non_finite_values(tmp_path):
    store = ResultsStore(tmp_path)
    rec = _record("r1", k_opt_mean=math.nan, pos_err_max_m=math.inf, eq_residual_max=-math.inf,
                  steps=np.int64(7), wall_s=np.float64(0.5),
                  velocity_limits=np.array([0.3, 0.25]), extra={"a": (np.float64(math.nan),)})
    assert not store.has_run("r1")
    store.save_run(rec, None)
    assert store.has_run("r1") and not (tmp_path / "traces").exists()  # no trace: none written
    text = (tmp_path / "records" / "runs" / "r1.json").read_text()
    expected = {**_record("r1"), "k_opt_mean": None, "pos_err_max_m": "inf",
                "eq_residual_max": "-inf", "steps": 7, "wall_s": 0.5,
                "velocity_limits": [0.3, 0.25], "extra": {"a": [None]}}
    assert text == json.dumps(expected, sort_keys=True, indent=1)
    assert store.run_record("r1") == expected and store.run_record("r2") is None
    df = store.run_records()
    assert list(df.columns) == list(RUN_COLUMNS) and len(df) == 1
    row = df.iloc[0]
    assert pd.isna(row.k_opt_mean) and row.pos_err_max_m == math.inf
    assert row.eq_residual_max == -math.inf and row.steps == 7
    empty = ResultsStore(tmp_path / "none").run_records()
    assert list(empty.columns) == list(RUN_COLUMNS) and len(empty) == 0


def test_the_trace_is_written_before_the_record(tmp_path):
    """A record on disk means the run is complete: when its trace cannot be written, no record
    is (and resume runs it again)."""
    store = ResultsStore(tmp_path)
    (tmp_path / "traces").write_text("a file where the traces folder should be")
    with pytest.raises(OSError):
        store.save_run(_record("r1"), b"trace")
    assert not store.has_run("r1")
    ok = ResultsStore(tmp_path / "ok")
    trace = pd.DataFrame({"t": [0.0, 1e-3], "k": [1.0, 1.5]})
    ok.save_run(_record("r1"), parquet_bytes(trace))
    pd.testing.assert_frame_equal(ok.trace("r1"), trace)


def test_open_existing_needs_a_results_folder(tmp_path):
    with pytest.raises(ToknetError, match="^results folder does not exist: "):
        ResultsStore.open_existing(tmp_path / "missing")
    with pytest.raises(ToknetError, match=r"^not a toknet-bench results folder \(no records/"):
        ResultsStore.open_existing(tmp_path)
    (tmp_path / "runs.csv").write_text("run_id\n")
    assert ResultsStore.open_existing(tmp_path).root == tmp_path
    other = tmp_path / "other"
    (other / "records" / "runs").mkdir(parents=True)
    assert ResultsStore.open_existing(other).run_dir == other / "records" / "runs"


def test_pruning_removes_only_the_stale_runs_of_the_same_suite_and_profile(tmp_path):
    store = ResultsStore(tmp_path)
    store.save_run(_record("keep"), b"t")
    for i in range(5):  # stale runs (one without a trace) among unreadable files
        store.save_run(_record(f"stale{i}"), None if i == 2 else b"t")
        (tmp_path / "records" / "runs" / f"broken{i}.json").write_text("{not json")
    store.save_run(_record("fast", profile="fast"), b"t")  # another profile: kept
    store.save_run(_record("other", suite="other"), b"t")  # another suite: kept
    assert store.prune_suite("resume", "default", {"keep"}) == 5
    left = sorted(p.stem for p in store.run_dir.glob("*.json"))
    assert left == [*(f"broken{i}" for i in range(5)), "fast", "keep", "other"]
    assert sorted(p.stem for p in store.trace_dir.glob("*")) == ["fast", "keep", "other"]
    assert store.prune_suite("resume", "default", {"keep"}) == 0
    for name in ("resume__a", "resume__b", "other__b"):
        atomic_write_bytes(store.snap_dir / f"{name}.parquet", b"x")
    assert store.prune_snapshots("resume", {"a"}) == 1
    assert sorted(p.stem for p in store.snap_dir.iterdir()) == ["other__b", "resume__a"]
    assert store.snapshot_path("s", "qp:osqp/x").name == "s__qp_osqp_x.parquet"
    assert store.has_snapshots("resume", "a") and not store.has_snapshots("resume", "b")


def test_stale_results_stop_the_run_unless_overwrite(tmp_path, capsys):
    """A record of the same suite that its runs no longer have stops run_suite (with and
    without resume) before anything is deleted or written; with overwrite it is removed, and
    said so."""
    suite = _suite(solvers=["exact"], seeds=[0])
    store = ResultsStore(tmp_path)
    store.save_run(_record("0123456789ab", suite="resume"), b"t")
    store.save_run(_record("fedcba987654", suite="resume"), None)  # a failed run: no trace
    run_suite(suite, tmp_path / "new" / "nested", report=False, progress=False)  # mkdir -p
    assert capsys.readouterr().err == ""  # progress=False: silent
    files = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for resume in (False, True):
        with pytest.raises(ToknetError, match=r"^results folder .* holds 2 results of another "
                           r"version of suite 'resume' \(the folder records no definition"):
            run_suite(suite, tmp_path, resume=resume, report=False, progress=None)
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == files
    run_suite(suite, tmp_path, report=False, progress=None, overwrite=True)
    err = capsys.readouterr().err
    assert "removed 2 results of another version of suite 'resume'" in err
    assert "[1/1] paper-arm/c/none/exact: t_max_reached (" in err  # no terminal: plain lines
    assert [p.stem for p in store.run_dir.glob("*.json")] == [suite.runs[0].run_id]
    assert not store.trace_path("0123456789ab").exists()
    store.save_run(_record("0123456789ab", suite="resume"), b"t")
    run_suite(suite, tmp_path, resume=True, report=False, progress=False, overwrite=True)
    assert capsys.readouterr().err == ""  # quiet: removed without a word
    assert not store.has_run("0123456789ab")
    old = parquet_bytes(pd.DataFrame({"suite": ["resume"], "solver": ["old"]}))
    atomic_write_bytes(store.snapshot_path("resume", "old"), old)  # no snapshot set: kept
    run_suite(suite, tmp_path, resume=True, report=False, progress=None)
    assert "removed" not in capsys.readouterr().err  # nothing stale: nothing said
    assert store.has_snapshots("resume", "old")
    # a stale record and a stale snapshot table: both counted, both removed
    store.save_run(_record("ba9876543210", suite="resume"), b"t")
    snap = _suite(solvers=["exact"], seeds=[0], snapshots=SNAP)
    with pytest.raises(ToknetError, match="holds 2 results"):
        run_suite(snap, tmp_path, resume=True, report=False, progress=False, solvers=["exact"])
    summary = run_suite(snap, tmp_path, resume=True, report=False, progress=None,
                        solvers=["exact"], overwrite=True)
    assert "removed 2 results" in capsys.readouterr().err
    assert (summary.total, summary.skipped) == (1, 1)  # --solvers exact: no snapshot task
    assert not store.has_snapshots("resume", "old")  # the snapshot set no longer has it
    assert not store.has_run("ba9876543210")


def test_tables_are_rebuilt_sorted_with_their_dictionary(tmp_path):
    store = ResultsStore(tmp_path)
    for rid, seed, solver in (("c", 1, "exact"), ("a", 0, "exact"), ("b", 0, "daqp")):
        store.save_run(_record(rid, seed=seed, solver=solver), None)
    snap = pd.DataFrame({"suite": ["resume"] * 3, "solver": ["daqp"] * 3,
                         "mode": ["warm", "cold", "cold"], "instance_id": [0, 1, 0]})
    store.save_snapshots("resume", "daqp", parquet_bytes(snap))
    store.save_snapshots("resume", "empty", parquet_bytes(snap.iloc[:0]))
    atomic_write_bytes(tmp_path / "breakdown.csv", b"stale")
    runs, snaps = store.rebuild_tables()
    assert runs.run_id.tolist() == ["b", "a", "c"]
    assert pd.read_csv(tmp_path / "runs.csv").run_id.tolist() == ["b", "a", "c"]
    assert list(zip(snaps["mode"], snaps.instance_id, strict=True)) == [
        ("cold", 0), ("cold", 1), ("warm", 0)]
    assert list(pd.read_csv(tmp_path / "snapshots.csv").columns) == list(SNAPSHOT_COLUMNS)
    doc = pd.read_csv(tmp_path / "columns.csv", keep_default_na=False)
    assert list(doc.columns) == ["column", "unit", "meaning"]  # no index column
    # then performance_profiles.csv's own columns: the daqp table is a profile (unsolved)
    assert doc.column.tolist() == [*DOC_COLUMNS, "set", "tau", "rho"]
    row = doc.set_index("column").loc["pos_err_max_m"]
    assert row.unit == "m" and row.meaning
    assert not (tmp_path / "breakdown.csv").exists()  # no swept runs: removed
    empty = ResultsStore(tmp_path / "empty" / "nested")  # created, parents included
    runs, snaps = empty.rebuild_tables()
    assert len(runs) == len(snaps) == 0
    assert pd.read_csv(empty.root / "runs.csv").columns.tolist() == list(RUN_COLUMNS)


def test_meta_merges_suites_and_reads_old_digests(tmp_path):
    store = ResultsStore(tmp_path)
    assert store.meta() == {"suites": {}}
    store.write_meta({"a": {"digest": "1", "x": 1}, "b": {"digest": "2"}})
    meta = store.write_meta({"a": {"digest": "3"}})
    assert meta["suites"] == {"a": {"digest": "3"}, "b": {"digest": "2"}}  # a replaced whole
    assert store.meta()["suites"] == meta["suites"]
    on_disk = json.loads((tmp_path / "meta.json").read_text())
    on_disk["suites"]["old"] = "abc123"  # a folder written before entries were dicts
    (tmp_path / "meta.json").write_text(json.dumps(on_disk))
    assert store.meta()["suites"]["old"] == {"digest": "abc123"}
    m = collect_meta()
    assert datetime.fromisoformat(m["date"]).utcoffset().total_seconds() == 0
    assert m["python"] == platform.python_version() and m["cpu_count"] == os.cpu_count()
    assert m["platform"] == platform.platform() and m["cpu"]
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines()
                 if ln.startswith("model name")]
        if names:
            assert m["cpu"] == names[0]
    assert m["versions"]["numpy"] == np.__version__ and m["versions"]["pandas"] == pd.__version__
    assert set(m["versions"]) == set(PACKAGES)
    for name in PACKAGES:
        try:
            assert m["versions"][name] == metadata.version(name), name
        except metadata.PackageNotFoundError:
            assert m["versions"][name] is None, name
    here = Path(results_mod.__file__).resolve().parent
    git = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=here)
    assert m["git_commit"] == (git.stdout.strip() if git.returncode == 0 else "")


def test_tuning_entries(tmp_path):
    store = ResultsStore(tmp_path)
    assert store.tuning() == {}
    path = tmp_path / "tuning.json"
    path.write_text("{broken")
    assert store.tuning() == {}
    path.write_text("[1, 2]")
    assert store.tuning() == {}
    entry = {"solver": "osqp", "changed": {"eps_abs": 1e-6}}
    path.write_text(json.dumps({"solvers": [entry, "junk", {"no": "solver"}]}))
    assert store.tuning() == {"osqp": entry}


# -- aggregates over runs.csv -------------------------------------------------------------------


def test_dominant_cause():
    assert dominant({}) == "" and dominant({"max_iter": 0}) == ""
    assert dominant({"nan": 2, "max_iter": 2, "error": 1}) == "max_iter"  # tie: CAUSES order
    assert dominant({"error": math.nan, "infeasible": 0.5}) == "infeasible"
    assert dominant({"unknown": 9, "refused": 1}) == "refused"


def test_faster_than_exact_by_more_than_a_period():
    keys = {"suite": "s", "robot": "r", "path": "p", "noise": "n", "channel": "state"}
    rows = [
        ("exact", 0, "completed", 1.0, {}),
        ("exact", 0, "completed", 0.5, {}),  # a second (swept) exact run: the first counts
        ("daqp", 0, "completed", 0.9, {}),  # 0.1 s faster than exact: impossible
        ("osqp", 0, "completed", 0.9995, {}),  # within one period: fine
        ("scs", 0, "completed", 0.75, {}),  # exactly 0.25 s faster
        ("rnn", 0, "failed", 0.5, {}),  # not completed
        ("piqp", 1, "completed", 0.5, {}),  # no exact run of seed 1 to compare with
        ("exact", 2, "t_max_reached", math.nan, {}),
        ("clarabel", 2, "completed", 0.5, {}),  # the exact run did not complete
        ("daqp", 3, "completed", 2.0, {}),  # listed before seed 3's exact run
        ("exact", 3, "completed", 1.0, {}),
        ("osqp", 3, "completed", 1.5, {}),
        *((f"other-{k}", 0, "completed", 0.1, {k: "x"}) for k in
          ("robot", "path", "noise", "channel", "suite")),  # other keys: no exact run
    ]
    runs = pd.DataFrame([{**keys, "solver": sol, "seed": seed, "status": st, "task_time_s": t,
                          **other} for sol, seed, st, t, other in rows])
    want = [False, False, True, False, True, False, False, False, False, False, False, False,
            False, False, False, False, False]
    got = faster_than_exact(runs)
    assert got.dtype == bool and got.tolist() == want
    assert faster_than_exact(runs, 0.25).tolist()[2:5] == [False, False, False]  # not > dt
    dt = pd.Series(np.full(len(runs), 1e-3))
    dt[2] = 0.2  # a period per run
    assert faster_than_exact(runs, dt).tolist()[2:5] == [False, False, True]
    assert faster_than_exact(runs, 1e-4).tolist()[2:5] == [True, True, True]
    labelled = runs.set_axis(np.arange(100, 100 + len(runs)))  # another index
    got = faster_than_exact(labelled)
    assert got.index.tolist() == labelled.index.tolist() and got.tolist() == want
    one_key = runs.drop(columns=["robot", "path", "noise", "channel", "seed"]).iloc[:6]
    assert faster_than_exact(one_key).tolist() == [False, False, True, False, True, False]
    two_keys = pd.DataFrame({"suite": "s", "seed": [0, 1, 1, 0],
                             "solver": ["exact", "exact", "daqp", "osqp"],
                             "status": "completed", "task_time_s": [1.0, 0.4, 0.5, 0.5]})
    assert faster_than_exact(two_keys).tolist() == [False, False, False, True]  # per seed
    text = runs.astype({"task_time_s": object})
    text.loc[5, "task_time_s"] = "n/a"  # a missing time as text: not a number, not faster
    assert faster_than_exact(text).tolist() == want
    missing = runs.astype({"status": "string"})
    missing.loc[2, "status"] = pd.NA  # an unknown status: not faster
    assert faster_than_exact(missing).tolist() == [w and i != 2 for i, w in enumerate(want)]


def test_a_solver_valid_run_faster_than_exact_is_not_flagged():
    """Under noise and feedback a run whose every command met (5) takes another path, on which
    the greedy exact run bounds nothing: only a run that is not solver_valid (or has no such
    record) is flagged."""
    runs = pd.DataFrame({"suite": "s", "seed": 0, "status": "completed",
                         "solver": ["exact", "piqp", "rnn", "daqp"],
                         "task_time_s": [1.0, 0.9, 0.9, 0.9],
                         "solver_valid": [True, True, False, False],
                         "solver_invalid_reason": ["", "", "k above k*", "n/a: not (5)"]})
    assert faster_than_exact(runs).tolist() == [False, False, True, True]
    assert faster_than_exact(runs.drop(columns="solver_valid")).tolist() == [False, True, True,
                                                                            True]


def _lam_trace(lam: np.ndarray, t0: float = 0.1) -> pd.DataFrame:
    return pd.DataFrame({"t": t0 + 1e-3 * np.arange(len(lam)),
                         **{f"lam_{i}": lam[:, i] for i in range(3)}})


def test_error_identity_and_lambda_bound_by_hand():
    t = np.arange(6) * 0.05
    rd = np.c_[t, 2 * t, np.zeros(6)]
    r = np.c_[t ** 2, np.zeros(6), np.ones(6)]
    lam = np.c_[np.arange(6.0), -np.arange(6.0) ** 2, np.full(6, 3.0)]
    trace = pd.DataFrame({"t": t, **{f"rd_{a}": rd[:, i] for i, a in enumerate("xyz")},
                          **{f"r_{a}": r[:, i] for i, a in enumerate("xyz")},
                          **{f"lam_{i}": lam[:, i] for i in range(3)}})
    e = rd - r
    for tr in (trace, trace.astype(object)):  # an object-typed trace gives floats too
        de, dl = error_identity(tr, 0.01)
        assert de.dtype == dl.dtype == np.float64 and de.shape == dl.shape == (5, 3)
        np.testing.assert_allclose(de, e[1:] - e[1], atol=1e-15)
        np.testing.assert_allclose(dl, -0.01 * (lam[:-1] - lam[0]), atol=1e-15)
    # λ on a circle of radius 2 (t ≥ 0.1 s) plus a far start-up point: the bound is ε·2·2/2
    ang = np.linspace(0.0, 2 * math.pi, 41)[:-1]
    circ = np.c_[2 * np.cos(ang), 2 * np.sin(ang), np.zeros(40)]
    lam = np.r_[[[100.0, 0.0, 0.0]], circ, [[math.nan, 0.0, 0.0]]]
    tr = pd.DataFrame({"t": np.r_[0.0, 0.1 + 1e-3 * np.arange(41)],
                       **{f"lam_{i}": lam[:, i] for i in range(3)}})
    for frame in (tr, tr.astype(object)):
        bound, u = lambda_error_bound(frame, 0.01)
        assert bound == pytest.approx(0.01 * 2.0, rel=1e-12)
        assert np.linalg.norm(u) == pytest.approx(1.0) and u[2] == 0.0
    bound0, _ = lambda_error_bound(tr, 0.01, t_from=0.0)  # with the start-up point
    assert bound0 == pytest.approx(0.01 * 102.0 / 2)
    still = tr.assign(lam_0=1.0, lam_1=1.0, lam_2=1.0)
    b, u = lambda_error_bound(still, 0.01)
    assert b == 0.0 and np.isnan(u).all() and u.shape == (3,)
    b, u = lambda_error_bound(tr.iloc[:2], 0.01)  # one finite λ after t_from
    assert math.isnan(b) and np.isnan(u).all() and u.shape == (3,)
    b, u = lambda_error_bound(tr.iloc[:3], 0.01)  # two: their distance
    assert b == pytest.approx(0.01 * np.linalg.norm(circ[0] - circ[1]) / 2, rel=1e-12)


def test_lambda_bound_finds_the_diameter_among_sampled_steps():
    """The diameter's ends are found where the search looks: every step of a short trajectory
    (first and last included), 1500 evenly spaced steps of a long one, and each axis's extremes
    (docs/design.md §6). Here the two ends lie on the diagonal (±1, ±1)/√2 · 2 (distance 4) and
    are no axis's extreme; the axis extremes are at most 3.6 apart: missing an end tilts u and
    the bound drops below ε·4/2."""
    eps = 0.01
    diag = np.array([1.0, 1.0, 0.0]) * math.sqrt(2.0)

    def trajectory(length: int, ends: tuple[int, int]) -> np.ndarray:
        lam = np.zeros((length, 3))
        # every axis's extremes elsewhere: (±1.8, 0, 0), (0, ±1.6, 0), (0, 0, ±0.1)
        for k, point in enumerate(([1.8, 0, 0], [-1.8, 0, 0], [0, 1.6, 0], [0, -1.6, 0],
                                   [0, 0, 0.1], [0, 0, -0.1])):
            lam[(k + 2) * length // 9] = point
        lam[ends[0]], lam[ends[1]] = diag, -diag
        return lam

    for ends in ((0, 199), (1, 198), (57, 141)):
        bound, u = lambda_error_bound(_lam_trace(trajectory(200, ends)), eps)
        assert bound == pytest.approx(eps * 2.0, rel=1e-12), ends
        assert abs(abs(u @ diag) / 2.0 - 1.0) < 1e-12
    # 3000 steps: the ends on the 1500-step grid but off a 1501-step one
    grid = set(np.linspace(0, 2999, 1500).astype(int))
    other = set(np.linspace(0, 2999, 1501).astype(int))
    ends = sorted(grid - other)
    bound, _ = lambda_error_bound(_lam_trace(trajectory(3000, (ends[5], ends[-5]))), eps)
    assert bound == pytest.approx(eps * 2.0, rel=1e-12)
    # off the grid, the axis extremes are found anyway: (−2, 0, 0) and (2, 0, 0) against
    # the on-grid (0, ±1, 0)
    lam = np.zeros((3000, 3))
    lam[0], lam[-1] = [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]
    off = sorted(set(range(3000)) - grid)
    lam[off[10]], lam[off[-10]] = [-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]
    bound, u = lambda_error_bound(_lam_trace(lam), eps)
    assert bound == pytest.approx(eps * 2.0, rel=1e-12) and abs(u[0]) == pytest.approx(1.0)


def test_parquet_bytes_are_lz4_without_the_index():
    import io

    import pyarrow.parquet as pq

    df = pd.DataFrame({"a": [3.0, 1.0, 2.0], "b": ["x", "y", "z"]}).iloc[[2, 0, 1]]
    blob = parquet_bytes(df)
    back = pd.read_parquet(io.BytesIO(blob))
    assert back.index.tolist() == [0, 1, 2] and list(back.columns) == ["a", "b"]
    assert back.a.tolist() == [2.0, 3.0, 1.0]
    meta = pq.ParquetFile(io.BytesIO(blob)).metadata
    assert meta.num_columns == 2
    assert {meta.row_group(0).column(i).compression for i in range(2)} == {"LZ4"}
    assert not any(meta.row_group(0).column(i).is_stats_set for i in range(2))  # none written


def _frames() -> dict[str, pd.DataFrame]:
    """Frames of every kind a results folder holds: a trace's (floats with NaN, ±inf, bools,
    ints, text with '' — the fast path), and ones ``from_pandas`` converts itself."""
    rng = np.random.default_rng(3)
    x = rng.standard_normal(500)
    x[[3, 70]] = np.nan
    x[5], x[6] = np.inf, -np.inf
    trace = pd.DataFrame({
        "t": np.arange(500) * 1e-3, "k": x, "theta_0": rng.standard_normal(500),
        "iterations": np.where(np.arange(500) % 7 == 0, np.nan, 3.0),
        "ok": np.arange(500) % 5 != 0, "steps": np.arange(500, dtype=np.int64),
        "status": ["optimal", "infeasible", ""] * 166 + ["optimal", ""],
        "failure_cause": [""] * 499 + ["time_limit"],
        "lam_0": np.full(500, np.nan),
    })
    mixed = pd.DataFrame({"a": [1.0, 2.0], "b": [[1, 2], None], "c": ["x", None]},
                         dtype=object).astype({"a": float})
    attrs = trace.iloc[:3].copy()
    attrs.attrs["note"] = "kept"
    named = trace.iloc[:3].copy()
    named.columns.name = "cols"
    return {"trace": trace, "reordered": trace.iloc[::-1], "empty": trace.iloc[:0],
            "mixed": mixed, "attrs": attrs, "named": named}


@pytest.mark.parametrize("kind", list(_frames()))
def test_parquet_bytes_hold_what_pandas_writes(kind):
    """The bytes hold the table pandas' own ``to_parquet(index=False)`` writes — columns,
    types, values, nulls for NaN, pandas metadata — and read back as the frame (index reset)."""
    import io

    import pyarrow.parquet as pq

    df = _frames()[kind]
    ours = pq.read_table(io.BytesIO(parquet_bytes(df)))
    buf = io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False)
    theirs = pq.read_table(io.BytesIO(buf.getvalue()))
    assert ours.equals(theirs, check_metadata=True)
    for a, b in zip(ours.columns, theirs.columns, strict=True):
        assert a.null_count == b.null_count
    assert parquet_bytes(df, TraceColumns(df)) == parquet_bytes(df)  # the columns given
    back = pd.read_parquet(io.BytesIO(parquet_bytes(df)))
    pd.testing.assert_frame_equal(back, pd.read_parquet(io.BytesIO(buf.getvalue())),
                                  check_exact=True)
    if kind != "mixed":  # (a list column reads back as arrays)
        pd.testing.assert_frame_equal(back, df.reset_index(drop=True), check_exact=True,
                                      check_names=kind != "named")


def test_an_exact_run_that_gave_on_the_path_sets_no_bound():
    """An exact run with fallback steps or hard stops (the greedy optimum could not meet an
    acceleration box) is no time bound: a planner faster than it is not flagged; on a case
    whose exact run kept k* on every step it is."""
    keys = {"suite": "s", "robot": "r", "path": "p", "noise": "n", "channel": "state"}
    rows = [("exact", 0, 4.7, 120, 120), ("toppra-track", 0, 3.6, 0, 0),
            ("exact", 1, 8.7, 0, 0), ("toppra-track", 1, 8.0, 0, 0),
            ("exact", 2, 4.7, 3, 0), ("daqp", 2, 4.1, 3, 0)]
    runs = pd.DataFrame([{**keys, "solver": sol, "seed": seed, "status": "completed",
                          "task_time_s": t, "fallback_steps": fb, "hard_stops": hs}
                         for sol, seed, t, fb, hs in rows])
    assert faster_than_exact(runs).tolist() == [False, False, False, True, False, False]
