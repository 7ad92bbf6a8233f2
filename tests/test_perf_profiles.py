"""Performance profiles (Dolan–Moré; results/perf_profiles.py, docs/design.md §6) against
profiles computed by hand from a small hand-written snapshots.csv and runs table."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest

from toknet_bench.results.perf_profiles import (
    performance_ratios,
    run_profiles,
    snapshot_profiles,
    tau_grid,
)
from toknet_bench.results.store import ResultsStore

# Three solvers on four instances: r0, r1 from a rollout (cold and warm), x0, x1 random
# (cold only). "False": the solve failed (its time is not a solve time).
SNAPSHOTS_CSV = """\
suite,instance_id,source,solver,mode,solve_time_s,success
hand,r0,rollout,A,cold,1.0e-3,True
hand,r0,rollout,B,cold,2.0e-3,True
hand,r0,rollout,C,cold,4.0e-3,False
hand,r1,rollout,A,cold,3.0e-3,True
hand,r1,rollout,B,cold,1.5e-3,True
hand,r1,rollout,C,cold,1.5e-3,True
hand,x0,random,A,cold,5.0e-4,False
hand,x0,random,B,cold,5.0e-3,True
hand,x0,random,C,cold,1.0e-3,True
hand,x1,random,A,cold,1.0e-3,False
hand,x1,random,B,cold,2.0e-3,False
hand,x1,random,C,cold,3.0e-3,False
hand,r0,rollout,A,warm,2.0e-3,True
hand,r0,rollout,B,warm,1.0e-3,True
hand,r0,rollout,C,warm,1.0e-3,True
hand,r1,rollout,A,warm,1.0e-3,True
hand,r1,rollout,B,warm,4.0e-3,True
hand,r1,rollout,C,warm,3.0e-3,False
"""

INF = math.inf
#: The performance ratios by hand: per (set, mode), per solver, t / the fastest successful
#: time on each instance (∞: not solved; x0's fastest is C's 1 ms, A's faster solve failed;
#: nobody solved x1).
HAND = {
    ("rollout", "cold"): {"A": [1, 2], "B": [2, 1], "C": [INF, 1]},
    ("random", "cold"): {"A": [INF, INF], "B": [5, INF], "C": [1, INF]},
    ("all", "cold"): {"A": [1, 2, INF, INF], "B": [2, 1, 5, INF], "C": [INF, 1, 1, INF]},
    ("rollout", "warm"): {"A": [2, 1], "B": [1, 4], "C": [1, INF]},
    ("all", "warm"): {"A": [2, 1], "B": [1, 4], "C": [1, INF]},
}


def hand_rho(ratios: list[float], tau: float) -> float:
    """ρ(τ) by its definition: the share of the instances solved (a finite ratio) within
    τ × the fastest."""
    return sum(1 for r in ratios if r < INF and r <= tau) / len(ratios)


def _snaps() -> pd.DataFrame:
    return pd.read_csv(io.StringIO(SNAPSHOTS_CSV))


def test_snapshot_profiles_equal_the_hand_computed_ones():
    """Every (set, mode) of the hand table and no other (warm has no random instance); the
    ratios, and ρ at τ = 1, 2, 10 and ∞, equal the hand-computed ones."""
    profiles = {(p.set, p.mode): p for p in snapshot_profiles(_snaps())}
    assert set(profiles) == set(HAND)
    for key, by_solver in HAND.items():
        p = profiles[key]
        assert p.solvers == ["A", "B", "C"] and p.left_out == []
        for s, ratios in by_solver.items():
            np.testing.assert_allclose(p.ratios[s].to_numpy(), ratios, rtol=1e-12)
            for tau in (1.0, 2.0, 10.0, INF):
                assert p.rho(s, tau) == pytest.approx(hand_rho(ratios, tau), abs=0), (key, s)
    # the figures read off the hand table, written out: ties at τ = 1 count for both
    cold = profiles["all", "cold"]
    assert [float(cold.rho(s, 1.0)) for s in "ABC"] == [0.25, 0.25, 0.5]
    assert [float(cold.rho(s, 10.0)) for s in "ABC"] == [0.5, 0.75, 0.5]
    assert [float(cold.rho(s, INF)) for s in "ABC"] == [0.5, 0.75, 0.5]  # x1: nobody


def test_performance_profiles_csv_from_a_results_folder(tmp_path):
    """The store writes performance_profiles.csv: per (set, mode, solver), ρ at τ = 1 and on
    a grid up to the set's largest finite ratio, each the hand-computed value; columns.csv
    documents its columns."""
    store = ResultsStore(tmp_path)
    snaps = _snaps().assign(profile="default", robot="r", path="p", noise="none", channel="")
    store.snap_dir.mkdir(parents=True)
    snaps.to_parquet(store.snapshot_path("hand", "all"), index=False)
    store.rebuild_tables()
    table = pd.read_csv(tmp_path / "performance_profiles.csv")
    assert list(table.columns) == ["suite", "set", "mode", "solver", "tau", "rho"]
    for (set_, mode), by_solver in HAND.items():
        finite = [r for rs in by_solver.values() for r in rs if r < INF]
        for s, ratios in by_solver.items():
            rows = table[(table["set"] == set_) & (table["mode"] == mode)
                         & (table["solver"] == s)]
            taus = rows["tau"].to_numpy()
            assert taus[0] == 1.0 and taus[-1] == pytest.approx(max(finite), rel=1e-12)
            assert np.all(np.diff(taus) > 0)
            want = [hand_rho(ratios, t) for t in taus]
            np.testing.assert_array_equal(rows["rho"].to_numpy(), want)
    assert set(zip(table["set"], table["mode"], strict=True)) == set(HAND)
    doc = pd.read_csv(tmp_path / "columns.csv")
    assert {"tau", "rho", "set"} <= set(doc["column"])


def test_tau_grid_holds_one_the_doublings_the_decades_and_the_largest_ratio():
    grid = tau_grid(37.5)
    assert grid[0] == 1.0 and grid[-1] == 37.5
    for tau in (2.0, 4.0, 8.0, 16.0, 32.0, 10.0, 2 ** (1 / 8)):
        assert np.any(np.isclose(grid, tau, rtol=1e-12, atol=0)), tau
    assert not (grid > 37.5).any()
    np.testing.assert_array_equal(tau_grid(1.0), [1.0])


def test_a_zero_time_is_the_timer_floor_and_unsolved_problems_are_inf():
    times = pd.DataFrame({"A": [0.0, 2.0], "B": [1e-9, 1.0]})
    solved = pd.DataFrame({"A": [True, False], "B": [True, True]})
    r = performance_ratios(times, solved)
    assert r.to_numpy().tolist() == [[1.0, 1.0], [INF, 1.0]]


def test_closed_loop_profiles_over_the_cases():
    """Per case, each solver's median solver time per step against the fastest run that is
    solver_valid; a run that is not counts as unsolved; toppra-track (solver_valid n/a) is
    not profiled. C ran one case only: left out of the first profile, the second compares
    every solver on that case."""
    base = {"suite": "hand", "robot": "panda", "path": "circle", "noise": "none",
            "channel": "state", "status": "completed", "solver_invalid_reason": ""}
    rows = [  # case seed 0: A 10 µs, B 30 µs; seed 1: A 40 µs (not valid), B 20 µs
        dict(base, seed=0, solver="A", solve_time_median_s=1e-5, solver_valid=True),
        dict(base, seed=0, solver="B", solve_time_median_s=3e-5, solver_valid=True),
        dict(base, seed=1, solver="A", solve_time_median_s=4e-5, solver_valid=False),
        dict(base, seed=1, solver="B", solve_time_median_s=2e-5, solver_valid=True),
        dict(base, seed=0, solver="toppra-track", solve_time_median_s=1e-9, solver_valid=None,
             solver_invalid_reason="n/a: toppra-track does not solve (5)"),
        dict(base, seed=0, solver="C", solve_time_median_s=5e-6, solver_valid=True),
    ]
    runs = pd.DataFrame(rows)
    p, every = run_profiles(runs)
    assert (p.set, p.mode, p.solvers, p.left_out) == ("cases", "closed-loop", ["A", "B"], ["C"])
    assert (every.set, every.solvers, every.problems) == ("cases-of-every-solver",
                                                         ["A", "B", "C"], 1)
    assert every.ratios.iloc[0].tolist() == pytest.approx([2.0, 6.0, 1.0], rel=1e-12)
    np.testing.assert_allclose(p.ratios["A"].sort_values().to_numpy(), [1.0, INF])
    np.testing.assert_allclose(p.ratios["B"].sort_values().to_numpy(), [1.0, 3.0])
    assert [float(p.rho("A", t)) for t in (1, 2, 10)] == [0.5, 0.5, 0.5]
    assert [float(p.rho("B", t)) for t in (1, 2, 10)] == [0.5, 0.5, 1.0]


def test_report_draws_the_hand_profiles_beside_the_sgm_table(tmp_path):
    """index.html: per mode a figure with a panel per set (all, rollout, random; warm: the
    rollout's only), each solver's step curve through the hand-computed ρ at 1 and at each
    ratio, and the table of ρ at τ = 1, 2, 10."""
    import json
    import re

    from toknet_bench.report import build_report

    store = ResultsStore(tmp_path)
    store.snap_dir.mkdir(parents=True)
    _snaps().assign(profile="default", robot="r", path="p", noise="none", channel="").to_parquet(
        store.snapshot_path("hand", "all"), index=False)
    store.rebuild_tables()
    html = build_report(tmp_path).read_text()
    figs = json.loads(re.search(r'id="figures">(.*?)</script>', html, re.S).group(1))
    cold, warm = figs["profile-hand-cold"], figs["profile-hand-warm"]
    panels = {"x": ("all", "cold"), "x2": ("rollout", "cold"), "x3": ("random", "cold")}
    assert len(cold["data"]) == 9 and len(warm["data"]) == 3
    for tr in cold["data"] + warm["data"]:
        key = panels[tr["xaxis"]] if tr in cold["data"] else ("rollout", "warm")
        ratios = HAND[key][tr["name"]]
        assert tr["x"][0] == 1.0 and tr["line"]["shape"] == "hv"
        assert tr["y"] == [hand_rho(ratios, t) for t in tr["x"]]
        assert {r for r in ratios if 1 < r < INF} <= set(tr["x"])
    assert cold["layout"]["xaxis"]["type"] == "log"
    table = html.split('id="profile-hand-cold-all"', 1)[1].split("</table>", 1)[0]
    cells = re.findall(r'<td class="num"[^>]*>([0-9.]+)</td>', table)
    # A, B, C: ρ(1), ρ(2), ρ(10), solved
    assert cells == ["0.250", "0.500", "0.500", "0.500", "0.250", "0.500", "0.750", "0.750",
                     "0.500", "0.500", "0.500", "0.500"]
    assert html.index('id="sgm-hand-cold"') < html.index('id="profile-hand-cold"')


def test_a_problem_a_solver_ran_twice_is_solved_when_both_were_at_the_slower_time():
    """Two rows of one instance and solver (e.g. two profiles in one folder): solved only
    when both solved, at the larger of their times."""
    snaps = pd.DataFrame({
        "suite": "hand", "mode": "cold", "source": "rollout",
        "instance_id": ["p", "p", "p", "q", "q", "q"],
        "solver": ["A", "A", "B", "A", "A", "B"],
        "solve_time_s": [1e-3, 3e-3, 2e-3, 1e-3, 1e-3, 2e-3],
        "success": [True, True, True, True, False, True],
    })
    p = {x.set: x for x in snapshot_profiles(snaps)}["rollout"]
    assert p.ratios.loc["p"].tolist() == pytest.approx([1.5, 1.0], rel=1e-12)
    assert p.ratios.loc["q"].tolist() == [INF, 1.0]
