"""Tune solver settings on a suite's snapshot instances (``toknet-bench tune``, docs/design.md §7).

:func:`tune` is the entry point: it checks its input, runs one study per solver and picks
its settings (:mod:`~toknet_bench.run.tune_study`: the cold snapshot objective, the pick
stable under timing noise), validates the changed settings in closed loop
(:mod:`~toknet_bench.run.tune_validation`: default and tuned profile side by side, the
verdict), and writes the tuned profile (:func:`profile_toml`), ``FILE.tuning.json`` and
``.csv`` (:class:`TuneResult`) and the terminal table (:func:`summary_text`).
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ToknetError
from ..solvers.profiles import Profile
from .tune_study import SolverTuning, search_space, study_outcomes
from .tune_validation import LOOP_FIGURES, rejected_in_closed_loop

if TYPE_CHECKING:  # the suite module loads the solvers: imported where used
    from ..suite.load import Suite

#: Default number of trials per study (trial 0, the current settings, included).
DEFAULT_TRIALS = 30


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
        outcomes = study_outcomes(suite, names, instances, trials, storage, seed, resume, bar)
        name = suite.profile.name + "-tuned" if files is None else files["toml"].stem
        profile = _profile(suite, outcomes, name)
        result = TuneResult(suite.name, profile, outcomes, len(instances),
                            None if files is None else files["toml"])
        if files is not None:  # the tuned profile is kept even if the validation is interrupted
            _write(result, suite, files, trials, seed)
        if rejected_in_closed_loop(suite, profile, outcomes, files, jobs, results, resume, bar):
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
