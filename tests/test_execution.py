"""Execution: crashes and hangs are isolated; interrupted suites resume to the same results;
--jobs 2 equals --jobs 1; the Dask executor equals the local one."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import TIMING_COLUMNS
from toknet_bench.errors import ToknetError
from toknet_bench.run.runner import run_suite
from toknet_bench.solvers import QPSolver, register_solver
from toknet_bench.suite.load import parse_suite


class AbortSolver(QPSolver):
    """Takes the whole process down, like a segfaulting native solver."""

    name = "test-abort"

    def _solve(self, qp, warm_start):
        os.abort()


class HangSolver(QPSolver):
    """Never returns."""

    name = "test-hang"

    def _solve(self, qp, warm_start):
        time.sleep(3600)


class RaiseSolver(QPSolver):
    """Raises from outside the solver's own error handling (at reset)."""

    name = "test-raise"

    def reset(self):
        raise RuntimeError("boom at reset")

    def _solve(self, qp, warm_start):  # never reached
        raise AssertionError


@pytest.fixture
def misbehaving_solvers():
    """Registered only for the test that needs them (forked children inherit the registry)."""
    from toknet_bench.solvers import base

    for cls in (AbortSolver, HangSolver, RaiseSolver):
        register_solver(cls.name, cls)
    yield
    for cls in (AbortSolver, HangSolver, RaiseSolver):
        base._REGISTRY.pop(cls.name, None)

SUITE = {
    "name": "exec",
    "solvers": ["exact", "daqp"],
    "t_max": 0.5,
    "paths": [{"name": "c", "kind": "circle", "size": 0.005, "duration": 0.5}],
    "noise": [{"name": "none", "velocity_limit": 0.3},
              {"name": "base", "preset": "base", "velocity_limit": 0.3}],
    "seeds": [0, 1],
}


def _runs(out):
    df = pd.read_csv(out / "runs.csv")
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns]).sort_values(
        "run_id").reset_index(drop=True)


def _traces(out, run_ids):
    cols = ["t", "s", "k", "k_star", "pos_err", "theta_0", "theta_6"]
    return {r: pd.read_parquet(out / "traces" / f"{r}.parquet")[cols] for r in run_ids}


def test_crash_hang_and_raise_are_isolated(tmp_path, misbehaving_solvers):
    suite = parse_suite({**SUITE, "seeds": [0], "noise": SUITE["noise"][:1],
                         "solvers": ["test-abort", "test-hang", "test-raise", "exact"]})
    summary = run_suite(suite, tmp_path, jobs=2, timeout_s=8.0, report=False, progress=False)
    df = pd.read_csv(tmp_path / "runs.csv").set_index("solver")
    assert df.loc["exact", "status"] == "completed"
    assert df.loc["test-abort", "status"] == "failed"
    assert "SIGABRT" in df.loc["test-abort", "reason"]
    assert df.loc["test-hang", "status"] == "failed"
    assert "timed out after 8 s" in df.loc["test-hang", "reason"]
    assert df.loc["test-raise", "status"] == "failed"
    assert "boom at reset" in df.loc["test-raise", "reason"]
    assert summary.failed == 3


def test_jobs_2_equals_jobs_1(tmp_path):
    suite = parse_suite(SUITE)
    run_suite(suite, tmp_path / "a", jobs=1, report=False, progress=False)
    run_suite(suite, tmp_path / "b", jobs=2, report=False, progress=False)
    a, b = _runs(tmp_path / "a"), _runs(tmp_path / "b")
    pd.testing.assert_frame_equal(a, b)
    ta, tb = _traces(tmp_path / "a", a.run_id), _traces(tmp_path / "b", a.run_id)
    for r in a.run_id:
        pd.testing.assert_frame_equal(ta[r], tb[r])


def test_sigkill_mid_suite_then_resume_equals_uninterrupted(tmp_path):
    out = tmp_path / "killed"
    suite_file = tmp_path / "exec.toml"
    suite_file.write_text(
        'name = "exec"\nsolvers = ["exact", "daqp", "piqp"]\nt_max = 0.5\nseeds = [0, 1, 2]\n'
        '[[paths]]\nname = "c"\nkind = "circle"\nsize = 0.02\nduration = 0.5\n'
        '[[noise]]\nname = "none"\nvelocity_limit = 0.3\n'
    )
    cmd = [sys.executable, "-m", "toknet_bench", "run", str(suite_file), "--out", str(out),
           "--quiet"]
    proc = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done = list((out / "records" / "runs").glob("*.json")) if out.exists() else []
        if len(done) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the runner and its children, mid-suite
    proc.wait()
    partial = len(list((out / "records" / "runs").glob("*.json")))
    assert 2 <= partial < 9
    subprocess.run([*cmd, "--resume"], check=True)
    full = tmp_path / "full"
    subprocess.run([*cmd[:-3], "--out", str(full), "--quiet"], check=True)
    a, b = _runs(out), _runs(full)
    assert len(a) == 9
    pd.testing.assert_frame_equal(a, b)
    for r in a.run_id:
        pd.testing.assert_frame_equal(_traces(out, [r])[r], _traces(full, [r])[r])


def test_dask_executor_equals_local(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    suite = parse_suite({**SUITE, "seeds": [0]})
    run_suite(suite, tmp_path / "local", jobs=1, report=False, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                                  dashboard_address=None, processes=True) as cluster, \
            distributed.Client(cluster) as client:
        run_suite(suite, tmp_path / "dask", executor="dask", client=client, report=False,
                  progress=False)
    a, b = _runs(tmp_path / "local"), _runs(tmp_path / "dask")
    pd.testing.assert_frame_equal(a, b)
    assert np.isfinite(a["pos_err_max_m"]).all()


def test_stale_runs_of_an_edited_suite_are_removed_with_overwrite(tmp_path):
    base = {**SUITE, "seeds": [0], "noise": SUITE["noise"][:1]}
    run_suite(parse_suite(base), tmp_path, report=False, progress=False)
    edited = {**base, "control_dt": 5e-4}  # same suite name, other configuration
    with pytest.raises(ToknetError, match=r"settings\.control_dt 0\.001 → 0\.0005\)"):
        run_suite(parse_suite(edited), tmp_path, report=False, progress=False)
    run_suite(parse_suite(edited), tmp_path, report=False, progress=False, overwrite=True)
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert sorted(runs.run_id) == sorted(r.run_id for r in parse_suite(edited).runs)
    assert len(list((tmp_path / "traces").glob("*.parquet"))) == len(runs)
    # a --solvers subset runs only its solvers and keeps the suite's other runs
    full = parse_suite(edited)
    before = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "records" / "runs").iterdir()}
    summary = run_suite(full, tmp_path, report=False, progress=False, solvers=["exact"])
    assert summary.total == summary.done == 1
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert sorted(runs.run_id) == sorted(r.run_id for r in full.runs)
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "records" / "runs").iterdir()}
    daqp = next(r.run_id for r in full.runs if r.solver == "daqp")
    assert after[f"{daqp}.json"] == before[f"{daqp}.json"]  # not re-run, not removed


class ScaledExact(QPSolver):
    """The exact optimum slowed to 90 % (README's library example): k = 0.9 k*, θ̇ = 0.9 θ̇*."""

    name = "test-exact-90"

    def _solve(self, qp, warm_start):
        from toknet_bench import solve_reference
        from toknet_bench.solvers import Solution

        ref = solve_reference(qp)
        w = None if ref.w is None else 0.9 * ref.w
        return Solution(w=w, status=ref.status, found=ref.w is not None,
                        solve_time_s=ref.time_s)


def test_time_ratio_toppra_is_the_task_time_over_toppras():
    """A run at 90 % of the exact optimum follows the exact run's joint path (dθ/ds = θ̇*/k*)
    at 0.9 of its speed, so TOPP-RA traverses that path in the exact run's time and the ratio
    task time / TOPP-RA time is 1/0.9 (0.9 if inverted); the exact run sits at 1. Measured:
    1.11098 (1.2e-4 below 1/0.9: the start from rest)."""
    from toknet_bench.run.execution import RunTask, execute
    from toknet_bench.solvers import base

    register_solver(ScaledExact.name, ScaledExact)
    try:
        suite = parse_suite({
            "name": "ratio", "solvers": ["exact", ScaledExact.name], "t_max": 3.0,
            "paths": [{"name": "c", "kind": "circle", "size": 0.025, "duration": 2.0}],
            "noise": [{"name": "none", "velocity_limit": 0.3}]})
        rec = {cfg.solver: execute(RunTask(cfg))[0] for cfg in suite.runs}
    finally:
        base._REGISTRY.pop(ScaledExact.name, None)
    exact, slow = rec["exact"], rec[ScaledExact.name]
    assert exact["status"] == slow["status"] == "completed"
    assert slow["task_time_s"] == pytest.approx(exact["task_time_s"] / 0.9, rel=1e-3)
    assert slow["toppra_time_s"] == pytest.approx(exact["task_time_s"], rel=1e-3)
    assert slow["time_ratio_toppra"] == pytest.approx(1 / 0.9, rel=1e-3)
    assert exact["time_ratio_toppra"] == pytest.approx(1.0, rel=1e-6)
    assert slow["toppra_reason"] == exact["toppra_reason"] == ""


def test_a_run_record_states_its_acceleration_limits(tmp_path):
    """The record carries the suite's acceleration limit per joint [rad/s²] (the run page's
    ±a lines), and None without one."""
    import json

    for a, want in ((2.0, [2.0] * 7), (None, None)):
        extra = {} if a is None else {"acceleration_limit": a}
        suite = parse_suite({**SUITE, **extra, "seeds": [0], "noise": SUITE["noise"][:1],
                             "solvers": ["exact"]})
        out = tmp_path / str(a)
        run_suite(suite, out, jobs=1, report=False, progress=False)
        (rec,) = (out / "records" / "runs").glob("*.json")
        assert json.loads(rec.read_text())["acceleration_limits"] == want
