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
from .results import ResultsStore, faster_than_exact, lambda_error_bound, valid_mask
from .schema import unit

BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"
PROPOSED = "rnn-nt"
#: ε [s] of a run whose record does not state it (the paper's).
DEFAULT_EPSILON = 1e-4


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


def _verdict(ok: bool | None, *judged: pd.Series | None) -> str:
    """"holds" / "does not hold" ("n/a" for None) on valid runs (docs/design.md §4). When a run
    in ``judged`` is not valid, an invalid run cannot support a claim: "not judged: run invalid
    (…)"; one whose measured figure misses the claim anyway refutes it: "does not hold (run
    invalid: …)"."""
    bad = [r for r in judged if r is not None and not bool(r["valid"])]
    if bad:
        why = "; ".join(f"{r.solver} {r.path}/{r.noise}: {r.invalid_reason or r.status}"
                        for r in bad)
        return f"does not hold (run invalid: {why})" if ok is False else (
            f"not judged: run invalid ({why})"
        )
    return "n/a" if ok is None else ("holds" if ok else "does not hold")


def _error_bound(store: ResultsStore, run: pd.Series) -> str:
    """The measured lower bound ε·(max − min of λᵀu)/2 on the max error of a b = 0 network run
    (:func:`toknet_bench.metrics.lambda_error_bound`), as text; "" without trace or λ."""
    rec = store.run_record(run.run_id) or {}
    if float(rec.get("feedback_gain", 0.0)) != 0.0:
        return ""
    path = store.trace_dir / f"{run.run_id}.parquet"
    if not path.is_file():
        return ""
    tr = store.trace(run.run_id)
    if "lam_2" not in tr.columns:
        return ""
    bound, u = lambda_error_bound(tr, float(rec.get("epsilon", DEFAULT_EPSILON)))
    if not math.isfinite(bound):
        return ""
    return (f"; lower bound ε·(max − min of λᵀu)/2 (t ≥ 0.1 s) = {_fmt(bound, 'm')}, "
            f"u = ({', '.join(f'{x:.2f}' for x in u)})")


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


def claims_table(root: str | Path, suite: str = "paper") -> pd.DataFrame:
    """One row per claim: claim, paper's figure, measured figure(s), verdict."""
    store = ResultsStore.open_existing(root)
    runs = pd.read_csv(store.root / "runs.csv")
    runs = runs[runs.suite == suite].copy()
    if runs.empty:
        raise ToknetError(f"{root}: no runs of suite {suite!r} in runs.csv")
    runs["valid"] = valid_mask(runs)
    if "invalid_reason" not in runs.columns:
        runs["invalid_reason"] = ""
    why = runs["invalid_reason"].astype(object)
    runs["invalid_reason"] = why.where(why.notna(), "").astype(str)

    def period(run_id: str) -> float:
        rec = store.run_record(run_id) or {}
        return float(rec.get("control_dt", 1e-3))

    runs["faster"] = faster_than_exact(runs, runs["run_id"].map(period).astype(float))
    rows = []

    def run(solver, path, noise):
        return _pick(runs, solver, path, noise)

    for path, t_paper, e_paper in (("circle", 8.8, 5e-4), ("square", 10.5, 1e-3)):
        r = run(PROPOSED, path, "base")
        ex = run("exact", path, "none")
        ex_base = run("exact", path, "base")
        if r is not None:
            done = r.status == "completed"
            exact_text = "".join(
                f"; exact optimum ({noise}): {_col(e, 'task_time_s')}"
                for noise, e in (("no noise", ex), ("base noise", ex_base)) if e is not None
            )
            flag = "; faster than the exact optimum: leaves the constraints" if r.faster else ""
            rows.append(
                {
                    "claim": f"{path}: done in {t_paper} s of 12 s (base noise, ±0.3 rad/s)",
                    "paper": f"{t_paper} s",
                    "measured": f"{PROPOSED}: {r.status}, {_col(r, 'task_time_s')}"
                    + exact_text + flag,
                    "verdict": _verdict(done and r.task_time_s <= 12.0, r),
                }
            )
            rows.append(
                {
                    "claim": f"{path}: position error within {e_paper:g} m",
                    "paper": f"≤ {e_paper:g} m",
                    "measured": f"{PROPOSED}: max {_col(r, 'pos_err_max_m')}"
                    + _error_bound(store, r),
                    "verdict": _verdict(bool(r.pos_err_max_m <= e_paper), r),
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
                    "verdict": _verdict(bool(r.vel_violation_max <= 1e-9), r),
                }
            )
    for level in ("level1", "level2", "level3"):
        parts, oks, used = [], [], []
        for path in ("circle", "square"):
            r = run(PROPOSED, path, level)
            if r is not None:
                used.append(r)
                parts.append(f"{path} {r.status}, max {_col(r, 'pos_err_max_m')}")
                oks.append(r.status == "completed" and r.pos_err_max_m <= 1e-3)
        if parts:
            rows.append(
                {
                    "claim": f"{level}: completed, position error within 1e-4…1e-3 m",
                    "paper": "≤ 1e-3 m",
                    "measured": f"{PROPOSED}: " + "; ".join(parts),
                    "verdict": _verdict(all(oks), *used),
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
                "verdict": _verdict(bool(ratio > 10), ex),
            }
        )
    for noise in ("none", "base"):
        prop = run(PROPOSED, "circle", noise)
        if prop is None:
            continue
        parts, oks, used = [], [], [prop]
        for other in ("pdnn-minnorm", "pdnn-feedback", "pdnn-minnorm-nt", "pdnn-feedback-nt"):
            r = run(other, "circle", noise)
            if r is not None:
                if r.status == "completed":  # a run that never finished is slower anyway
                    used.append(r)
                t = r.task_time_s if r.status == "completed" else math.inf
                parts.append(f"{other} {_col(r, 'task_time_s') if math.isfinite(t) else r.status}")
                oks.append(t > prop.task_time_s)
        if parts:
            rows.append(
                {
                    "claim": f"circle/{noise}: (31), (32) slower than {PROPOSED}",
                    "paper": "slower",
                    "measured": f"{PROPOSED} {_col(prop, 'task_time_s')}; " + ", ".join(parts),
                    "verdict": _verdict(all(oks), *used),
                }
            )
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
