"""The paper's claims (docs/design.md §4) beside the measured figures of a results folder.

``toknet-bench claims DIR`` prints the table as Markdown; ``--update FILE`` rewrites the block
between ``<!-- claims:begin -->`` and ``<!-- claims:end -->`` in FILE (the README), so the
table there is generated from results, never typed by hand.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import ToknetError
from .results import ResultsStore
from .schema import unit

BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"
PROPOSED = "rnn-nt"


def _fmt(x: float, unit: str = "") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if unit == "s":
        return f"{x:.2f} s"
    if unit == "m":
        return f"{x:.2e} m"
    if unit == "rad/s":
        return f"{x:.2e} rad/s"
    return f"{x:.3g}"


def _col(run: pd.Series, col: str) -> str:
    """The value of column ``col`` of ``run`` formatted in the column's unit."""
    return _fmt(run[col], unit(col))


def _pick(runs: pd.DataFrame, solver: str, path: str, noise: str) -> pd.Series | None:
    sel = runs[(runs.solver == solver) & (runs.path == path) & (runs.noise == noise)]
    return None if sel.empty else sel.iloc[0]


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("holds" if ok else "does not hold")


def corner_jump_ratio(store: ResultsStore, run_id: str, corners: np.ndarray) -> float:
    """Largest step-to-step change of k within 1 % of S of a corner, over the largest elsewhere."""
    tr = store.trace(run_id)
    k, s = tr["k"].to_numpy(float), tr["s"].to_numpy(float)
    dk = np.abs(np.diff(k))
    near = np.zeros(dk.size, dtype=bool)
    S = 12.0 if not len(s) else max(s.max(), 1e-9)
    for c in corners:
        near |= np.abs(s[1:] - c) < 0.01 * S
    if not near.any() or near.all():
        return math.nan
    return float(dk[near].max() / max(dk[~near].max(), 1e-300))


def corner_jump(store: ResultsStore, run_id: str, corners: np.ndarray, S: float) -> float:
    """Largest step-to-step change of k within 1 % of S [s] of a corner (s = ``corners``)."""
    tr = store.trace(run_id)
    k, s = tr["k"].to_numpy(float), tr["s"].to_numpy(float)
    dk = np.abs(np.diff(k))
    near = np.zeros(dk.size, dtype=bool)
    for c in corners:
        near |= np.abs(s[1:] - c) < 0.01 * S
    return float(dk[near].max()) if near.any() else math.nan


#: The `limits` suite's cases measured as the paper's future work (docs/design.md §5).
FUTURE_WORK = (("smoothed", "k_smoothing σ = 50"), ("k-rate", "k_rate_limit r = 5 /s"))


def future_work_rows(store: ResultsStore, runs: pd.DataFrame) -> list[dict]:
    """Rows "the paper's future work, measured": smoothing k on the paper arm's square (the
    ``limits`` suite, exact solver), against the same run with acceleration limits only: the
    task-time cost and the largest step of k near a corner."""
    sel = runs[(runs.suite == "limits") & (runs.robot == "paper-arm") & (runs.path == "square")
               & (runs.solver == "exact")]
    base = _pick(sel, "exact", "square", "accel")
    if base is None:
        return []
    corners, S = np.array([3.0, 6.0, 9.0]), 12.0
    have = (store.trace_dir / f"{base.run_id}.parquet").is_file()
    j0 = corner_jump(store, base.run_id, corners, S) if have else math.nan
    rows = []
    for case, label in FUTURE_WORK:
        r = _pick(sel, "exact", "square", case)
        if r is None or r.status != "completed":
            continue
        j = corner_jump(store, r.run_id, corners, S) if have else math.nan
        cost = (r.task_time_s / base.task_time_s - 1.0) * 100.0
        rows.append({
            "claim": f"the paper's future work, measured: {label} (square, a = 2 rad/s²)",
            "paper": "future work",
            "measured": f"exact: {_col(r, 'task_time_s')} vs {_col(base, 'task_time_s')} "
                        f"({cost:+.2f} %); largest step of k near a corner {_fmt(j)} vs "
                        f"{_fmt(j0)}",
            "verdict": "measured",
        })
    return rows


def claims_table(root: str | Path, suite: str = "paper") -> pd.DataFrame:
    """One row per claim: claim, paper's figure, measured figure(s), verdict."""
    store = ResultsStore.open_existing(root)
    every = pd.read_csv(store.root / "runs.csv")
    runs = every[every.suite == suite]
    if runs.empty:
        raise ToknetError(f"{root}: no runs of suite {suite!r} in runs.csv")
    rows = []

    def run(solver, path, noise):
        return _pick(runs, solver, path, noise)

    for path, t_paper, e_paper in (("circle", 8.8, 5e-4), ("square", 10.5, 1e-3)):
        r = run(PROPOSED, path, "base")
        ex = run("exact", path, "none")
        if r is not None:
            done = r.status == "completed"
            rows.append(
                {
                    "claim": f"{path}: done in {t_paper} s of 12 s (base noise, ±0.3 rad/s)",
                    "paper": f"{t_paper} s",
                    "measured": f"{PROPOSED}: {r.status}, {_col(r, 'task_time_s')}"
                    + (
                        f"; exact optimum (no noise): {_col(ex, 'task_time_s')}"
                        if ex is not None
                        else ""
                    ),
                    "verdict": _verdict(done and r.task_time_s <= 12.0),
                }
            )
            rows.append(
                {
                    "claim": f"{path}: position error within {e_paper:g} m",
                    "paper": f"≤ {e_paper:g} m",
                    "measured": f"{PROPOSED}: max {_col(r, 'pos_err_max_m')}",
                    "verdict": _verdict(bool(r.pos_err_max_m <= e_paper)),
                }
            )
    for path in ("circle", "square"):
        r = run(PROPOSED, path, "base")
        if r is not None:
            rows.append(
                {
                    "claim": f"{path}: joint velocities within ±0.3 rad/s under base noise",
                    "paper": "within limits",
                    "measured": f"{PROPOSED}: max violation {_col(r, 'vel_violation_max')}",
                    "verdict": _verdict(bool(r.vel_violation_max <= 1e-9)),
                }
            )
    for level in ("level1", "level2", "level3"):
        parts, oks = [], []
        for path in ("circle", "square"):
            r = run(PROPOSED, path, level)
            if r is not None:
                parts.append(f"{path} {r.status}, max {_col(r, 'pos_err_max_m')}")
                oks.append(r.status == "completed" and r.pos_err_max_m <= 1e-3)
        if parts:
            rows.append(
                {
                    "claim": f"{level}: completed, position error within 1e-4…1e-3 m",
                    "paper": "≤ 1e-3 m",
                    "measured": f"{PROPOSED}: " + "; ".join(parts),
                    "verdict": _verdict(all(oks)),
                }
            )
    ex = run("exact", "square", "none")
    if ex is not None and (store.trace_dir / f"{ex.run_id}.parquet").is_file():
        ratio = corner_jump_ratio(store, ex.run_id, np.array([3.0, 6.0, 9.0]))
        rows.append(
            {
                "claim": "k jumps at the square's corners",
                "paper": "jumps (Fig.)",
                "measured": f"exact: largest step of k near a corner = {_fmt(ratio)}× elsewhere",
                "verdict": _verdict(bool(ratio > 10)),
            }
        )
    for noise in ("none", "base"):
        prop = run(PROPOSED, "circle", noise)
        if prop is None:
            continue
        parts, oks = [], []
        for other in ("pdnn-minnorm", "pdnn-feedback", "pdnn-minnorm-nt", "pdnn-feedback-nt"):
            r = run(other, "circle", noise)
            if r is not None:
                t = r.task_time_s if r.status == "completed" else math.inf
                parts.append(f"{other} {_col(r, 'task_time_s') if math.isfinite(t) else r.status}")
                oks.append(t > prop.task_time_s)
        if parts:
            rows.append(
                {
                    "claim": f"circle/{noise}: (31), (32) slower than {PROPOSED}",
                    "paper": "slower",
                    "measured": f"{PROPOSED} {_col(prop, 'task_time_s')}; " + ", ".join(parts),
                    "verdict": _verdict(all(oks)),
                }
            )
    rows.extend(future_work_rows(store, every))
    return pd.DataFrame(rows, columns=["claim", "paper", "measured", "verdict"])


def claims_markdown(root: str | Path, suite: str = "paper") -> str:
    table = claims_table(root, suite)
    lines = ["| claim | paper | measured here | verdict |", "|---|---|---|---|"]
    for r in table.itertuples(index=False):
        lines.append(f"| {r.claim} | {r.paper} | {r.measured} | {r.verdict} |")
    return "\n".join(lines)


def update_block(path: str | Path, markdown: str) -> None:
    """Replace the claims block of ``path`` (between the BEGIN/END markers) by ``markdown``."""
    p = Path(path)
    text = p.read_text()
    if BEGIN not in text or END not in text:
        raise ToknetError(f"{p}: no {BEGIN} … {END} block to update")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    p.write_text(f"{head}{BEGIN}\n{markdown}\n{END}{tail}")
