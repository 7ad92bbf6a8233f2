"""Tune solver settings on a suite's snapshot instances (``toknet-bench tune``, docs/design.md §7).

For every solver, one Optuna study searches the native settings its adapter declares
(:attr:`toknet_bench.solvers.settings.Library.search_space`) on the suite's snapshot
instances, solved **cold** (every solve from scratch, as the ``cold`` rows of
``snapshots.csv``). The study minimizes the count of instances not solved to the profile's
tolerance (verified by :func:`toknet_bench.solvers.verify`): a number that does not depend
on the machine, so the TPE sampler (seeded with ``seed``) draws the same trials on every run.

**The pick is stable under timing noise.** Among the trials with the fewest failures (trial
0, the current settings, included when it is one of them), time decides, and only beyond its
measured scatter: those whose study SGM is within :data:`RETIME_WITHIN` of the fastest are
solved again, :data:`RETIME_ROUNDS` interleaved rounds each (:func:`retime`); the kept trial is
the *earliest* whose best round is within the band of the fastest one's, the band
``max(TIME_FLOOR, exp(3σ))``, σ the rounds' robust spread (:func:`pick`). Trial 0 is the
earliest, so the defaults stay unless a setting is faster beyond the scatter or fails less.
``sgm`` [s] is the shifted geometric mean of the solve times, a failure charged ``max(its
time, penalty)``, with the shift and the penalty of the report's SGM table (``SGM_SHIFT_S``;
the profile's time limit, ``DEFAULT_PENALTY_S`` without one).

A trial is given up (pruned) as soon as it has failed on more instances than the best trial
so far: it cannot win, and a setting that makes every solve run into the time limit would
otherwise cost instances × limit. Studies are kept in an SQLite file next to the output
(``FILE.toml`` → ``FILE.optuna.db``): ``resume=True`` continues them up to ``trials``
finished trials each, without it an existing study is replaced.

**Held-out validation.** The suite's closed-loop runs of the changed solvers are run with
the default and the tuned profile side by side (:func:`judge`): a setting that completes
fewer runs, fails more steps, or has fewer runs ``solver_valid`` or ``meets_task`` is
rejected (the profile keeps that solver's defaults); one whose only loss is a median solve
time slower beyond :data:`TIME_FLOOR` is adopted with a warning if it gained accuracy
(snapshots or closed loop), else rejected. The terminal table and ``FILE.tuning.json`` say
which, and what got worse.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ..errors import ToknetError
from ..report.compare import TIMING_FLOOR
from ..results.stats import shifted_geometric_mean
from ..solvers.profiles import Profile

if TYPE_CHECKING:  # the suite module loads the solvers: imported where used
    from ..suite.load import Suite

#: Default number of trials per study (trial 0, the current settings, included).
DEFAULT_TRIALS = 30
#: Interleaved re-timing rounds of the trials tied on the fewest failures [-].
RETIME_ROUNDS = 7
#: Tied trials whose study SGM is within this factor of the fastest one's are re-timed [-].
RETIME_WITHIN = 3.0
#: The smallest timing ratio that counts [-], in the pick (the band's floor) and in the
#: closed loop (a median solve time this many times the default's is worse): the run-to-run
#: scatter of single timings on one machine, as ``compare`` judges timings.
TIME_FLOOR = TIMING_FLOOR
#: Written into each study: a study of another objective is not resumed.
OBJECTIVE = "failures"
#: The closed-loop figures compared, default → tuned (:func:`judge`), per solver.
LOOP_FIGURES = ("completed", "failures", "solver_valid", "meets_task", "solve_time_median_s")


@dataclass(frozen=True)
class Score:
    """A solver's cold snapshot figures under one set of settings.

    Attributes:
        instances: instances solved.
        successes: instances solved to the profile's tolerance.
        sgm_s: shifted geometric mean solve time, failures at the penalty [s] (the best
            re-timing round when re-timed).
        objective: what the study minimized: the failures (module docstring).
        failed_statuses: the solver's status → count over the failed instances.
    """

    instances: int
    successes: int
    sgm_s: float
    objective: float
    failed_statuses: dict[str, int] = field(default_factory=dict)

    @property
    def success(self) -> float:
        """Success rate [-]."""
        return self.successes / self.instances if self.instances else math.nan


@dataclass
class SolverTuning:
    """One solver's tuning outcome.

    Attributes:
        solver: the solver name.
        changed: whether the output profile changes its settings.
        note: why it keeps its defaults, or what changed.
        settings: the tuned native settings written into ``[solvers.NAME]`` (``{}``: none).
        trials: completed trials of its study.
        default, tuned: the snapshot figures of trial 0 and of the picked settings.
        tried: the picked settings as validated (kept when the validation rejects them).
        trial: the picked trial's number (0: the current settings).
        retime: how the pick was timed: ``{"rounds", "band", "trials": {number: best round's
            SGM [s]}, "picked"}`` (None: no tie on the fewest failures to break).
        closed_loop: per side (``default_``, ``tuned_``): ``completed``, ``failures`` (failed
            steps), ``solver_valid`` and ``meets_task`` (runs), ``solve_time_median_s`` (the
            median over runs of a run's median), and ``runs``; None without validation.
        verdict: ``adopted``, ``adopted with warning``, ``rejected`` or ``""`` (not validated).
        worse: what got worse in the closed loop, e.g. ``"failed steps 0 → 3"``.
    """

    solver: str
    changed: bool
    note: str
    settings: dict = field(default_factory=dict)
    trials: int = 0
    default: Score | None = None
    tuned: Score | None = None
    tried: dict = field(default_factory=dict)
    trial: int = 0
    retime: dict | None = None
    closed_loop: dict | None = None
    verdict: str = ""
    worse: list[str] = field(default_factory=list)


@dataclass
class TuneResult:
    """What :func:`tune` did: the tuned profile and one :class:`SolverTuning` per solver."""

    suite: str
    profile: Profile
    solvers: list[SolverTuning]
    instances: int
    path: Path | None = None
    wall_s: float = 0.0

    def table(self) -> list[dict]:
        """One flat row per solver (the CSV's columns)."""
        rows = []
        for s in self.solvers:
            d, t, c = s.default, s.tuned, s.closed_loop or {}
            row = {
                "solver": s.solver, "changed": s.changed, "trials": s.trials,
                "success_default": d.success if d else math.nan,
                "success_tuned": t.success if t else math.nan,
                "sgm_default_s": d.sgm_s if d else math.nan,
                "sgm_tuned_s": t.sgm_s if t else math.nan,
                "runs": c.get("runs", 0),
            }
            for key in LOOP_FIGURES:
                row[f"{key}_default"] = c.get(f"default_{key}", "")
                row[f"{key}_tuned"] = c.get(f"tuned_{key}", "")
            row.update(verdict=s.verdict, worse="; ".join(s.worse),
                       settings=json.dumps(s.settings, sort_keys=True),
                       tried=json.dumps(s.tried, sort_keys=True), note=s.note)
            rows.append(row)
        return rows

    def as_json(self) -> dict:
        """The ``tuning.json`` document (README, "Tuning solver settings")."""
        return {
            "suite": self.suite,
            "profile": self.profile.name,
            "profile_file": None if self.path is None else str(self.path),
            "mode": "cold",
            "instances": self.instances,
            "solvers": [asdict(s) for s in self.solvers],
        }


# -- the search space and the objective ---------------------------------------------------------


def search_space(solver: str) -> tuple:
    """The :class:`~toknet_bench.solvers.settings.Param` entries of ``solver``'s library."""
    from ..solvers.base import solver_entry

    cls = solver_entry(solver).cls
    lib = None if cls is None else cls.library
    return () if lib is None else lib.search_space


def penalty_s(profile: Profile) -> float:
    """Time charged to a failed solve [s]: the profile's time limit (as the report does)."""
    from ..report.data import DEFAULT_PENALTY_S

    return float(profile.time_limit_s) if profile.time_limit_s else DEFAULT_PENALTY_S


def score(suite: Suite, solver: str, instances: list, profile: Profile,
          give_up_after: int | None = None) -> Score:
    """``solver``'s cold figures on ``instances`` with ``profile`` (every solve from scratch).

    ``give_up_after``: stop after that many failures plus one (the figures then cover only
    the instances solved so far: ``Score.instances < len(instances)``)."""
    from ..loop.controllers import make_controller
    from ..report.data import SGM_SHIFT_S
    from .snapshots import _solve_one

    ctrl = make_controller(solver, profile, suite.epsilon)
    tol = profile.tolerance
    rows, failures = [], 0
    for inst in instances:
        rows.append(_solve_one(suite, ctrl, inst, "cold", True, tol, profile.name))
        failures += not rows[-1]["success"]
        if give_up_after is not None and failures > give_up_after:
            break
    ok = np.array([bool(r["success"]) for r in rows])
    t = np.array([float(r["solve_time_s"]) for r in rows])
    pen = penalty_s(profile)
    charged = np.where(ok & np.isfinite(t), t, np.fmax(np.nan_to_num(t, nan=0.0), pen))
    sgm = shifted_geometric_mean(charged, SGM_SHIFT_S)
    statuses = Counter(str(r["status"]) for r, good in zip(rows, ok, strict=True) if not good)
    return Score(len(rows), int(ok.sum()), sgm, float(failures), dict(statuses))


def pick(sgms: dict[int, Sequence[float]]) -> tuple[int, float, dict[int, float]]:
    """The trial kept among trials tied on failures, from their re-timed SGMs.

    Args:
        sgms: trial number → its SGMs [s], one per interleaved round.

    Returns:
        ``(number, band, best)``: the *earliest* trial whose best round (the minimum: a busy
        machine only adds time) is within ``band`` times the fastest one's, ``band =
        max(TIME_FLOOR, exp(3σ))`` with σ the robust spread (1.4826·MAD) of every round's
        log(SGM / its trial's median); the best rounds [s].
    """
    best = {n: float(np.min(v)) for n, v in sgms.items()}
    logs = np.concatenate([np.log(np.asarray(v, dtype=float) / np.median(v))
                           for v in sgms.values()])
    sigma = 1.4826 * float(np.median(np.abs(logs - np.median(logs))))
    band = max(TIME_FLOOR, math.exp(3.0 * sigma))
    fastest = min(best.values())
    return min(n for n, b in best.items() if b <= band * fastest), band, best


def retime(suite: Suite, solver: str, instances: list, profiles: dict[int, Profile],
           rounds: int = RETIME_ROUNDS, bar=None) -> dict[int, list[float]]:
    """Each trial's SGM on ``instances`` (cold), ``rounds`` times, the trials interleaved
    (round r solves them in a rotated order, so a drift of the machine hits all alike)."""
    numbers = sorted(profiles)
    out: dict[int, list[float]] = {n: [] for n in numbers}
    for r in range(rounds):
        t0 = time.monotonic()
        for n in numbers[r % len(numbers):] + numbers[:r % len(numbers)]:
            out[n].append(score(suite, solver, instances, profiles[n]).sgm_s)
        if bar is not None:
            bar.update(f"{solver} re-timing {r + 1}/{rounds}", "done", time.monotonic() - t0)
    return out


# -- input checks -------------------------------------------------------------------------------


def check_trials(trials: int) -> int:
    """``trials`` if it is an integer ≥ 1 (one-line error if not)."""
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ToknetError(f"--trials must be an integer >= 1, got {trials!r}")
    return trials


def tune_solvers(suite: Suite, solvers: Sequence[str] | None) -> list[str]:
    """The solvers to tune: the given ones, or the suite's QP solvers with snapshots.

    Raises:
        ToknetError: an unknown solver, a network or other solver without snapshot mode.
    """
    from ..loop.controllers import controller_names
    from ..networks import NETWORKS
    from ..solvers import solver_names

    qp = set(solver_names())
    if solvers is None:
        names = [s for s in dict.fromkeys([*suite.snapshots.solvers, *suite.solvers]) if s in qp]
        if not names:
            raise ToknetError(f"suite {suite.name!r} has no QP solver to tune")
        return names
    if not solvers:
        raise ToknetError("--solvers needs at least one solver name")
    for s in solvers:
        if s in NETWORKS:
            raise ToknetError(f"solver {s!r} is a recurrent network: it has no solver settings "
                              "to tune (tune takes QP solvers)")
        if s not in qp:
            known = controller_names()
            if s in known:
                raise ToknetError(f"solver {s!r} has no snapshot mode: it cannot be tuned")
            raise ToknetError(f"unknown solver {s!r}; known solvers: {', '.join(known)}")
    return list(dict.fromkeys(solvers))


def paths_for(out: str | Path) -> dict[str, Path]:
    """The files of a tuning output ``FILE.toml``: the profile, the Optuna database, the
    tables, and the two validation results folders."""
    out = Path(out)
    if out.suffix != ".toml":
        raise ToknetError(f"--out must name a .toml file, got {str(out)!r}")
    stem = out.with_suffix("")
    return {
        "toml": out, "db": Path(f"{stem}.optuna.db"), "json": Path(f"{stem}.tuning.json"),
        "csv": Path(f"{stem}.tuning.csv"), "default": Path(f"{stem}.default"),
        "tuned": Path(f"{stem}.tuned"),
    }


# -- the studies --------------------------------------------------------------------------------


def _study(solver: str, suite: Suite, storage, seed: int, resume: bool):
    import optuna

    name = f"{suite.name}:{solver}"
    exists = storage is not None and name in {s.study_name for s in
                                              optuna.get_all_study_summaries(storage)}
    if exists and not resume:
        optuna.delete_study(study_name=name, storage=storage)
    study = optuna.create_study(study_name=name, storage=storage, direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed),
                                load_if_exists=True)
    key = {"suite_digest": suite.digest, "profile": suite.profile.name, "objective": OBJECTIVE}
    if exists and resume:
        old = {k: study.user_attrs.get(k) for k in key}
        if old != key:
            raise ToknetError(f"--resume: study {name!r} was made with {old}, not {key}; "
                              "run without --resume to start again")
    for k, v in key.items():
        study.set_user_attr(k, v)
    return study


def _complete(study) -> list:
    import optuna

    return [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]


def _finished(study) -> list:
    """Completed, pruned (given up: too many failures) and failed trials."""
    import optuna

    state = optuna.trial.TrialState
    return [t for t in study.trials if t.state in (state.COMPLETE, state.PRUNED, state.FAIL)]


def _score_of(trial) -> Score:
    a = trial.user_attrs
    return Score(a["instances"], a["successes"], a["sgm_s"], trial.value, a["failed_statuses"])


def _run_study(suite: Suite, solver: str, instances: list, trials: int, storage, seed: int,
               resume: bool, bar) -> tuple[list[tuple[int, dict, Score]], int]:
    """One solver's study: its completed trials as (number, settings, score), trial 0 (the
    current settings, number 0) first, and the count of finished trials."""
    import optuna

    space = search_space(solver)
    base = suite.profile
    study = _study(solver, suite, storage, seed, resume)

    def objective(trial) -> float:
        params, limit = {}, None
        if not trial.user_attrs.get("baseline"):
            params = {p.name: p.suggest(trial) for p in space}
            best = [t.value for t in _complete(study)]
            limit = int(min(best)) if best else None  # more failures than that cannot win
        sc = score(suite, solver, instances, base.with_overrides(solver, **params)
                   if params else base, limit)
        for k in ("instances", "successes", "sgm_s", "failed_statuses"):
            trial.set_user_attr(k, getattr(sc, k))
        if sc.instances < len(instances):
            raise optuna.TrialPruned(f"more than {limit} failures")
        return sc.objective

    done = _finished(study)
    has_baseline = any(t.user_attrs.get("baseline") for t in done) or any(
        t.user_attrs.get("baseline") for t in study.trials
        if t.state == optuna.trial.TrialState.WAITING)
    if not has_baseline:
        study.enqueue_trial({}, user_attrs={"baseline": True})
    todo = max(trials - len(done), 0) if space else (0 if has_baseline else 1)

    def tick(study, trial) -> None:
        value = ("failed" if trial.state == optuna.trial.TrialState.FAIL else
                 trial.state.name.lower() if trial.value is None else
                 f"{trial.value:g} failed instances")
        bar.update(f"{solver} trial {trial.number}", value, trial.duration.total_seconds()
                   if trial.duration else 0.0)

    if todo:
        study.optimize(objective, n_trials=todo, callbacks=[tick], catch=(Exception,))
    n = len(_finished(study))
    done = sorted(_complete(study), key=lambda t: (not t.user_attrs.get("baseline"), t.number))
    if not done or not done[0].user_attrs.get("baseline"):
        raise ToknetError(f"{solver}: trial 0 (the current settings) did not complete")
    return [(t.number, dict(t.params), _score_of(t)) for t in done], n


# -- the output profile -------------------------------------------------------------------------


def merged_profile(base: Profile, tuned: dict[str, dict], others: Sequence[str],
                   name: str) -> tuple[Profile, dict[str, str]]:
    """``base`` with each solver's ``tuned`` settings in its own section, named ``name``.

    A section is inherited by the solver's twins (``[solvers.proxqp]`` by ``proxqp-native``):
    for every solver of ``others`` whose settings would change by inheritance alone, the
    inherited keys are pinned in its own section to what it had (its library's default when
    the base set none). Returns the profile and, per solver, the keys it could not pin.
    """
    from ..solvers.base import profile_settings, solver_entry

    prof = replace(base, name=name, source=None)
    for solver, settings in tuned.items():
        prof = prof.with_overrides(solver, **settings)
    unpinned: dict[str, str] = {}
    for solver in dict.fromkeys([*tuned, *others]):
        intended = base.with_overrides(solver, **tuned[solver]) if solver in tuned else base
        want, got = profile_settings(solver, intended), profile_settings(solver, prof)
        leaked = [k for k in got if k not in want or got[k] != want[k]]
        if not leaked:
            continue
        cls = solver_entry(solver).cls
        defaults = cls.library.defaults() if cls is not None and cls.library else {}
        pins = {k: want.get(k, defaults.get(k)) for k in leaked}
        missing = [k for k, v in pins.items() if v is None]
        if missing:
            unpinned[solver] = ", ".join(missing)
        prof = prof.with_overrides(solver, **{k: v for k, v in pins.items() if v is not None})
    return prof, unpinned


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    raise ToknetError(f"cannot write setting value {v!r} to TOML")


def profile_toml(profile: Profile, header: str = "") -> str:
    """``profile`` as TOML text that :func:`~toknet_bench.solvers.profiles.load_profile` reads
    back."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    lines += [f"name = {_toml_value(profile.name)}",
              f"description = {_toml_value(profile.description)}",
              f"tolerance = {_toml_value(profile.tolerance)}",
              f"map_tolerance = {_toml_value(profile.map_tolerance)}"]
    if profile.time_limit_s is not None:
        lines.append(f"time_limit_s = {_toml_value(profile.time_limit_s)}")
    for solver in sorted(profile.solvers):
        lines += ["", f"[solvers.{json.dumps(solver)}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in sorted(profile.solvers[solver].items())]
    return "\n".join(lines) + "\n"


# -- validation on the closed loop --------------------------------------------------------------


def _closed_loop(suite: Suite, profile: Profile, solvers: list[str], out: Path, jobs: int,
                 bar, resume: bool) -> dict[str, dict]:
    """The suite's runs of ``solvers`` with ``profile`` into ``out`` (``resume``: runs already
    there are kept), each run ticking ``bar``: per solver, ``runs`` and the
    :data:`LOOP_FIGURES` (counts over runs; the median over runs of ``solve_time_median_s``)."""
    from ..results.store import ResultsStore
    from ..suite.runs import SnapshotSpec
    from .runner import run_suite

    run = replace(suite, profile=profile, snapshots=SnapshotSpec())
    planned = sum(cfg.solver in solvers for cfg in run.runs)
    bar.grow(planned)
    summary = run_suite(run, out, solvers=solvers, jobs=jobs, report=False, progress=False,
                        resume=resume, overwrite=True,  # tune's own folders
                        on_result=lambda task, outcome: bar.update(
                            task.label, outcome[0].get("status", ""),
                            float(outcome[0].get("wall_s") or 0.0)))
    bar.grow(-summary.skipped)  # kept from an earlier run: nothing to wait for
    ids = {cfg.run_id for cfg in run.runs if cfg.solver in solvers}
    table = ResultsStore(out).run_table()
    table = table[table["run_id"].isin(ids)]
    figures: dict[str, dict] = {}
    for s in solvers:
        rows = table[table["solver"] == s]
        times = pd.to_numeric(rows["solve_time_median_s"], errors="coerce").dropna()
        figures[s] = {
            "runs": len(rows),
            "completed": int((rows["status"] == "completed").sum()),
            "failures": int(pd.to_numeric(rows["failures"], errors="coerce").fillna(0).sum()),
            "solver_valid": int((rows["solver_valid"] == True).sum()),  # noqa: E712 (NaN, bool)
            "meets_task": int((rows["meets_task"] == True).sum()),  # noqa: E712
            "solve_time_median_s": float(times.median()) if len(times) else math.nan,
        }
    return figures


def _reuse_runs(suite: Suite, solvers: list[str], results: Path, out: Path) -> int:
    """Copy into ``out`` the records (and traces) of the suite's runs of ``solvers`` that the
    results folder ``results`` already holds with the suite's profile (same run_id: same
    configuration); returns how many."""
    from ..results.store import ResultsStore

    src, dst = ResultsStore(results), ResultsStore(out)
    n = 0
    for cfg in suite.runs:
        if cfg.solver not in solvers or not src.has_run(cfg.run_id):
            continue
        for folder_src, folder_dst, ext in ((src.trace_dir, dst.trace_dir, "parquet"),
                                            (src.run_dir, dst.run_dir, "json")):
            path = folder_src / f"{cfg.run_id}.{ext}"
            if path.is_file():
                folder_dst.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, folder_dst / path.name)
        n += 1
    return n


# -- the entry point ----------------------------------------------------------------------------


def tune(
    suite: Suite | str,
    solvers: Sequence[str] | None = None,
    trials: int = DEFAULT_TRIALS,
    out: str | Path | None = None,
    resume: bool = False,
    seed: int = 0,
    progress: bool | None = None,
    *,
    jobs: int | None = None,
    results: str | Path | None = None,
) -> TuneResult:
    """Tune ``solvers``' native settings on ``suite``'s snapshot instances (module docstring).

    Args:
        suite: a :class:`Suite`, or a bundled suite name or TOML file.
        solvers: the solvers to tune (default: the suite's QP solvers).
        trials: trials per study, trial 0 (the current settings) included.
        out: the tuned profile ``FILE.toml``; beside it ``FILE.optuna.db`` (the studies),
            ``FILE.tuning.json`` / ``.csv`` (the side-by-side table), and the validation
            results folders ``FILE.default/``, ``FILE.tuned/``. ``None``: nothing is kept
            (studies in memory, validation in a temporary folder).
        resume: continue the studies in ``FILE.optuna.db`` (without: they are replaced).
        seed: the TPE sampler's seed.
        progress: progress bar (None: on a terminal only; False: silent).
        jobs: closed-loop validation runs at a time (default: the CPU count).
        results: a results folder of the suite: its runs of the changed solvers with the
            suite's profile are reused as the default side of the validation, and
            ``tuning.json`` is copied into it.

    Raises:
        ToknetError: bad trials, solvers, output path or resume; a suite without snapshots.
    """
    import optuna

    from ..suite.load import Suite, load_suite
    from .snapshots import make_instances

    t0 = time.monotonic()
    check_trials(trials)
    if not isinstance(suite, Suite):
        suite = load_suite(suite)
    names = tune_solvers(suite, solvers)
    spec = suite.snapshots
    if not (spec.rollout_instances or spec.random_instances):
        raise ToknetError(f"suite {suite.name!r} has no snapshot instances ([snapshots] "
                          "rollout_instances / random_instances): nothing to tune on")
    files = paths_for(out) if out is not None else None
    if files is None and resume:
        raise ToknetError("--resume needs --out FILE.toml (the studies are kept beside it)")
    if results is not None and not Path(results).is_dir():
        raise ToknetError(f"--results {results}: not a folder")
    if files is not None:
        files["toml"].parent.mkdir(parents=True, exist_ok=True)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = None if files is None else f"sqlite:///{files['db'].resolve()}"
    instances = make_instances(suite)

    from .runner import _Progress

    bar = _Progress(sum(trials if search_space(s) else 1 for s in names), progress)
    try:
        outcomes = _studies(suite, names, instances, trials, storage, seed, resume, bar)
        name = suite.profile.name + "-tuned" if files is None else files["toml"].stem
        profile = _profile(suite, outcomes, name)
        result = TuneResult(suite.name, profile, outcomes, len(instances),
                            None if files is None else files["toml"])
        if files is not None:  # the tuned profile is kept even if the validation is interrupted
            _write(result, suite, files, trials, seed)
        if _validate(suite, profile, outcomes, files, jobs, results, resume, bar):
            result.profile = _profile(suite, outcomes, name)  # without the rejected settings
    finally:
        bar.close()
    result.wall_s = time.monotonic() - t0
    if files is not None:
        _write(result, suite, files, trials, seed)
        if results is not None:
            shutil.copyfile(files["json"], Path(results) / "tuning.json")
    return result


def _profile(suite: Suite, outcomes: list[SolverTuning], name: str) -> Profile:
    """The suite's profile with the changed solvers' settings (checked by the solvers)."""
    from ..solvers import solver_names, validate_profile

    qp = set(solver_names())
    others = [s for s in dict.fromkeys([*suite.solvers, *suite.snapshots.solvers]) if s in qp]
    tuned = {o.solver: o.settings for o in outcomes if o.changed}
    profile, unpinned = merged_profile(suite.profile, tuned, others, name)
    for o in outcomes:
        if o.solver in unpinned and "inherits its twin" not in o.note:
            o.note += f" (inherits its twin's tuned {unpinned[o.solver]})"
    validate_profile(profile)
    return profile


def _studies(suite: Suite, names: list[str], instances, trials: int, storage: str | None,
             seed: int, resume: bool, bar) -> list[SolverTuning]:
    """One study per solver; each solver's outcome (tuned, or why it keeps its defaults)."""
    outcomes: list[SolverTuning] = []
    for solver in names:
        done, n = _run_study(suite, solver, instances, trials, storage, seed, resume, bar)
        default = done[0][2]
        if not search_space(solver):
            note = "keeps defaults: no search space (nothing to tune)"
            outcomes.append(SolverTuning(solver, False, note, {}, n, default, default))
            continue
        outcomes.append(_choose(suite, solver, instances, done, n, bar))
    return outcomes


def _choose(suite: Suite, solver: str, instances: list, done: list[tuple[int, dict, Score]],
            n: int, bar) -> SolverTuning:
    """The pick among a study's completed trials (``done[0]``: trial 0), module docstring."""
    fewest = min(sc.instances - sc.successes for _, _, sc in done)
    tied = [i for i, (_, _, sc) in enumerate(done) if sc.instances - sc.successes == fewest]
    quickest = min(done[i][2].sgm_s for i in tied)
    tied = [i for i in tied if done[i][2].sgm_s <= RETIME_WITHIN * quickest]
    scores = {i: done[i][2] for i in tied}
    retimed = None
    if len(tied) > 1:
        bar.grow(RETIME_ROUNDS)
        base = suite.profile
        profiles = {i: base.with_overrides(solver, **done[i][1]) if i else base for i in tied}
        got, band, best = pick(retime(suite, solver, instances, profiles, bar=bar))
        scores = {i: replace(sc, sgm_s=best[i]) for i, sc in scores.items()}
        retimed = {"rounds": RETIME_ROUNDS, "band": band, "picked": done[got][0],
                   "trials": {done[i][0]: best[i] for i in tied}}
    else:
        got = tied[0]
    default = scores.get(0, done[0][2])
    if got == 0:
        why = ("no trial solved more instances" if 0 in tied and len(tied) == 1 else
               "no trial solved more instances, or as many faster beyond the timing scatter")
        note = f"keeps defaults: {why} ({n} trials)"
        return SolverTuning(solver, False, note, {}, n, default, default, retime=retimed)
    number, params, _ = done[got]
    note = f"tuned: trial {number}"
    return SolverTuning(solver, True, note, params, n, default, scores[got], tried=dict(params),
                        trial=number, retime=retimed)


def _validate(suite: Suite, profile: Profile, outcomes: list[SolverTuning],
              files: dict[str, Path] | None, jobs: int | None, results: str | Path | None,
              resume: bool, bar) -> bool:
    """Held-out work: the suite's closed-loop runs of the changed solvers, with the default
    and the tuned profile; fills each outcome's ``closed_loop``, ``verdict`` and ``worse``,
    and undoes a rejected solver's change. Returns whether any was rejected."""
    changed = [o.solver for o in outcomes if o.changed]
    with_runs = [s for s in changed if any(r.solver == s for r in suite.runs)]
    if not with_runs:
        return False
    tmp = None
    if files is None:
        tmp = tempfile.mkdtemp(prefix="toknet-tune-")
        folders = {"default": Path(tmp) / "default", "tuned": Path(tmp) / "tuned"}
    else:
        folders = {k: files[k] for k in ("default", "tuned")}
    try:
        jobs = jobs or os.cpu_count() or 1
        reused = 0 if results is None else _reuse_runs(suite, with_runs, Path(results),
                                                       folders["default"])
        before = _closed_loop(suite, suite.profile, with_runs, folders["default"], jobs, bar,
                              resume or reused > 0)
        after = _closed_loop(suite, profile, with_runs, folders["tuned"], jobs, bar, False)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    rejected = False
    for o in outcomes:
        if o.solver not in before:
            continue
        b, a = before[o.solver], after[o.solver]
        o.closed_loop = {"runs": b["runs"], **{f"default_{k}": b[k] for k in LOOP_FIGURES},
                         **{f"tuned_{k}": a[k] for k in LOOP_FIGURES}}
        o.verdict, o.worse = judge(o)
        if o.verdict == "rejected":
            rejected = True
            o.changed, o.settings = False, {}
            o.note = (f"keeps defaults: trial {o.trial}'s settings were rejected in closed "
                      "loop")
    return rejected


def judge(o: SolverTuning) -> tuple[str, list[str]]:
    """The verdict on a changed solver's closed-loop validation (``o.closed_loop``) and what
    got worse: ``rejected`` when completed runs, runs ``solver_valid`` or ``meets_task``
    fell or failed steps rose; when only the median solve time rose beyond
    :data:`TIME_FLOOR`, ``adopted with warning`` if the settings gained accuracy (more
    snapshots solved, or a closed-loop count better), else ``rejected``; else ``adopted``."""
    c = o.closed_loop or {}
    worse, better = [], False
    for key, label, lower_is_better in (("completed", "completed runs", False),
                                        ("failures", "failed steps", True),
                                        ("solver_valid", "runs solver_valid", False),
                                        ("meets_task", "runs meeting the task", False)):
        d, t = c[f"default_{key}"], c[f"tuned_{key}"]
        if (t > d) if lower_is_better else (t < d):
            worse.append(f"{label} {d} → {t}")
        better |= (t < d) if lower_is_better else (t > d)
    d, t = c["default_solve_time_median_s"], c["tuned_solve_time_median_s"]
    slower = d > 0 and t > TIME_FLOOR * d
    if slower:
        worse.append(f"median solve time {d:.3g} → {t:.3g} s ({t / d:.1f}×)")
    if len(worse) > slower:  # a count got worse
        return "rejected", worse
    if slower:
        gained = better or (o.tuned is not None and o.default is not None
                            and o.tuned.successes > o.default.successes)
        return ("adopted with warning" if gained else "rejected"), worse
    return "adopted", worse


def _write(result: TuneResult, suite: Suite, files: dict[str, Path], trials: int,
           seed: int) -> None:
    changed = [s.solver for s in result.solvers if s.changed]
    has_runs = {r.solver for r in suite.runs}
    verdicts = [f"{s.solver} " + (s.verdict or ("not validated yet" if s.solver in has_runs
                                                else "no runs in the suite"))
                for s in result.solvers if s.changed or s.verdict]
    header = (f"Solver settings tuned by `toknet-bench tune {suite.name}` ({trials} trials per "
              f"solver, seed {seed}) on the suite's {result.instances} snapshot instances, "
              f"cold,\nstarting from profile {suite.profile.name!r}. Tuned: "
              f"{', '.join(changed) or 'none'}. Closed loop: {'; '.join(verdicts) or '-'}.\n"
              f"Side by side: {files['json'].name}.")
    try:
        files["toml"].write_text(profile_toml(result.profile, header), encoding="utf-8")
        doc = result.as_json()
        doc.update(trials=trials, seed=seed, wall_s=result.wall_s)
        files["json"].write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
        rows = result.table()
        with files["csv"].open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    except OSError as exc:
        raise ToknetError(f"cannot write {files['toml']}: {exc.strerror or exc}") from None


def summary_text(result: TuneResult) -> str:
    """The printed tables, default → tuned: the snapshots (cold) and settings per solver,
    then the closed-loop validation with its verdict, and a line per setting not adopted
    silently (what got worse)."""
    lines = [f"{'solver':<16} {'solved (cold)':>15} {'SGM [s]':>21}  settings"]
    for s in result.solvers:
        d, t = s.default, s.tuned
        succ = f"{d.successes}/{d.instances} → {t.successes}/{t.instances}" if d and t else "–"
        sgm = f"{d.sgm_s:.3g} → {t.sgm_s:.3g}" if d and t else "–"
        shown = s.settings or s.tried
        what = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                         for k, v in sorted(shown.items())) if shown else ""
        tail = "; ".join(filter(None, [what, "" if s.changed else s.note]))
        lines.append(f"{s.solver:<16} {succ:>15} {sgm:>21}  {tail}")
    validated = [s for s in result.solvers if s.closed_loop]
    if not validated:
        return "\n".join(lines)
    lines += ["", "closed loop, the suite's runs (default → tuned):",
              f"{'solver':<16} {'runs':>4} {'completed':>10} {'failed steps':>14} "
              f"{'solver_valid':>13} {'meets_task':>11} {'median solve [s]':>21}  verdict"]
    for s in validated:
        c = s.closed_loop

        def pair(key: str, width: int, c: dict = c) -> str:
            d, t = c[f"default_{key}"], c[f"tuned_{key}"]
            text = f"{d:.3g} → {t:.3g}" if isinstance(d, float) else f"{d} → {t}"
            return f"{text:>{width}}"

        lines.append(f"{s.solver:<16} {c['runs']:>4} {pair('completed', 10)} "
                     f"{pair('failures', 14)} {pair('solver_valid', 13)} "
                     f"{pair('meets_task', 11)} {pair('solve_time_median_s', 21)}  {s.verdict}")
    for s in validated:
        if s.worse:
            keeps = ("the profile keeps its defaults" if s.verdict == "rejected" else
                     "adopted for its accuracy gain")
            lines.append(f"warning: {s.solver}: worse in closed loop: {'; '.join(s.worse)}; "
                         f"{keeps}")
    return "\n".join(lines)
