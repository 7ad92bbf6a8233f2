"""Declarative benchmark suites (TOML in ``problems/``) expanded into runs.

A :class:`Suite` owns the whole configuration: the profile, the base rollout settings, the
robots, paths and noise cases, the seeds and solvers. Its runs (``suite.runs``) are their
product; every run is a :class:`RunConfig` that refers to those objects, and whose ``run_id``
is a hash of its whole configuration (stable across processes and machines; the run and its
parts are :mod:`.runs`). The file's
schema is :mod:`.schema`; here are the checks that need more than the file. See
``README.md`` ("Suite files") and docs/reference.md ("Suite files") for the format.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..bundled import suites_dir
from ..errors import ToknetError, UnreachablePathError
from ..loop.rollout import RolloutSettings
from ..networks.gains import base_step
from ..problem.noise import HarmonicNoise, NoiseSignal, noise_preset
from ..problem.noise_families import ColoredNoise, NoiseSum, make_noise
from ..problem.robots import Robot, RobotError, robot_name_problem
from ..results.judge import TaskTolerances
from ..solvers import validate_profile
from ..solvers.profiles import Profile, load_profile
from .runs import (
    _CASE_LIMITS,
    _LIMITS,
    BreakdownSpec,
    NoiseCase,
    PathSpec,
    RobotSpec,
    RunConfig,
    SnapshotSpec,
    SweepSpec,
)
from .schema import (
    SAFE_NAME,
    SIGNALS,
    SUITE_SWEEP_KEYS,
    DhRobot,
    HarmonicSignal,
    NamedRobot,
    PathTable,
    SnapshotTable,
    SuiteFile,
    SumCase,
    SweepTable,
    UrdfRobot,
    validate,
)

#: Most control periods in one run (t_max / control_dt): the trace buffers hold all of them.
MAX_CONTROL_STEPS = 1_000_000
#: Most integration steps per control period the networks, the state-noise lag and the
#: actuation channel's sampling may need (docs/design.md §2: ``h ≤ 1/(40 f_max)``,
#: ``h ≤ ε/20``); past it a run would take hours or not end.
MAX_FINE_STEPS_PER_PERIOD = 10_000


def suite_names() -> list[str]:
    """Names of the bundled suites."""
    return sorted(p.stem for p in suites_dir().glob("*.toml"))




@dataclass(frozen=True)
class Suite:
    """A parsed, validated suite: the whole configuration; ``runs`` is its expanded product
    (robots × their paths × noise cases × seeds × solvers, in file order), each at the
    nominal point and then at every swept value, one axis at a time (docs/design.md §7);
    ``task``: the ``[task]`` table's tolerances (its defaults when absent)."""

    name: str
    profile: Profile
    settings: RolloutSettings
    robots: tuple[RobotSpec, ...]
    paths: tuple[PathSpec, ...]
    noise: tuple[NoiseCase, ...]
    tasks: tuple[str, ...] = ("position",)
    seeds: tuple[int, ...] = (0,)
    solvers: tuple[str, ...] = ("exact",)
    failure_policy: str = "hold"
    q0_jitter: float = 0.0
    snapshots: SnapshotSpec = field(default_factory=SnapshotSpec)
    sweep: SweepSpec = field(default_factory=SweepSpec)
    breakdown: BreakdownSpec = field(default_factory=BreakdownSpec)
    task: TaskTolerances = field(default_factory=TaskTolerances)
    description: str = ""
    source: str = "<suite>"
    digest: str = ""
    runs: tuple[RunConfig, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", tuple(self._expand()))

    def _expand(self):
        for robot in self.robots:
            for path in self.paths:
                if robot.paths is not None and path.name not in robot.paths:
                    continue
                for noise in self.noise:
                    settings = self.settings
                    if noise.t_max is not None:
                        settings = replace(settings, t_max=noise.t_max)
                    if noise.setting_overrides:
                        settings = replace(settings, **dict(noise.setting_overrides))
                    for task in self.tasks:
                        yield from self._seeded(robot, path, noise,
                                                replace(settings, orientation=task == "pose"))

    def _seeded(self, robot: RobotSpec, path: PathSpec, noise: NoiseCase,
                settings: RolloutSettings):
        """The runs of one robot, path, noise case and task: seeds × solvers, each nominal run
        followed by its swept ones."""
        for seed in self.seeds:
            for solver in self.solvers:
                if noise.solvers is not None and solver not in noise.solvers:
                    continue
                if robot.solvers is not None and solver not in robot.solvers:
                    continue
                nominal = RunConfig(
                    self.name, robot, path, noise, seed, solver, settings,
                    self.profile, self.failure_policy, self.q0_jitter,
                )
                yield nominal
                yield from self._swept(nominal)

    def _swept(self, nominal: RunConfig):
        """The runs of ``nominal`` with one swept axis moved to each of its values (a value
        equal to the nominal one is the nominal run itself, not repeated)."""
        case, st = nominal.noise, nominal.settings
        moves: list[tuple[str, float, dict]] = []
        moves += [("noise_scale", v, {"noise": replace(case, scale=v)}) for v in case.scales]
        moves += [
            ("frequency_scale", v, {"noise": replace(case, frequency_scale=v)})
            for v in case.frequency_scales
        ]
        if self.sweep.applies(case.name, nominal.solver):
            for key, values in self.sweep.axes:
                for v in values:
                    if key == "velocity_limit":
                        moves.append((key, v, {"velocity_sweep": v}))
                    else:
                        moves.append((key, v, {"settings": replace(st, **{key: v})}))
        for axis, value, change in moves:
            if _nominal_value(nominal, axis) == value:
                continue
            yield replace(nominal, sweep_axis=axis, **change)

    @property
    def swept(self) -> bool:
        """True when the suite sweeps anything."""
        return bool(self.sweep.axes) or any(n.scales or n.frequency_scales for n in self.noise)

    @property
    def epsilon(self) -> float:
        """ε [s] of the networks and of the state-noise lag (suite-wide)."""
        return self.settings.epsilon

    def describe(self) -> dict[str, Any]:
        """What the results folder's ``meta.json`` records of this suite (docs/design.md §7):
        digest, description, source, the profile as it ran, the task tolerances (``task``)
        and the file order of robots, paths, noise cases and solvers; for a suite with noise
        other than harmonic ``noise_signals`` (each such case's kind, channel and parameters);
        for a suite with sweeps also ``sweep`` (the swept values) and ``breakdown`` (the
        thresholds)."""
        p = self.profile
        out = {
            "digest": self.digest,
            # (Suite.task comes with the [task] table's parser; the defaults until then)
            "task": self.task.as_dict(),
            "description": self.description,
            "source": self.source,
            "profile": {
                "name": p.name,
                "tolerance": p.tolerance,
                "time_limit_s": p.time_limit_s,
                "description": p.description,
                "solvers": {k: dict(v) for k, v in p.solvers.items()},
            },
            "order": {
                "robots": list(dict.fromkeys(r.name for r in self.robots)),
                "paths": [x.name for x in self.paths],
                "noise": [x.name for x in self.noise],
                "solvers": list(self.solvers),
            },
        }
        if self.tasks != ("position",):  # only then: meta.json of position suites as it was
            out["order"]["tasks"] = list(self.tasks)
        signals = {n.name: {"kind": n.noise.kind, "channel": n.channel, **n.noise.parameters()}
                   for n in self.noise if not isinstance(n.noise, HarmonicNoise)}
        if signals:  # only then: meta.json of harmonic suites stays as it was
            out["noise_signals"] = signals
        if self.swept:  # only then: meta.json of unswept suites stays as it was
            out["sweep"] = {
                "noise": {
                    n.name: {
                        "noise_scale": list(n.scales),
                        "frequency_scale": list(n.frequency_scales),
                    }
                    for n in self.noise
                    if n.scales or n.frequency_scales
                },
                "axes": {k: list(v) for k, v in self.sweep.axes},
                "solvers": None if self.sweep.solvers is None else list(self.sweep.solvers),
                "noise_cases": None if self.sweep.noise is None else list(self.sweep.noise),
            }
            out["breakdown"] = {
                "pos_err_max_m": self.breakdown.pos_err_max_m,
                "vel_violation_max": self.breakdown.vel_violation_max,
            }
        return out


def _nominal_value(cfg: RunConfig, axis: str) -> float | None:
    """The value of sweep axis ``axis`` at the nominal run ``cfg`` (None: the robot's own
    per-joint velocity limits, no single value)."""
    if axis == "noise_scale":
        return cfg.noise.scale
    if axis == "frequency_scale":
        return cfg.noise.frequency_scale
    if axis == "velocity_limit":
        return cfg.velocity_limit
    return getattr(cfg.settings, axis)


# -- parsing: the file's schema is schema.py; here the checks that need more than it -----------


class _Ctx:
    """Error context: every message names the file and the key."""

    def __init__(self, source: str) -> None:
        self.source = source
        #: Relative paths in the suite (a robot's ``urdf``) resolve against the file's folder.
        self.folder = Path(source).parent
        #: The key that set the runs' tasks: ``tasks``, or the older ``orientation`` flag.
        self.task_key = "tasks"

    def fail(self, where: str, what: str) -> ToknetError:
        return ToknetError(f"{self.source}: {where}: {what}")


def _frozen(value: Any) -> Any:
    """Lists as tuples (nested too): the specs are hashable."""
    return tuple(_frozen(v) for v in value) if isinstance(value, list) else value


def _parse_name(ctx: _Ctx, name: str | None) -> str:
    name = name or Path(ctx.source).stem
    if not SAFE_NAME.fullmatch(name):
        raise ctx.fail(
            "name",
            f"{name!r} is not a safe file name (it names the results folder): use letters, "
            "digits, '.', '_' and '-', not starting with '.' or '-'",
        )
    return name


def _robot_spec(ctx: _Ctx, where: str, e: Any) -> RobotSpec:
    """A ``robots`` entry's spec: a bundled robot's name or table, or a URDF (hashed) or DH
    robot."""
    if isinstance(e, str):
        return RobotSpec(e)
    fields: dict[str, Any] = {
        k: _frozen(getattr(e, k))
        for k in ("q0", "velocity_limit", "paths", "solvers", "tool_offset", "effort_limit")
    }
    name = e.name
    if isinstance(e, UrdfRobot):
        raw = Path(e.urdf).expanduser()
        path = (raw if raw.is_absolute() else ctx.folder / raw).resolve()
        if not path.is_file():
            raise ctx.fail(f"{where}.urdf", f"URDF file not found: {path}")
        try:
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError as exc:
            raise ctx.fail(f"{where}.urdf", f"cannot read {path}: {exc}") from None
        fields |= {"source": "urdf", "urdf": str(path), "urdf_sha256": digest,
                   "frame": e.frame, "locked_joints": tuple(e.locked_joints)}
        name = name or path.stem
    elif isinstance(e, DhRobot):
        fields |= {"source": "dh", "dh": _frozen(e.dh)}
        if e.links is not None:
            fields["links"] = tuple((x.mass, tuple(x.com), tuple(x.inertia)) for x in e.links)
    if not isinstance(e, NamedRobot) and robot_name_problem(name) is None:
        raise ctx.fail(f"{where}.name", f"{name!r} is a bundled robot's name; choose another")
    return RobotSpec(name, **fields)


def _parse_robot(ctx: _Ctx, where: str, e: Any) -> RobotSpec:
    """A ``robots`` entry, checked against its robot: the entries' counts, its position
    limits, q0 within them."""
    spec = _robot_spec(ctx, where, e)

    def build(spec: RobotSpec) -> Robot:
        try:
            return spec.load()
        except RobotError as exc:
            raise ctx.fail(f"{where}.{exc.key}", str(exc)) from None
        except ToknetError as exc:
            raise ctx.fail(where, str(exc)) from None

    n = build(replace(spec, q0=None)).nq
    if spec.q0 is not None and len(spec.q0) != n:
        raise ctx.fail(f"{where}.q0", f"must have {n} entries for {spec.name}")
    for key in ("velocity_limit", "effort_limit", "links"):
        value = getattr(spec, key)
        if isinstance(value, tuple) and len(value) != n:
            raise ctx.fail(f"{where}.{key}", f"must have {n} entries for {spec.name}")
    limits = None if isinstance(e, str) else e.position_limits
    if limits is not None:
        pairs = [limits] * n if limits and not isinstance(limits[0], list) else limits
        if len(pairs) != n:
            raise ctx.fail(f"{where}.position_limits",
                           f"must be [lower, upper] or {n} such pairs [rad], got {limits!r}")
        spec = replace(spec, position_limits=_frozen(pairs))
    robot = build(spec)
    q0 = robot.q0
    out = np.flatnonzero((q0 < robot.lower_position) | (q0 > robot.upper_position))
    if out.size:
        i = int(out[0])
        raise ctx.fail(
            f"{where}.q0",
            f"{spec.name}: joint {i + 1} starts at {q0[i]:g}, outside its position limits "
            f"[{robot.lower_position[i]:g}, {robot.upper_position[i]:g}]"
            + ("" if spec.q0 is not None else " (give q0; the default is zeros)"),
        )
    return spec


def _parse_robots(ctx: _Ctx, raw: list, paths: tuple[PathSpec, ...],
                  solvers: tuple[str, ...]) -> tuple[RobotSpec, ...]:
    robots = tuple(_parse_robot(ctx, f"robots[{i}]", e) for i, e in enumerate(raw))
    names = {p.name for p in paths}
    for i, robot in enumerate(robots):
        unknown = [p for p in robot.paths or () if p not in names]
        if unknown:
            raise ctx.fail(f"robots[{i}].paths", f"{robot.name}: unknown path {unknown[0]!r}")
        other = [s for s in robot.solvers or () if s not in solvers]
        if other:
            raise ctx.fail(f"robots[{i}].solvers",
                           f"{robot.name}: {other[0]!r} is not one of the suite's solvers")
        if robot in robots[:i]:
            raise ctx.fail(f"robots[{i}]", f"same as an earlier entry ({robot.name})")
        other = next(
            (j for j, r in enumerate(robots[:i])
             if r.name == robot.name and r.model_key != robot.model_key),
            None,
        )
        if other is not None:
            raise ctx.fail(
                f"robots[{i}].name",
                f"{robot.name!r} names robots[{other}] too, a different model; "
                "give each its own name (results are grouped by robot name)",
            )
    return robots


def _parse_path(ctx: _Ctx, where: str, t: PathTable) -> PathSpec:
    spec = PathSpec(
        t.name, t.kind, 1.0 if t.size is None else t.size, t.duration, _frozen(t.plane),
        _frozen(t.waypoints),
    )
    try:
        spec.build(np.zeros(3))
    except (ToknetError, ValueError) as exc:
        raise ctx.fail(where, str(exc).splitlines()[0]) from None
    return spec


def _unique(ctx: _Ctx, key: str, items: tuple) -> tuple:
    names = [x.name for x in items]
    if len(set(names)) != len(names):
        raise ctx.fail(key, f"names must be unique, got {names}")
    return items


def _harmonic(ctx: _Ctx, where: str, t: HarmonicSignal) -> HarmonicNoise:
    """A harmonic table: its preset with the fields it gives replaced."""
    base = HarmonicNoise()
    if t.preset is not None:
        try:
            base = noise_preset(t.preset)
        except ToknetError as exc:
            raise ctx.fail(f"{where}.preset", str(exc)) from None
    keys = ("amplitudes", "frequencies", "phases", "bias")
    try:
        return replace(base, **{k: _frozen(getattr(t, k)) for k in keys
                                if getattr(t, k) is not None})
    except ToknetError as exc:
        raise ctx.fail(where, str(exc)) from None


def _signal(ctx: _Ctx, where: str, t: Any, weights: Any = None) -> NoiseSignal:
    """The noise of one table (a case's or a term's; docs/design.md §3 "Noise families"):
    a harmonic one by :func:`_harmonic`, a sum of its ``terms``, another family from its
    keys; ``weights`` of the case."""
    if isinstance(t, SumCase):
        terms = tuple(_signal(ctx, f"{where}.terms[{i}]", x) for i, x in enumerate(t.terms))
        params: dict[str, Any] = {"terms": terms}
        kind = "sum"
    elif isinstance(t, HarmonicSignal):
        params = asdict(_harmonic(ctx, where, t)) | {"weights": None}
        kind = "harmonic"
    else:
        kind = t.kind
        params = {k: _frozen(getattr(t, k)) for k in SIGNALS[kind].model_fields if k != "kind"}
    try:
        return NoiseSum(**params, weights=weights) if kind == "sum" else make_noise(
            kind, **(params | {"weights": weights}))
    except ToknetError as exc:
        key = next((k for k in (*params, "weights") if str(exc).startswith(k)), None)
        raise ctx.fail(f"{where}.{key}" if key else where, str(exc)) from None


def _parse_noise(ctx: _Ctx, where: str, t: Any) -> NoiseCase:
    """A ``[[noise]]`` case: its noise (:func:`_signal`) and the keys every kind shares."""
    noise = _signal(ctx, where, t, _frozen(t.weights))
    if t.frequency_scale is not None and not noise.has_frequencies:
        raise ctx.fail(f"{where}.frequency_scale",
                       f"a {noise.kind!r} noise has no frequencies to scale")
    return NoiseCase(
        t.name, t.channel, noise, t.velocity_limit, t.t_max, t.design_frequency_scale,
        _frozen(t.solvers),
        scales=_frozen(t.scale or ()),
        frequency_scales=_frozen(t.frequency_scale or ()),
        setting_overrides=tuple((k, _frozen(getattr(t, k))) for k in _CASE_LIMITS
                     if getattr(t, k) is not None),
    )


def _parse_sweep(
    ctx: _Ctx, raw: dict, t: SweepTable, solvers: tuple[str, ...], noises: tuple[NoiseCase, ...]
) -> SweepSpec:
    """``[sweep]`` (its axes in file order), checked against the suite's solvers and cases."""
    axes = tuple((k, _frozen(getattr(t, k))) for k in raw if k in SUITE_SWEEP_KEYS)
    other = [s for s in t.solvers or () if s not in solvers]
    if other:
        raise ctx.fail("sweep.solvers", f"{other[0]!r} is not one of the suite's solvers")
    names = [n.name for n in noises]
    other = [n for n in t.noise or () if n not in names]
    if other:
        known = ", ".join(names)
        raise ctx.fail("sweep.noise", f"unknown noise case {other[0]!r} (known: {known})")
    return SweepSpec(axes, _frozen(t.solvers), _frozen(t.noise))


def _known_solvers() -> list[str]:
    from ..loop.controllers import controller_names

    return controller_names()


def _check_solvers(ctx: _Ctx, where: str, names: tuple[str, ...], known: list[str]) -> None:
    for s in names:
        if s not in known:
            raise ctx.fail(where, f"unknown solver {s!r}; known solvers: {', '.join(known)}")


def _parse_solvers(ctx: _Ctx, raw: Any, noises: tuple[NoiseCase, ...]) -> tuple[str, ...]:
    known = _known_solvers()
    solvers = tuple(known if raw == "all" else raw)
    _check_solvers(ctx, "solvers", solvers, known)
    for i, n in enumerate(noises):
        where = f"noise[{i}].solvers"
        _check_solvers(ctx, where, n.solvers or (), known)
        other = [s for s in n.solvers or () if s not in solvers]
        if other:
            raise ctx.fail(where, f"{other[0]!r} is not one of the suite's solvers")
    return solvers


def _parse_profile(ctx: _Ctx, name: str) -> Profile:
    try:
        profile = load_profile(name)
        validate_profile(profile)
        return profile
    except ToknetError as exc:
        raise ctx.fail("profile", str(exc)) from None


def _parse_settings(ctx: _Ctx, f: SuiteFile) -> RolloutSettings:
    """The suite-wide rollout settings (docs/design.md §5)."""
    settings = RolloutSettings(
        **{k: getattr(f, k) for k in ("control_dt", "t_max", "epsilon", "k_max", "rho",
                                      "feedback_gain", "orientation")},
        **{k: _frozen(getattr(f, k)) for k in _LIMITS if getattr(f, k) is not None},
    )
    _check_settings(ctx, settings, "")
    return settings


def _check_settings(ctx: _Ctx, settings: RolloutSettings, prefix: str) -> None:
    """control_dt <= t_max and ε not too small for control_dt (keys named ``prefix + key``)."""
    if settings.control_dt > settings.t_max:
        raise ctx.fail(f"{prefix}control_dt", f"must not exceed t_max ({settings.t_max})")
    fine = math.ceil(settings.control_dt * 20 / settings.epsilon - 1e-9)  # h ≤ ε/20
    if fine > MAX_FINE_STEPS_PER_PERIOD:
        raise ctx.fail(
            f"{prefix}epsilon",
            f"{settings.epsilon:g} s with control_dt = {settings.control_dt:g} s needs {fine} "
            f"integration steps per control period (h <= epsilon/20); at most "
            f"{MAX_FINE_STEPS_PER_PERIOD} allowed",
        )


def _check_steps(ctx: _Ctx, settings: RolloutSettings, noises: tuple[NoiseCase, ...]) -> None:
    """Reject t_max and noise frequencies that need more steps than the caps allow."""
    dt = settings.control_dt
    for i, n in enumerate(noises):
        t_max = settings.t_max if n.t_max is None else n.t_max
        steps = math.ceil(t_max / dt - 1e-9)
        if steps > MAX_CONTROL_STEPS:
            key = "t_max" if n.t_max is None else f"noise[{i}].t_max"
            raise ctx.fail(
                key,
                f"{t_max:g} s is {steps} control periods of {dt:g} s; at most "
                f"{MAX_CONTROL_STEPS} allowed",
            )
        nominal = n.noise.frequency_bound(t_max)
        f_run = nominal * max((1.0, *n.frequency_scales))
        f = max(f_run, *(n.design_frequencies or (0.0,)))
        fine = math.ceil(dt * 40 * f - 1e-9)  # the networks' and the lag's h <= 1/(40 f_max)
        if fine > MAX_FINE_STEPS_PER_PERIOD:
            raise ctx.fail(
                f"noise[{i}].frequency_scale" if f_run > nominal
                else f"noise[{i}].{_FREQUENCY_KEYS.get(n.noise.kind, 'frequencies')}",
                f"{f:g} Hz needs {fine} integration steps per {dt:g} s control period "
                f"(40 per noise period); at most {MAX_FINE_STEPS_PER_PERIOD} allowed "
                f"(f <= {MAX_FINE_STEPS_PER_PERIOD / (40 * dt):g} Hz)",
            )
        _check_band(ctx, f"noise[{i}]", n, settings.epsilon)


#: The key that names a family's frequencies in messages.
_FREQUENCY_KEYS = {"harmonic": "frequencies", "chirp": "frequency", "colored": "band",
                   "uniform": "period", "sum": "terms"}


def _check_band(ctx: _Ctx, where: str, case: NoiseCase, epsilon: float) -> None:
    """A coloured noise's band (× its largest ``frequency_scale``) below the Nyquist
    frequency 1/(2h) of the networks' fine step h = ε/20 (:func:`~..networks.gains.base_step`):
    a table at that step could not carry it."""
    h = base_step(epsilon)
    terms = case.noise.terms if isinstance(case.noise, NoiseSum) else (case.noise,)
    for j, term in enumerate(terms):
        if not isinstance(term, ColoredNoise):
            continue
        hi = term.band[1] * max((1.0, *case.frequency_scales))
        if hi >= 0.5 / h:
            sub = f".terms[{j}]" if isinstance(case.noise, NoiseSum) else ""
            raise ctx.fail(f"{where}{sub}.band",
                           f"f_hi = {hi:g} Hz is above the Nyquist frequency {0.5 / h:g} Hz "
                           f"of the fine step h = {h:g} s (epsilon/20)")


def _check_runs(ctx: _Ctx, suite: Suite) -> None:
    """Every (robot, path, noise case) can run: weights fit the channel, the path can start."""
    if not suite.runs:
        raise ctx.fail("noise", "no runs: no noise case's solvers are among the suite's")
    seen: set[tuple] = set()
    for cfg in suite.runs:
        key = (cfg.robot, cfg.path, cfg.noise.name, cfg.velocity_limit, cfg.settings.orientation)
        if key in seen:
            continue
        seen.add(key)
        robot = cfg.robot.load()
        weights = cfg.noise.noise.weights
        size = robot.nq + 1 if cfg.noise.channel == "state" else robot.nq
        if weights is not None and len(weights) != size:
            i = [n.name for n in suite.noise].index(cfg.noise.name)
            raise ctx.fail(
                f"noise[{i}].weights",
                f"has {len(weights)} entries; the {cfg.noise.channel} channel of "
                f"{robot.name} needs {size}" + (" ([θ̇; k])" if size > robot.nq else ""),
            )
        if cfg.settings.orientation:
            _check_pose(ctx, robot, cfg, suite.robots.index(cfg.robot))
        _check_feasible(ctx, robot, cfg)
        _check_dynamics(ctx, suite, robot, cfg)


def _check_dynamics(ctx: _Ctx, suite: Suite, robot: Robot, cfg: RunConfig) -> None:
    """The robot has the dynamics its runs' plant and torque limit ask for
    (:func:`~toknet_bench.problem.dynamics.check_dynamics`): one line naming the key (the
    noise case's or the suite's plant or torque limit, the robot's effort limits)."""
    from ..problem.dynamics import check_dynamics

    st = cfg.settings
    try:
        check_dynamics(robot, cfg.start_pose(robot), st.plant, st.torque_limit)
    except RobotError as exc:
        if exc.key == "effort_limit":
            where = f"robots[{suite.robots.index(cfg.robot)}].effort_limit"
        else:
            i = [n.name for n in suite.noise].index(cfg.noise.name)
            own = dict(cfg.noise.setting_overrides)
            where = f"noise[{i}].{exc.key}" if exc.key in own else exc.key
        raise ctx.fail(where, str(exc)) from None


#: A pose task's J at the start pose must have a singular value above this [m/rad] (rank 6).
POSE_RANK_TOL = 1e-9


def _check_pose(ctx: _Ctx, robot: Robot, cfg: RunConfig, i: int) -> None:
    """A pose task needs an end effector whose orientation the joints can hold: J (6 × n) of
    rank 6 at the start pose (fewer than 6 joints, or a frame whose angular rows are
    degenerate, cannot)."""
    q0 = robot.q0 if cfg.robot.q0 is None else np.asarray(cfg.robot.q0)
    J = robot.jacobian(q0, orientation=True)
    rank = int((np.linalg.svd(J, compute_uv=False) > POSE_RANK_TOL).sum())
    if rank < 6:
        rot = int((np.linalg.svd(J[3:], compute_uv=False) > POSE_RANK_TOL).sum())
        raise ctx.fail(
            ctx.task_key,
            f'"pose" on robots[{i}] ({robot.name}): its end effector\'s orientation cannot be '
            f"held: J at the start pose has rank {rank} < 6 ({robot.nq} joints; its angular "
            f"rows rank {rot} of 3); give this robot position tasks only",
        )


def _check_feasible(ctx: _Ctx, robot: Robot, cfg: RunConfig) -> None:
    from ..loop.rollout import check_reachable

    q0 = robot.q0 if cfg.robot.q0 is None else np.asarray(cfg.robot.q0)
    limits = cfg.velocity_limits(robot)
    try:
        check_reachable(robot, cfg.path.build(robot.position(q0)), q0, -limits, limits,
                        cfg.settings.orientation)
    except UnreachablePathError as exc:  # (its class kept)
        raise UnreachablePathError(str(ctx.fail(f"path {cfg.path.name!r}", str(exc)))) from None
    except ToknetError as exc:
        raise ctx.fail(f"path {cfg.path.name!r}", str(exc)) from None


def _parse_snapshots(ctx: _Ctx, s: SnapshotTable, solvers: tuple[str, ...]) -> SnapshotSpec:
    names = solvers if s.solvers is None else tuple(s.solvers)
    _check_solvers(ctx, "snapshots.solvers", names, _known_solvers())
    return SnapshotSpec(s.rollout_instances, s.random_instances, names, s.budget_eps)


def parse_suite(data: dict, source: str = "<suite>", *, profile: str | None = None) -> Suite:
    """Validate a suite's parsed TOML and build the :class:`Suite` (its runs expanded).

    Args:
        data: the parsed TOML.
        source: file name for error messages.
        profile: override the suite's profile (the CLI's ``--profile``).
    """
    ctx = _Ctx(source)
    f = validate(data, source)
    paths = _unique(ctx, "paths", tuple(
        _parse_path(ctx, f"paths[{i}]", t) for i, t in enumerate(f.paths)))
    noises = _unique(ctx, "noise", tuple(
        _parse_noise(ctx, f"noise[{i}]", t) for i, t in enumerate(f.noise)))
    solvers = _parse_solvers(ctx, f.solvers, noises)
    settings = _parse_settings(ctx, f)
    _check_steps(ctx, settings, noises)
    sweep = _parse_sweep(ctx, data.get("sweep", {}), f.sweep, solvers, noises)
    for key, values in sweep.axes:
        if key in ("epsilon", "control_dt"):
            for v in values:
                swept = replace(settings, **{key: v})
                _check_settings(ctx, swept, "sweep.")
                _check_steps(ctx, swept, noises)
    tasks = tuple(f.tasks) if f.tasks is not None else ("pose",) if f.orientation else (
        "position",)
    if f.tasks is None and f.orientation:
        ctx.task_key = "orientation"
    suite = Suite(
        name=_parse_name(ctx, f.name),
        profile=_parse_profile(ctx, profile or f.profile),
        settings=settings,
        robots=_parse_robots(ctx, f.robots, paths, solvers),
        paths=paths,
        noise=noises,
        tasks=tasks,
        seeds=tuple(f.seeds),
        solvers=solvers,
        failure_policy=f.failure_policy,
        q0_jitter=f.q0_jitter,
        snapshots=_parse_snapshots(ctx, f.snapshots, solvers),
        sweep=sweep,
        breakdown=BreakdownSpec(f.breakdown.pos_err_max_m, f.breakdown.vel_violation_max),
        task=TaskTolerances(**f.task.model_dump(exclude_none=True)),
        description=f.description,
        source=source,
        digest=hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[
            :16
        ],
    )
    _check_runs(ctx, suite)
    return suite


def is_bundled_name(text: str) -> bool:
    """Whether a SUITE argument names a bundled suite: no suffix, no path separator, and no
    *file* of that name (a folder named like a bundled suite, e.g. its results, does not
    shadow it); anything else is a TOML file's path."""
    seps = {"/", os.sep, os.altsep} - {None}
    return not Path(text).suffix and not any(s in text for s in seps) and not Path(text).is_file()


def load_suite(name_or_path: str | Path, *, profile: str | None = None) -> Suite:
    """A bundled suite by name (``paper``, ``quick``, ...) or a TOML file path
    (:func:`is_bundled_name` tells which)."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if is_bundled_name(text_name):
        path = suites_dir() / f"{text_name}.toml"
        if not path.is_file():
            raise ToknetError(
                f"unknown suite {text_name!r}; bundled suites: {', '.join(suite_names())} "
                "(or give a path to a .toml file)"
            )
    if not path.is_file():
        raise ToknetError(f"suite file not found: {path}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ToknetError(f"{path}: invalid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ToknetError(f"{path}: cannot read: {exc}") from None
    return parse_suite(data, str(path), profile=profile)
