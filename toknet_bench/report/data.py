"""Tables behind the report: loading a results folder and the aggregates of DESIGN §6.

Everything here is plain pandas on ``runs.csv`` / ``snapshots.csv`` / ``meta.json`` so the
report can be rebuilt from a results folder alone. Rows and columns come out sorted so the
generated HTML diffs cleanly between builds.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..metrics import normalized_sgm, shifted_geometric_mean
from ..results import COLUMN_DOC, RUN_KEYS, SNAPSHOT_STRING_COLUMNS

#: Solver names that are recurrent networks (their traces carry the network state λ).
NETWORK_PREFIXES = ("rnn", "pdnn")

#: Shift [s] of the shifted geometric mean of snapshot solve times (stated in the report).
SGM_SHIFT_S = 1e-5
#: Penalty time [s] of a failed snapshot solve when the profile states no time limit.
DEFAULT_PENALTY_S = 1.0

_STR_RUN = (*RUN_KEYS[:-3], "solver", "profile", "status", "reason")


def is_network(solver: str) -> bool:
    return solver.startswith(NETWORK_PREFIXES)


@dataclass
class Results:
    root: Path
    runs: pd.DataFrame
    snaps: pd.DataFrame
    meta: dict
    suites: dict = field(default_factory=dict)  # name -> SuiteInfo or None
    full_suites: dict = field(default_factory=dict)  # name -> Suite or None (lazy)


def _read_csv(path: Path) -> pd.DataFrame:
    if not path.is_file() or path.stat().st_size == 0:
        return pd.DataFrame()
    try:
        return pd.read_csv(path, keep_default_na=True)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def _strings(df: pd.DataFrame, cols) -> pd.DataFrame:
    for c in cols:
        if c in df.columns:
            df[c] = df[c].astype(object).where(df[c].notna(), "").astype(str)
    return df


def _seed_str(df: pd.DataFrame) -> pd.DataFrame:
    if "seed" in df.columns:
        df["seed"] = df["seed"].map(
            lambda v: (
                ""
                if (isinstance(v, float) and math.isnan(v))
                else str(int(v))
                if isinstance(v, float) and v.is_integer()
                else str(v)
            )
        )
    return df


def load_results(root: Path) -> Results:
    """Read runs.csv, snapshots.csv and meta.json (each may be missing or empty)."""
    root = Path(root)
    runs = _seed_str(_strings(_read_csv(root / "runs.csv"), _STR_RUN))
    snaps = _strings(_read_csv(root / "snapshots.csv"), SNAPSHOT_STRING_COLUMNS)
    if "success" in snaps.columns:
        snaps["success"] = snaps["success"].map(
            lambda v: str(v).strip().lower() in ("true", "1", "1.0")
        )
    meta_path = root / "meta.json"
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    res = Results(root, runs, snaps, meta)
    names = sorted(
        set(runs.get("suite", pd.Series(dtype=str)))
        | set(snaps.get("suite", pd.Series(dtype=str)))
        | set(meta.get("suites", {}))
    )
    for name in names:
        res.suites[name] = _try_suite(name, runs, meta)
    return res


@dataclass
class SuiteInfo:
    """What the report takes from a bundled suite file (order and labels only)."""

    description: str
    solvers: list[str]
    noise: list[str]
    noise_limits: dict[str, str]


def _try_suite(name: str, runs: pd.DataFrame, meta: dict) -> SuiteInfo | None:
    """Presentation details of the bundled suite ``name`` when its digest matches meta.json.

    Only the TOML is read (cheap): solver and noise-case order, description, the noise
    cases' velocity limits. ``None`` when the suite is not bundled or has changed since.
    """
    import hashlib
    import tomllib

    try:
        from ..suite import suites_dir

        path = suites_dir() / f"{name}.toml"
        data = tomllib.loads(path.read_text())
    except Exception:  # noqa: BLE001 - any failure only means "no extra details"
        return None
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()
    want = meta.get("suites", {}).get(name)
    if not want or not digest.startswith(want):
        return None
    noise = [n.get("name", "") for n in data.get("noise", []) if isinstance(n, dict)]
    limits = {}
    for n in data.get("noise", []):
        if isinstance(n, dict) and "velocity_limit" in n:
            v = n["velocity_limit"]
            vals = v if isinstance(v, list) else [v]
            limits[n.get("name", "")] = "±" + "/".join(f"{float(x):g}" for x in vals) + " rad/s"
    return SuiteInfo(str(data.get("description", "")), list(data.get("solvers", [])), noise, limits)


def solver_order(res: Results, suite: str, names) -> list[str]:
    names = list(dict.fromkeys(names))
    s = res.suites.get(suite)
    if s is not None:
        ref = [n for n in s.solvers if n in names]
        return ref + sorted(n for n in names if n not in ref)
    return sorted(names)


def noise_order(res: Results, suite: str, names) -> list[str]:
    names = list(dict.fromkeys(names))
    s = res.suites.get(suite)
    ref: list[str] = []
    if s is not None:
        ref = [n for n in s.noise if n in names]
    rest = sorted(n for n in names if n not in ref)
    if not ref and "none" in rest:  # noise-free first
        rest.remove("none")
        rest.insert(0, "none")
    return ref + rest


def _number(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) and x > 0 else None


def velocity_limits(res: Results, run: pd.Series) -> tuple[np.ndarray | None, str]:
    """Joint velocity limits [rad/s] of a run and where they come from.

    The ``velocity_limit`` column of runs.csv (the largest limit, symmetric ±) when present;
    otherwise the per-joint limits of the matching run of the bundled suite (loaded lazily,
    only when its digest matches meta.json); else ``(None, "")``.
    """
    v = _number(run.get("velocity_limit"))
    if v is not None:
        return np.array([v]), "runs.csv velocity_limit (largest joint limit)"
    name = run.get("suite")
    if name not in res.full_suites:
        res.full_suites[name] = None
        if res.suites.get(name) is not None:
            try:
                from ..suite import load_suite

                solvers = sorted(set(res.runs.loc[res.runs["suite"] == name, "solver"]))
                res.full_suites[name] = load_suite(name, solvers=solvers)
            except Exception:  # noqa: BLE001
                pass
    suite = res.full_suites[name]
    if suite is None:
        return None, ""
    for cfg in suite.runs:
        if cfg.run_id == run["run_id"]:
            try:
                from ..robots import load_robot

                return cfg.limits(load_robot(cfg.robot)), "suite file (per joint)"
            except Exception:  # noqa: BLE001
                return None, ""
    return None, ""


# -- summary table (runs) ----------------------------------------------------------------------

#: (column, aggregate over a suite's runs of one solver, better: low | high | one).
#: Tracking-quality columns aggregate over *completed* runs only: a run that failed at once
#: (quadprog refuses (5)) never moved, and its zero error must not rank best.
SUMMARY_SPEC = (
    ("completed", "count", "high"),
    ("task_time_s", "median", "low"),
    ("k_opt_mean", "cmedian", "one"),
    ("k_opt_min", "cmin", "one"),
    ("pos_err_max_m", "cmax", "low"),
    ("pos_err_rms_m", "cmedian", "low"),
    ("vel_violation_max", "cmax", "low"),
    ("eq_residual_max", "cmax", "low"),
    ("solve_time_median_s", "median", "low"),
    ("solve_time_p95_s", "median", "low"),
    ("failures", "sum", "low"),
)

AGG_TEXT = {
    "count": "completed runs / runs",
    "median": "median over runs",
    "max": "max over runs",
    "min": "min over runs",
    "sum": "sum over runs",
    "cmedian": "median over completed runs",
    "cmax": "max over completed runs",
    "cmin": "min over completed runs",
}


def unit(col: str) -> str:
    return COLUMN_DOC.get(col, ("", ""))[0]


def _agg(values: pd.Series, how: str) -> float:
    v = pd.to_numeric(values, errors="coerce").to_numpy(float)
    v = v[~np.isnan(v)]
    if how == "sum":
        return float(v.sum()) if v.size else math.nan
    if not v.size:
        return math.nan
    return float({"median": np.median, "max": np.max, "min": np.min}[how](v))


def mark_best(values: list[float], better: str) -> list[bool]:
    """Flags of the best entries of a column (ties all marked; NaN never best)."""
    arr = np.asarray(values, dtype=float)
    score = {"low": arr, "high": -arr, "one": np.abs(arr - 1.0)}[better]
    ok = np.isfinite(score)
    if not ok.any():
        return [False] * len(values)
    best = score[ok].min()
    tol = 1e-12 * max(1.0, abs(best))
    return [bool(o and s <= best + tol) for o, s in zip(ok, score, strict=True)]


def summary_rows(res: Results, suite: str) -> list[dict]:
    """One row per solver of ``suite``: cells {value, text, best} in SUMMARY_SPEC order."""
    runs = res.runs[res.runs["suite"] == suite]
    solvers = solver_order(res, suite, runs["solver"])
    rows = []
    for solver in solvers:
        g = runs[runs["solver"] == solver]
        cells = {}
        for col, how, _ in SUMMARY_SPEC:
            if how == "count":
                n_ok = int((g["status"] == "completed").sum())
                cells[col] = {
                    "value": n_ok / len(g) if len(g) else math.nan,
                    "text": f"{n_ok}/{len(g)}",
                }
            else:
                src = g[g["status"] == "completed"] if how.startswith("c") else g
                val = _agg(src[col], how.removeprefix("c")) if col in g.columns else math.nan
                text = (
                    fmt_int(val)
                    if col == "failures"
                    else fmt(val, 6)
                    if col.startswith("k_opt")
                    else fmt(val)
                )
                cells[col] = {"value": val, "text": text}
        rows.append({"solver": solver, "runs": len(g), "cells": cells})
    for col, _, better in SUMMARY_SPEC:
        flags = mark_best([r["cells"][col]["value"] for r in rows], better)
        for r, f in zip(rows, flags, strict=True):
            r["cells"][col]["best"] = f and len(rows) > 1
    return rows


# -- snapshots: shifted geometric means --------------------------------------------------------


def sgm_rows(res: Results, suite: str, penalty_s: float, shift_s: float = SGM_SHIFT_S):
    """Per (mode, solver): instances, success rate, SGM of solve times (failures at
    ``penalty_s``) normalized so the best solver of the mode is 1.0, and of raw times."""
    snaps = res.snaps[res.snaps["suite"] == suite] if len(res.snaps) else res.snaps
    out = []
    if not len(snaps):
        return out
    for mode in sorted(set(snaps["mode"])):
        m = snaps[snaps["mode"] == mode]
        t = pd.to_numeric(m["solve_time_s"], errors="coerce").to_numpy(float)
        ok = m["success"].to_numpy(bool)
        table = pd.DataFrame(
            {
                "solver": m["solver"].to_numpy(),
                # a failure costs the time limit, or its own time when it took longer
                "pen": np.where(
                    ok & np.isfinite(t), t, np.fmax(np.nan_to_num(t, nan=0.0), penalty_s)
                ),
                "raw": t,
            }
        )
        norm_pen = normalized_sgm(table, "solver", "pen", shift_s)
        norm_raw = normalized_sgm(table[np.isfinite(table["raw"])], "solver", "raw", shift_s)
        rows = []
        for solver in solver_order(res, suite, m["solver"]):
            g = table[table["solver"] == solver]
            raw = g["raw"].to_numpy(float)
            raw = raw[np.isfinite(raw)]
            rows.append(
                {
                    "solver": solver,
                    "instances": len(g),
                    "success": float(ok[m["solver"].to_numpy() == solver].mean()),
                    "sgm_pen": shifted_geometric_mean(g["pen"].to_numpy(float), shift_s),
                    "sgm_raw": shifted_geometric_mean(raw, shift_s) if raw.size else math.nan,
                    "norm_pen": float(norm_pen.get(solver, math.nan)),
                    "norm_raw": float(norm_raw.get(solver, math.nan)),
                }
            )
        for key, better in (("norm_pen", "low"), ("norm_raw", "low"), ("success", "high")):
            flags = mark_best([r[key] for r in rows], better)
            for r, f in zip(rows, flags, strict=True):
                r[f"best_{key}"] = f and len(rows) > 1
        out.append({"mode": mode, "rows": rows})
    return out


# -- formatting --------------------------------------------------------------------------------


def fmt(v, digits: int = 4) -> str:
    """Compact, deterministic number formatting for tables."""
    if v is None:
        return ""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x == 0:
        return "0"
    if 1e-3 <= abs(x) < 1e5:
        return f"{x:.{digits}g}"
    return f"{x:.{digits - 1}e}"


def fmt_int(v) -> str:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    return "–" if math.isnan(x) else str(int(round(x)))


def sort_key(v) -> str:
    """``data-sort`` attribute value: numbers as repr floats, missing as empty."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return ""
    return "" if math.isnan(x) else repr(x)
