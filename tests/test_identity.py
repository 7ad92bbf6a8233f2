"""Identity: the quick suite's runs.csv equals the pinned one, outside the timing columns.

``tests/data/quick_runs_main.csv`` is ``toknet-bench run quick`` (``run_suite`` of the bundled
``quick`` suite) with every timing column (``columns.TIMING_COLUMNS``) and every provenance
column (``columns.PROVENANCE_COLUMNS``: versions and commit) removed. It was last regenerated
when issue 25 changed results on purpose (``exact``'s minimum-norm command, TOPP-RA with the
run's own boundary conditions) and issue 26 moved the run ids (the structural moves of issue
27, limits.py, trace.py, noise.py, the RK4 loops' shared helpers, left every column
bit-identical), and last when issue 30 took a completed run's end error at ``task_time_s``
(``pos_err_rms_m`` moved; ``pos_err_max_m`` not on this suite) and gave quick a 0.01 rad/s
velocity tolerance (``meets_task``, ``task_reason``); every other column stayed bit-identical.
Issue 34 added the columns ``n_joints`` and ``task_dim`` (7 and 3 here); every other column
stayed bit-identical. Issue 32 added the dynamics columns (``plant`` … ``toppra_torque_reason``:
the paper arm has no dynamics, so NaN and the reason) and the met runs' ``task_reason`` says
the torque was not judged; every other column stayed bit-identical. DAQP's explicit
proximal weight (``eps_prox``, issue 34) moved the daqp runs' ``run_id`` (it hashes their
native settings); every other column stayed bit-identical.
No other column depends on the machine or the time of day on this suite: its solvers run far
below the profile's 1 s per-solve time limit (``fail_time_limit`` 0 everywhere), ``run_id``
hashes the configuration, and the sort order is the key columns'.
Strings, booleans and integers are compared exactly, floats to ``FLOAT_RTOL`` relative with an
absolute floor ``FLOAT_ATOL`` (NaN equals NaN; docs/design.md §8 "Identical results"). The
TOPP-RA columns (``TOPPRA_COLUMNS``) are compared to ``TOPPRA_RTOL``, their precision: the
reference is stable to 1e-9 on a given trace, but a rounding difference between machines moves
a redundant arm's null-space motion, and under the base noise its reference with it, by up to
1.2e-4 (docs/design.md §6).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from toknet_bench.columns import BY_NAME, PROVENANCE_COLUMNS, TIMING_COLUMNS
from toknet_bench.run.runner import run_suite
from toknet_bench.suite.load import load_suite

PINNED = Path(__file__).parent / "data" / "quick_runs_main.csv"
#: Relative tolerance of float columns [-], and its absolute floor (for values near 0).
FLOAT_RTOL = 1e-12
FLOAT_ATOL = 1e-12
#: Columns not pinned: what produced the run (versions, commit), which differ by machine, and
#: the pose task's orientation error (issue 34: empty for the quick suite's position tasks).
NEW_COLUMNS = PROVENANCE_COLUMNS + ("orient_err_max_rad",)
#: The TOPP-RA reference's columns and their relative tolerance [-] (see the docstring).
TOPPRA_COLUMNS = ("toppra_time_s", "time_ratio_toppra")
TOPPRA_RTOL = 5e-4


def _read(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and the rows of a CSV, as the text written (no parsing)."""
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def _float(text: str) -> float:
    return math.nan if text == "" else float(text)


def differences(expected: list[dict[str, str]], actual: list[dict[str, str]],
                columns: list[str], rtol: float = FLOAT_RTOL,
                atol: float = FLOAT_ATOL) -> list[str]:
    """Every cell where ``actual`` differs from ``expected`` (rows matched by ``run_id``):
    floats by more than ``max(rtol |x|, atol)``, anything else as text."""
    out: list[str] = []
    want = {r["run_id"]: r for r in expected}
    have = {r["run_id"]: r for r in actual}
    if set(want) != set(have):
        out.append(f"run_ids: missing {sorted(set(want) - set(have))}, "
                   f"extra {sorted(set(have) - set(want))}")
    for rid in sorted(set(want) & set(have)):
        for c in columns:
            a, b = want[rid][c], have[rid][c]
            if BY_NAME[c].dtype == "float":
                x, y = _float(a), _float(b)
                tol = max(TOPPRA_RTOL, rtol) if c in TOPPRA_COLUMNS else rtol
                same = (math.isnan(x) and math.isnan(y)) or x == y or (
                    math.isfinite(x) and abs(y - x) <= max(tol * abs(x), atol))
            else:  # str, bool, int: exactly the text written
                same = a == b
            if not same:
                out.append(f"{rid} ({want[rid]['solver']}/{want[rid]['noise']}) {c}: "
                           f"main {a!r}, now {b!r}")
    return out


def _pinned() -> tuple[list[str], list[dict[str, str]]]:
    header, rows = _read(PINNED)
    assert not set(header) & set(TIMING_COLUMNS)
    return header, rows


def test_comparison_catches_a_change_in_the_last_digits():
    """A k_opt off by 1e-9 (relative), a flipped flag, a changed count, a TOPP-RA time off by
    2e-3: each is reported; a TOPP-RA ratio off by 1e-4, within its precision, is not."""
    header, rows = _pinned()
    changed = [dict(r) for r in rows]
    changed[0]["k_opt_mean"] = repr(float(changed[0]["k_opt_mean"]) * (1 + 1e-9))
    changed[1]["solver_valid"] = "False" if changed[1]["solver_valid"] == "True" else "True"
    changed[2]["steps"] = str(int(changed[2]["steps"]) + 1)
    changed[3]["toppra_time_s"] = repr(float(changed[3]["toppra_time_s"]) * (1 + 2e-3))
    changed[4]["time_ratio_toppra"] = repr(float(changed[4]["time_ratio_toppra"]) * (1 + 1e-4))
    found = differences(rows, changed, header)
    assert sorted(f.split()[2].rstrip(":") for f in found) == ["k_opt_mean", "solver_valid",
                                                               "steps", "toppra_time_s"]
    assert differences(rows, [dict(r) for r in rows], header) == []


def test_quick_runs_csv_matches_main_outside_timing(tmp_path):
    """``run quick`` with the current code: runs.csv equals main's, column by column."""
    header, expected = _pinned()
    summary = run_suite(load_suite("quick"), tmp_path / "q", jobs=2, progress=False,
                        report=False)
    assert summary.failed == 0
    now_header, actual = _read(tmp_path / "q" / "runs.csv")
    assert [c for c in now_header if c not in TIMING_COLUMNS + NEW_COLUMNS] == header
    found = differences(expected, actual, header)
    assert not found, "runs.csv differs from main's:\n" + "\n".join(found[:40])
