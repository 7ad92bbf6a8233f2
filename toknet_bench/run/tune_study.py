"""The tuning's studies and its pick (``toknet-bench tune``, docs/design.md §7).

For every solver (:func:`study_outcomes`), one Optuna study searches the native settings its
adapter declares (:attr:`toknet_bench.solvers.settings.Library.search_space`) on the suite's
snapshot instances, solved **cold** (every solve from scratch, as the ``cold`` rows of
``snapshots.csv``). The study minimizes the count of instances not solved to the profile's
tolerance (verified by :func:`toknet_bench.solvers.verify`): a number that does not depend
on the machine, so the TPE sampler (seeded with ``seed``) draws the same trials on every run.

**The pick is stable under timing noise.** Among the trials with the fewest failures (trial
0, the current settings, included when it is one of them), time decides, and only beyond its
measured scatter: those whose study SGM is within :data:`RETIME_WITHIN` of the fastest are
solved again, :data:`RETIME_ROUNDS` interleaved rounds each (:func:`retimed_sgms`); the kept
trial is the *earliest* whose best round is within the band of the fastest one's, the band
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
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ToknetError
from ..report.compare import TIMING_FLOOR
from ..results.stats import shifted_geometric_mean
from ..solvers.profiles import Profile

if TYPE_CHECKING:  # the suite module loads the solvers: imported where used
    from ..suite.load import Suite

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


def retimed_sgms(suite: Suite, solver: str, instances: list, profiles: dict[int, Profile],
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


def _study_trials(suite: Suite, solver: str, instances: list, trials: int, storage,
                  seed: int, resume: bool, bar) -> tuple[list[tuple[int, dict, Score]], int]:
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


def study_outcomes(suite: Suite, names: list[str], instances, trials: int,
                   storage: str | None, seed: int, resume: bool, bar) -> list[SolverTuning]:
    """One study per solver; each solver's outcome (tuned, or why it keeps its defaults)."""
    outcomes: list[SolverTuning] = []
    for solver in names:
        done, n = _study_trials(suite, solver, instances, trials, storage, seed, resume, bar)
        default = done[0][2]
        if not search_space(solver):
            note = "keeps defaults: no search space (nothing to tune)"
            outcomes.append(SolverTuning(solver, False, note, {}, n, default, default))
            continue
        outcomes.append(_picked_outcome(suite, solver, instances, done, n, bar))
    return outcomes


def _picked_outcome(suite: Suite, solver: str, instances: list,
                    done: list[tuple[int, dict, Score]], n: int, bar) -> SolverTuning:
    """The solver's outcome: the pick among its study's completed trials (``done[0]``: trial
    0), module docstring."""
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
        got, band, best = pick(retimed_sgms(suite, solver, instances, profiles, bar=bar))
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
