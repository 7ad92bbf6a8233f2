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

from ..columns import unit
from ..errors import ToknetError
from ..results.breakdown import solver_valid_mask, task_mask
from ..results.judge import TaskTolerances, task_columns
from ..results.stats import faster_than_exact, lambda_error_bound, time_sources_text
from ..results.store import ResultsStore, read_table

BEGIN, END = "<!-- claims:begin -->", "<!-- claims:end -->"
PROPOSED = "rnn-nt"
#: ε [s] of a run whose record does not state it (the paper's).
DEFAULT_EPSILON = 1e-4
#: Each noise-tolerant network and its plain twin (the same network without compensators).
NT_TWINS = {"rnn-nt": "rnn", "pdnn-minnorm-nt": "pdnn-minnorm", "pdnn-feedback-nt": "pdnn-feedback"}
#: The ε-scaling claim holds when the fitted log-log slope of the error against ε is in here.
EPS_SLOPE_RANGE = (0.5, 1.5)

# -- the paper's Sec. 3.1 set-up (docs/design.md §4), against which a run's recorded ----------
# configuration (its record's ``config``) is compared: the paper's own figures, and where the
# paper gives none the paper suite's choice (problems/paper.toml). Written out here, not read
# from the suite or noise modules: the claims read results only (tests/test_claims.py checks
# these against problems/paper.toml and noise.PRESETS).
#: The paper's robot, its T_task [s] (the path's nominal duration and T_max) and ε [s].
PAPER_ROBOT, PAPER_T, PAPER_EPSILON = "paper-arm", 12.0, 1e-4
#: The paper's noise cases (``state`` channel, no bias): amplitudes, frequencies [Hz], phases
#: [rad], and the joint velocity limit [rad/s] the paper pairs with each.
PAPER_NOISE: dict[str, tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], float]] = {
    "none": ((), (), (), 0.3),
    "base": ((20.0, 30.0, 10.0), (1000.0, 500.0, 100.0), (1.5, 2.0, 5.0), 0.3),
    "level1": ((20.0, 30.0, 50.0), (50.0, 100.0, 200.0), (3.0, 4.0, 5.0), 0.6),
    "level2": ((200.0, 300.0, 500.0), (1000.0, 1500.0, 2000.0), (3.0, 4.0, 5.0), 0.6),
    "level3": ((500.0, 600.0, 1000.0), (2000.0, 2500.0, 4000.0), (3.0, 4.0, 5.0), 0.6),
}
#: The paper's two paths: kind, and the paper suite's size [m] (circle: radius, square: side)
#: and plane (the paper gives neither).
PAPER_PATHS: dict[str, tuple[str, float, object]] = {
    "circle": ("circle", 0.15, "xy"),
    "square": ("square", 0.28, [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]]),
}
#: The paper suite's control period [s] (the paper's simulations give none).
PAPER_SUITE_DT = 1e-3
#: What the paper leaves out of (5): position feedback gain [1/s], ρ, k's upper bound, the
#: orientation task (m = 6).
PAPER_FORMULATION = {"feedback_gain": 0.0, "rho": 0.0, "k_max": math.inf, "orientation": False}
#: Configuration keys the set-up does not cover: the solver and its settings, the seed, the
#: failure policy, and the start pose (the paper's θ₀ is random).
NOT_SETUP = ("suite", "seed", "solver", "profile", "solver_settings", "failure_policy", "q0",
             "q0_jitter")


def _number(v: object) -> float | None:
    """A recorded number as a float ("inf"/"-inf" as ±∞); None for anything else."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return float(v)
    return {"inf": math.inf, "-inf": -math.inf}.get(v) if isinstance(v, str) else None


def _same(a: object, b: object) -> bool:
    """Whether a recorded configuration value ``a`` is ``b`` (numbers to 1e-12 relative, lists
    item by item)."""
    if isinstance(a, list | tuple) or isinstance(b, list | tuple):
        return (isinstance(a, list | tuple) and isinstance(b, list | tuple) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b, strict=True)))
    x, y = _number(a), _number(b)
    if x is not None and y is not None:
        return x == y or math.isclose(x, y, rel_tol=1e-12)
    return a == b


def _g(v: object) -> str:
    """A recorded value as text: a number as ``:g``, a list item by item."""
    if isinstance(v, list | tuple):
        return "(" + ", ".join(map(_g, v)) + ")"
    x = _number(v)
    return str(v) if x is None else f"{x:g}"


def _noise_text(bias: object, amps: object, freqs: object, phases: object,
                weights: object = None) -> str:
    """A harmonic noise as text: "none", or its amplitudes, frequencies [Hz] and phases."""
    if not amps and not _number(bias):
        return "none"
    text = f"A = {_g(amps)}, f = {_g(freqs)} Hz, ψ = {_g(phases)}"
    text += f", bias {float(bias):g}" if _number(bias) else ""
    return text + (f", weights {_g(weights)}" if weights else "")


def _robot_differences(cfg: dict) -> list[str]:
    if cfg.get("robot") != PAPER_ROBOT:
        return [f"the suite's robot is {cfg.get('robot')}, the paper's the 7-joint ARM "
                f"({PAPER_ROBOT})"]
    model = cfg.get("robot_model")
    return [f"the suite changes {PAPER_ROBOT}'s model ({', '.join(sorted(model))})"] if model \
        else []


def _path_differences(cfg: dict, path: str) -> list[str]:
    p = cfg.get("path") if isinstance(cfg.get("path"), dict) else {}
    kind, size, plane = PAPER_PATHS[path]
    if p.get("kind") != kind:
        return [f"the suite's {path} is a {p.get('kind')}, the paper's a {kind}"]
    out = []
    if not _same(p.get("duration"), PAPER_T):
        out.append(f"the suite's {path} lasts {_g(p.get('duration'))} s, the paper's {PAPER_T:g} s")
    if not _same(p.get("size"), size):
        word = "radius" if kind == "circle" else "side"
        out.append(f"the suite's {path} has a {word} of {_g(p.get('size'))} m, the paper suite's "
                   f"{size:g} m (the paper gives none)")
    if not _same(p.get("plane"), plane):
        out.append(f"the suite's {path} lies in the plane {_g(p.get('plane'))}, the paper suite's "
                   f"in {_g(plane)} (the paper gives none)")
    return out


def _noise_differences(record: dict, noise: str) -> list[str]:
    cfg = record["config"]
    n = cfg.get("noise") if isinstance(cfg.get("noise"), dict) else {}
    amps, freqs, phases, limit = PAPER_NOISE[noise]
    out = []
    if n.get("channel") != "state":
        out.append(f"the suite's {noise} noise enters the {n.get('channel')} channel, the "
                   "paper's the state channel")
    own = (n.get("bias"), n.get("amplitudes"), n.get("frequencies"), n.get("phases"))
    if not (_same(own, (0.0, amps, freqs, phases)) and n.get("weights") is None):
        out.append(f"the suite's {noise} noise is {_noise_text(*own, n.get('weights'))}, the "
                   f"paper's {_noise_text(0.0, amps, freqs, phases)}")
    for key, what in (("noise_scale", "amplitudes"), ("frequency_scale", "frequencies")):
        if key in n:
            out.append(f"the suite scales the noise's {what} by {_g(n[key])}")
    if not _same(n.get("design_frequency_scale", 1.0), 1.0):
        out.append(f"the -nt compensators are designed for {_g(n['design_frequency_scale'])}× the "
                   "noise's frequencies, the paper's for its own")
    limits = record.get("velocity_limits") or [cfg.get("velocity_limit")]
    if not all(_same(v, limit) for v in limits):
        shown = "/".join(dict.fromkeys(map(_g, limits)))
        out.append(f"the joint velocity limits are ±{shown} rad/s, the paper's ±{limit:g} "
                   f"rad/s under its {noise} noise")
    return out


def _settings_differences(cfg: dict) -> list[str]:
    out = []
    for key, paper, text in (
        ("t_max", PAPER_T, "T_max is {} s, the paper's {:g} s"),
        ("epsilon", PAPER_EPSILON, "ε is {} s, the paper's {:g} s"),
        ("control_dt", PAPER_SUITE_DT,
         "the control period is {} s, the paper suite's {:g} s (the paper gives none)"),
    ):
        if not _same(cfg.get(key), paper):
            out.append(text.format(_g(cfg.get(key)), paper))
    for key, paper in PAPER_FORMULATION.items():
        if not _same(cfg.get(key, paper), paper):
            out.append(f"the suite sets {key} = {_g(cfg[key])} in (5), the paper's {_g(paper)}")
    known = {"robot", "robot_model", "path", "noise", "t_max", "epsilon", "control_dt",
             "velocity_limit", *PAPER_FORMULATION, *NOT_SETUP}
    out += [f"the suite sets {k} = {_g(v)}, the paper none"
            for k, v in cfg.items() if k not in known]
    return out


def setup_differences(record: dict | None, path: str, noise: str) -> list[str]:
    """How the set-up of a run on the paper's ``path`` and ``noise`` case differs from the
    paper's Sec. 3.1 (docs/design.md §4), one text per difference ([]: none), from the run's
    ``record`` (its recorded ``config`` and ``velocity_limits``): robot, path kind, duration,
    size and plane, T_max, noise channel and preset, velocity limits, ε, control period and
    the terms of (5). The solver, its settings, the seed and the start pose are not compared."""
    if not isinstance((record or {}).get("config"), dict):
        return ["the run's record has no configuration (written before records kept it): "
                "run the suite again"]
    cfg = record["config"]
    return (_robot_differences(cfg) + _path_differences(cfg, path)
            + _noise_differences(record, noise) + _settings_differences(cfg))


def _applicability(store: ResultsStore, rows: list[dict]) -> list[dict]:
    """``rows`` with the verdict of each claim whose judged runs (its ``judges``) ran another
    set-up than the paper's replaced by "not applicable: <the differences>"."""
    for row in rows:
        judged = row.pop("judges", ())
        diffs = [d for r in judged
                 for d in setup_differences(store.run_record(r.run_id), r.path, r.noise)]
        if diffs:
            row["verdict"] = "not applicable: " + "; ".join(dict.fromkeys(diffs))
    return rows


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


def _first_run(runs: pd.DataFrame, solver: str, path: str, noise: str,
               like: pd.Series | None = None) -> pd.Series | None:
    """The first run of ``solver`` on ``path``/``noise``; with ``like``, the one on the same
    robot and seed as ``like`` (and channel, on ``like``'s noise case), so that two solvers
    are compared on the same case (docs/design.md §4); None when there is none."""
    sel = runs[(runs.solver == solver) & (runs.path == path) & (runs.noise == noise)]
    if like is not None:
        keys = ["robot", "seed"] + (["channel"] if noise == like.noise else [])
        for k in (k for k in keys if k in sel.columns):
            sel = sel[sel[k].astype(str) == str(like[k])]
    return None if sel.empty else sel.iloc[0]


def _verdict(ok: bool | None, note: str = "") -> str:
    """A claim's verdict (docs/design.md §4): "holds" or "does not hold" as the measured
    figures decide (never "not judged"), with ``note`` — the measured detail or the
    qualifier of a flaw in a run — after a colon or semicolon; "n/a" without data (a run of
    another set-up than the paper's: "not applicable", :func:`_applicability`)."""
    if ok is None:
        return "n/a"
    head = "holds" if ok else "does not hold"
    if not note:
        return head
    return head + ("" if note.startswith((",", " ", ";", ":")) else ": ") + note


def _mm(x: float) -> str:
    """A path error [m] as text in millimetres."""
    return f"{x * 1e3:.3g} mm"


def _task_flaw(r: pd.Series) -> str:
    """"; the run fails the task (…)" for a run that does not meet it ('' when it does)."""
    return "" if bool(r["meets_task"]) else (
        f"; {r.solver}'s run fails the task ({r.task_reason or r.status})")


def _error_bound(store: ResultsStore, run: pd.Series) -> str:
    """The measured lower bound ε·(max − min of λᵀu)/2 on the max error of a b = 0 network run
    (:func:`toknet_bench.loop.metrics.lambda_error_bound`), as text; "" without trace or λ."""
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
    base = _first_run(sel, "exact", "square", "accel")
    if base is None:
        return []
    corners, S = np.array([3.0, 6.0, 9.0]), 12.0
    have = (store.trace_dir / f"{base.run_id}.parquet").is_file()
    j0 = corner_jump(store, base.run_id, corners, S) if have else math.nan
    rows = []
    for case, label in FUTURE_WORK:
        r = _first_run(sel, "exact", "square", case)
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
    """One row per claim: claim, paper's figure, measured figure(s), verdict ("not
    applicable: …" where the judged runs' recorded set-up is not the paper's Sec. 3.1)."""
    store = ResultsStore.open_existing(root)
    every = read_table(store.root / "runs.csv")
    everything = every
    every = every[every.suite == suite]
    if every.empty:
        raise ToknetError(f"{root}: no runs of suite {suite!r} in runs.csv")
    # the paper's lines read the nominal runs; swept runs feed the sweep lines
    from ..results.breakdown import sweep_axes

    swept = sweep_axes(every) != ""
    suites = store.meta()["suites"]
    runs = _judged(store, every[~swept].copy(), suites)
    runs["_vel_tol"] = TaskTolerances.from_meta(suites.get(suite)).velocity_excess

    def run(solver, path, noise, like=None):
        return _first_run(runs, solver, path, noise, like)

    rows = _applicability(store, [
        *_time_and_error_claims(store, run),
        *_velocity_claims(run),
        *_level_claims(run),
        *_corner_claims(store, run),
        *_slower_claims(run),
    ]) + future_work_rows(store, everything)
    if swept.any():
        meta = suites.get(suite, {})
        rows += sweep_claims(task_columns(every, suites), meta.get("breakdown") or {})
    return pd.DataFrame(rows, columns=["claim", "paper", "measured", "verdict"])


def _judged(store: ResultsStore, runs: pd.DataFrame, suites: dict) -> pd.DataFrame:
    """``runs`` with ``solver_valid``, ``solver_invalid_reason``, ``meets_task``,
    ``task_reason`` ('' when met; judged here with ``suites``' tolerances, meta.json's entries,
    for a runs.csv written before the columns) and ``faster`` (faster than the exact optimum
    by more than the run's control period) filled in."""
    runs["solver_valid"] = solver_valid_mask(runs)
    if "meets_task" not in runs.columns or "task_reason" not in runs.columns:
        runs = task_columns(runs, suites)
    runs["meets_task"] = task_mask(runs)
    for col in ("solver_invalid_reason", "task_reason"):
        why = runs[col].astype(object) if col in runs.columns else pd.Series("", runs.index)
        runs[col] = why.where(why.notna(), "").astype(str)

    def period(run_id: str) -> float:
        rec = store.run_record(run_id) or {}
        return float(rec.get("control_dt", 1e-3))

    runs["faster"] = faster_than_exact(runs, runs["run_id"].map(period).astype(float))
    return runs


def time_source_text(store: ResultsStore, run: pd.Series) -> str:
    """Where the time of a run faster than the exact optimum came from
    (:func:`toknet_bench.results.stats.time_sources_text`, from its trace); '' without a trace."""
    if not (store.trace_dir / f"{run.run_id}.parquet").is_file():
        return ""
    return "; where the time came from: " + time_sources_text(store.trace(run.run_id))


def _time_verdict(r: pd.Series, ex: pd.Series | None, limit: float) -> str:
    """The verdict on "done in ``limit`` s" [s] for run ``r``: its own task time decides, but
    a run faster than the exact optimum ``ex`` gained the difference off its constraints, so
    the exact optimum's time decides, and the gain qualifies it."""
    if r.status != "completed":
        return _verdict(False, f"{r.solver} {r.status}")
    t = float(r.task_time_s)
    if not (r.faster and ex is not None and ex.status == "completed"):
        return _verdict(t <= limit) + _task_flaw(r)
    t_ex = float(ex.task_time_s)
    gain = (t_ex - t) / t_ex * 100.0
    tail = (f"; {r.solver}'s {t:.2f} s includes {gain:.1f} % gained by leaving the path by up "
            f"to {_mm(r.pos_err_max_m)}")
    if t_ex <= limit:
        return _verdict(True, f" at the exact optimum's {t_ex:.2f} s" + tail)
    return _verdict(False, f" within the constraints: the exact optimum takes {t_ex:.2f} s"
                    + tail)


def _time_and_error_claims(store: ResultsStore, run) -> list[dict]:
    rows = []
    for path, t_paper, e_paper in (("circle", 8.8, 5e-4), ("square", 10.5, 1e-3)):
        r = run(PROPOSED, path, "base")
        if r is None:
            continue
        ex, ex_base = run("exact", path, "none", r), run("exact", path, "base", r)
        exact_text = "".join(
            f"; exact optimum ({noise}): {_col(e, 'task_time_s')}"
            for noise, e in (("no noise", ex), ("base noise", ex_base)) if e is not None
        )
        flag = ("; faster than the exact optimum: leaves the constraints"
                + time_source_text(store, r)) if r.faster else ""
        rows.append(
            {
                "claim": f"{path}: done in {t_paper} s of 12 s (base noise, ±0.3 rad/s)",
                "paper": f"{t_paper} s",
                "measured": f"{PROPOSED}: {r.status}, {_col(r, 'task_time_s')}"
                + exact_text + flag,
                # the paper's figure has one decimal: 8.8 s stands for up to 8.85 s
                "verdict": _time_verdict(r, ex_base if ex_base is not None else ex,
                                         t_paper + 0.05),
                "judges": [r],
            }
        )
        err = float(r.pos_err_max_m)
        rows.append(
            {
                "claim": f"{path}: position error within {e_paper:g} m",
                "paper": f"≤ {e_paper:g} m",
                "measured": f"{PROPOSED}: max {_col(r, 'pos_err_max_m')}"
                + _error_bound(store, r),
                "verdict": _verdict(bool(err <= e_paper), "" if err <= e_paper else
                                    f"{_mm(err)} is {err / e_paper:.1f}× the claim"),
                "judges": [r],
            }
        )
    return rows


def _velocity_claims(run) -> list[dict]:
    rows = []
    for path in ("circle", "square"):
        r = run(PROPOSED, path, "base")
        if r is None:
            continue
        v = float(r.vel_violation_max)
        limit = float(pd.to_numeric(r.get("velocity_limit", math.nan), errors="coerce"))
        share = f" ({v / limit * 100:.1f} %)" if limit > 0 else ""
        note = "" if v <= 1e-9 else (
            f" as stated; the limit is exceeded by {v:.1e} rad/s{share}"
            + ("" if not v <= r.get("_vel_tol", math.nan) else
               f", within the task's velocity excess {r['_vel_tol']:g} rad/s")
            + " (noise's, applied after the command)")
        rows.append(
            {
                "claim": f"{path}: joint velocities within ±0.3 rad/s under base noise",
                "paper": "within limits",
                "measured": f"{PROPOSED}: max violation {_col(r, 'vel_violation_max')}",
                "verdict": _verdict(bool(v <= 1e-9), note),
                "judges": [r],
            }
        )
    return rows


def _level_claims(run) -> list[dict]:
    rows = []
    for level in ("level1", "level2", "level3"):
        parts, misses, judged = [], [], []
        for path in ("circle", "square"):
            r = run(PROPOSED, path, level)
            if r is None:
                continue
            judged.append(r)
            parts.append(f"{path} {r.status}, max {_col(r, 'pos_err_max_m')}")
            if r.status != "completed":
                misses.append(f"{path} {r.status}")
            elif not r.pos_err_max_m <= 1e-3:
                misses.append(f"{path} {_mm(r.pos_err_max_m)}")
        if parts:
            rows.append(
                {
                    "claim": f"{level}: completed, position error within 1e-4…1e-3 m",
                    "paper": "≤ 1e-3 m",
                    "measured": f"{PROPOSED}: " + "; ".join(parts),
                    "verdict": _verdict(not misses, ", ".join(misses) + " > 1 mm"
                                        if misses else ""),
                    "judges": judged,
                }
            )
    return rows


def _corner_claims(store: ResultsStore, run) -> list[dict]:
    ex = run("exact", "square", "none")
    if ex is None or not (store.trace_dir / f"{ex.run_id}.parquet").is_file():
        return []
    ratio = corner_jump_ratio(store, ex.run_id, np.array([3.0, 6.0, 9.0]))
    return [
        {
            "claim": "k jumps at the square's corners",
            "paper": "jumps (Fig.)",
            "measured": f"exact: largest step of k near a corner = {_fmt(ratio)}× elsewhere",
            "verdict": _verdict(None if math.isnan(ratio) else bool(ratio > 10))
            + ("" if math.isnan(ratio) else _task_flaw(ex)),
            "judges": [ex],
        }
    ]


def _slower_verdict(prop: pd.Series, times: dict[str, float], ex: pd.Series | None) -> str:
    """The verdict on "(31), (32) slower than rnn-nt" from the others' task ``times`` [s]
    (inf: never finished): when rnn-nt ran faster than the exact optimum ``ex``, its time was
    gained off its constraints, so the claim is also judged at the exact optimum's time."""
    t = float(prop.task_time_s)
    ok = all(v > t for v in times.values())
    slow = ", ".join(f"{s} {v:.2f} s" for s, v in times.items() if v <= t)
    if not (prop.faster and ex is not None and ex.status == "completed"):
        return _verdict(ok, "" if ok else f"{slow} not slower")
    t_ex = float(ex.task_time_s)
    at_ex = all(v > t_ex for v in times.values())
    if ok and at_ex:
        return _verdict(True, f", and would hold at the exact optimum's {t_ex:.2f} s")
    if ok:
        return _verdict(True, f" only by {prop.solver}'s time gained off its constraints: "
                              f"not at the exact optimum's {t_ex:.2f} s")
    return _verdict(False, f"{slow} not slower")


def _slower_claims(run) -> list[dict]:
    rows = []
    for noise in ("none", "base"):
        prop = run(PROPOSED, "circle", noise)
        if prop is None:
            continue
        parts, times, missing = [], {}, []
        for other in ("pdnn-minnorm", "pdnn-feedback", "pdnn-minnorm-nt", "pdnn-feedback-nt"):
            r = run(other, "circle", noise, prop)  # the same case as rnn-nt's run
            if r is None and run(other, "circle", noise) is not None:
                missing.append(other)
            if r is not None:
                t = r.task_time_s if r.status == "completed" else math.inf
                parts.append(f"{other} {_col(r, 'task_time_s') if math.isfinite(t) else r.status}")
                times[other] = t  # a run that never finished is slower anyway
        if parts:
            rows.append(
                {
                    "claim": f"circle/{noise}: (31), (32) slower than {PROPOSED}",
                    "paper": "slower",
                    "measured": f"{PROPOSED} {_col(prop, 'task_time_s')}; " + ", ".join(parts)
                    + "".join(f"; {m}: no run on {PROPOSED}'s robot and seed" for m in missing),
                    "verdict": _slower_verdict(prop, times, run("exact", "circle", noise, prop)),
                    "judges": [prop],
                }
            )
    return rows


def _curve_values(curve: pd.DataFrame, col: str) -> dict[float, float]:
    """Swept value → median of ``col`` over the runs at it (completed runs; NaN when none
    completed)."""
    out = {}
    for v, h in curve.groupby("value", sort=True):
        done = h[h["status"] == "completed"]
        e = pd.to_numeric(done[col], errors="coerce").dropna()
        out[float(v)] = float(np.median(e)) if len(e) else math.nan
    return out


def eps_slope(errors: dict[float, float]) -> float:
    """Least-squares slope of log(error) against log(ε) (NaN with fewer than 2 points)."""
    pts = [(math.log(x), math.log(e)) for x, e in errors.items() if e > 0 and math.isfinite(e)]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def sweep_claims(runs: pd.DataFrame, thresholds: dict) -> list[dict]:
    """The sweep lines of the claims table (docs/design.md §4): per path and noise case, the
    -nt networks' advantage over their plain twins along the noise scale and the frequency
    mismatch — the ratio twin / nt of ``vel_violation_max``, where state noise shows (it
    reaches the joints through the lag, docs/design.md §3) — with both breakdown points; and
    per solver swept in ε, the log-log slope of its ``pos_err_max_m`` against ε (the error
    bound ε/‖ṙ_d‖ of docs/design.md §6 is linear in ε)."""
    from ..results.breakdown import breakdown_point, curves, holds

    found: dict[tuple, tuple[pd.DataFrame, float]] = {}
    for (_, _robot, path, noise, solver), axis, c in curves(runs):
        point, _ = breakdown_point(axis, c, holds(c, thresholds))
        found[(path, noise, axis, solver)] = (c, point)
    rows = []
    what = {
        "noise_scale": ("noise amplitude", "×"),
        "frequency_scale": ("frequency mismatch", "f×"),
    }
    for (path, noise, axis, nt), (c_nt, bd_nt) in found.items():
        twin = NT_TWINS.get(nt)
        if axis not in what or (path, noise, axis, twin) not in found:
            continue
        c_tw, bd_tw = found[(path, noise, axis, twin)]
        err_nt = _curve_values(c_nt, "vel_violation_max")
        err_tw = _curve_values(c_tw, "vel_violation_max")
        parts, oks = [], []
        for v in sorted(set(err_nt) & set(err_tw)):
            a, b = err_nt[v], err_tw[v]
            ratio = b / a if a > 0 and math.isfinite(a) and math.isfinite(b) else math.nan
            parts.append(f"{what[axis][1]}{v:g}: {_fmt(ratio)}")
            if math.isfinite(ratio):
                oks.append(ratio > 1.0)
        values = sorted(err_nt)
        rows.append(
            {
                "claim": f"{path}/{noise}: {nt}'s joint velocities overshoot their limits less "
                f"than {twin}'s over the {what[axis][0]} sweep {values[0]:g}–{values[-1]:g}",
                "paper": "the -nt compensators suppress the harmonic noise",
                "measured": f"velocity violation {twin}/{nt}: " + ", ".join(parts)
                + f"; breakdown {nt} {_fmt(bd_nt)}, {twin} {_fmt(bd_tw)}",
                "verdict": _verdict(all(oks) if oks else None),
            }
        )
    for (path, noise, axis, solver), (c, _) in found.items():
        if axis != "epsilon":
            continue
        err = _curve_values(c, "pos_err_max_m")
        slope = eps_slope(err)
        lo, hi = EPS_SLOPE_RANGE
        pts = ", ".join(f"{v:g}: {_fmt(e, 'm')}" for v, e in err.items())
        rows.append(
            {
                "claim": f"{path}/{noise}: {solver}'s position error scales with ε",
                "paper": "ε: the networks' time scale; e = e(0) − ε(λ − λ(0)) (docs/design.md §6)",
                "measured": f"log-log slope {slope:.2f} (ε {pts})",
                "verdict": _verdict(None if math.isnan(slope) else bool(lo <= slope <= hi)),
            }
        )
    return rows


def claims_markdown(root: str | Path, suite: str = "paper") -> str:
    table = claims_table(root, suite)
    lines = ["| claim | paper | measured here | verdict |", "|---|---|---|---|"]
    for r in table.itertuples(index=False):
        lines.append(f"| {r.claim} | {r.paper} | {r.measured} | {r.verdict} |")
    return "\n".join(lines)


def results_page(root: str | Path, suite: str = "paper") -> str:
    """A Markdown page of the claims of ``suite`` in results folder ``root``: what produced the
    figures (commit, date, machine, versions, the suite's task tolerances), then the claims
    table. ``toknet-bench claims DIR --markdown FILE`` writes it (docs/paper-results.md)."""
    store = ResultsStore.open_existing(root)
    meta = store.meta()
    entry = (meta.get("suites") or {}).get(suite) or {}
    versions = meta.get("versions") or {}
    shown = ", ".join(f"{k} {v}" for k, v in versions.items() if v and k in _PAGE_PACKAGES)
    runs = store.run_records()
    n = int((runs["suite"] == suite).sum()) if len(runs) else 0
    lines = [
        f"# The paper's claims, measured ({suite} suite)",
        "",
        f"Generated by `toknet-bench claims {Path(root).name} --suite {suite} --markdown FILE`"
        " from a results folder; do not edit by hand.",
        "",
        f"- runs: {n}; profile: {_profile_text(entry.get('profile'))}",
        f"- commit: {meta.get('git_commit') or 'unknown'}; date: {meta.get('date', 'unknown')}",
        f"- machine: {meta.get('cpu', 'unknown')}, {meta.get('cpu_count', '?')} CPUs"
        + _speed_text(meta),
        f"- versions: {shown}",
        f"- task tolerances: {_task_text(entry.get('task'))}",
        "",
        "Verdicts: \"holds\", \"holds\" with a qualifier, or \"does not hold\" "
        "(docs/design.md §4).",
        "",
        claims_markdown(root, suite),
        "",
    ]
    return "\n".join(lines)


#: The packages a results page names (the rest are in meta.json).
_PAGE_PACKAGES = ("toknet-bench", "numpy", "pin", "daqp", "osqp", "clarabel", "proxsuite",
                  "toppra", "numba")


def _speed_text(meta: dict) -> str:
    """The machine speed figure of meta.json (docs/design.md §7) as text ('' without one)."""
    speed = meta.get("machine_speed")
    if not isinstance(speed, dict) or not isinstance(speed.get("speed_s"), int | float):
        return ""
    share = speed.get("cpu_share")
    text = f"; machine speed figure {speed['speed_s'] * 1e6:.1f} µs"
    return text + (f" (CPU share {share:.2f})" if isinstance(share, int | float) else "")


def _profile_text(profile: object) -> str:
    """A suite's profile as meta.json records it, as text."""
    if isinstance(profile, dict):
        return str(profile.get("name") or profile.get("description") or "")
    return str(profile or "")


def _task_text(task: object) -> str:
    """A suite's task tolerances as text."""
    if not isinstance(task, dict):
        return "defaults (docs/design.md §6)"
    units = {"position": "m", "velocity_excess": "rad/s", "acceleration_excess": "rad/s²"}
    return ", ".join(f"{k} {v:g} {units.get(k, '')}".strip() for k, v in task.items())


def update_block(path: str | Path, markdown: str) -> None:
    """Replace the claims block of ``path`` (between the BEGIN/END markers) by ``markdown``."""
    p = Path(path)
    text = p.read_text()
    if BEGIN not in text or END not in text:
        raise ToknetError(f"{p}: no {BEGIN} … {END} block to update")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    p.write_text(f"{head}{BEGIN}\n{markdown}\n{END}{tail}")
