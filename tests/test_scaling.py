"""The scaling page (results/scaling.py, report/scaling_page.py; docs/design.md §6): the power
law fit against numpy.polyfit and scipy.stats.linregress on synthetic data with a known
exponent, the per-N table, ``n_joints``/``task_dim`` as recorded, and the page itself."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from toknet_bench.report import build_report
from toknet_bench.results.scaling import power_fit, size_table
from toknet_bench.results.store import ResultsStore

try:  # the quick run made once by test_report.py
    from test_report import quick_results
except ImportError:  # pragma: no cover - other import modes
    from tests.test_report import quick_results

N = np.array([7, 14, 28, 56, 112, 224], dtype=float)


def test_power_fit_is_the_least_squares_line_on_log_log_with_a_t_interval():
    """t = 2e-6 N^1.5 with 5 % log-normal noise: the exponent and coefficient are polyfit's
    on log-log, the interval linregress's slope ± t_{0.975, k−2} × its standard error, and it
    holds the known exponent."""
    rng = np.random.default_rng(7)
    t = 2e-6 * N ** 1.5 * np.exp(rng.normal(0, 0.05, N.size))
    f = power_fit(N, t)
    slope, intercept = np.polyfit(np.log(N), np.log(t), 1)
    assert f.exponent == pytest.approx(slope, rel=1e-12)
    assert f.coefficient == pytest.approx(math.exp(intercept), rel=1e-10)
    lr = stats.linregress(np.log(N), np.log(t))
    half = stats.t.ppf(0.975, N.size - 2) * lr.stderr
    assert (f.low, f.high) == pytest.approx((lr.slope - half, lr.slope + half), rel=1e-10)
    assert f.points == 6
    np.testing.assert_allclose(f.at(N), np.exp(intercept) * N ** slope, rtol=1e-10)


def test_the_interval_covers_the_known_exponent_95_times_in_100():
    """Over 2000 noisy data sets (5 % log-normal noise, six sizes) the interval holds the
    generating exponent 1.5 in 95 % of them (± 4 binomial standard deviations, 0.02): a
    normal quantile instead of Student's (four degrees of freedom) would cover 88 %."""
    rng = np.random.default_rng(11)
    noise = np.exp(rng.normal(0, 0.05, (2000, N.size)))
    fits = [power_fit(N, 2e-6 * N ** 1.5 * e) for e in noise]
    covered = np.mean([f.low <= 1.5 <= f.high for f in fits])
    assert abs(covered - 0.95) < 0.02


def test_power_fit_recovers_an_exact_power_law_and_says_when_it_cannot():
    f = power_fit(N, 3e-5 * N ** 2.25)
    assert f.exponent == pytest.approx(2.25, rel=1e-12)
    assert f.high - f.low < 1e-9 and f.coefficient == pytest.approx(3e-5, rel=1e-10)
    two = power_fit([8, 32], [1e-5, 4e-5])  # exponent 1, no interval from two points
    assert two.exponent == pytest.approx(1.0, rel=1e-12) and math.isnan(two.low)
    assert math.isnan(power_fit([8, 8, 8], [1.0, 2.0, 3.0]).exponent)  # one N
    # a failed or zero time is no point: the rest still fit
    f = power_fit([4, 8, 16, 32], [1.0, 2.0, math.nan, 0.0])
    assert f.points == 2 and f.exponent == pytest.approx(1.0, rel=1e-12)


def _run(solver: str, n: int, seed: int, solve: float, **kw) -> dict:
    row = {"suite": "sz", "robot": f"chain{n}", "path": "circle", "noise": "none",
           "channel": "state", "seed": seed, "solver": solver, "profile": "default",
           "run_id": f"{solver}-{n}-{seed}", "status": "completed", "n_joints": n,
           "task_dim": 3, "solve_time_median_s": solve, "harness_overhead_us_median": 20.0 * n,
           "wall_s": 4 * solve * 1000, "steps": 1000, "solver_valid": True,
           "solver_invalid_reason": "", "sweep_axis": ""}
    row.update(kw)
    return row


def test_size_table_takes_medians_of_the_completed_nominal_runs():
    runs = pd.DataFrame([
        _run("daqp", 8, 0, 1e-5), _run("daqp", 8, 1, 6e-5), _run("daqp", 8, 2, 2e-5),
        _run("daqp", 8, 3, 9.0, status="failed"),  # not completed: left out
        _run("daqp", 8, 4, 9.0, sweep_axis="epsilon"),  # swept: left out
        _run("daqp", 16, 0, 4e-5),
    ])
    table = size_table(runs).set_index("n_joints")
    assert table.loc[8, "runs"] == 3 and table.loc[16, "runs"] == 1
    assert table.loc[8, "solve_time_s"] == pytest.approx(2e-5, rel=1e-12)
    assert table.loc[8, "harness_s"] == pytest.approx(160e-6, rel=1e-12)
    assert table.loc[8, "step_s"] == pytest.approx(8e-5, rel=1e-12)  # wall 4·t·1000 / 1000
    assert table.loc[16, "solver_share"] == pytest.approx(0.25, rel=1e-12)


def test_the_share_is_of_the_loop_step_where_the_run_records_it():
    """solver_share = solve_time_median_s / step_time_median_s (the loop step's median, not the
    wall time per step with the run's set-up and its k* checks); a run without the column (an
    older results folder) falls back to wall_s / steps."""
    runs = pd.DataFrame([_run("daqp", 8, 0, 1e-5, step_time_median_s=2e-5),
                         _run("daqp", 16, 0, 1e-5, step_time_median_s=math.nan)])
    table = size_table(runs).set_index("n_joints")
    assert table.loc[8, "solver_share"] == pytest.approx(0.5, rel=1e-12)
    assert table.loc[8, "step_s"] == pytest.approx(4e-5, rel=1e-12)  # wall per step
    assert table.loc[16, "solver_share"] == pytest.approx(0.25, rel=1e-12)  # wall 4·t per step


def test_the_null_floor_counts_at_t_max_and_has_no_share():
    """The null controller's runs end at t_max by design: they are the floor (harness time
    per N) and have no solver share; another solver's t_max_reached run stays out."""
    runs = pd.DataFrame([
        _run("null", 8, 0, 0.0, status="t_max_reached", harness_overhead_us_median=7.0),
        _run("null", 8, 1, 0.0, status="failed"),  # failed: left out, as any solver's
        _run("daqp", 8, 0, 1e-5, status="t_max_reached"),
    ])
    table = size_table(runs)
    assert table["solver"].tolist() == ["null"] and table["runs"].tolist() == [1]
    assert table["harness_s"].iat[0] == pytest.approx(7e-6, rel=1e-12)
    assert math.isnan(table["solver_share"].iat[0])


def _folder(tmp_path, sizes: tuple[int, ...]) -> ResultsStore:
    store = ResultsStore(tmp_path)
    store.run_dir.mkdir(parents=True)
    for n in sizes:
        for solver, c, p in (("daqp", 1e-7, 1.5), ("rnn-nt", 3e-6, 1.0)):
            for seed in (0, 1):
                rec = _run(solver, n, seed, c * n ** p * (1.1 if seed else 1.0))
                (store.run_dir / f"{rec['run_id']}.json").write_text(json.dumps(rec))
    store.rebuild_tables()
    return store


def test_the_page_appears_with_more_than_one_n_and_shows_each_fit(tmp_path):
    """Four sizes: scaling.html with, per solver, the fitted exponent of the medians (the
    seeds' times differ by a constant factor, so the exponent is the generating one) and the
    index links it; one size: no page (a stale one removed) and no link."""
    store = _folder(tmp_path / "four", (7, 14, 28, 56))
    index = build_report(store.root).read_text()
    page = (store.root / "scaling.html").read_text()
    assert 'href="scaling.html"' in index
    rows = re.findall(r"<tr><td>([\w-]+)</td><td class=\"num\" data-sort=\"([^\"]+)\">",
                      page.split('id="scaling-sz-m3-fits"', 1)[1])
    assert [(s, float(p)) for s, p in rows] == [("daqp", pytest.approx(1.5, rel=1e-9)),
                                              ("rnn-nt", pytest.approx(1.0, rel=1e-9))]
    figs = json.loads(re.search(r'id="figures">(.*?)</script>', page, re.S).group(1))
    assert {"scaling-sz-m3-time", "scaling-sz-m3-harness", "scaling-sz-m3-networks"} <= set(figs)
    time_fig = figs["scaling-sz-m3-time"]
    assert time_fig["layout"]["xaxis"]["type"] == time_fig["layout"]["yaxis"]["type"] == "log"
    one = _folder(tmp_path / "one", (7,))
    (one.root / "scaling.html").write_text("stale")
    assert 'href="scaling.html"' not in build_report(one.root).read_text()
    assert not (one.root / "scaling.html").exists()


def test_runs_and_snapshots_record_the_robot_size(tmp_path_factory):
    """The quick suite's paper arm has 7 joints and a position task (m = 3): every run and
    every snapshot row says so."""
    root = quick_results(tmp_path_factory)
    for name in ("runs.csv", "snapshots.csv"):
        table = pd.read_csv(root / name)
        assert set(table["n_joints"]) == {7} and set(table["task_dim"]) == {3}, name
