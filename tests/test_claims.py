"""The claims table is computed from a results folder and written into a README block."""

import re

import pytest

from toknet_bench import ToknetError
from toknet_bench.claims import BEGIN, END, claims_markdown, claims_table, update_block
from toknet_bench.runner import run_suite
from toknet_bench.suite import parse_suite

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
    table = claims_table(folder)
    claims = " ".join(table.claim)
    assert "circle: done in 8.8 s" in claims and "square: position error" in claims
    assert "k jumps at the square's corners" in claims
    assert all(v.startswith(("holds", "does not hold", "n/a")) for v in table.verdict)
    assert not any("not judged" in v for v in table.verdict)
    row = table[table.claim.str.contains("slower than")].iloc[0]
    # pdnn-minnorm moves at nominal speed: S = 1 s; rnn-nt faster: the claim holds, judged on
    # the measured times whatever the networks' solver flag (their start-up transient)
    t_prop, t_other = (float(x) for x in re.findall(r"(\d+\.\d+) s", row.measured)[:2])
    assert t_prop < t_other
    assert row.verdict.startswith("holds")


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
    row = claims_table(tmp_path)
    row = row[row.claim == "circle/none: (31), (32) slower than rnn-nt"].iloc[0]
    assert row.measured == ("rnn-nt 8.00 s; pdnn-minnorm 7.00 s; "
                            "pdnn-feedback: no run on rnn-nt's robot and seed")
    assert row.verdict == "does not hold: pdnn-minnorm 7.00 s not slower"


def test_results_page_names_what_produced_it(folder):
    """`claims --markdown FILE` writes a page whose provenance lines are meta.json's own values
    (commit, CPU, the suite's task tolerances) above the claims table."""
    import json

    from toknet_bench.claims import claims_markdown, results_page

    meta = json.loads((folder / "meta.json").read_text())
    task = meta["suites"]["paper"]["task"]
    page = results_page(folder, "paper")
    assert page.startswith("# The paper's claims, measured (paper suite)")
    assert f"commit: {meta['git_commit'] or 'unknown'}" in page
    assert meta["cpu"] in page
    assert f"position {task['position']:g} m" in page
    assert page.rstrip().endswith(claims_markdown(folder, "paper").rstrip())
