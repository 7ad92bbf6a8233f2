"""Declarative benchmark suites (TOML in ``problems/``) expanded into runs.

A suite names robots, paths, noise cases, seeds and solvers; its runs are their product.
Every run is a :class:`RunConfig`, whose ``run_id`` is a hash of its whole configuration
(stable across processes and machines). See ``README.md`` ("Suite files") for the format.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bundled import suites_dir
from .errors import ToknetError
from .noise import HarmonicNoise, noise_preset
from .paths import PATH_KINDS, make_path
from .paths import Path as DesiredPath
from .robots import Robot, load_robot, robot_names
from .rollout import CHANNELS, NoiseSpec, RolloutSettings

_TOP = {
    "name",
    "description",
    "robots",
    "paths",
    "noise",
    "seeds",
    "solvers",
    "profile",
    "epsilon",
    "control_dt",
    "t_max",
    "k_max",
    "rho",
    "feedback_gain",
    "orientation",
    "snapshots",
    "failure_policy",
    "q0_jitter",
}
_ROBOT = {"name", "q0", "velocity_limit", "paths"}
_PATH = {"name", "kind", "size", "duration", "plane", "waypoints"}
_NOISE = {
    "name",
    "preset",
    "channel",
    "bias",
    "amplitudes",
    "frequencies",
    "phases",
    "weights",
    "velocity_limit",
    "t_max",
    "design_frequency_scale",
    "solvers",
}
_SNAP = {"rollout_instances", "random_instances", "solvers", "budget_eps"}


def suite_names() -> list[str]:
    """Names of the bundled suites."""
    return sorted(p.stem for p in suites_dir().glob("*.toml"))


@dataclass(frozen=True)
class PathSpec:
    """A path placed at the robot's start end-effector position (sizes [m], duration [s])."""

    name: str
    kind: str
    size: float
    duration: float
    plane: str | tuple[tuple[float, ...], ...] = "xy"
    waypoints: tuple[tuple[float, ...], ...] | None = None

    def build(self, start: np.ndarray) -> DesiredPath:
        return make_path(self.kind, start, self.size, self.duration, self.plane, self.waypoints)


@dataclass(frozen=True)
class NoiseCase:
    """A noise case: the noise, its channel, and the limits that go with it in the paper."""

    name: str
    channel: str
    bias: float
    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    phases: tuple[float, ...]
    weights: tuple[float, ...] | None = None
    velocity_limit: float | None = None
    t_max: float | None = None
    design_frequency_scale: float = 1.0
    solvers: tuple[str, ...] | None = None  # only these of the suite's solvers (None = all)

    @property
    def noise(self) -> HarmonicNoise:
        return HarmonicNoise(
            self.bias, self.amplitudes, self.frequencies, self.phases, self.weights
        )

    @property
    def spec(self) -> NoiseSpec:
        return NoiseSpec(self.noise, self.channel, self.name)

    @property
    def design_frequencies(self) -> tuple[float, ...] | None:
        """The -nt compensators' design frequencies [Hz]: the actual ones × the scale."""
        freqs = tuple(f * self.design_frequency_scale for f in self.frequencies)
        return freqs or None


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one closed-loop run; ``run_id`` hashes all of it."""

    suite: str
    robot: str
    path: PathSpec
    noise: NoiseCase
    seed: int
    solver: str
    profile: str
    epsilon: float
    control_dt: float
    t_max: float
    k_max: float = math.inf
    rho: float = 0.0
    feedback_gain: float = 0.0
    orientation: bool = False
    q0: tuple[float, ...] | None = None
    velocity_limit: float | tuple[float, ...] | None = None
    failure_policy: str = "hold"
    q0_jitter: float = 0.0

    @property
    def run_id(self) -> str:
        """12 hex digits of the SHA-256 of the canonical JSON of the configuration."""
        blob = json.dumps(asdict(self), sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]

    @property
    def keys(self) -> dict[str, Any]:
        """The run keys of ``runs.csv`` (DESIGN §7)."""
        return {
            "run_id": self.run_id,
            "suite": self.suite,
            "robot": self.robot,
            "path": self.path.name,
            "noise": self.noise.name,
            "channel": self.noise.channel,
            "seed": self.seed,
            "solver": self.solver,
            "profile": self.profile,
        }

    @property
    def settings(self) -> RolloutSettings:
        return RolloutSettings(
            control_dt=self.control_dt,
            t_max=self.t_max,
            epsilon=self.epsilon,
            k_max=self.k_max,
            rho=self.rho,
            feedback_gain=self.feedback_gain,
            orientation=self.orientation,
        )

    def limits(self, robot: Robot) -> np.ndarray:
        """The symmetric joint velocity limits of this run [rad/s]."""
        v = robot.velocity_limit if self.velocity_limit is None else self.velocity_limit
        return np.broadcast_to(np.asarray(v, dtype=float), (robot.nq,)).copy()

    def start(self, robot: Robot) -> np.ndarray:
        """The start configuration [rad]: the robot's (or the suite's) nominal pose, perturbed
        by a normal jitter of std ``q0_jitter`` seeded by the run's seed, within the position
        limits. Whether the path can start from it is checked when the run starts."""
        q = robot.q0.copy() if self.q0 is None else np.asarray(self.q0, dtype=float)
        if self.q0_jitter > 0:
            rng = np.random.default_rng([self.seed, 0x5EED])
            q = q + rng.normal(0.0, self.q0_jitter, q.shape)
            q = np.clip(q, robot.lower_position, robot.upper_position)
        return q


@dataclass(frozen=True)
class SnapshotSpec:
    """Open-loop instance sets: sampled from the ``exact`` rollout and from random states."""

    rollout_instances: int = 0
    random_instances: int = 0
    solvers: tuple[str, ...] = ()
    budget_eps: float = 5e4


@dataclass(frozen=True)
class Suite:
    """A parsed, validated suite."""

    name: str
    description: str
    source: str
    runs: tuple[RunConfig, ...]
    snapshots: SnapshotSpec = field(default_factory=SnapshotSpec)
    digest: str = ""

    @property
    def solvers(self) -> list[str]:
        return list(dict.fromkeys(r.solver for r in self.runs))


class _Ctx:
    """Error context: every message names the file and the key."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, what: str) -> ToknetError:
        return ToknetError(f"{self.source}: {where}: {what}")

    def check_keys(self, where: str, table: Any, allowed: set[str]) -> dict:
        if not isinstance(table, dict):
            raise self.fail(where, f"must be a table, got {type(table).__name__}")
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise self.fail(
                where, f"unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})"
            )
        return table

    def number(
        self,
        where: str,
        value: Any,
        *,
        positive: bool = False,
        nonneg: bool = False,
        allow_inf: bool = False,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"must be a number, got {value!r}")
        v = float(value)
        if math.isnan(v) or (math.isinf(v) and not allow_inf):
            raise self.fail(where, f"must be a finite number, got {value!r}")
        if positive and not v > 0:
            raise self.fail(where, f"must be > 0, got {value!r}")
        if nonneg and v < 0:
            raise self.fail(where, f"must be >= 0, got {value!r}")
        return v

    def numbers(self, where: str, value: Any) -> tuple[float, ...]:
        if not isinstance(value, list):
            raise self.fail(where, f"must be a list of numbers, got {value!r}")
        return tuple(self.number(f"{where}[{i}]", v) for i, v in enumerate(value))

    def string(self, where: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(where, f"must be a non-empty string, got {value!r}")
        return value


def _parse_path(ctx: _Ctx, where: str, table: Any) -> PathSpec:
    t = ctx.check_keys(where, table, _PATH)
    for key in ("name", "kind", "duration"):
        if key not in t:
            raise ctx.fail(where, f"missing key {key!r}")
    kind = ctx.string(f"{where}.kind", t["kind"])
    if kind not in PATH_KINDS:
        raise ctx.fail(
            f"{where}.kind", f"unknown path kind {kind!r} (known: {', '.join(PATH_KINDS)})"
        )
    plane = t.get("plane", "xy")
    if isinstance(plane, list):
        plane = tuple(ctx.numbers(f"{where}.plane[{i}]", v) for i, v in enumerate(plane))
    waypoints = t.get("waypoints")
    if waypoints is not None:
        if not isinstance(waypoints, list):
            raise ctx.fail(f"{where}.waypoints", "must be a list of [x, y, z] offsets")
        waypoints = tuple(
            ctx.numbers(f"{where}.waypoints[{i}]", v) for i, v in enumerate(waypoints)
        )
    if kind != "polyline" and "size" not in t:
        raise ctx.fail(where, "missing key 'size' (radius or side [m])")
    spec = PathSpec(
        ctx.string(f"{where}.name", t["name"]),
        kind,
        ctx.number(f"{where}.size", t.get("size", 1.0), positive=True),
        ctx.number(f"{where}.duration", t["duration"], positive=True),
        plane,
        waypoints,
    )
    try:
        spec.build(np.zeros(3))
    except ToknetError as exc:
        raise ctx.fail(where, str(exc)) from None
    return spec


def _parse_noise(ctx: _Ctx, where: str, table: Any) -> NoiseCase:
    t = ctx.check_keys(where, table, _NOISE)
    if "solvers" in t and not isinstance(t["solvers"], list):
        raise ctx.fail(f"{where}.solvers", "must be a list of solver names")
    if "name" not in t:
        raise ctx.fail(where, "missing key 'name'")
    name = ctx.string(f"{where}.name", t["name"])
    base = HarmonicNoise()
    if "preset" in t:
        try:
            base = noise_preset(ctx.string(f"{where}.preset", t["preset"]))
        except ToknetError as exc:
            raise ctx.fail(f"{where}.preset", str(exc)) from None
    channel = t.get("channel", "state")
    if channel not in CHANNELS:
        raise ctx.fail(
            f"{where}.channel", f"unknown channel {channel!r} (known: {', '.join(CHANNELS)})"
        )
    amps = (
        ctx.numbers(f"{where}.amplitudes", t["amplitudes"])
        if "amplitudes" in t
        else base.amplitudes
    )
    freqs = (
        ctx.numbers(f"{where}.frequencies", t["frequencies"])
        if "frequencies" in t
        else base.frequencies
    )
    phases = ctx.numbers(f"{where}.phases", t["phases"]) if "phases" in t else base.phases
    weights = ctx.numbers(f"{where}.weights", t["weights"]) if "weights" in t else None
    bias = ctx.number(f"{where}.bias", t["bias"]) if "bias" in t else base.bias
    case = NoiseCase(
        name,
        channel,
        bias,
        amps,
        freqs,
        phases,
        weights,
        ctx.number(f"{where}.velocity_limit", t["velocity_limit"], positive=True)
        if "velocity_limit" in t
        else None,
        ctx.number(f"{where}.t_max", t["t_max"], positive=True) if "t_max" in t else None,
        ctx.number(
            f"{where}.design_frequency_scale", t.get("design_frequency_scale", 1.0), positive=True
        ),
        tuple(ctx.string(f"{where}.solvers", x) for x in t["solvers"]) if "solvers" in t else None,
    )
    try:
        case.noise  # noqa: B018 - validates lengths and values
    except ToknetError as exc:
        raise ctx.fail(where, str(exc)) from None
    return case


def _known_solvers() -> list[str]:
    from .controllers import controller_names

    return controller_names()


def parse_suite(
    data: dict,
    source: str = "<suite>",
    *,
    solvers: list[str] | None = None,
    profile: str | None = None,
) -> Suite:
    """Validate a suite's parsed TOML and expand it into runs.

    Args:
        data: the parsed TOML.
        source: file name for error messages.
        solvers: override the suite's solver list (the CLI's ``--solvers``).
        profile: override the suite's profile (the CLI's ``--profile``).
    """
    ctx = _Ctx(source)
    t = ctx.check_keys("top level", data, _TOP)
    name = ctx.string("name", t.get("name", Path(source).stem))
    description = str(t.get("description", ""))

    # robots: names or tables {name, q0, velocity_limit}
    robots_raw = t.get("robots", ["paper-arm"])
    if not isinstance(robots_raw, list) or not robots_raw:
        raise ctx.fail("robots", "must be a non-empty list of robot names or tables")
    robots: list[tuple[str, tuple[float, ...] | None, float | None, list[str] | None]] = []
    for i, entry in enumerate(robots_raw):
        where = f"robots[{i}]"
        entry = {"name": entry} if isinstance(entry, str) else entry
        e = ctx.check_keys(where, entry, _ROBOT)
        rname = ctx.string(f"{where}.name", e.get("name"))
        if rname not in robot_names():
            raise ctx.fail(
                f"{where}.name", f"unknown robot {rname!r} (known: {', '.join(robot_names())})"
            )
        q0 = ctx.numbers(f"{where}.q0", e["q0"]) if "q0" in e else None
        if q0 is not None and len(q0) != load_robot(rname).nq:
            raise ctx.fail(f"{where}.q0", f"must have {load_robot(rname).nq} entries for {rname}")
        vl = (
            ctx.number(f"{where}.velocity_limit", e["velocity_limit"], positive=True)
            if "velocity_limit" in e
            else None
        )
        only = [ctx.string(f"{where}.paths", p) for p in e["paths"]] if "paths" in e else None
        robots.append((rname, q0, vl, only))

    paths_raw = t.get("paths")
    if not isinstance(paths_raw, list) or not paths_raw:
        raise ctx.fail("paths", "must be a non-empty array of tables ([[paths]])")
    paths = [_parse_path(ctx, f"paths[{i}]", p) for i, p in enumerate(paths_raw)]
    noise_raw = t.get("noise", [{"name": "none"}])
    if not isinstance(noise_raw, list) or not noise_raw:
        raise ctx.fail("noise", "must be a non-empty array of tables ([[noise]])")
    noises = [_parse_noise(ctx, f"noise[{i}]", n) for i, n in enumerate(noise_raw)]
    for kind, items in (("paths", paths), ("noise", noises)):
        names = [x.name for x in items]
        if len(set(names)) != len(names):
            raise ctx.fail(kind, f"names must be unique, got {names}")
    for rname, _, _, only in robots:
        unknown = [p for p in only or () if p not in {x.name for x in paths}]
        if unknown:
            raise ctx.fail("robots", f"{rname}: unknown path {unknown[0]!r}")

    seeds_raw = t.get("seeds", [0])
    if (
        not isinstance(seeds_raw, list)
        or not seeds_raw
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds_raw)
    ):
        raise ctx.fail("seeds", f"must be a non-empty list of integers, got {seeds_raw!r}")

    known = _known_solvers()
    solver_list = solvers if solvers is not None else t.get("solvers", ["exact"])
    if solver_list == "all":
        solver_list = known
    if not isinstance(solver_list, list) or not solver_list:
        raise ctx.fail("solvers", 'must be a non-empty list of solver names or "all"')
    for s in [*solver_list, *(x for n in noises for x in n.solvers or ())]:
        if s not in known:
            raise ctx.fail("solvers", f"unknown solver {s!r}; known solvers: {', '.join(known)}")

    from .profiles import load_profile
    from .solvers import validate_profile

    prof = profile or t.get("profile", "default")
    try:
        validate_profile(load_profile(ctx.string("profile", prof)))
    except ToknetError as exc:
        raise ctx.fail("profile", str(exc)) from None

    common = {
        "epsilon": ctx.number("epsilon", t.get("epsilon", 1e-4), positive=True),
        "control_dt": ctx.number("control_dt", t.get("control_dt", 1e-3), positive=True),
        "k_max": ctx.number("k_max", t.get("k_max", math.inf), positive=True, allow_inf=True),
        "rho": ctx.number("rho", t.get("rho", 0.0), nonneg=True),
        "feedback_gain": ctx.number("feedback_gain", t.get("feedback_gain", 0.0), nonneg=True),
    }
    t_max = ctx.number("t_max", t.get("t_max", 12.0), positive=True)
    q0_jitter = ctx.number("q0_jitter", t.get("q0_jitter", 0.0), nonneg=True)
    policy = t.get("failure_policy", "hold")
    if policy not in ("hold", "stop"):
        raise ctx.fail("failure_policy", f"must be \"hold\" or \"stop\", got {policy!r}")
    orientation = t.get("orientation", False)
    if not isinstance(orientation, bool):
        raise ctx.fail("orientation", f"must be true or false, got {orientation!r}")
    if common["control_dt"] > t_max:
        raise ctx.fail("control_dt", f"must not exceed t_max ({t_max})")

    runs = []
    for rname, q0, vl_robot, only in robots:
        robot = load_robot(rname)
        start_q = robot.q0 if q0 is None else np.asarray(q0)
        for path in paths:
            if only is not None and path.name not in only:
                continue
            for noise in noises:
                vl = noise.velocity_limit if noise.velocity_limit is not None else vl_robot
                _check_feasible(ctx, robot, path, start_q, vl)
                for seed in seeds_raw:
                    for solver in solver_list:
                        if noise.solvers is not None and solver not in noise.solvers:
                            continue
                        runs.append(
                            RunConfig(
                                suite=name,
                                robot=rname,
                                path=path,
                                noise=noise,
                                seed=seed,
                                solver=solver,
                                profile=prof,
                                t_max=noise.t_max if noise.t_max is not None else t_max,
                                orientation=orientation,
                                failure_policy=policy,
                                q0_jitter=q0_jitter,
                                q0=q0,
                                velocity_limit=vl,
                                **common,
                            )
                        )

    snap_raw = ctx.check_keys("snapshots", t.get("snapshots", {}), _SNAP)
    snap_solvers = snap_raw.get("solvers", solver_list)
    for s in snap_solvers:
        if s not in known:
            raise ctx.fail(
                "snapshots.solvers", f"unknown solver {s!r}; known solvers: {', '.join(known)}"
            )
    if solvers is not None:
        snap_solvers = [s for s in snap_solvers if s in solvers] or list(solvers)
    snaps = SnapshotSpec(
        int(
            ctx.number(
                "snapshots.rollout_instances", snap_raw.get("rollout_instances", 0), nonneg=True
            )
        ),
        int(
            ctx.number(
                "snapshots.random_instances", snap_raw.get("random_instances", 0), nonneg=True
            )
        ),
        tuple(snap_solvers),
        ctx.number("snapshots.budget_eps", snap_raw.get("budget_eps", 5e4), positive=True),
    )
    digest = hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return Suite(name, description, source, tuple(runs), snaps, digest)


def _check_feasible(
    ctx: _Ctx, robot: Robot, path: PathSpec, q0: np.ndarray, vl: float | None
) -> None:
    from .rollout import check_reachable

    limits = robot.velocity_limit if vl is None else np.full(robot.nq, vl)
    try:
        check_reachable(robot, path.build(robot.position(q0)), q0, -limits, limits)
    except ToknetError as exc:
        raise ctx.fail(f"path {path.name!r}", str(exc)) from None


def load_suite(
    name_or_path: str | Path, *, solvers: list[str] | None = None, profile: str | None = None
) -> Suite:
    """A bundled suite by name (``paper``, ``quick``, ...) or a TOML file path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if not path.suffix and not path.exists():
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
    return parse_suite(data, str(path), solvers=solvers, profile=profile)
