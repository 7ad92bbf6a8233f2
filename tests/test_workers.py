"""The local pool's workers run several tasks each: a crash after other tasks in the same
worker loses only its own task, results equal one fresh worker per task, and no worker
outlives the pool. A run's trace comes before its record and is written meanwhile; a run
lost after it leaves no trace."""

import io
import os
import time
from pathlib import Path

import pandas as pd
import pytest

from toknet_bench.columns import TIMING_COLUMNS
from toknet_bench.results.store import ResultsStore, StagedFile
from toknet_bench.run import execution
from toknet_bench.run.execution import RunTask, run_local
from toknet_bench.run.runner import run_suite
from toknet_bench.solvers import QPSolver, register_solver
from toknet_bench.suite.load import parse_suite

SUITE = {
    "name": "workers",
    "solvers": ["exact", "daqp", "test-abort-worker"],
    "t_max": 0.3,
    "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.3}],
    "noise": [{"name": "base", "preset": "base", "velocity_limit": 0.3}],
    "seeds": [0, 1],
}


class AbortWorkerSolver(QPSolver):
    """Takes its worker process down at the first solve, like a segfaulting native solver."""

    name = "test-abort-worker"

    def _solve(self, qp, warm_start):
        os.abort()


@pytest.fixture
def abort_solver():
    from toknet_bench.solvers import base

    register_solver(AbortWorkerSolver.name, AbortWorkerSolver)
    yield
    base._REGISTRY.pop(AbortWorkerSolver.name, None)


def _run(tasks: list[RunTask]) -> pd.DataFrame:
    """The records of ``tasks`` run on one worker at a time, by run_id (timings dropped)."""
    records = []
    run_local(tasks, 1, lambda task, outcome, seconds: records.append(outcome[0]))
    df = pd.DataFrame(records).set_index("run_id").sort_index()
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])


def test_a_crash_between_tasks_of_one_worker_loses_only_its_own(abort_solver, monkeypatch):
    suite = parse_suite(SUITE)
    # daqp, exact, abort per seed: each abort kills a worker that ran tasks before
    tasks = [RunTask(c) for c in sorted(suite.runs, key=lambda c: (c.seed, c.solver))]
    assert [t.config.solver for t in tasks][:3] == ["daqp", "exact", "test-abort-worker"]
    shared = _run(tasks)
    assert len(shared) == 6
    for rid, row in shared.iterrows():
        if row["solver"] == "test-abort-worker":
            assert row["status"] == "failed" and "SIGABRT" in row["reason"]
        else:
            assert row["status"] == "completed", rid
    # a fresh worker per task gives the same records
    monkeypatch.setattr(execution, "TASKS_PER_WORKER", 1)
    fresh = _run(tasks)
    pd.testing.assert_frame_equal(shared, fresh)


def test_no_worker_outlives_the_pool(monkeypatch):
    pids = []
    init = execution._Worker.__init__

    def tracked(self, *args):
        init(self, *args)
        pids.append(self.pid)

    monkeypatch.setattr(execution._Worker, "__init__", tracked)
    monkeypatch.setattr(execution, "TASKS_PER_WORKER", 2)  # 3 tasks: 2 workers, one recycled
    suite = parse_suite({**SUITE, "solvers": ["daqp"], "seeds": [0, 1, 2]})
    assert len(_run([RunTask(c) for c in suite.runs])) == 3
    assert len(pids) == 2
    for pid in pids:  # every worker was waited for
        with pytest.raises(ChildProcessError):
            os.waitpid(pid, os.WNOHANG)
    assert not execution._Worker._held  # and every pipe end closed


def _trace_rows(blob: bytes) -> pd.DataFrame:
    """A trace's rows without its wall-time columns (they differ from run to run)."""
    df = pd.read_parquet(io.BytesIO(blob))
    return df.drop(columns=["solve_time_s", "build_time_s"])


def test_a_worker_sends_the_trace_before_the_record(tmp_path):
    """The trace reaches ``stage`` before its record is computed, equal to the trace the run
    gives in this process; the outcome carries what ``stage`` returned."""
    suite = parse_suite({**SUITE, "solvers": ["daqp"], "seeds": [0, 1]})
    tasks = [RunTask(c) for c in suite.runs]
    store = ResultsStore(tmp_path)
    events = []

    def stage(task, blob):
        events.append(("trace", task.key))
        return store.stage_trace(task.key, blob)

    def done(task, outcome, seconds):
        events.append(("outcome", task.key))
        assert isinstance(outcome[1], StagedFile) and outcome[1].tmp.is_file()
        assert not outcome[1].path.exists()  # in place only with its record
        store.save_run(*outcome)

    run_local(tasks, 1, done, stage=stage)
    assert events == [(e, t.key) for t in tasks for e in ("trace", "outcome")]
    assert sorted(p.name for p in (tmp_path / "traces").iterdir()) == sorted(
        f"{t.key}.parquet" for t in tasks)  # no temporary file left
    for t in tasks:
        record, blob = execution.execute(t)
        assert isinstance(blob, bytes) and store.has_run(t.key)
        pd.testing.assert_frame_equal(_trace_rows(store.trace_path(t.key).read_bytes()),
                                      _trace_rows(blob))
    # without ``stage`` (run_isolated, Dask) the outcome carries the bytes
    record, blob = execution.run_isolated(tasks[0])
    assert record["status"] == "completed" and isinstance(blob, bytes)


@pytest.mark.parametrize("fault", ["hang", "raise"])
def test_a_run_lost_after_its_trace_leaves_no_trace(tmp_path, monkeypatch, fault):
    """A run killed (past its time limit) or raising after its trace was staged leaves its
    failed record and no trace, nor a temporary file: a trace on disk has its record."""
    def toppra_fault(*args):
        if fault == "hang":
            time.sleep(3600)
        raise RuntimeError("reference broke")

    monkeypatch.setattr(execution, "_toppra_columns", toppra_fault)  # inherited by the fork
    suite = parse_suite({**SUITE, "solvers": ["daqp"], "seeds": [0]})
    summary = run_suite(suite, tmp_path, timeout_s=4.0, report=False, progress=False)
    assert summary.failed == 1
    runs = pd.read_csv(tmp_path / "runs.csv")
    reason = "timed out after 4 s" if fault == "hang" else "RuntimeError: reference broke"
    assert runs["status"].tolist() == ["failed"] and reason in runs["reason"][0]
    assert not list((tmp_path / "traces").iterdir())


def test_a_kept_dask_child_runs_the_next_task_and_a_dead_one_is_replaced():
    """run_isolated with ``reuse`` (the Dask executor's) runs the thread's next task in the
    same child (its pid unchanged); after that child is killed, the next task still completes
    on a fresh child; without ``reuse`` no child is kept."""
    import signal

    suite = parse_suite({**SUITE, "solvers": ["daqp"], "seeds": [0, 1, 2]})
    tasks = [RunTask(c) for c in suite.runs]
    resident = execution._RESIDENT
    assert execution.run_isolated(tasks[0], reuse=True)[0]["status"] == "completed"
    first = resident.worker.pid
    assert execution.run_isolated(tasks[1], reuse=True)[0]["status"] == "completed"
    assert resident.worker.pid == first
    os.kill(first, signal.SIGKILL)
    stat, deadline = Path(f"/proc/{first}/stat"), time.monotonic() + 10
    while stat.is_file() and stat.read_text().split()[2] != "Z" and time.monotonic() < deadline:
        time.sleep(0.01)  # until it is dead (a zombie: not yet reaped)
    record, _ = execution.run_isolated(tasks[2], reuse=True)
    assert record["status"] == "completed" and resident.worker.pid != first
    resident.worker.close()
    resident.worker = None
    execution.run_isolated(tasks[0])
    assert resident.worker is None
