"""Build the HTML report of a results folder: ``index.html`` + ``pages/<run_id>.html``.

Fully offline: plotly.js (its basic bundle, shipped in ``static/``) is written once as
``plotly.min.js`` next to ``index.html``; every page references it (no CDN, no inlining).
Output is deterministic (sorted rows, no timestamps other than meta.json's date) so reports
of the same results diff cleanly.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import re
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from ..columns import BY_NAME, RUN_COLUMNS, unit
from ..results.breakdown import sweep_axes
from ..results.stats import (
    BOUND_FROM_S,
    case_keys,
    error_identity,
    lambda_error_bound,
    time_sources_text,
)
from ..results.store import atomic_write_bytes
from . import figures as F
from . import run_figures as RF
from .data import (
    AGG_TEXT,
    DEFAULT_PENALTY_S,
    FASTER_TEXT,
    SGM_SHIFT_S,
    SUMMARY_SPEC,
    Results,
    acceleration_limits,
    breakdown_rows,
    cause_text,
    control_period,
    fmt,
    fmt_int,
    is_network,
    limits_text,
    load_results,
    marks_note,
    noise_order,
    ordered,
    run_cause_counts,
    run_flags,
    sgm_rows,
    solver_order,
    sort_key,
    summary_table,
    sweep_groups,
    tuning_rows,
    velocity_limits,
)
from .data import slug as _slug
from .noise_figures import family_figures
from .profile_figures import profile_sections
from .scaling_page import write_scaling_page
from .torque import OVER_LIMIT_LINE, effort_limits, over_limit, torque_figure

#: How the index's log charts draw a zero (figures.zero_floor, figures.zero_marks).
ZERO_NOTE = (f'A zero cannot sit on a log axis: a panel with zeros draws them on a dotted line '
             f'labelled "{F.ZERO_TEXT}", a decade below its smallest value (rounded down to a '
             f'power of ten); hovering a point there says 0.')
#: Total budget [bytes] for the plot data of all run pages (plotly.min.js is ~1.2 MB more).
RUN_PAGES_BUDGET = 9_000_000
#: Per-page plot-data budget bounds [bytes].
PAGE_BUDGET_MIN, PAGE_BUDGET_MAX = 40_000, 600_000
STATIC_FILES = ("report.css", "report.js")
#: plotly.js v4.1.1 basic bundle (npm ``plotly.js-basic-dist-min``, MIT, see
#: ``static/plotly-basic.LICENSE``): 1.2 MB instead of the full bundle's 4.8 MB, so a page
#: opens in < 3 s in a fresh browser. No Python package of plotly is used.
PLOTLY_BUNDLE = "plotly-basic.min.js"

_INT_COLS = {n for n in RUN_COLUMNS if BY_NAME[n].dtype == "int"}


def plotly_js_version() -> str:
    """Version of the shipped plotly.js bundle, read from its banner ("" if none)."""
    head = _static_text(PLOTLY_BUNDLE)[:200].decode("ascii", "replace")
    m = re.search(r"plotly\.js .*? v(\d+\.\d+\.\d+)", head)
    return m.group(1) if m else ""


def _env() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(Path(__file__).parent / "templates")),
        autoescape=jinja2.select_autoescape(["html"]),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
    )
    env.filters["fmt"] = fmt
    env.filters["fmt_int"] = fmt_int
    env.filters["sortkey"] = sort_key
    env.filters["pct"] = lambda v: (
        "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * float(v):.0f} %"
    )
    return env


def _static_text(name: str) -> bytes:
    return (Path(__file__).parent / "static" / name).read_bytes()


def _write(path: Path, data: bytes) -> None:
    """Atomic write, world-readable (the report may be served by a web server)."""
    atomic_write_bytes(path, data)
    path.chmod(0o644)


def _write_if_changed(path: Path, data: bytes) -> None:
    if path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data:
        path.chmod(0o644)
        return
    _write(path, data)


def _write_assets(root: Path) -> None:
    """plotly.js (the basic bundle: scatter only, which is all the report draws) as
    ``plotly.min.js``, and the report's CSS and JS, next to ``index.html``."""
    _write_if_changed(root / "plotly.min.js", _static_text(PLOTLY_BUNDLE))
    for name in STATIC_FILES:
        _write_if_changed(root / name, _static_text(name))
    (root / ".plotly.version").unlink(missing_ok=True)  # stamp of earlier versions


def _figs_json(figs: dict) -> str:
    """JSON for a ``<script type="application/json">`` block (``</`` escaped)."""
    text = json.dumps(
        figs,
        separators=(",", ":"),
        sort_keys=True,
        allow_nan=False,
        ensure_ascii=False,
        default=_json_default,
    )
    return text.replace("</", "<\\/")


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(type(o))


def _clean_nan(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean_nan(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean_nan(v) for v in obj]
    return obj


def _value_text(col: str, v) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if col in _INT_COLS:
        return fmt_int(v) if not isinstance(v, str) else v
    if isinstance(v, str):
        return v
    return fmt(v, 6)


def _run_label(run: pd.Series) -> str:
    return f"{run['robot']} · {run['path']} · {run['noise']}/{run['channel']} · seed {run['seed']}"


def _page_budget(n_runs: int) -> float:
    """Bytes of plot data allowed per run page (the run pages share RUN_PAGES_BUDGET)."""
    return min(PAGE_BUDGET_MAX, max(PAGE_BUDGET_MIN, RUN_PAGES_BUDGET / max(n_runs, 1)))


def _buckets(budget: float, n_series: int) -> int:
    """Downsampling buckets for ``n_series`` curves: 2 points per bucket, x and y as
    base64 float32 (~10.7 bytes per point)."""
    return int(min(2000, max(50, budget / (max(n_series, 1) * 2 * 10.7))))


def _trace_columns(cols, prefix: str) -> list[str]:
    return [c for c in cols if c.startswith(prefix)]


def _has_values(tr: pd.DataFrame, cols: list[str]) -> bool:
    return bool(cols) and bool(np.isfinite(tr[cols].to_numpy(float)).any())


def _run_figures(res: Results, run: pd.Series, tr: pd.DataFrame, n_runs: int):
    lam = _trace_columns(tr.columns, "lam_")
    comp = _trace_columns(tr.columns, "comp_")
    nq = len(_trace_columns(tr.columns, "thetadot_"))
    show_lam = _has_values(tr, lam)
    show_comp = _has_values(tr, comp)
    n_series = (
        4 + 1 + 2 * (nq + 1) + 3 + 2 + len(_trace_columns(tr.columns, "tau_"))
        + (len(lam) if show_lam else 0)
        + (len(comp) if show_comp else 0)
    )
    budget = _page_budget(n_runs)
    buckets = _buckets(budget, n_series)
    limits, limit_src = velocity_limits(res, run)
    eps = _identity_epsilon(res, run, tr) if show_lam else None
    n_series += 6 if eps else 0
    buckets = _buckets(budget, n_series)
    figs = _figures_at(res, run, tr, buckets, limits, show_lam, show_comp, eps)
    size = len(_figs_json(_clean_nan(dict(figs))))
    if size > 1.05 * budget and buckets > 50:  # estimate was off: rescale once
        buckets = max(50, int(buckets * budget / size))
        figs = _figures_at(res, run, tr, buckets, limits, show_lam, show_comp, eps)
    return figs, buckets, (limits, limit_src)


def _identity_epsilon(res: Results, run: pd.Series, tr: pd.DataFrame) -> float | None:
    """ε [s] of a network run with b = 0 (from its record), whose page overlays e(t) and
    ε(λ(t) − λ(0)); None otherwise (QP runs, feedback b = K_p e, records without ε)."""
    rec = res.record(str(run["run_id"])) or {}
    eps, kp = rec.get("epsilon"), rec.get("feedback_gain")
    need = {"rd_x", "r_x", "lam_0", "lam_1", "lam_2"}
    if not is_network(str(run["solver"])) or eps is None or kp is None or float(kp) != 0.0:
        return None
    return float(eps) if need <= set(tr.columns) and len(tr) > 2 else None


def _validity_text(f: pd.Series) -> str:
    """The task's judgement ("meets the task" or "fails the task: <reason>"), the solver's
    ("(5) met within the solver tolerance" or "(5) not met: <reason>") and the
    faster-than-exact flag (docs/design.md §6), of a run's row of :func:`run_flags`."""
    task = ("meets the task" if f["meets_task"]
            else f"fails the task: {f['task_reason'] or 'not completed'}")
    solver = ("(5) met within the solver tolerance" if f["solver_valid"]
              else f"solver check {f['solver_invalid_reason']}" if not f["solver_applies"]
              else f"(5) not met: {f['solver_invalid_reason'] or 'not completed'}")
    return f"{task}; {solver}" + (f"; {FASTER_TEXT}" if f["faster"] else "")


def _realtime_text(res: Results, run: pd.Series) -> str:
    """Worst-case solve times and deadline misses against the run's control period."""
    rec = res.record(str(run["run_id"])) or {}
    dt = rec.get("control_dt")
    per = f"{float(dt) * 1e3:g} ms" if dt is not None else "control_dt"
    return (
        f"solve time median {fmt(run.get('solve_time_median_s'))} s, p99 "
        f"{fmt(run.get('solve_time_p99_s'))} s, max {fmt(run.get('solve_time_max_s'))} s; "
        f"{fmt_int(run.get('deadline_misses'))} of {fmt_int(run.get('steps'))} steps missed "
        f"the {per} deadline (solve + build > control period)"
    )


def _identity_text(res: Results, run: pd.Series, tr: pd.DataFrame) -> str:
    """For a b = 0 network run: how closely e(t) − e(0) = −ε(λ(t) − λ(0)) holds, and the lower
    bound ε·(max − min of λᵀu)/2 next to the measured max error."""
    eps = _identity_epsilon(res, run, tr)
    if not eps:
        return ""
    de, dl = error_identity(tr, eps)
    dev = float(np.nanmax(np.abs(de - dl))) if len(de) else math.nan
    bound, u = lambda_error_bound(tr, eps)
    return (
        f"With b = 0, e(t) − e(0) = −ε(λ(t) − λ(0)) holds on this trace to {fmt(dev)} m "
        f"(largest |e − e(t₁)| {fmt(float(np.nanmax(np.abs(de))))} m; the rest is the hold of J "
        f"and ṙ_d over each period). Lower bound on the max error, whatever e(0): "
        f"ε·(max − min of λᵀu)/2 over t ≥ {BOUND_FROM_S:g} s = {fmt(bound)} m with "
        f"u = ({', '.join(f'{x:.3f}' for x in u)}) "
        f"(the direction of λ's largest spread); measured max {fmt(run.get('pos_err_max_m'))} m."
    )


def _figures_at(res, run, tr, buckets, limits, show_lam, show_comp, eps=None) -> list:
    figs = [
        ("path", RF.path_figure(tr, buckets)),
        ("pos_err", RF.pos_err_figure(tr, buckets)),
        ("velocity", RF.velocity_figure(tr, buckets, limits)),
        ("acceleration", RF.acceleration_figure(tr, buckets, control_period(res, run["run_id"]),
                                               acceleration_limits(res, run))),
        ("k", RF.k_figure(tr, buckets)),
    ]
    torque = torque_figure(tr, buckets, effort_limits(res, run))
    if torque is not None:
        figs.insert(4, ("torque", torque))
    if show_lam:
        title = (
            "Network state λ" if is_network(run["solver"]) else "Equality multipliers λ (QP duals)"
        )
        figs.append(("lambda", RF.state_figure(tr, buckets, "lam_", title, "λ")))
    if eps:
        figs.append(("error_identity", RF.error_identity_figure(tr, buckets, eps)))
    if show_comp:
        figs.append(("comp", RF.state_figure(tr, buckets, "comp_", "Compensator states", "state")))
    figs.append(("solve_time", RF.solve_time_figure(tr, buckets)))
    return figs


def _suite_sections(res: Results, colors: dict[str, str]) -> tuple[list[dict], dict]:
    figs: dict[str, dict] = {}
    sections = []
    for suite in sorted(set(res.runs.get("suite", [])) | set(res.snaps.get("suite", []))):
        runs = res.runs[res.runs["suite"] == suite] if len(res.runs) else res.runs
        snaps = res.snaps[res.snaps["suite"] == suite] if len(res.snaps) else res.snaps
        slug = _slug(suite)
        noise_figs = []
        if len(runs):
            solvers = solver_order(res, suite, runs["solver"])
            nominal = runs[sweep_axes(runs) == ""]  # swept runs have their own section
            groups = dict(iter(nominal.groupby(["robot", "path"])))
            robots = ordered(res, suite, "robots", [k[0] for k in groups])
            paths = ordered(res, suite, "paths", [k[1] for k in groups])
            for robot, path in ((r, p) for r in robots for p in paths if (r, p) in groups):
                g = groups[(robot, path)]
                fid = f"noise-{slug}-{_slug(robot)}-{_slug(path)}"
                noises = noise_order(res, suite, g["noise"])
                figs[fid] = F.noise_figure(
                    g, noises, solvers, colors, f"Noise robustness — {robot}, path {path}"
                )
                noise_figs.append(fid)
        front_figs = _front_figures(res, suite, runs, colors, figs) if len(runs) else []
        families, family_figs = family_figures(res, suite, slug)
        figs.update(family_figs)
        sweep_figs = []
        for g in sweep_groups(res, suite) if len(runs) else []:
            fid = "sweep-" + "-".join(_slug(x) for x in (suite, g["robot"], g["path"],
                                                          g["noise"], g["axis"]))
            figs[fid] = F.sweep_figure(
                g["curves"], g["axis"], colors,
                f"{g['axis']} sweep — {g['robot']}, path {g['path']}, noise {g['noise']}",
                g["thresholds"],
            )
            sweep_figs.append(fid)
        summary, marks = summary_table(res, suite) if len(runs) else ([], [])
        acc_fig, penalty = None, _penalty(res, suite, snaps)
        if len(snaps):
            fid = f"accuracy-{slug}"
            figs[fid] = F.accuracy_figure(
                snaps,
                solver_order(res, suite, snaps["solver"]),
                colors,
                "Snapshots: solve time vs accuracy",
            )
            acc_fig = fid
        order = solver_order(res, suite, [*runs.get("solver", []), *snaps.get("solver", [])])
        prof_figs, profiles = profile_sections(suite, snaps, runs, order, colors, slug)
        figs.update(prof_figs)
        sections.append(
            {
                "name": suite,
                "profiles": profiles,
                "slug": slug,
                "summary": summary,
                "marks_note": marks_note(marks) if marks else "",
                "noise_figs": noise_figs,
                "front_figs": front_figs,
                "families": families,
                "front_cap": FRONT_CAP,
                "sweep_figs": sweep_figs,
                "breakdown": breakdown_rows(res, suite) if sweep_figs else [],
                "thresholds": res.meta["suites"].get(suite, {}).get("breakdown") or {},
                "acc_fig": acc_fig,
                "sgm": sgm_rows(res, suite, penalty) if len(snaps) else [],
                "penalty": penalty,
                "n_instances": int(snaps["instance_id"].nunique()) if len(snaps) else 0,
            }
        )
    return sections, figs


#: Most time-accuracy front figures drawn per suite (cases in suite order; the rest are in
#: runs.csv's ``pareto`` column).
FRONT_CAP = 24


def _front_figures(res: Results, suite: str, runs: pd.DataFrame, colors: dict[str, str],
                   figs: dict[str, dict]) -> list[str]:
    """The time-accuracy front of each nominal case of ``suite`` (robot, path, noise,
    channel, seed; at most FRONT_CAP) with two or more completed runs, added to ``figs``;
    their ids."""
    nominal = runs[sweep_axes(runs) == ""]
    key = case_keys(nominal)
    robots = ordered(res, suite, "robots", list(nominal["robot"]))
    paths = ordered(res, suite, "paths", list(nominal["path"]))
    noises = noise_order(res, suite, nominal["noise"])
    rank = {k: (robots.index(k[0]) if k[0] in robots else 0,
                paths.index(k[1]) if k[1] in paths else 0,
                noises.index(k[2]) if k[2] in noises else 0, k) for k in set(key)}
    out = []
    for k in sorted(rank, key=rank.__getitem__):
        case = nominal[key == k]
        if (case["status"].astype(str) == "completed").sum() < 2 or len(out) >= FRONT_CAP:
            continue
        robot, path, noise, channel, seed = (list(k) + [""] * 5)[:5]
        fid = "front-" + "-".join(_slug(str(x)) for x in (suite, *k[:5]) if str(x))
        over = over_limit(case)
        figs[fid] = F.front_figure(
            case, colors, f"Time-accuracy front — {robot}, path {path}, noise {noise}"
            + (f" ({channel})" if channel and noise != "none" else "")
            + (f", seed {seed}" if seed else "")
            + (" (red outline: torque over the effort limits)" if over.any() else ""),
            over, OVER_LIMIT_LINE)
        out.append(fid)
    return out


def _penalty(res: Results, suite: str, snaps: pd.DataFrame) -> float:
    """Time [s] charged to a failed snapshot solve: the time limit of the profile the suite's
    snapshots ran with (meta.json); DEFAULT_PENALTY_S when it states none or is unknown."""
    prof = res.suite(suite).profile
    ran = set(snaps["profile"]) if len(snaps) and "profile" in snaps.columns else set()
    limit = prof.get("time_limit_s")
    if prof.get("name") in ran and limit is not None and math.isfinite(float(limit)):
        return float(limit)
    return DEFAULT_PENALTY_S


def _profile_note(profile: dict) -> str:
    """``tolerance 1e-06, time limit 1 s`` of the profile as it ran ("" when unknown)."""
    parts = []
    if profile.get("tolerance") is not None:
        parts.append(f"tolerance {float(profile['tolerance']):g}")
    if profile.get("time_limit_s") is not None:
        parts.append(f"time limit {float(profile['time_limit_s']):g} s")
    return ", ".join(parts)


def _noise_limits(res: Results, runs: pd.DataFrame) -> str:
    """The joint velocity limits the runs of one noise case ran with (distinct texts)."""
    texts = []
    for _, run in runs.iterrows():
        limits, src = velocity_limits(res, run)
        if limits is not None:
            per_joint = src.startswith("run record")
            texts.append(limits_text(limits) + ("" if per_joint else " (largest joint)"))
    return "; ".join(dict.fromkeys(texts))


def _what_was_run(res: Results) -> list[dict]:
    out = []
    runs, snaps = res.runs, res.snaps
    for suite in sorted(set(runs.get("suite", [])) | set(snaps.get("suite", []))):
        r = runs[runs["suite"] == suite] if len(runs) else runs
        s = snaps[snaps["suite"] == suite] if len(snaps) else snaps
        info = res.suite(suite)
        noise = []
        for n in noise_order(res, suite, r["noise"] if len(r) else []):
            g = r[r["noise"] == n]
            ch = sorted(set(g["channel"]) - {""})
            noise.append({"name": n, "channels": ", ".join(ch), "limit": _noise_limits(res, g)})
        solvers = solver_order(
            res, suite, list(r["solver"] if len(r) else []) + list(s["solver"] if len(s) else [])
        )
        profiles = sorted(
            (set(r["profile"]) if len(r) else set()) | (set(s["profile"]) if len(s) else set())
        )
        out.append(
            {
                "name": suite,
                "digest": info.digest,
                "description": info.description,
                "robots": ordered(res, suite, "robots", r["robot"]) if len(r) else [],
                "paths": ordered(res, suite, "paths", r["path"]) if len(r) else [],
                "noise": noise,
                "solvers": solvers,
                "profiles": profiles,
                "profile_note": (
                    _profile_note(info.profile) if info.profile.get("name") in profiles else ""
                ),
                "seeds": sorted(set(r["seed"]), key=lambda x: (len(x), x)) if len(r) else [],
                "n_runs": len(r),
                "n_snap": len(s),
                "n_instances": int(s["instance_id"].nunique()) if len(s) else 0,
                "modes": sorted(set(s["mode"])) if len(s) else [],
            }
        )
    return out


def _run_rows(res: Results) -> list[dict]:
    rows = []
    flags = run_flags(res, res.runs) if len(res.runs) else None
    for i, run in res.runs.iterrows():
        rows.append(
            {
                "valid": bool(flags.at[i, "meets_task"]),
                "judgement": _validity_text(flags.loc[i]),
                "faster": bool(flags.at[i, "faster"]),
                "run_id": run["run_id"],
                "cols": [
                    run[k]
                    for k in (
                        "suite",
                        "robot",
                        "path",
                        "noise",
                        "channel",
                        "seed",
                        "solver",
                        "profile",
                    )
                ],
                "status": run["status"],
                "metrics": [(run.get(c), c) for c in RUN_TABLE_METRICS],
                "failures_text": cause_text(run_cause_counts(run.to_frame().T),
                                            run.get("failures")),
                "has_page": True,
            }
        )
    return rows


RUN_TABLE_METRICS = (
    "task_time_s",
    "k_opt_mean",
    "k_opt_min",
    "pos_err_max_m",
    "vel_violation_max",
    "accel_max",
    "eq_residual_max",
    "solve_time_median_s",
    "solve_time_p99_s",
    "solve_time_max_s",
    "deadline_misses",
    "failures",
)


@dataclass(frozen=True)
class _Pages:
    """What every run page needs: the folder, the results, the page template, the runs'
    validity flags, the run ids in page order (for prev/next links) and meta.json."""

    root: Path
    res: Results
    template: jinja2.Template
    flags: pd.DataFrame | None
    ids: list[str]
    meta: dict


def _run_page(ctx: _Pages, i: int, run: pd.Series) -> None:
    """Write ``pages/<run_id>.html`` of the ``i``-th run."""
    res, ids, flags, meta = ctx.res, ctx.ids, ctx.flags, ctx.meta
    trace_path = ctx.root / "traces" / f"{run['run_id']}.parquet"
    figs, buckets, (limits, limit_src), n_steps, tr = [], None, (None, ""), 0, None
    if trace_path.is_file():
        tr = pd.read_parquet(trace_path)
        n_steps = len(tr)
        if n_steps:
            figs, buckets, (limits, limit_src) = _run_figures(res, run, tr, len(ids))
    metrics = []
    for col in [c for c in RUN_COLUMNS if c in run.index] + sorted(
        c for c in run.index if c not in RUN_COLUMNS
    ):
        c = BY_NAME.get(col)
        metrics.append(
            {
                "col": col,
                "value": _value_text(col, run[col]),
                "unit": c.unit if c else "",
                "meaning": c.meaning if c else "",
            }
        )
    html = ctx.template.render(
        validity=_validity_text(flags.loc[run.name]),
        realtime=_realtime_text(res, run),
        identity=_identity_text(res, run, tr) if n_steps else "",
        time_source=time_sources_text(tr) if n_steps and flags.at[run.name, "faster"] else "",
        title=f"run {run['run_id']} — {run['solver']}",
        prefix="../",
        run=run,
        label=_run_label(run),
        metrics=metrics,
        fig_ids=[f for f, _ in figs],
        figs_json=_figs_json(_clean_nan(dict(figs))),
        buckets=buckets,
        n_steps=n_steps,
        limits=None if limits is None else ", ".join(f"{v:g}" for v in limits),
        accel_limits=None if (a := acceleration_limits(res, run)) is None
        else ", ".join(f"{v:g}" for v in a),
        limit_src=limit_src,
        prev_id=ids[i - 1] if i > 0 else None,
        next_id=ids[i + 1] if i + 1 < len(ids) else None,
        meta=meta,
    )
    _write_if_changed(ctx.root / "pages" / f"{run['run_id']}.html", html.encode())


#: Fewest run pages per extra page-writing process (below that, forking costs more than it
#: saves).
PAGES_PER_PROCESS = 16
#: The pages' context while forked page writers run (they inherit it; nothing is pickled).
_FORKED: _Pages | None = None


def _write_pages(ctx: _Pages, j: int, jobs: int) -> None:
    """The run pages ``i`` with ``i % jobs == j``."""
    for i, (_, run) in enumerate(ctx.res.runs.iterrows()):
        if i % jobs == j:
            _run_page(ctx, i, run)


def _write_share(share: tuple[int, int]) -> None:
    """In a forked writer: its share ``(j, jobs)`` of the pages (:func:`_write_pages`)."""
    assert _FORKED is not None
    _write_pages(_FORKED, *share)


def _write_run_pages(ctx: _Pages, jobs: int) -> None:
    """Every run page, in this process or (``jobs`` > 1, enough pages, ``fork`` available)
    split over ``jobs`` forked processes, page ``i`` to process ``i % jobs``. The pages are
    the same files either way; a writer's exception is raised here."""
    global _FORKED
    jobs = min(int(jobs), len(ctx.ids) // PAGES_PER_PROCESS)
    if jobs <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        _write_pages(ctx, 0, 1)
        return
    _FORKED = ctx
    try:
        with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("fork")) as pool:
            list(pool.map(_write_share, [(j, jobs) for j in range(jobs)]))
    finally:
        _FORKED = None


def build_report(root: Path | str, jobs: int = 1) -> Path:
    """Write ``index.html``, ``pages/<run_id>.html`` and the assets; return index.html.

    ``jobs`` > 1 writes the run pages in that many forked processes (from a process whose
    other threads hold no lock a page needs: the CLI's local runner passes its ``--jobs``)."""
    root = Path(root)
    res = load_results(root)
    env = _env()
    _write_assets(root)
    all_solvers = list(res.runs.get("solver", [])) + list(res.snaps.get("solver", []))
    colors = F.colors_for(all_solvers)
    sections, index_figs = _suite_sections(res, colors)
    meta = res.meta
    versions = sorted(
        [*meta.get("versions", {}).items(), ("plotly.js (this report)", plotly_js_version())]
    )
    headers = [
        {
            "col": col,
            "label": col.replace("_", "_<wbr>"),
            "unit": unit(col) if col != "completed" else "",
            "agg": AGG_TEXT[how],
            "better": better,
            "meaning": BY_NAME[col].meaning if col in BY_NAME else "runs with status completed",
        }
        for col, how, better in SUMMARY_SPEC
    ]
    files = [
        f
        for f in ("runs.csv", "snapshots.csv", "breakdown.csv", "performance_profiles.csv",
                  "columns.csv", "meta.json")
        if (root / f).is_file()
    ]
    scaling = write_scaling_page(root, res, env, colors, _write_if_changed,
                                 lambda figs: _figs_json(_clean_nan(figs)))
    index = env.get_template("index.html").render(
        scaling=scaling,
        title="toknet-bench report",
        prefix="",
        meta=meta,
        versions=versions,
        suites=_what_was_run(res),
        sections=sections,
        tuning=tuning_rows(res),
        headers=headers,
        runs=_run_rows(res),
        run_metrics=[(c, unit(c)) for c in RUN_TABLE_METRICS],
        files=files,
        shift=SGM_SHIFT_S,
        zero_note=ZERO_NOTE,
        faster_text=FASTER_TEXT,
        figs_json=_figs_json(_clean_nan(index_figs)),
    )
    _write_if_changed(root / "index.html", index.encode())

    pages = root / "pages"
    pages.mkdir(exist_ok=True)
    ids = list(res.runs["run_id"]) if len(res.runs) else []
    flags = run_flags(res, res.runs) if len(res.runs) else None
    _write_run_pages(_Pages(root, res, env.get_template("run.html"), flags, ids, meta), jobs)
    keep = {f"{r}.html" for r in ids}
    for old in pages.glob("*.html"):  # pages of runs no longer in runs.csv
        if old.name not in keep:
            old.unlink()
    return root / "index.html"
