"""The local pool's workers run several tasks each: a crash after other tasks in the same
worker loses only its own task, results equal one fresh worker per task, and no worker
outlives the pool."""

import os

import pandas as pd
import pytest

from toknet_bench import execution
from toknet_bench.execution import RunTask, run_local
from toknet_bench.schema import TIMING_COLUMNS
from toknet_bench.solvers import QPSolver, register_solver
from toknet_bench.suite import parse_suite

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

    def tracked(self):
        init(self)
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
