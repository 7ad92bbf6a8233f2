"""End to end through the command line: the quick suite's outputs, and bad input exits
non-zero with one line naming the problem."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toknet_bench.cli import build_parser, main
from toknet_bench.columns import RUN_COLUMNS, SNAPSHOT_COLUMNS
from toknet_bench.errors import ToknetError

#: This checkout's package, also from another working directory (else an installed copy runs).
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(
    [str(Path(__file__).resolve().parents[1]), os.environ.get("PYTHONPATH", "")])}


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "toknet_bench", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600, env=ENV)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    res = cli("run", "quick", "--out", str(out), "--jobs", "2")
    assert res.returncode == 0, res.stderr
    return out, res


def test_quick_run_outputs(quick_run):
    out, res = quick_run
    assert f"report:  {out / 'index.html'}" in res.stdout
    runs = pd.read_csv(out / "runs.csv")
    assert list(runs.columns) == list(RUN_COLUMNS)
    assert len(runs) == 8 and set(runs.status) <= {"completed", "t_max_reached", "failed"}
    assert (runs[runs.solver == "exact"].status == "completed").all()
    snaps = pd.read_csv(out / "snapshots.csv")
    assert list(snaps.columns) == list(SNAPSHOT_COLUMNS)
    assert set(snaps.solver) == {"exact", "daqp", "osqp-native", "rnn-nt"}
    for run_id in runs.run_id:
        assert (out / "traces" / f"{run_id}.parquet").is_file()
        assert (out / "pages" / f"{run_id}.html").is_file()
    meta = json.loads((out / "meta.json").read_text())
    assert meta["versions"]["qpsolvers"] and "quick" in meta["suites"]
    quick = meta["suites"]["quick"]
    assert quick["profile"]["name"] == "default" and quick["order"]["noise"] == ["none", "base"]
    assert quick["order"]["solvers"] == ["exact", "daqp", "osqp-native", "rnn-nt"]
    for run_id in runs.run_id:  # per-joint limits: the quick suite's ±0.3 rad/s, 7 joints
        record = json.loads((out / "records" / "runs" / f"{run_id}.json").read_text())
        assert record["velocity_limits"] == [0.3] * 7 and record["velocity_limit"] == 0.3


def test_report_rebuilds_and_claims_need_paper_runs(quick_run):
    out, _ = quick_run
    res = cli("report", str(out))
    assert res.returncode == 0 and "index.html" in res.stdout
    res = cli("claims", str(out))
    assert res.returncode == 2 and "no runs of suite 'paper'" in res.stderr


def test_list_and_export(tmp_path):
    res = cli("list", "solvers")
    assert res.returncode == 0 and "osqp-native" in res.stdout and "rnn-nt" in res.stdout
    for what in ("robots", "paths", "suites", "profiles"):
        assert cli("list", what).returncode == 0
    res = cli("export", "quick", "--format", "qpbenchmark", "--out", str(tmp_path / "q.parquet"))
    assert res.returncode == 0, res.stderr
    df = pd.read_parquet(tmp_path / "q.parquet")
    assert list(df.columns) == ["P", "q", "G", "h", "A", "b", "lb", "ub", "name"]
    n = df.q.iloc[0].size
    assert df.P.iloc[0].size == n * n and df.A.iloc[0].size % n == 0
    res = cli("export", "quick", "--format", "npz", "--out", str(tmp_path / "npz"))
    assert res.returncode == 0
    import qpsolvers

    files = sorted((tmp_path / "npz").glob("*.npz"))
    assert len(files) == len(df)
    problem = qpsolvers.Problem.load(str(files[0]))
    assert problem.P.shape == (n, n)
    # a plain np.load reads every array (no pickled objects): floats, G and h with zero rows
    with np.load(files[0], allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    assert sorted(arrays) == sorted(["P", "q", "G", "h", "A", "b", "lb", "ub"])
    assert all(a.dtype == np.float64 for a in arrays.values())
    assert arrays["G"].shape == (0, n) and arrays["h"].shape == (0,)
    (same,) = df.P[df.name == files[0].stem]  # the same instance as in the parquet export
    assert np.array_equal(arrays["P"].ravel(), same)
    # and the problem still solves to its k*: maximize k (q = -e_k) s.t. A w = b, lb <= w <= ub,
    # checked against an LP of the same arrays
    from scipy.optimize import linprog

    lp = linprog(arrays["q"], A_eq=arrays["A"], b_eq=arrays["b"],
                 bounds=list(zip(arrays["lb"], arrays["ub"], strict=True)))
    sol = qpsolvers.solve_problem(problem, solver="daqp")
    assert lp.status == 0 and sol.found
    assert abs(sol.x[-1] - lp.x[-1]) <= 1e-6 * abs(lp.x[-1])


BAD_SUITE = {
    "broken TOML": ("name = 'x'\n[[paths]\n", "invalid TOML"),
    "unknown key": ("name = 'x'\ncolour = 'red'\n", "unknown key 'colour'"),
    "unknown solver": ("solvers = ['fastest']\n", "unknown solver 'fastest'; known solvers:"),
    "negative control_dt": ("control_dt = -0.001\n", "control_dt: must be > 0"),
    "NaN control_dt": ("control_dt = nan\n", "control_dt: must be a finite number"),
    "zero t_max": ("t_max = 0\n", "t_max: must be > 0"),
    "infeasible limits": ("[[noise]]\nname = 'n'\nvelocity_limit = 1e-300\n", "path infeasible"),
    # malformed input a new user might write (issue 11, item 10)
    "unsafe name": ("name = '../../elsewhere'\n", "name: '../../elsewhere' is not a safe file"),
    "1e9 Hz noise": ("[[noise]]\nname = 'n'\namplitudes = [1.0]\nfrequencies = [1e9]\n"
                     "phases = [0.0]\n", "1e+09 Hz needs 40000000 integration steps"),
    "huge t_max": ("t_max = 1e9\n", "t_max: 1e+09 s is 1000000000000 control periods"),
    "zero k_max": ("k_max = 0\n", "k_max: must be > 0"),
    "unknown channel": ("[[noise]]\nname = 'n'\nchannel = 'ether'\n", "unknown channel 'ether'"),
    "weights length": ("[[noise]]\nname = 'n'\npreset = 'base'\nweights = [1.0]\n",
                       "weights: has 1 entries; the state channel of paper-arm needs 8"),
    "q0 length": ("robots = [{ name = 'paper-arm', q0 = [0.0] }]\n", "q0: must have 7 entries"),
    "duplicate solvers": ("solvers = ['exact', 'daqp', 'exact']\n", "'exact' is listed twice"),
    "negative seed": ("seeds = [-3]\n", "seeds: must be a non-empty list of integers >= 0"),
    "empty seeds": ("seeds = []\n", "seeds: must be a non-empty list"),
    "wrong type": ("t_max = '12'\n", "t_max: must be a number, got '12'"),
    "polyline without waypoints": ("[[paths]]\nname = 'p'\nkind = 'polyline'\nduration = 1.0\n",
                                   "missing key 'waypoints'"),
    "snapshots as a list": ("snapshots = []\n", "snapshots: must be a table"),
    # sweeps (issue 14)
    "empty scale": ("[[noise]]\nname = 'n'\nscale = []\n", "noise[0].scale: must be a non-empty"),
    "non-positive scale": ("[[noise]]\nname = 'n'\nscale = [1.0, 0.0]\n",
                           "noise[0].scale[1]: must be > 0"),
    "duplicate scale": ("[[noise]]\nname = 'n'\nscale = [0.1, 1, 0.1]\n",
                        "noise[0].scale: 0.1 is listed twice"),
    "duplicate frequency_scale": ("[[noise]]\nname = 'n'\nfrequency_scale = [1.1, 1.1]\n",
                                  "frequency_scale: 1.1 is listed twice"),
    "sweep over an unknown key": ("[sweep]\nrho = [0.1, 1.0]\n", "sweep: unknown key 'rho'"),
    "duplicate sweep values": ("[sweep]\nepsilon = [1e-4, 1e-4]\n",
                               "sweep.epsilon: 0.0001 is listed twice"),
}
PATHS = "[[paths]]\nname = 'c'\nkind = 'circle'\nsize = 0.05\nduration = 1.0\n"


@pytest.mark.parametrize("case", BAD_SUITE)
def test_bad_suite_files(case, tmp_path):
    text, message = BAD_SUITE[case]
    f = tmp_path / "bad.toml"
    f.write_text(text if case == "broken TOML" else text + PATHS)
    res = cli("run", str(f), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]  # nothing written


def test_unsafe_name_writes_nothing_outside(tmp_path):
    """Without --out the folder would be reports/<name>: a name with '..' is refused."""
    work = tmp_path / "work"
    work.mkdir()
    f = work / "evil.toml"
    f.write_text("name = '../../escaped'\n" + PATHS)
    res = cli("run", str(f), cwd=work)
    assert res.returncode == 2 and "not a safe file name" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["evil.toml", "work"]


def test_out_is_an_existing_file(tmp_path):
    f = tmp_path / "results.txt"
    f.write_text("keep me")
    for out in (f, f / "sub"):
        res = cli("run", "quick", "--out", str(out))
        assert res.returncode == 2, res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and ("is an existing file" in lines[0] or "is a file" in lines[0])
    assert f.read_text() == "keep me" and sorted(tmp_path.iterdir()) == [f]


@pytest.mark.parametrize("args, message", [
    (("run", "/nonexistent/suite.toml"), "suite file not found"),
    (("run", "nosuchsuite"), "unknown suite 'nosuchsuite'"),
    (("run", "quick", "--solvers", "nope"), "unknown solver 'nope'"),
    (("run", "quick", "--solvers", "daqp,nope"), "unknown solver 'nope'"),
    (("run", "quick", "--solvers", "rnn"), "--solvers rnn selects no task of suite 'quick'"),
    (("run", "quick", "--solvers", ","), "argument --solvers: needs at least one solver name"),
    (("run", "quick", "--timeout", "0"), "timeout must be > 0 s"),
    (("run", "quick", "--profile", "nope"), "unknown profile 'nope'"),
    (("run", "quick", "--jobs", "0"), "argument --jobs: must be an integer >= 1, got '0'"),
    (("run", "quick", "--no-such-flag"), "unrecognized arguments: --no-such-flag"),
    (("report", "/nonexistent/folder"), "results folder does not exist"),
])
def test_bad_arguments(args, message):
    res = cli(*args)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr


@pytest.mark.parametrize("command", [["run", "quick"], ["tune", "quick"], ["report", "."]])
@pytest.mark.parametrize("jobs", ["0", "-2", "two"])
def test_jobs_is_checked_alike_by_every_command(command, jobs, capsys):
    """--jobs is declared once (cli.add_jobs): run, tune and report refuse it alike, in one
    line, before anything is loaded."""
    assert main([*command, "--jobs", jobs]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"toknet-bench: error: argument --jobs: must be an integer >= 1, got "
                   f"{jobs!r} (see toknet-bench {command[0]} --help)"]


@pytest.mark.parametrize("command", [["run", "quick"], ["tune", "quick"]])
def test_solvers_is_one_list(command):
    args = build_parser().parse_args([*command, "--solvers", " daqp, ,osqp-native,"])
    assert args.solvers == ["daqp", "osqp-native"]
    assert build_parser().parse_args(command).solvers is None


@pytest.mark.parametrize("where", ["before", "after"])
def test_debug_before_or_after_the_command(where, capsys):
    args = ["run", "nosuchsuite"]
    args = ["--debug", *args] if where == "before" else [*args, "--debug"]
    with pytest.raises(ToknetError, match="unknown suite 'nosuchsuite'"):
        main(args)
    assert main(["run", "nosuchsuite"]) == 2  # without --debug: one line, exit 2
    assert "Traceback" not in capsys.readouterr().err


def test_list_without_kind_shows_every_kind():
    res = cli("list")
    assert res.returncode == 0, res.stderr
    out = res.stdout
    heads = [line for line in out.splitlines() if line.endswith(":") and " " not in line]
    assert heads == ["solvers:", "robots:", "paths:", "suites:", "profiles:"]
    for name in ("osqp-native", "rnn-nt", "paper-arm", "xarm7", "polyline", "quick",
                 "high-accuracy"):
        assert name in out, name
    assert cli("list", "paths").stdout.split() == ["circle", "square", "polyline"]


def test_a_folder_named_like_a_bundled_suite_does_not_shadow_it(tmp_path):
    """`export quick --out quick` makes a folder quick/; the bare name still means the
    bundled suite. A name with a path separator, or an existing file, is a file."""
    for _ in range(2):
        res = cli("export", "quick", "--format", "npz", "--out", "quick", cwd=tmp_path)
        assert res.returncode == 0, res.stderr
    assert (tmp_path / "quick").is_dir()
    res = cli("run", "./quick", cwd=tmp_path)
    assert res.returncode == 2 and "suite file not found: quick" in res.stderr
    (tmp_path / "mine").write_text("name = 'mine'\n" + PATHS + "[snapshots]\n"
                                   "random_instances = 1\n")
    res = cli("export", "mine", "--format", "npz", "--out", "m", cwd=tmp_path)
    assert res.returncode == 0, res.stderr  # an existing file without suffix: a file
    assert len(list((tmp_path / "m").glob("*.npz"))) == 1


def test_a_run_into_results_of_another_version_stops_until_overwrite(tmp_path, capsys):
    """Run a suite file into a folder, edit its path's size, run again: exit 2, one line
    naming the folder and the edited key, every file intact; with --overwrite the old run's
    record and trace are replaced by the edited suite's, and how many were removed is said."""
    from toknet_bench.cli import main

    suite, out = tmp_path / "s.toml", tmp_path / "out"
    text = ("name = 's'\nsolvers = ['exact']\nt_max = 0.02\n[[noise]]\nname = 'none'\n"
            "velocity_limit = 0.3\n[[paths]]\nname = 'c'\nkind = 'circle'\nsize = 0.005\n"
            "duration = 0.05\n")
    suite.write_text(text)
    assert main(["run", str(suite), "--out", str(out), "--quiet"]) == 0
    (old,) = [p.stem for p in (out / "records" / "runs").glob("*.json")]
    files = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    suite.write_text(text.replace("size = 0.005", "size = 0.006"))
    capsys.readouterr()
    for extra in ([], ["--resume"]):
        assert main(["run", str(suite), "--out", str(out), "--quiet", *extra]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 2 and err[1].startswith(f"toknet-bench: error: results folder {out} ")
        assert "holds 1 results of another version of suite 's' (paths.c.size 0.005 → 0.006)"\
            in err[1] and "--overwrite" in err[1]
        assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == files
    assert main(["run", str(suite), "--out", str(out), "--overwrite"]) == 0
    err = capsys.readouterr().err
    assert "removed 1 results of another version of suite 's' (paths.c.size 0.005 → 0.006)" in err
    (new,) = [p.stem for p in (out / "records" / "runs").glob("*.json")]
    assert new != old and [p.stem for p in (out / "traces").glob("*.parquet")] == [new]
    assert pd.read_csv(out / "runs.csv").run_id.tolist() == [new]
