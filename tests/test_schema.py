"""The column schema: one table from which the CSV column lists derive, and what
metrics.run_metrics returns for a trace worked out by hand."""

import math

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import (
    BY_NAME,
    COLUMNS,
    DOC_COLUMNS,
    PROVENANCE_COLUMNS,
    RUN_COLUMNS,
    RUN_KEYS,
    RUN_METRICS,
    RUN_STRING_COLUMNS,
    SNAPSHOT_COLUMNS,
    SNAPSHOT_STRING_COLUMNS,
    TIMING_COLUMNS,
)
from toknet_bench.loop.metrics import run_metrics


def test_table_is_well_formed():
    assert len({c.name for c in COLUMNS}) == len(COLUMNS)
    for c in COLUMNS:
        assert c.table in ("runs", "snapshots", "both"), c.name
        assert c.dtype in ("str", "int", "float", "bool"), c.name
        assert c.meaning, c.name
        assert not (c.timing and c.dtype != "float"), c.name
        if c.name.endswith("_s") and c.name != "settle_time_eps":
            assert c.unit == "s", c.name
        if c.name.endswith("_m"):
            assert c.unit == "m", c.name


def test_derived_lists():
    assert RUN_COLUMNS[: len(RUN_KEYS)] == RUN_KEYS
    assert RUN_COLUMNS[len(RUN_KEYS) : len(RUN_KEYS) + len(RUN_METRICS)] == RUN_METRICS
    assert RUN_KEYS == (
        "run_id", "suite", "robot", "path", "noise", "channel", "seed", "solver", "profile"
    )
    assert RUN_METRICS[0] == "status" and RUN_METRICS[-1] == "wall_s"
    assert set(RUN_STRING_COLUMNS) == {
        "run_id", "suite", "robot", "path", "noise", "channel", "solver", "profile", "status",
        "reason", "solver_invalid_reason", "task_reason", "toppra_reason", "sweep_axis",
        "plant", "torque_reason", "toppra_torque_reason", "solver_version",
        "toknet_bench_version",
        "toknet_bench_commit", "numpy_version", "pinocchio_version",
    }
    assert PROVENANCE_COLUMNS == ("solver_version", "toknet_bench_version",
                                  "toknet_bench_commit", "numpy_version", "pinocchio_version")
    assert {"mode", "instance_id", "source", "status", "reason"} <= set(SNAPSHOT_STRING_COLUMNS)
    assert not set(SNAPSHOT_STRING_COLUMNS) & {"k", "k_star", "success", "iterations"}
    assert set(TIMING_COLUMNS) == {
        "solve_time_median_s", "solve_time_p95_s", "build_time_median_s", "wall_s",
        "solve_time_p99_s", "solve_time_max_s", "deadline_misses",
        "harness_overhead_us_median", "step_time_median_s", "solve_time_s", "build_time_s",
    }
    assert len(DOC_COLUMNS) == len(COLUMNS) == len(set(RUN_COLUMNS) | set(SNAPSHOT_COLUMNS))
    shared = [c for c in SNAPSHOT_COLUMNS if c in RUN_COLUMNS]
    assert shared == [c for c in RUN_COLUMNS if c in SNAPSHOT_COLUMNS]  # one order for both
    assert BY_NAME["velocity_limit"].unit == "rad/s" and BY_NAME["velocity_limit"].table == "runs"


def test_run_metrics_of_a_hand_trace():
    """Three steps worked out by hand; the final error counts in the position errors."""
    trace = pd.DataFrame(
        {
            "k": [1.0, 2.0, 3.0],
            "k_star": [2.0, 2.0, math.nan],  # the last step has no k*: left out of k_opt
            "pos_err": [3e-4, 4e-4, 0.0],
            "bound_violation": [0.0, 0.01, 0.0],
            "eq_residual": [1e-9, 2e-9, 3e-9],
            "solve_time_s": [1e-5, 3e-5, 2e-5],
            "build_time_s": [1e-6, 1e-6, 4e-6],
            "ok": [True, False, True],
        }
    )
    m = run_metrics(trace, "completed", 1.5, final_err=1e-4, wall_s=0.25)
    assert tuple(m) == RUN_METRICS
    err = np.array([3e-4, 4e-4, 0.0, 1e-4])
    assert m["k_opt_mean"] == pytest.approx(0.75) and m["k_opt_min"] == pytest.approx(0.5)
    assert m["pos_err_max_m"] == pytest.approx(4e-4)
    assert m["pos_err_rms_m"] == pytest.approx(math.sqrt(np.mean(err**2)))
    assert m["vel_violation_max"] == pytest.approx(0.01)
    assert m["eq_residual_max"] == pytest.approx(3e-9)
    assert m["solve_time_median_s"] == pytest.approx(2e-5)
    assert m["solve_time_p95_s"] == pytest.approx(2e-5 + 0.9 * 1e-5)  # linear interpolation
    assert m["build_time_median_s"] == pytest.approx(1e-6)
    assert (m["failures"], m["steps"], m["status"]) == (1, 3, "completed")
    assert (m["task_time_s"], m["wall_s"]) == (1.5, 0.25)
