"""Suites: bundled suites parse and expand as documented; run_id is stable; bad files fail
with one line naming the file, the key and the problem."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from toknet_bench import ToknetError
from toknet_bench.suite import load_suite, parse_suite, suite_names

MINIMAL = {
    "name": "t",
    "solvers": ["exact"],
    "paths": [{"name": "c", "kind": "circle", "size": 0.05, "duration": 2.0}],
    "noise": [{"name": "none", "velocity_limit": 0.3}],
}


def test_bundled_suites_load():
    assert {"paper", "quick", "robots", "noise-channels"} <= set(suite_names())
    for name in suite_names():
        assert load_suite(name).runs


def test_paper_suite_expands_to_the_documented_run_count():
    suite = load_suite("paper")
    # 2 paths × 1 seed × (19 solvers for none and base + 12 for each of level1-3)
    assert len(suite.runs) == 2 * (2 * 19 + 3 * 12) == 148
    assert len({r.run_id for r in suite.runs}) == 148
    per_noise = {n: sum(r.noise.name == n for r in suite.runs) for n in limits_names()}
    assert per_noise == {"none": 38, "base": 38, "level1": 24, "level2": 24, "level3": 24}
    limits = {r.noise.name: r.velocity_limit for r in suite.runs}
    assert limits == {"none": 0.3, "base": 0.3, "level1": 0.6, "level2": 0.6, "level3": 0.6}


def limits_names():
    return ["none", "base", "level1", "level2", "level3"]


def test_run_id_is_stable_across_processes():
    ids = [r.run_id for r in load_suite("quick").runs]
    code = (
        "from toknet_bench.suite import load_suite; "
        "print(' '.join(r.run_id for r in load_suite('quick').runs))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ids


def test_run_id_changes_with_any_setting():
    a = parse_suite(MINIMAL).runs[0].run_id
    b = parse_suite({**MINIMAL, "control_dt": 5e-4}).runs[0].run_id
    c = parse_suite({**MINIMAL, "seeds": [1]}).runs[0].run_id
    assert len({a, b, c}) == 3


def test_solvers_override_and_unknown_solver_lists_known():
    suite = parse_suite(MINIMAL, solvers=["daqp", "rnn"])
    assert suite.solvers == ["daqp", "rnn"]
    with pytest.raises(ToknetError, match="unknown solver 'nope'; known solvers: .*daqp"):
        parse_suite(MINIMAL, solvers=["nope"])


@pytest.mark.parametrize(
    "change, match",
    [
        ({"bogus": 1}, "top level: unknown key 'bogus'"),
        ({"control_dt": float("nan")}, "control_dt: must be a finite number"),
        ({"control_dt": -1e-3}, "control_dt: must be > 0"),
        ({"t_max": 0}, "t_max: must be > 0"),
        ({"robots": ["r2d2"]}, r"robots\[0\].name: unknown robot 'r2d2'"),
        ({"paths": [{"name": "c", "kind": "helix", "size": 1, "duration": 1}]}, "path kind"),
        ({"paths": [{"name": "c", "kind": "circle", "duration": 1}]}, "missing key 'size'"),
        ({"noise": [{"name": "n", "preset": "loud"}]}, "unknown noise preset 'loud'"),
        ({"noise": [{"name": "n", "channel": "ether"}]}, "unknown channel 'ether'"),
        ({"noise": [{"name": "n", "amplitudes": [1.0], "frequencies": []}]}, "frequencies"),
        ({"noise": [{"name": "n", "velocity_limit": 1e-300}]}, "path infeasible"),
        ({"seeds": ["a"]}, "seeds: must be a non-empty list of integers"),
        ({"profile": "fastest"}, "profile: unknown profile 'fastest'"),
        ({"failure_policy": "pray"}, "failure_policy: must be"),
        ({"noise": [{"name": "n", "solvers": ["warp"]}]}, "unknown solver 'warp'"),
    ],
)
def test_bad_suites_name_the_problem(change, match):
    with pytest.raises(ToknetError, match=match) as info:
        parse_suite({**MINIMAL, **change}, "my.toml")
    assert str(info.value).startswith("my.toml: ")
    assert "\n" not in str(info.value)


def test_broken_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[[paths]\n")
    with pytest.raises(ToknetError, match="bad.toml: invalid TOML"):
        load_suite(bad)
    with pytest.raises(ToknetError, match="suite file not found"):
        load_suite(tmp_path / "missing.toml")
    with pytest.raises(ToknetError, match="unknown suite 'nosuch'; bundled suites: .*paper"):
        load_suite("nosuch")


def test_suite_file_round_trip(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(textwrap.dedent("""
        name = "mine"
        robots = [{ name = "panda" }]
        solvers = ["exact", "daqp"]
        seeds = [0, 1]
        [[paths]]
        name = "poly"
        kind = "polyline"
        duration = 2.0
        waypoints = [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.05, 0.05, 0.0]]
        [[noise]]
        name = "act"
        channel = "actuation"
        amplitudes = [0.01]
        frequencies = [5.0]
        phases = [0.0]
    """))
    suite = load_suite(f)
    assert len(suite.runs) == 4 and {r.robot for r in suite.runs} == {"panda"}
    assert suite.runs[0].noise.channel == "actuation"


def test_seeded_start_jitter():
    from toknet_bench import load_robot

    suite = parse_suite({**MINIMAL, "seeds": [0, 1], "q0_jitter": 0.05})
    robot = load_robot("paper-arm")
    a, b = (r.start(robot) for r in suite.runs)
    assert not (a == b).all() and np.abs(a - robot.q0).max() < 0.3
    np.testing.assert_array_equal(a, suite.runs[0].start(robot))  # deterministic per seed
    assert (parse_suite(MINIMAL).runs[0].start(robot) == robot.q0).all()
