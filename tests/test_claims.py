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
    judged = ("holds", "does not hold", "n/a", "not judged: run invalid (",
              "does not hold (run invalid: ")
    assert all(v.startswith(judged) for v in table.verdict)
    row = table[table.claim.str.contains("slower than")].iloc[0]
    # pdnn-minnorm moves at nominal speed: S = 1 s; rnn-nt faster, but its start-up transient
    # leaves the equality (docs/design.md §6), so the claim is not judged on it
    t_prop, t_other = (float(x) for x in re.findall(r"(\d+\.\d+) s", row.measured)[:2])
    assert t_prop < t_other
    assert row.verdict.startswith("not judged: run invalid (rnn-nt circle/none: eq residual")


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
