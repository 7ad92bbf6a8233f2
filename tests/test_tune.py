"""``toknet-bench tune``: search spaces, seeded and resumable studies, the output profile."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import optuna
import pandas as pd
import pytest

from toknet_bench import cli
from toknet_bench.run.snapshots import make_instances
from toknet_bench.run.tune import tune
from toknet_bench.run.tune_study import search_space
from toknet_bench.solvers import make_solver, validate_profile, verify
from toknet_bench.solvers.profiles import load_profile
from toknet_bench.solvers.settings import LIBRARIES
from toknet_bench.suite.load import load_suite

#: A tiny suite on the paper arm: one 2 s circle, noise-free, 5 + 5 snapshot instances.
TINY = """
name = "tiny"
robots = ["paper-arm"]
solvers = ["exact", "daqp", "proxqp-native"]
profile = "default"
epsilon = 1e-4
control_dt = 1e-3
t_max = 2.0

[[paths]]
name = "circle"
kind = "circle"
size = 0.025
duration = 2.0
plane = "xy"

[[noise]]
name = "none"
preset = "none"
velocity_limit = 0.3
"""
SNAPS = """
[snapshots]
rollout_instances = 5
random_instances = 5
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    path = tmp_path_factory.mktemp("suite") / "tiny.toml"
    path.write_text(TINY + SNAPS)
    return str(path)


@pytest.fixture(scope="module")
def instances(tiny):
    return make_instances(load_suite(tiny))


def _trials(db, name):
    study = optuna.load_study(study_name=name, storage=f"sqlite:///{db}")
    state = optuna.trial.TrialState
    return [t for t in study.trials if t.state in (state.COMPLETE, state.PRUNED)]


# every library whose adapters declare a search space, and solver names that use it
SPACE_SOLVERS = [lib.name for lib in LIBRARIES.values() if lib.search_space]
SPACE_SOLVERS += ["osqp-native", "proxqp-native", "clarabel-native"]


def test_every_library_but_quadprog_has_a_space():
    assert set(SPACE_SOLVERS) >= {"osqp", "proxqp", "clarabel", "daqp", "highs", "piqp", "scs"}
    assert search_space("quadprog") == () and search_space("exact") == ()


@pytest.mark.parametrize("solver", SPACE_SOLVERS)
def test_space_values_accepted_by_the_installed_solver(solver, instances):
    """Sampled values of every entry pass validate_profile and the solver takes them."""
    space = search_space(solver)
    assert space
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    for _ in range(2):
        trial = study.ask()
        values = {p.name: p.suggest(trial) for p in space}
        assert set(values) == {p.name for p in space}
        profile = load_profile("default").with_overrides(solver, **values)
        validate_profile(profile)  # a name the solver does not have raises
        sol = make_solver(solver, profile).solve(instances[0].qp)
        assert sol.status != "exception", sol.reason  # a value it refuses would raise


def test_misspelled_space_entry_is_rejected():
    profile = load_profile("default").with_overrides("osqp", eps_prim_infeas=1e-6)
    with pytest.raises(Exception, match="eps_prim_infeas"):
        validate_profile(profile)


def test_seeded_resumable_and_used_by_run(tiny, tmp_path, capsys):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    tune(tiny, ["proxqp-native"], trials=3, out=a, seed=7, progress=False)
    tune(tiny, ["proxqp-native"], trials=3, out=b, seed=7, progress=False)
    ta, tb = _trials(tmp_path / "a.optuna.db", "tiny:proxqp-native"), \
        _trials(tmp_path / "b.optuna.db", "tiny:proxqp-native")
    assert [t.params for t in ta] == [t.params for t in tb]
    assert ta[0].params == {} and ta[0].user_attrs["baseline"]  # trial 0: current settings
    assert len(ta[1].params) == len(search_space("proxqp-native"))
    tune(tiny, ["proxqp-native"], trials=3, out=tmp_path / "c.toml", seed=8, progress=False)
    assert [t.params for t in _trials(tmp_path / "c.optuna.db", "tiny:proxqp-native")][1:] != \
        [t.params for t in ta][1:]

    # --resume continues: 3 -> 5 trials, the first 3 not recomputed
    assert cli.main(["tune", tiny, "--solvers", "proxqp-native", "--trials", "5", "--out", str(a),
                     "--seed", "7", "--resume", "--quiet"]) == 0
    after = _trials(tmp_path / "a.optuna.db", "tiny:proxqp-native")
    assert len(after) == 5
    assert [(t.datetime_start, t.value) for t in after[:3]] == \
        [(t.datetime_start, t.value) for t in ta]
    # without --resume the study starts again
    tune(tiny, ["proxqp-native"], trials=2, out=a, seed=7, progress=False)
    again = _trials(tmp_path / "a.optuna.db", "tiny:proxqp-native")
    assert len(again) == 2 and again[0].datetime_start > after[-1].datetime_start

    # the output profile loads, validates, keeps the suite profile's figures
    res = tune(tiny, ["proxqp-native"], trials=4, out=a, seed=7, progress=False)
    prof = load_profile(str(a))
    validate_profile(prof)
    base = load_profile("default")
    assert (prof.tolerance, prof.time_limit_s, prof.map_tolerance, prof.description) == \
        (base.tolerance, base.time_limit_s, base.map_tolerance, base.description)
    (row,) = res.solvers
    assert prof.section("proxqp-native") == row.settings
    doc = json.loads((tmp_path / "a.tuning.json").read_text())
    assert doc["solvers"][0]["solver"] == "proxqp-native" and doc["mode"] == "cold"
    assert pd.read_csv(tmp_path / "a.tuning.csv")["solver"].tolist() == ["proxqp-native"]
    if row.changed:  # validated on the closed loop: the suite's one run, twice
        assert row.closed_loop["runs"] == 1
        assert (tmp_path / "a.default" / "runs.csv").is_file()
        assert (tmp_path / "a.tuned" / "runs.csv").is_file()
    else:
        assert row.note.startswith("keeps defaults")
        assert row.closed_loop is None
    capsys.readouterr()

    # run --profile FILE.toml uses it
    assert row.changed  # default proxqp-native: false infeasibility on 7 of 10 states
    out = tmp_path / "res"
    assert cli.main(["run", tiny, "--profile", str(a), "--out", str(out), "--solvers",
                     "proxqp-native", "--quiet"]) == 0
    assert set(pd.read_csv(out / "runs.csv")["profile"]) == {"a"}
    meta = json.loads((out / "meta.json").read_text())
    assert json.dumps(meta, sort_keys=True).count(json.dumps(row.settings, sort_keys=True)[1:-1])
    solver = make_solver("proxqp-native", load_profile(str(a)))
    assert {k: solver.settings[k] for k in row.settings} == row.settings


def test_proxqp_false_infeasible_removed_by_its_infeasibility_tolerances(tiny, instances):
    """The paper arm's states where default ProxQP (cold and native) reports
    PRIMAL_INFEASIBLE although k* exists; its own infeasibility tolerances fix them."""
    base = load_profile("default")
    low = {p.name: p.low for p in search_space("proxqp")
           if p.name in ("eps_primal_inf", "eps_dual_inf")}
    assert set(low) == {"eps_primal_inf", "eps_dual_inf"}
    for solver in ("proxqp", "proxqp-native"):
        default = make_solver(solver, base)
        tuned = make_solver(solver, base.with_overrides(solver, **low))
        hits = 0
        for inst in instances:
            sol = default.solve(inst.qp)
            if sol.status != "PROXQP_PRIMAL_INFEASIBLE":
                continue
            hits += 1
            assert math.isfinite(inst.k_star) and inst.k_star > 0  # feasible: k* exists
            fixed = tuned.solve(inst.qp)
            ver = verify(inst.qp, fixed, inst.k_star, base.tolerance)
            assert fixed.found and abs(fixed.k - inst.k_star) <= 1e-6 * inst.k_star, ver
        assert hits >= 2, solver

    res = tune(tiny, ["proxqp-native"], trials=5, seed=0, progress=False)
    (row,) = res.solvers
    assert row.default.failed_statuses.get("PROXQP_PRIMAL_INFEASIBLE", 0) >= 2
    assert row.changed and row.tuned.successes > row.default.successes
    assert row.tuned.failed_statuses.get("PROXQP_PRIMAL_INFEASIBLE", 0) == 0
    assert res.profile.section("proxqp-native") == row.settings


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--trials", "0"], "argument --trials: must be an integer >= 1"),
        (["--trials", "-3"], "argument --trials: must be an integer >= 1"),
        (["--solvers", "nosuch"], "unknown solver 'nosuch'"),
        (["--solvers", "rnn-nt"], "recurrent network"),
        (["--out", "x.json"], "--out must name a .toml file"),
    ],
)
def test_bad_input_one_line_exit_2(tiny, tmp_path, capsys, args, expect):
    if "--out" not in args:
        args = [*args, "--out", str(tmp_path / "t.toml")]
    assert cli.main(["tune", tiny, *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expect in err


def test_suite_without_snapshots_exit_2(tmp_path, capsys):
    path = tmp_path / "nosnap.toml"
    path.write_text(TINY)
    assert cli.main(["tune", str(path), "--out", str(tmp_path / "t.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no snapshot instances" in err


def test_pick_is_the_earliest_within_the_scatter_of_the_fastest():
    """Hand cases of tune_study.pick: trial numbers → their re-timed SGMs [s]."""
    from toknet_bench.run.tune_study import TIME_FLOOR, pick

    assert TIME_FLOOR == 1.5  # compare's floor: single timings scatter by up to 1.5x
    flat = [1.0] * 5
    # no scatter: the band is its floor; 1/0.7 = 1.43x faster is no gain, 1/0.6 = 1.67x is
    assert pick({0: flat, 3: [0.7] * 5})[:2] == (0, 1.5)
    assert pick({0: flat, 3: [0.6] * 5})[0] == 3
    assert pick({0: flat, 3: [0.6] * 5, 5: [0.45] * 5})[0] == 3  # 3 is within 1.5 of 5
    # scatter: rounds 1.0, 1.2, 0.8, 1.1, 0.9 (x 0.7 for trial 1); logs about the median 0,
    # ±0.182/0.223/0.095/0.105: MAD 0.1054, σ = 0.1562, band e^(3σ) = 1.598 > 0.8/0.56
    noisy = [1.0, 1.2, 0.8, 1.1, 0.9]
    number, band, best = pick({0: noisy, 1: [0.7 * x for x in noisy]})
    assert number == 0 and band == pytest.approx(1.598, abs=1e-3)
    assert best == {0: 0.8, 1: pytest.approx(0.56)}  # the best round: load only adds time
    assert pick({0: noisy, 1: [0.6 * x for x in noisy]})[0] == 1  # 1/0.6 = 1.67 > 1.598


def test_pick_does_not_flip_under_timing_noise():
    """Trials 0, 4, 9 with true SGMs 1.0, 0.97, 0.5, measured with 5 % log-normal noise, five
    rounds: the pick is 9 on every draw (and 0 without trial 9), where the fastest single
    measurement (the former rule) flips between 0 and 4, and so does the fastest best round."""
    from toknet_bench.run.tune_study import pick

    truth = {0: 1.0, 4: 0.97, 9: 0.5}
    picks, picks_no9, single, fastest = set(), set(), set(), set()
    for seed in range(50):
        rng = np.random.default_rng(seed)
        sgms = {n: list(v * np.exp(rng.normal(0.0, 0.05, 5))) for n, v in truth.items()}
        picks.add(pick(sgms)[0])
        picks_no9.add(pick({n: v for n, v in sgms.items() if n != 9})[0])
        single.add(min((v[0], n) for n, v in sgms.items() if n != 9)[1])
        fastest.add(min((min(v), n) for n, v in sgms.items() if n != 9)[1])
    assert picks == {9} and picks_no9 == {0}
    assert single == {0, 4} and fastest == {0, 4}


def test_the_same_seed_draws_the_same_trials_beyond_the_start_up(tiny, tmp_path):
    """The study minimizes the failures alone (no timing), so TPE's trials after its 10
    random start-up trials repeat too: two studies of 13 trials with the same seed."""
    runs = []
    for name in ("a", "b"):
        tune(tiny, ["daqp"], trials=13, out=tmp_path / f"{name}.toml", seed=3, progress=False)
        runs.append(_trials(tmp_path / f"{name}.optuna.db", "tiny:daqp"))
    a, b = runs
    assert len(a) == 13 and [t.params for t in a] == [t.params for t in b]
    assert all(t.value == int(t.value) for t in a)  # failure counts


def test_judge_the_closed_loop_rule():
    """tune_validation.closed_loop_verdict: fewer completed runs, more failed steps, fewer
    solver_valid or meets_task runs reject; a slower median solve alone warns when accuracy
    was gained, else rejects."""
    from toknet_bench.run.tune_study import Score, SolverTuning
    from toknet_bench.run.tune_validation import closed_loop_verdict

    def case(default: dict, tuned: dict, snap_gain: bool = False) -> tuple[str, list[str]]:
        base = {"completed": 2, "failures": 0, "solver_valid": 0, "meets_task": 0,
                "solve_time_median_s": 2e-5}
        loop = {"runs": 2, **{f"default_{k}": v for k, v in {**base, **default}.items()},
                **{f"tuned_{k}": v for k, v in {**base, **tuned}.items()}}
        d, t = Score(10, 0, 1.0, 10.0), Score(10, 10 if snap_gain else 0, 1e-4, 0.0)
        o = SolverTuning("osqp-native", True, "", {}, 30, d, t, closed_loop=loop)
        return closed_loop_verdict(o)

    # the osqp-native: 2/2 → 2/2 completed, but 0 → 3 failed steps, 18 → 180 µs
    verdict, worse = case({"solve_time_median_s": 1.8e-5}, {"failures": 3,
                                                            "solve_time_median_s": 1.8e-4},
                          snap_gain=True)
    assert verdict == "rejected"
    assert worse == ["failed steps 0 → 3", "median solve time 1.8e-05 → 0.00018 s (10.0×)"]
    assert case({}, {"completed": 1})[0] == "rejected"
    assert case({"solver_valid": 2}, {"solver_valid": 1})[0] == "rejected"
    assert case({"meets_task": 1}, {"meets_task": 0})[0] == "rejected"
    slower = {"solve_time_median_s": 4e-5}  # 2x: beyond the 1.5 factor
    assert case({}, slower, snap_gain=True)[0] == "adopted with warning"
    assert case({}, {**slower, "meets_task": 1})[0] == "adopted with warning"
    assert case({}, slower)[0] == "rejected"
    assert case({}, {"solve_time_median_s": 2.9e-5}) == ("adopted", [])  # 1.45x: scatter
    assert case({"failures": 5}, {"failures": 0}) == ("adopted", [])


def test_a_setting_worse_in_closed_loop_is_rejected(tiny, tmp_path):
    """Settings that lose the closed loop (DAQP with 2 iterations: the run stops after 50
    consecutive failed steps; its defaults complete without a failure) are validated on the
    suite's run, rejected, and absent from the profile; the JSON and the terminal table say
    what got worse. (proxqp-native with 3 iterations was the case until issue 34: its default
    run here fails about 150 of 1200 steps and went over 50 in a row when J changed by one
    ulp.)"""
    from toknet_bench.run.runner import _Progress
    from toknet_bench.run.tune import TuneResult, _profile, summary_text
    from toknet_bench.run.tune_study import SolverTuning
    from toknet_bench.run.tune_validation import rejected_in_closed_loop

    suite = load_suite(tiny)
    bad = {"iter_limit": 2}
    o = SolverTuning("daqp", True, "tuned: trial 7", bad, 7, tried=dict(bad), trial=7)
    profile = _profile(suite, [o], "t")
    assert profile.section("daqp") == bad
    bar = _Progress(1, False)
    assert rejected_in_closed_loop(suite, profile, [o], None, 1, None, False, bar) is True
    c = o.closed_loop
    assert c["runs"] == 1 and (c["default_completed"], c["tuned_completed"]) == (1, 0)
    assert o.verdict == "rejected" and not o.changed and o.settings == {} and o.tried == bad
    assert o.worse[0] == "completed runs 1 → 0"
    assert _profile(suite, [o], "t").section("daqp") == {}
    text = summary_text(TuneResult("tiny", profile, [o], 0))
    assert "rejected" in text and "keeps its defaults" in text
    assert "warning: daqp: worse in closed loop: completed runs 1 → 0" in text
    doc = TuneResult("tiny", profile, [o], 0).as_json()["solvers"][0]
    assert doc["verdict"] == "rejected" and doc["worse"] == o.worse and doc["settings"] == {}


def test_twin_keeps_its_settings_when_only_the_twin_is_tuned():
    """[solvers.proxqp] is inherited by proxqp-native: the merged profile pins the inherited
    key to ProxQP's documented default (eps_primal_inf = 1e-4) in proxqp-native's section."""
    from toknet_bench.run.tune import merged_profile
    from toknet_bench.solvers.base import profile_settings

    base = load_profile("default")
    prof, unpinned = merged_profile(base, {"proxqp": {"eps_primal_inf": 1e-9}},
                                    ["proxqp-native", "osqp"], "t")
    assert prof.name == "t" and unpinned == {}
    assert profile_settings("proxqp", prof)["eps_primal_inf"] == 1e-9
    assert prof.section("proxqp-native") == {"eps_primal_inf": 1e-4}
    assert prof.section("osqp") == {}
    validate_profile(prof)


def test_results_folder_gets_tuning_json_and_lends_its_default_runs(tiny, tmp_path):
    res_dir = tmp_path / "results"
    assert cli.main(["run", tiny, "--out", str(res_dir), "--solvers", "proxqp-native",
                     "--quiet"]) == 0
    (record,) = (res_dir / "records" / "runs").glob("*.json")
    out = tmp_path / "t.toml"
    res = tune(tiny, ["proxqp-native"], trials=4, out=out, seed=7, progress=False,
               results=res_dir)
    doc = json.loads((res_dir / "tuning.json").read_text())
    assert doc == json.loads((tmp_path / "t.tuning.json").read_text())
    (row,) = res.solvers
    assert row.closed_loop is not None  # the default side is the results folder's run
    copied = tmp_path / "t.default" / "records" / "runs" / record.name
    assert json.loads(copied.read_text())["wall_s"] == json.loads(record.read_text())["wall_s"]
    status = json.loads(record.read_text())["status"]
    assert row.closed_loop["default_completed"] == (status == "completed")
    runs = pd.read_csv(res_dir / "runs.csv")
    assert row.closed_loop["default_failures"] == runs.failures.sum()
    assert row.closed_loop["default_meets_task"] == runs.meets_task.sum()


def test_cli_default_trials_is_the_library_default():
    from toknet_bench.run.tune import DEFAULT_TRIALS

    assert cli.DEFAULT_TRIALS == DEFAULT_TRIALS
    args = cli.build_parser().parse_args(["tune", "quick"])
    assert args.trials == DEFAULT_TRIALS and args.seed == 0 and not args.resume


def test_one_progress_bar_for_trials_and_validation(tiny, capfd, monkeypatch):
    """On a terminal (progress=True) the trials, the re-timing and both sides of the
    closed-loop validation tick one tqdm bar (it grows), with the failures and an ETA."""
    from tqdm import tqdm

    monkeypatch.setattr(tqdm, "monitor_interval", 0)  # no monitor thread: the runs fork
    res = tune(tiny, ["proxqp-native"], trials=3, seed=7, progress=True, jobs=1)
    assert res.solvers[0].closed_loop is not None  # validation ran: 2 runs on the same bar
    err = capfd.readouterr().err
    frames = [f for f in err.replace("\r", "\n").splitlines() if "task" in f and "|" in f]
    assert sum(" 0%|" in f for f in frames) == 1  # one bar started
    # 3 trials + 7 re-timing rounds (a tie on the fewest failures) + 2 validation runs
    assert frames[-1].lstrip().startswith("100%|") and "12/12" in frames[-1]
    # failures (the count of failed runs: proxqp-native's default run here is marginal, ~150
    # of its 1200 steps fail, and one ulp in J decides whether 50 come in a row) and time left
    assert re.search(r"failed=\d+", frames[-1]) and "<" in frames[-1]
