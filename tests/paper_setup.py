"""Test tooling: records of hand-made runs that carry the paper suite's own configuration.

The claims judge a run only when its record's ``config`` is the paper's Sec. 3.1 set-up
(docs/design.md §4). Hand-made runs (a runs.csv written by a test) get the configuration
that problems/paper.toml gives the same path, noise case and solver, written as the runner
writes it (``RunConfig.canonical()`` through the store's JSON), so that the claims' set-up
check reads what a real paper run records.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from toknet_bench.results.store import _clean
from toknet_bench.suite.load import load_suite
from toknet_bench.suite.runs import RunConfig


def recorded_setup(cfg: RunConfig) -> dict:
    """The ``config`` and ``velocity_limits`` that run ``cfg``'s record holds, as the store
    writes them (JSON: tuples as lists, ∞ as "inf")."""
    limits = cfg.velocity_limits(cfg.robot.load())
    rec = {"config": cfg.canonical(), "velocity_limits": np.asarray(limits).tolist()}
    return json.loads(json.dumps(_clean(rec)))


def paper_config(path: str, noise: str, solver: str = "exact") -> dict:
    """:func:`recorded_setup` of the paper suite's nominal run on ``path``/``noise`` with
    ``solver`` (its first, when ``solver`` does not run there)."""
    runs = [c for c in load_suite("paper").runs
            if c.path.name == path and c.noise.name == noise and not c.sweep_axis]
    return recorded_setup(next((c for c in runs if c.solver == solver), runs[0]))


def write_records(folder: Path, rows: list[dict], **change: object) -> None:
    """A record per hand-made row of ``rows`` (its run_id, path, noise, solver): the row and
    the paper suite's configuration of its case, with ``change`` set in that configuration."""
    run_dir = Path(folder) / "records" / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    for row in rows:
        rec = {**row, **paper_config(row["path"], row["noise"], row["solver"])}
        rec["config"].update(change)
        (run_dir / f"{row['run_id']}.json").write_text(json.dumps(rec))
