"""The scaling study's pieces (issue 34): the ``null`` controller (the harness's floor) and the
``scaling`` suite, on the local pool and on Dask."""

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from toknet_bench import Circle, ToknetError, load_robot
from toknet_bench.loop.controllers import controller_availability, make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate


def _lp_k(J, rdot, limit):
    """max k s.t. Jθ̇ = kṙ_d, |θ̇| ≤ limit, k ≥ 0, by HiGHS, built here directly."""
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([J, -rdot[:, None]]),
                  b_eq=np.zeros(len(rdot)), bounds=[(-v, v) for v in limit] + [(0, None)],
                  method="highs")
    assert res.status == 0
    return res.x[-1]


@pytest.mark.parametrize("name", ["paper-arm", "chain-40"])
def test_null_controller_solves_nothing_and_holds_the_start(name):
    """Every step: θ stays θ(0) exactly, s and k stay 0, no solve time; the rest of the step
    runs as for a solver: the trace's k* is the LP's at θ(0) for the path's start velocity."""
    robot = load_robot(name)
    path = Circle(robot.position(robot.q0), 0.05, 1.0, "xy")
    res = simulate(robot, path, make_controller("null"), RolloutSettings(t_max=0.2))
    m, tr = res.metrics, res.trace
    assert m["status"] == "t_max_reached" and m["steps"] == 200 == len(tr)
    theta = tr[[f"theta_{j}" for j in range(robot.nq)]].to_numpy()
    assert (theta == robot.q0).all()
    assert (tr["s"] == 0).all() and (tr["k"] == 0).all() and (tr["solve_time_s"] == 0).all()
    expected = _lp_k(robot.jacobian(robot.q0), path.velocity(0.0), robot.velocity_limit)
    np.testing.assert_allclose(tr["k_star"], expected, rtol=1e-9)
    assert math.isfinite(m["harness_overhead_us_median"])


def test_null_is_listed_and_takes_no_options():
    assert controller_availability()["null"] == (True, "", "baseline")
    with pytest.raises(ToknetError, match="solver 'null' takes no options"):
        make_controller("null", c0=1.0)
    ctrl = make_controller("null", failure_policy="stop")  # the suite's policy: ignored
    assert not ctrl.solves_formulation
    with pytest.raises(ToknetError, match="solver 'null' has no snapshot mode"):
        ctrl.snapshot(None, 1.0, 1e-6, cold=True, budget_eps=1.0)


def _scaling_subset() -> dict:
    """The bundled scaling suite cut to two sizes and three controllers (both tasks), with
    the number of steps cut: the same file otherwise."""
    import tomllib

    from toknet_bench.bundled import suites_dir

    data = tomllib.loads((suites_dir() / "scaling.toml").read_text())
    data.update(name="scaling-subset", t_max=0.05, solvers=["null", "exact", "piqp"],
                robots=["chain-7", "chain-40"])
    data.pop("snapshots")
    return data


def test_the_scaling_suite_on_dask_equals_the_local_pool(tmp_path):
    """The same runs from the local pool and from ``executor="dask"`` without a scheduler
    (the local Dask cluster it starts): runs.csv equal outside the timing columns, the
    traces' θ equal; both tasks ran (m = 3 and 6: the pose runs have an orientation error)."""
    pytest.importorskip("dask.distributed")
    import pandas as pd

    from toknet_bench.columns import TIMING_COLUMNS
    from toknet_bench.results.store import read_table
    from toknet_bench.run.runner import run_suite
    from toknet_bench.suite.load import parse_suite

    suite = parse_suite(_scaling_subset(), "scaling.toml (subset)")
    assert len(suite.runs) == 12
    run_suite(suite, tmp_path / "local", jobs=1, report=False, progress=False)
    run_suite(suite, tmp_path / "dask", executor="dask", jobs=2, report=False, progress=False)
    frames = []
    for out in ("local", "dask"):
        df = read_table(tmp_path / out / "runs.csv")
        frames.append(df.drop(columns=[c for c in TIMING_COLUMNS if c in df.columns])
                      .sort_values("run_id").reset_index(drop=True))
    pd.testing.assert_frame_equal(*frames)
    a = frames[0]
    assert (a["status"] != "failed").all(), a[["solver", "reason"]]
    assert set(a["solver"]) == {"null", "exact", "piqp"}
    assert a["orient_err_max_rad"].notna().sum() == 6  # the pose runs
    for r in a["run_id"]:
        ta, tb = (pd.read_parquet(tmp_path / out / "traces" / f"{r}.parquet")
                  for out in ("local", "dask"))
        cols = [c for c in ta.columns if c.startswith("theta_") or c in ("s", "k", "k_star")]
        pd.testing.assert_frame_equal(ta[cols], tb[cols])


def test_a_controller_named_null_is_read_back_by_name(tmp_path):
    """runs.csv as the store writes it (NaN as an empty cell): read_table keeps the text
    'null' (pandas' default reads it as missing) and an empty cell is still NaN."""
    import pandas as pd

    from toknet_bench.results.store import read_table

    path = tmp_path / "runs.csv"
    pd.DataFrame({"solver": ["null", "daqp"], "k": [math.nan, 1.5]}).to_csv(path, index=False)
    assert pd.read_csv(path)["solver"].isna().tolist() == [True, False]  # why it is needed
    df = read_table(path)
    assert df["solver"].tolist() == ["null", "daqp"]
    assert math.isnan(df["k"][0]) and df["k"][1] == 1.5
