"""Suites: bundled suites parse and expand as documented; run_id is stable; bad files fail
with one line naming the file, the key and the problem."""

import hashlib
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from toknet_bench import ToknetError
from toknet_bench.problem.robots import PAPER_ARM_DH, URDF_ROBOTS, example_robot_data_dir
from toknet_bench.run.runner import select
from toknet_bench.solvers.profiles import load_profile
from toknet_bench.suite.load import load_suite, parse_suite, suite_names

UR5 = str(example_robot_data_dir() / URDF_ROBOTS["ur5"].urdf)
UR5_Q0 = list(URDF_ROBOTS["ur5"].q0)
DH = [list(row) for row in PAPER_ARM_DH]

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
        "from toknet_bench.suite.load import load_suite; "
        "print(' '.join(r.run_id for r in load_suite('quick').runs))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ids


def test_run_id_changes_with_any_setting():
    a = parse_suite(MINIMAL).runs[0].run_id
    b = parse_suite({**MINIMAL, "control_dt": 5e-4}).runs[0].run_id
    c = parse_suite({**MINIMAL, "seeds": [1]}).runs[0].run_id
    assert len({a, b, c}) == 3


def test_run_ids_match_main():
    """Every run of every bundled suite keeps the run_id main's code gave it (the ids were
    dumped from main before the Suite/RunConfig restructuring, tests/data/run_ids_main.json;
    issue 30 moved robots' ids on purpose, its feedback_gain 10 1/s, and added robustness's
    noise scale ×5; issue 33 added the noise-families suite, issue 32 the dynamics suite;
    DAQP's required eps_prox moved the daqp runs' ids, and only theirs)."""
    want = json.loads((Path(__file__).parent / "data" / "run_ids_main.json").read_text())
    assert set(want) == set(suite_names())
    for name, ids in want.items():
        assert sorted(r.run_id for r in load_suite(name).runs) == ids, name


def test_run_id_is_the_hash_of_the_documented_configuration():
    """run_id = sha256 of the canonical JSON of the flat configuration, computed here by hand."""
    cfg = parse_suite(MINIMAL).runs[0]
    canonical = {
        "suite": "t", "robot": "paper-arm", "seed": 0, "solver": "exact", "profile": "default",
        "path": {"name": "c", "kind": "circle", "size": 0.05, "duration": 2.0, "plane": "xy",
                 "waypoints": None},
        "noise": {"name": "none", "channel": "state", "bias": 0.0, "amplitudes": [],
                  "frequencies": [], "phases": [], "weights": None, "velocity_limit": 0.3,
                  "t_max": None, "design_frequency_scale": 1.0, "solvers": None},
        "epsilon": 1e-4, "control_dt": 1e-3, "t_max": 12.0, "k_max": math.inf, "rho": 0.0,
        "feedback_gain": 0.0, "orientation": False, "q0": None, "velocity_limit": 0.3,
        "failure_policy": "hold", "q0_jitter": 0.0,
        # what the solver takes from the profile: exact has no native settings under default
        "solver_settings": {"tolerance": 1e-6, "native": {}},
    }
    blob = json.dumps(canonical, sort_keys=True)
    assert cfg.run_id == hashlib.sha256(blob.encode()).hexdigest()[:12]


def test_runs_refer_to_the_suites_objects():
    suite = load_suite("noise-channels")
    profile = load_profile("default")
    assert suite.profile == profile and suite.epsilon == 1e-4
    assert [n.name for n in suite.noise] == ["actuation", "measurement", "base+bias",
                                             "base-mismatch10"]
    assert suite.noise[2].noise.bias == 5.0  # the preset's fields, with the bias replaced
    assert suite.noise[2].noise.amplitudes == (20.0, 30.0, 10.0)
    for cfg in suite.runs:
        assert cfg.robot is suite.robots[0] and cfg.profile is suite.profile
        assert any(cfg.noise is n for n in suite.noise)
        assert cfg.settings.control_dt == 1e-3 and cfg.settings.t_max == 4.0
        assert cfg.keys["profile"] == "default" and cfg.keys["robot"] == "paper-arm"
    # a noise case's t_max applies to its runs only
    s = parse_suite({**MINIMAL, "noise": [{"name": "short", "t_max": 3.0}, {"name": "none"}]})
    assert [r.settings.t_max for r in s.runs] == [3.0, 12.0]
    assert s.settings.t_max == 12.0


def test_describe_is_what_the_report_reads():
    suite = load_suite("noise-channels")
    d = suite.describe()
    json.dumps(d)  # meta.json material
    assert set(d) == {"digest", "description", "source", "profile", "order", "task"}
    # the task tolerances meta.json records: the suite's [task] table, the default for the key
    # it leaves out (acceleration_excess)
    assert d["task"] == {"position": 1e-3, "velocity_excess": 4e-2, "acceleration_excess": 1e-2,
                         "orientation": 1e-2, "torque_excess": 0.0}
    assert d["digest"] == suite.digest and len(d["digest"]) == 16
    assert d["description"].startswith("Actuation and measurement noise")
    assert d["source"].endswith("noise-channels.toml")
    assert set(d["profile"]) == {"name", "tolerance", "time_limit_s", "description", "solvers"}
    assert d["profile"]["name"] == "default"
    assert d["order"] == {
        "robots": ["paper-arm"],
        "paths": ["circle"],
        "noise": ["actuation", "measurement", "base+bias", "base-mismatch10"],
        "solvers": ["exact", "daqp", "osqp-native", "rnn", "rnn-nt"],
    }
    high = load_suite("quick", profile="high-accuracy").describe()["profile"]
    assert high["name"] == "high-accuracy" and high["tolerance"] < d["profile"]["tolerance"]


def test_solver_selection_at_planning():
    suite = parse_suite({**MINIMAL, "solvers": ["exact", "daqp", "rnn"],
                         "snapshots": {"rollout_instances": 2, "solvers": ["daqp", "osqp"]}})
    assert suite.solvers == ("exact", "daqp", "rnn")
    runs, snaps = select(suite, ["rnn", "osqp"])
    assert [r.solver for r in runs] == ["rnn"] and snaps == ("osqp",)
    assert select(suite) == (suite.runs, ("daqp", "osqp"))
    with pytest.raises(ToknetError, match="unknown solver 'nope'; known solvers: .*daqp"):
        select(suite, ["nope"])
    with pytest.raises(ToknetError, match="--solvers piqp selects no task of suite 't'"):
        select(suite, ["piqp"])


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
        # malformed input a new user might write (issue 11, item 10)
        ({"name": "../out"}, "name: '../out' is not a safe file name"),
        ({"name": "a/b"}, "name: 'a/b' is not a safe file name"),
        ({"name": ".hidden"}, "not a safe file name"),
        ({"name": 7}, "name: must be a non-empty string"),
        ({"description": 5}, "description: must be a string"),
        ({"noise": [{"name": "n", "amplitudes": [1.0], "frequencies": [1e9], "phases": [0.0]}]},
         # h <= 1/(40 f): 1e9 Hz × 40 × 1e-3 s = 4e7 steps per control period
         r"noise\[0\].frequencies: 1e\+09 Hz needs 40000000 integration steps per 0.001 s"),
        ({"noise": [{"name": "n", "preset": "level3", "design_frequency_scale": 100.0}]},
         # the compensators' design frequency 4000 Hz × 100 → 16000 steps per period
         "400000 Hz needs 16000 integration steps"),
        ({"epsilon": 1e-9}, "epsilon: 1e-09 s with control_dt = 0.001 s needs 20000000 "),
        ({"t_max": 1e9}, "t_max: 1e[+]09 s is 1000000000000 control periods"),
        ({"noise": [{"name": "n", "t_max": 2e3}]}, r"noise\[0\].t_max: 2000 s is 2000000"),
        ({"control_dt": 1e-12}, "t_max: 12 s is 12000000000000 control periods"),
        ({"k_max": 0}, "k_max: must be > 0"),
        ({"robots": "paper-arm"}, "robots: must be a non-empty list"),
        ({"robots": []}, "robots: must be a non-empty list"),
        ({"robots": [{"name": "paper-arm", "q0": [0.0, 0.1]}]}, r"q0: must have 7 entries"),
        ({"robots": [{"name": "paper-arm", "paths": "c"}]}, "paths: must be a list of path"),
        ({"robots": [{"name": "paper-arm", "paths": ["x"]}]}, "unknown path 'x'"),
        ({"robots": ["paper-arm", "paper-arm"]}, r"robots\[1\]: same as an earlier entry"),
        ({"paths": []}, "paths: must be a non-empty array of tables"),
        ({"paths": {"name": "c"}}, "paths: must be a non-empty array of tables"),
        ({"paths": [{"name": "p", "kind": "polyline", "duration": 1.0}]},
         r"paths\[0\]: missing key 'waypoints'"),
        ({"paths": [{"name": "p", "kind": "polyline", "duration": 1.0, "waypoints": [[0, 0]]}]},
         r"waypoints\[0\]: must be an \[x, y, z\] offset"),
        ({"paths": [{"name": "c", "kind": "circle", "size": 0.05, "duration": 1, "plane": 3}]},
         r"paths\[0\].plane: must be"),
        ({"paths": [{"name": "c", "kind": "circle", "size": "big", "duration": 1}]},
         r"size: must be a number"),
        ({"noise": []}, "noise: must be a non-empty array of tables"),
        ({"noise": ["base"]}, r"noise\[0\]: must be a table"),
        ({"noise": [{"name": "n", "channel": 3}]}, "unknown channel 3"),
        ({"noise": [{"name": "n", "preset": "base", "weights": [1.0, 2.0]}]},
         r"weights: has 2 entries; the state channel of paper-arm needs 8"),
        ({"noise": [{"name": "n", "channel": "actuation", "amplitudes": [0.01],
                     "frequencies": [5.0], "phases": [0.0], "weights": [1.0] * 8}]},
         r"weights: has 8 entries; the actuation channel of paper-arm needs 7"),
        ({"noise": [{"name": "n", "solvers": "exact"}]}, "solvers: must be a list of solver"),
        ({"noise": [{"name": "n", "solvers": ["daqp"]}]}, "'daqp' is not one of the suite's"),
        ({"seeds": [-1]}, "seeds: must be a non-empty list of integers >= 0"),
        ({"seeds": [0, 0]}, "seeds: each seed must be listed once"),
        ({"seeds": []}, "seeds: must be a non-empty list"),
        ({"solvers": []}, "solvers: must be a non-empty list"),
        ({"solvers": "exact"}, "solvers: must be a non-empty list"),
        ({"solvers": ["exact", "exact"]}, "solvers: 'exact' is listed twice"),
        ({"profile": 1}, "profile: must be a non-empty string"),
        ({"orientation": "yes"}, "orientation: must be true or false"),
        ({"snapshots": []}, "snapshots: must be a table"),
        ({"snapshots": {"rollout_instances": 2.5}}, "rollout_instances: must be an integer"),
        ({"snapshots": {"random_instances": 10**9}}, "random_instances: must be an integer"),
        ({"snapshots": {"solvers": "exact"}}, "snapshots.solvers: must be a list"),
        ({"snapshots": {"solvers": ["exact", "exact"]}}, "'exact' is listed twice"),
        # sweeps (issue 14)
        ({"noise": [{"name": "n", "scale": []}]}, r"noise\[0\].scale: must be a non-empty list"),
        ({"noise": [{"name": "n", "scale": 2.0}]}, r"noise\[0\].scale: must be a non-empty list"),
        ({"noise": [{"name": "n", "scale": [1.0, 0.0]}]}, r"scale\[1\]: must be > 0"),
        ({"noise": [{"name": "n", "scale": [1.0, -2.0]}]}, r"scale\[1\]: must be > 0"),
        ({"noise": [{"name": "n", "scale": [1.0, 2.0, 1.0]}]}, "scale: 1 is listed twice"),
        ({"noise": [{"name": "n", "frequency_scale": [0.0]}]},
         r"frequency_scale\[0\]: must be > 0"),
        ({"noise": [{"name": "n", "frequency_scale": [0.8, 0.8]}]}, "0.8 is listed twice"),
        ({"noise": [{"name": "n", "preset": "level3", "frequency_scale": [1.0, 1e3]}]},
         r"noise\[0\].frequency_scale: 4e\+06 Hz needs 160000 integration steps"),
        ({"sweep": {"rho": [0.1]}}, "sweep: unknown key 'rho'"),
        ({"sweep": {"epsilon": []}}, "sweep.epsilon: must be a non-empty list"),
        ({"sweep": {"epsilon": [1e-4, 1e-4]}}, "sweep.epsilon: 0.0001 is listed twice"),
        ({"sweep": {"velocity_limit": [0.3, -0.1]}}, r"velocity_limit\[1\]: must be > 0"),
        ({"sweep": {"feedback_gain": [-1.0]}}, r"feedback_gain\[0\]: must be >= 0"),
        ({"sweep": {"epsilon": [1e-9]}}, "sweep.epsilon: 1e-09 s with control_dt = 0.001 s"),
        ({"sweep": {"solvers": ["exact"]}}, "sweep: sweeps nothing"),
        ({"sweep": {"epsilon": [1e-3], "solvers": ["daqp"]}},
         "sweep.solvers: 'daqp' is not one of the suite's solvers"),
        ({"sweep": {"epsilon": [1e-3], "noise": ["loud"]}}, "sweep.noise: unknown noise case"),
        ({"sweep": [1]}, "sweep: must be a table"),
        ({"breakdown": {"pos_err": 1e-3}}, "breakdown: unknown key 'pos_err'"),
        ({"breakdown": {"pos_err_max_m": -1.0}}, "breakdown.pos_err_max_m: must be >= 0"),
        ({"task": {"position": -1e-3}}, r"task.position: must be >= 0, got -0.001"),
        ({"task": {"velocity_excess": "small"}}, "task.velocity_excess: must be a number"),
        ({"task": {"pos": 1e-3}}, "task: unknown key 'pos' .allowed: acceleration_excess, "),
        ({"acceleration_limit": []}, r"acceleration_limit: must not be empty, got \[\]"),
        ({"acceleration_limit": [1.0, -1.0]}, r"acceleration_limit\[1\]: must be > 0, got -1.0"),
        ({"position_gain": 2}, "position_gain: must be <= 1, got 2"),
        ({"robots": [3]}, r"robots\[0\]: must be a table, got int"),
        # robots of your own (issue 13, items 2, 5, 6)
        ({"robots": [{"urdf": "/nonexistent/arm.urdf", "frame": "tool0"}]},
         r"robots\[0\].urdf: URDF file not found: /nonexistent/arm.urdf"),
        ({"robots": [{"urdf": UR5}]}, r"robots\[0\]: missing key 'frame'"),
        ({"robots": [{"urdf": UR5, "frame": "hand"}]},
         r"robots\[0\].frame: URDF ur5_robot.urdf: end-effector frame 'hand' not found "
         r"\(links: .*tool0"),
        ({"robots": [{"urdf": UR5, "frame": "tool0", "locked_joints": ["elbow"]}]},
         r"robots\[0\].locked_joints: URDF ur5_robot.urdf: joints to lock not found: elbow "
         r"\(joints: shoulder_pan_joint"),
        ({"robots": [{"urdf": UR5, "frame": "tool0", "q0": [0.0] * 7}]},
         r"robots\[0\].q0: must have 6 entries for ur5_robot"),
        ({"robots": [{"urdf": UR5, "frame": "tool0", "velocity_limit": [1.0] * 5}]},
         r"robots\[0\].velocity_limit: robot 'ur5_robot': velocity_limit must have 6 entries"),
        ({"robots": [{"urdf": UR5, "frame": "tool0", "name": "ur5"}]},
         r"robots\[0\].name: 'ur5' is a bundled robot's name"),
        ({"robots": [{"urdf": UR5, "frame": "tool0", "dh": DH}]}, "either 'urdf' or 'dh'"),
        ({"robots": [{"name": "paper-arm", "frame": "ee"}]}, r"robots\[0\]: unknown key 'frame'"),
        ({"robots": [{"dh": DH, "name": "d", "velocity_limit": 0.3, "frame": "ee"}]},
         r"robots\[0\]: unknown key 'frame'"),
        ({"robots": [{"dh": DH, "velocity_limit": 0.3}]}, r"robots\[0\]: missing key 'name'"),
        ({"robots": [{"dh": DH, "name": "d"}]}, r"robots\[0\]: missing key 'velocity_limit'"),
        ({"robots": [{"dh": DH, "name": "d", "velocity_limit": 0.0}]},
         r"robots\[0\].velocity_limit: must be > 0"),
        ({"robots": [{"dh": DH, "name": "d", "velocity_limit": [0.3] * 6 + [-1.0]}]},
         r"robots\[0\].velocity_limit\[6\]: must be > 0"),
        ({"robots": [{"dh": [[0, 0, 0.1]], "name": "d", "velocity_limit": 0.3}]},
         r"robots\[0\].dh\[0\]: must be a row of 4 numbers"),
        ({"robots": [{"dh": [[0, 0, "x", 0]], "name": "d", "velocity_limit": 0.3}]},
         r"robots\[0\].dh\[0\]\[2\]: must be a number"),
        ({"robots": [{"dh": [], "name": "d", "velocity_limit": 0.3}]},
         r"robots\[0\].dh: must be a non-empty list"),
        ({"robots": [{"dh": DH, "name": "d", "velocity_limit": 0.3, "q0": [0.0] * 6}]},
         r"robots\[0\].q0: must have 7 entries for d"),
        ({"robots": [{"name": "paper-arm", "tool_offset": [0, 0]}]},
         r"robots\[0\].tool_offset: must be \[x, y, z\]"),
        ({"robots": [{"name": "paper-arm", "position_limits": [[-1, 1]] * 6}]},
         r"robots\[0\].position_limits: must be \[lower, upper\] or 7 such pairs"),
        ({"robots": [{"name": "paper-arm", "position_limits": [[-1, 1]] * 6 + [[1, -1]]}]},
         r"robots\[0\].position_limits\[6\]: lower 1 must be below upper -1"),
        ({"robots": [{"name": "paper-arm", "position_limits": [-1.0, 1.0]}]},
         r"robots\[0\].q0: paper-arm: joint 2 starts at -1.6, outside its position limits"),
        ({"robots": [{"name": "panda", "q0": [0.0] * 7}]},
         r"robots\[0\].q0: panda: joint 4 starts at 0, outside its position limits \[-3.07"),
        ({"robots": ["paper-arm", {"name": "paper-arm", "tool_offset": [0, 0, 0.1]}]},
         r"robots\[1\].name: 'paper-arm' names robots\[0\] too, a different model"),
        # robots of any size and pose tasks (issue 34)
        ({"robots": ["chain-1"]}, r"robots\[0\].name: robot 'chain-1': a chain has 3 to 256 "
         r"joints \(chain-N with N from 3 to 256\), got N = 1$"),
        ({"robots": ["chain-0"]}, r"robots\[0\].name: robot 'chain-0': .* got N = 0$"),
        ({"robots": [{"name": "chain-257"}]}, r"robots\[0\].name: robot 'chain-257': a chain has "
         r"3 to 256 joints .* got N = 257$"),
        ({"robots": ["chain-5"], "tasks": ["pose"]},
         r'my.toml: tasks: "pose" on robots\[0\] \(chain-5\): its end effector\'s orientation '
         r"cannot be held: J at the start pose has rank 5 < 6 \(5 joints"),
        ({"robots": ["chain-5"], "orientation": True}, r'my.toml: orientation: "pose" on robots'),
        # a planar arm: seven parallel axes turn its frame about z only
        ({"robots": [{"dh": [[0, 0.1 if i else 0, 0, 0] for i in range(7)], "name": "planar7",
                      "velocity_limit": 1.0, "q0": [0.3] * 7}], "tasks": ["pose"]},
         r"tasks: \"pose\" on robots\[0\] \(planar7\): .* rank 3 < 6 \(7 joints; its angular "
         r"rows rank 1 of 3\)"),
        ({"tasks": ["yaw"]}, r"tasks\[0\]: unknown task 'yaw' \(known: position, pose\)"),
        ({"tasks": []}, "tasks: must be a non-empty list of tasks"),
        ({"tasks": ["pose", "pose"]}, "tasks: 'pose' is listed twice"),
        ({"tasks": ["pose"], "orientation": True}, "give either 'orientation' or 'tasks'"),
        ({"robots": [{"name": "chain-7", "solvers": ["osqp"]}]},
         r"robots\[0\].solvers: chain-7: 'osqp' is not one of the suite's solvers"),
        ({"robots": [{"name": "chain-7", "solvers": "exact"}]},
         r"robots\[0\].solvers: must be a list of solver names"),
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
    assert len(suite.runs) == 4 and {r.robot.name for r in suite.runs} == {"panda"}
    assert suite.runs[0].noise.channel == "actuation"


def test_seeded_start_jitter():
    from toknet_bench import load_robot

    suite = parse_suite({**MINIMAL, "seeds": [0, 1], "q0_jitter": 0.05})
    robot = load_robot("paper-arm")
    a, b = (r.start_pose(robot) for r in suite.runs)
    assert not (a == b).all() and np.abs(a - robot.q0).max() < 0.3
    np.testing.assert_array_equal(a, suite.runs[0].start_pose(robot))  # deterministic per seed
    assert (parse_suite(MINIMAL).runs[0].start_pose(robot) == robot.q0).all()


def test_task_table_sets_the_task_tolerances():
    """``[task]`` gives Suite.task the keys it sets; the others (and a suite without the
    table) keep TaskTolerances' defaults."""
    from toknet_bench.results.judge import TaskTolerances

    given = parse_suite({**MINIMAL, "task": {"position": 2e-3, "acceleration_excess": 0.5}})
    assert given.task == TaskTolerances(position=2e-3, acceleration_excess=0.5)
    assert given.task.velocity_excess == TaskTolerances().velocity_excess
    assert parse_suite(MINIMAL).task == TaskTolerances()
    assert parse_suite({**MINIMAL, "task": {"velocity_excess": 0}}).task.velocity_excess == 0.0


def test_bundled_suites_validate_against_the_written_json_schema(tmp_path, capsys):
    """``toknet-bench schema -o FILE`` writes a JSON Schema that every bundled suite meets and
    that rejects an unknown key (at the top and in a table) and a wrong type, as editors
    would flag them."""
    import tomllib

    import jsonschema

    from toknet_bench.bundled import suites_dir
    from toknet_bench.cli import main

    out = tmp_path / "suite.schema.json"
    assert main(["schema", "-o", str(out)]) == 0
    schema = json.loads(out.read_text())
    json.dumps(schema, allow_nan=False)  # strict JSON (no Infinity) that any editor reads
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == schema
    jsonschema.Draft202012Validator.check_schema(schema)
    check = jsonschema.Draft202012Validator(schema)
    files = sorted(suites_dir().glob("*.toml"))
    assert len(files) == len(suite_names()) >= 4
    for f in files:
        data = tomllib.loads(f.read_text())
        assert not [e.message for e in check.iter_errors(data)], f.name
    data = tomllib.loads((suites_dir() / "quick.toml").read_text())
    assert not check.is_valid({**data, "bogus": 1})
    assert not check.is_valid({**data, "paths": [{**data["paths"][0], "sizee": 0.1}]})
    assert not check.is_valid({**data, "paths": [{**data["paths"][0], "size": "big"}]})
    assert not check.is_valid({**data, "robots": [{"name": "paper-arm", "frame": "ee"}]})
    assert check.is_valid({**data, "robots": ["panda", {"dh": DH, "name": "d",
                                                        "velocity_limit": 0.3}]})


def test_reach_of_a_planar_arm_by_hand():
    """A planar arm of links 0.3 and 0.2 m (modified DH, rows (α, a, d, offset)), the end at
    the last joint's origin, plus a 0.1 m tool along x: it reaches 0.3 + 0.2 + 0.1 = 0.6 m
    from its first joint at the origin, and exactly that stretched (θ = 0)."""
    from toknet_bench import robot_from_dh
    from toknet_bench.loop.rollout import reach

    robot = robot_from_dh("planar", [[0, 0, 0, 0], [0, 0.3, 0, 0], [0, 0.2, 0, 0]], 1.0,
                          tool_offset=[0.1, 0, 0])
    center, radius = reach(robot)
    np.testing.assert_array_equal(center, [0.0, 0.0, 0.0])
    assert radius == pytest.approx(0.6, abs=1e-15)
    assert np.linalg.norm(robot.position(np.zeros(3))) == pytest.approx(0.6, abs=1e-15)
    rng = np.random.default_rng(0)
    for _ in range(200):  # every configuration within the reach
        assert np.linalg.norm(robot.position(rng.uniform(-np.pi, np.pi, 3))) <= 0.6 + 1e-12


def test_a_path_beyond_reach_is_refused_before_any_run():
    """The issue's example: a 5 m circle on the paper arm (reach 0.658 m, the sum of its DH
    link lengths, the first joint at z = 0.082 m) is refused at loading, one line naming the
    robot, the path and the farthest point against the reach; a 0.1 m circle loads."""
    from toknet_bench import UnreachablePathError

    dh = np.asarray(PAPER_ARM_DH, float)
    lengths = np.hypot(dh[1:, 1], dh[1:, 2]).sum()  # a, d of each joint after the first
    base = {**MINIMAL, "paths": [{"name": "far", "kind": "circle", "size": 5.0, "duration": 2.0}]}
    with pytest.raises(UnreachablePathError) as info:
        parse_suite(base)
    msg = str(info.value)
    assert "\n" not in msg and "path 'far': leaves the reach of robot 'paper-arm'" in msg
    assert f"the arm reaches {lengths:.4g} m at most" in msg
    assert "is 9.7" in msg  # the circle's far side: 2 × 5 m less the start's offset
    parse_suite({**base, "paths": [{"name": "near", "kind": "circle", "size": 0.1,
                                    "duration": 2.0}]})


def test_the_cli_refuses_a_path_beyond_reach_with_exit_2(tmp_path):
    src = (Path(__file__).parents[1] / "problems" / "quick.toml").read_text()
    far = tmp_path / "far.toml"
    far.write_text(src.replace("size = 0.025", "size = 5.0"))
    out = tmp_path / "out"
    res = subprocess.run([sys.executable, "-m", "toknet_bench", "run", str(far), "--out",
                          str(out)], capture_output=True, text=True, timeout=300)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert "path 'circle': leaves the reach of robot 'paper-arm'" in lines[0]
    assert not out.exists()  # refused before any run


def test_tasks_make_a_run_each_and_say_which():
    """``tasks = ["position", "pose"]``: each robot × path × noise × seed × solver twice, the
    pose run with orientation (m = 6) and an id of its own; meta.json's order lists them."""
    suite = parse_suite({**MINIMAL, "robots": ["chain-7", "mobile-panda"],
                         "tasks": ["position", "pose"]})
    assert [(r.robot.name, r.settings.orientation) for r in suite.runs] == [
        ("chain-7", False), ("chain-7", True), ("mobile-panda", False), ("mobile-panda", True)]
    assert len({r.run_id for r in suite.runs}) == 4
    assert suite.describe()["order"]["tasks"] == ["position", "pose"]
    legacy = parse_suite({**MINIMAL, "orientation": True})
    assert [r.settings.orientation for r in legacy.runs] == [True]
    assert "tasks" not in parse_suite(MINIMAL).describe()["order"]  # meta.json as it was


def test_a_robots_solvers_select_its_runs_and_keep_their_ids():
    """``robots[i].solvers``: that robot runs only those of the suite's solvers; the runs it
    keeps have the ids they have without the key."""
    base = {**MINIMAL, "solvers": ["exact", "daqp"]}
    full = parse_suite({**base, "robots": ["chain-7", "chain-14"]})
    some = parse_suite({**base, "robots": [{"name": "chain-7", "solvers": ["daqp"]},
                                           "chain-14"]})
    assert [(r.robot.name, r.solver) for r in some.runs] == [
        ("chain-7", "daqp"), ("chain-14", "exact"), ("chain-14", "daqp")]
    assert [r.run_id for r in some.runs] == [r.run_id for r in full.runs[1:]]
