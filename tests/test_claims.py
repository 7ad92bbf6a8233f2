"""The claims table is computed from a results folder and written into a README block."""

import re

import pytest

from tests.paper_setup import write_records
from toknet_bench import ToknetError
from toknet_bench.report.claims import BEGIN, END, claims_markdown, claims_table, update_block
from toknet_bench.run.runner import run_suite
from toknet_bench.suite.load import parse_suite

SUITE = {
    "name": "paper",
    "solvers": ["exact", "rnn-nt", "pdnn-minnorm"],
    "t_max": 1.5,
    "paths": [
        {"name": "circle", "kind": "circle", "size": 0.01, "duration": 1.0},
        {"name": "square", "kind": "square", "size": 0.02, "duration": 1.0},
    ],
    "noise": [
        {"name": "none", "velocity_limit": 0.3},
        {"name": "base", "preset": "base", "velocity_limit": 0.3},
    ],
}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("claims")
    run_suite(parse_suite(SUITE), out, jobs=2, report=False, progress=False)
    return out


def test_claims_table_from_results(folder):
    """The fixture's suite is named paper but is not the paper's set-up (a 1 s circle of
    1 cm, T_max 1.5 s): every claim reads "not applicable" with the differences (as
    problems/paper.toml and the paper's Sec. 3.1 state them), from the runs' records; the
    measured figures are still shown."""
    table = claims_table(folder)
    claims = " ".join(table.claim)
    assert "circle: done in 8.8 s" in claims and "square: position error" in claims
    assert "k jumps at the square's corners" in claims
    by = dict(zip(table.claim, table.verdict, strict=True))
    assert by["circle: done in 8.8 s of 12 s (base noise, ±0.3 rad/s)"] == (
        "not applicable: the suite's circle lasts 1 s, the paper's 12 s; the suite's circle "
        "has a radius of 0.01 m, the paper suite's 0.15 m (the paper gives none); T_max is "
        "1.5 s, the paper's 12 s")
    assert by["k jumps at the square's corners"] == (
        "not applicable: the suite's square lasts 1 s, the paper's 12 s; the suite's square "
        "has a side of 0.02 m, the paper suite's 0.28 m (the paper gives none); the suite's "
        "square lies in the plane xy, the paper suite's in ((0, -1, 0), (-1, 0, 0)) (the paper "
        "gives none); T_max is 1.5 s, the paper's 12 s")
    assert all(v.startswith("not applicable: ") for v in table.verdict)
    row = table[table.claim.str.contains("slower than")].iloc[0]
    # pdnn-minnorm moves at nominal speed: S = 1 s; rnn-nt faster
    t_prop, t_other = (float(x) for x in re.findall(r"(\d+\.\d+) s", row.measured)[:2])
    assert t_prop < t_other


def test_claims_command_prints_not_applicable(folder, capsys):
    """`toknet-bench claims DIR` prints the table with the "not applicable" verdicts."""
    from toknet_bench.cli import main

    assert main(["claims", str(folder)]) == 0
    lines = [x for x in capsys.readouterr().out.splitlines() if x.startswith("| circle: done")]
    assert len(lines) == 1
    assert lines[0].endswith("| not applicable: the suite's circle lasts 1 s, the paper's 12 s; "
                             "the suite's circle has a radius of 0.01 m, the paper suite's "
                             "0.15 m (the paper gives none); T_max is 1.5 s, the paper's 12 s |")


def test_readme_block_is_replaced(folder, tmp_path):
    md = claims_markdown(folder)
    f = tmp_path / "README.md"
    f.write_text(f"intro\n{BEGIN}\nOLD-CONTENT\n{END}\nrest\n")
    update_block(f, md)
    text = f.read_text()
    assert "OLD-CONTENT" not in text and md in text and text.startswith("intro") and "rest" in text
    f.write_text("no markers")
    with pytest.raises(ToknetError, match="no <!-- claims:begin -->"):
        update_block(f, md)


def test_slower_claim_compares_the_same_seed(tmp_path):
    """rnn-nt ran seed 1 only; pdnn-minnorm ran seeds 0 and 1, slower than rnn-nt on seed 0
    and faster on seed 1: the claim is judged on seed 1, the case both ran (docs/design.md
    §4), and a network without a run on that seed is named, not compared."""
    import pandas as pd

    base = {"suite": "paper", "robot": "paper-arm", "path": "circle", "noise": "none",
            "channel": "state", "profile": "default", "status": "completed", "solver_valid": True,
            "solver_invalid_reason": "", "pos_err_max_m": 1e-4, "vel_violation_max": 0.0}
    rows = [
        {**base, "run_id": "p1", "solver": "rnn-nt", "seed": 1, "task_time_s": 8.0},
        {**base, "run_id": "m0", "solver": "pdnn-minnorm", "seed": 0, "task_time_s": 9.0},
        {**base, "run_id": "m1", "solver": "pdnn-minnorm", "seed": 1, "task_time_s": 7.0},
        {**base, "run_id": "f0", "solver": "pdnn-feedback", "seed": 0, "task_time_s": 9.5},
    ]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    write_records(tmp_path, rows)
    row = claims_table(tmp_path)
    row = row[row.claim == "circle/none: (31), (32) slower than rnn-nt"].iloc[0]
    assert row.measured == ("rnn-nt 8.00 s; pdnn-minnorm 7.00 s; "
                            "pdnn-feedback: no run on rnn-nt's robot and seed")
    assert row.verdict == "does not hold: pdnn-minnorm 7.00 s not slower"


def test_results_page_names_what_produced_it(folder):
    """`claims --markdown FILE` writes a page whose provenance lines are meta.json's own values
    (commit, CPU, the suite's task tolerances) above the claims table."""
    import json

    from toknet_bench.report.claims import claims_markdown, results_page

    meta = json.loads((folder / "meta.json").read_text())
    task = meta["suites"]["paper"]["task"]
    page = results_page(folder, "paper")
    assert page.startswith("# The paper's claims, measured (paper suite)")
    assert f"commit: {meta['git_commit'] or 'unknown'}" in page
    assert meta["cpu"] in page
    assert f"position {task['position']:g} m" in page
    assert page.rstrip().endswith(claims_markdown(folder, "paper").rstrip())


def test_the_paper_suite_is_the_papers_set_up():
    """Every nominal run of problems/paper.toml on the claims' paths and noise cases has the
    paper's Sec. 3.1 set-up as its record holds it; quick's and paper-feedback's differ by
    what their suite files change (the expected texts from those files)."""
    from tests.paper_setup import recorded_setup
    from toknet_bench.report.claims import PAPER_NOISE, PAPER_PATHS, setup_differences
    from toknet_bench.suite.load import load_suite

    runs = [c for c in load_suite("paper").runs if not c.sweep_axis]
    assert {(c.path.name, c.noise.name) for c in runs} == {
        (p, n) for p in PAPER_PATHS for n in PAPER_NOISE}
    for c in runs:
        assert setup_differences(recorded_setup(c), c.path.name, c.noise.name) == [], c.run_id
    quick = next(c for c in load_suite("quick").runs if c.noise.name == "base")
    assert setup_differences(recorded_setup(quick), "circle", "base") == [
        "the suite's circle lasts 2 s, the paper's 12 s",
        "the suite's circle has a radius of 0.025 m, the paper suite's 0.15 m (the paper "
        "gives none)",
        "T_max is 2 s, the paper's 12 s",
    ]
    fb = next(c for c in load_suite("paper-feedback").runs if c.path.name == "square")
    assert setup_differences(recorded_setup(fb), "square", fb.noise.name) == [
        "the suite sets feedback_gain = 10 in (5), the paper's 0"]
    ur5 = next(c for c in load_suite("robots").runs if c.robot.name == "ur5")
    assert setup_differences(recorded_setup(ur5), "circle", "none")[0] == (
        "the suite's robot is ur5, the paper's the 7-joint ARM (paper-arm)")


def test_a_changed_noise_limit_or_epsilon_is_named():
    """The paper's circle under base noise with the noise moved to the actuation channel at
    half its amplitudes, ±0.4 rad/s and ε = 1e-3: each difference is named."""
    from tests.paper_setup import paper_config
    from toknet_bench.report.claims import setup_differences

    rec = paper_config("circle", "base", "rnn-nt")
    rec["config"]["epsilon"] = 1e-3
    rec["config"]["noise"].update(channel="actuation", amplitudes=[10.0, 15.0, 5.0])
    rec["velocity_limits"] = [0.4] * 7
    assert setup_differences(rec, "circle", "base") == [
        "the suite's base noise enters the actuation channel, the paper's the state channel",
        "the suite's base noise is A = (10, 15, 5), f = (1000, 500, 100) Hz, ψ = (1.5, 2, 5), "
        "the paper's A = (20, 30, 10), f = (1000, 500, 100) Hz, ψ = (1.5, 2, 5)",
        "the joint velocity limits are ±0.4 rad/s, the paper's ±0.3 rad/s under its base noise",
        "ε is 0.001 s, the paper's 0.0001 s",
    ]
    assert setup_differences({"run_id": "x"}, "circle", "base") == [
        "the run's record has no configuration (written before records kept it): run the "
        "suite again"]
