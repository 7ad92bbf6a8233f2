"""The runs of a suite (docs/design.md §7): what one run is made of — its robot entry
(:class:`RobotSpec`), path (:class:`PathSpec`), noise case (:class:`NoiseCase`), the run
itself (:class:`RunConfig`, whose ``run_id`` hashes its whole configuration) — and the
suite's snapshot, sweep and breakdown tables. :mod:`.suite` builds them from a file.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field
from functools import cache
from typing import Any

import numpy as np

from ..loop.rollout import RolloutSettings
from ..problem.noise import HarmonicNoise, NoiseSignal, NoiseSpec
from ..problem.paths import Path as DesiredPath
from ..problem.paths import make_path
from ..problem.robots import Robot, load_robot, robot_from_dh, robot_from_urdf
from ..solvers import run_settings
from ..solvers.profiles import Profile
from .schema import (
    SUITE_SWEEP_KEYS,
)

#: The real-controller limits a noise case may set for its runs (docs/design.md §5).
_CASE_LIMITS = ("acceleration_limit", "k_rate_limit", "k_smoothing", "plant", "torque_limit")
#: The suite-wide real-controller limits and the plant (RolloutSettings names).
_LIMITS = ("acceleration_limit", "position_limits", "position_gain", "k_rate_limit",
           "k_smoothing", "plant", "torque_limit")
#: Every sweep axis, by its runs.csv column (docs/design.md §6): a noise case's ``scale`` is
#: ``noise_scale``, its ``frequency_scale`` keeps its name; the ``[sweep]`` keys theirs.
SWEEP_AXES = ("noise_scale", "frequency_scale", *SUITE_SWEEP_KEYS)



@dataclass(frozen=True)
class RobotSpec:
    """A robot of the suite: a bundled robot, a URDF file or a DH table, and the suite's
    overrides (docs/reference.md, "robots entry").

    Attributes:
        name: robot name (a bundled robot's, ``toknet-bench list robots``, when
            ``source == "named"``).
        q0: start configuration [rad] (None: the robot's nominal pose; zeros for a URDF or
            DH robot).
        velocity_limit: joint velocity limit [rad/s], one for all joints or one per joint
            (None: the robot's own).
        paths: names of the suite's paths this robot runs (None: all).
        solvers: names of the suite's solvers this robot runs (None: all).
        source: ``named`` | ``urdf`` | ``dh``.
        urdf: absolute path of the URDF file (``source == "urdf"``).
        urdf_sha256: SHA-256 of the URDF file's bytes (what ``run_id`` hashes, not the path).
        frame: end-effector frame of the URDF.
        locked_joints: URDF joints fixed at 0.
        dh: the modified-DH table, rows (α [rad], a [m], d [m], offset [rad]).
        tool_offset: end-effector offset [m] in the end-effector frame (None: none).
        position_limits: (lower, upper) [rad] per joint, replacing the robot's (None: the
            URDF's; unlimited for a DH table).
        effort_limit: joint torque limits [N·m], one or one per joint, replacing the robot's
            (None: the URDF's; none for a DH table).
        links: a DH table's link inertias, one (mass [kg], com [m], (Ixx, Iyy, Izz, Ixy, Ixz,
            Iyz) [kg·m²]) per joint (None: no dynamics).
    """

    name: str
    q0: tuple[float, ...] | None = None
    velocity_limit: float | tuple[float, ...] | None = None
    paths: tuple[str, ...] | None = None
    source: str = "named"
    solvers: tuple[str, ...] | None = None
    urdf: str | None = None
    urdf_sha256: str | None = None
    frame: str | None = None
    locked_joints: tuple[str, ...] = ()
    dh: tuple[tuple[float, ...], ...] | None = None
    tool_offset: tuple[float, ...] | None = None
    position_limits: tuple[tuple[float, float], ...] | None = None
    effort_limit: float | tuple[float, ...] | None = None
    links: tuple[tuple[float, tuple[float, ...], tuple[float, ...]], ...] | None = None

    def load(self) -> Robot:
        """The robot (built once per process and spec; each call a copy with its own data)."""
        return _build_robot(self).replace()

    @property
    def model_key(self) -> tuple:
        """What defines the robot's model and limits (entries of one name must agree on it)."""
        return (self.source, self.urdf_sha256, self.frame, self.locked_joints, self.dh,
                self.tool_offset, self.position_limits, self.effort_limit, self.links)

    def canonical(self) -> dict[str, Any]:
        """The keys this robot adds to its runs' canonical configuration: none for a bundled
        robot without a tool offset or position limits (so those run ids stay as they were)."""
        extra = {
            "source": self.source if self.source != "named" else None,
            "urdf_sha256": self.urdf_sha256,
            "frame": self.frame,
            "locked_joints": list(self.locked_joints) or None,
            "dh": self.dh,
            "tool_offset": self.tool_offset,
            "position_limits": self.position_limits,
            "effort_limit": self.effort_limit,
            "links": self.links,
        }
        extra = {k: v for k, v in extra.items() if v is not None}
        return {"robot_model": extra} if extra else {}


@cache
def _build_robot(spec: RobotSpec) -> Robot:
    if spec.source == "urdf":
        assert spec.urdf is not None and spec.frame is not None
        robot = robot_from_urdf(
            spec.urdf, spec.frame, spec.name, spec.locked_joints, None, spec.velocity_limit
        )
    elif spec.source == "dh":
        assert spec.dh is not None and spec.velocity_limit is not None
        robot = robot_from_dh(spec.name, spec.dh, spec.velocity_limit, links=spec.links)
    else:
        robot = load_robot(spec.name)
    if spec.position_limits is not None:
        lo, hi = zip(*spec.position_limits, strict=True)
        robot = robot.replace(lower_position=lo, upper_position=hi)
    if spec.q0 is not None:
        robot = robot.replace(q0=spec.q0)
    if spec.effort_limit is not None:
        robot = robot.replace(effort_limit=spec.effort_limit)
    if spec.tool_offset is not None:
        robot = robot.with_tool_offset(spec.tool_offset)
    return robot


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
    """A noise case: the noise, its channel, and the limits that go with it in the paper.

    Attributes:
        name: label of the case.
        channel: ``state`` | ``actuation`` | ``measurement`` (docs/design.md §3).
        noise: the noise, any family (units of its channel).
        velocity_limit: symmetric joint limit [rad/s] of this case (None: the robot's).
        t_max: allocated time [s] of this case (None: the suite's).
        design_frequency_scale: the -nt compensators' design frequencies ÷ the nominal ones.
        solvers: only these of the suite's solvers run this case (None: all).
        scale: this run's multiplier of the amplitudes (1: nominal; :attr:`applied`).
        frequency_scale: this run's multiplier of the noise frequencies; the -nt compensators
            stay designed for the nominal ones (× design_frequency_scale).
        scales, frequency_scales: the swept values of ``scale`` and ``frequency_scale`` (the
            suite file's ``scale = [...]``, ``frequency_scale = [...]``; empty: not swept).
        setting_overrides: the case's own ``acceleration_limit``/``k_rate_limit``/``k_smoothing``/
            ``plant``/``torque_limit``
            (RolloutSettings names), overriding the suite's (docs/design.md §5).
    """

    name: str
    channel: str = "state"
    noise: NoiseSignal = field(default_factory=HarmonicNoise)
    velocity_limit: float | None = None
    t_max: float | None = None
    design_frequency_scale: float = 1.0
    solvers: tuple[str, ...] | None = None
    scale: float = 1.0
    frequency_scale: float = 1.0
    scales: tuple[float, ...] = ()
    frequency_scales: tuple[float, ...] = ()
    setting_overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def applied(self) -> NoiseSignal:
        """The noise this run applies: its amplitudes × ``scale``
        (:meth:`~toknet_bench.problem.noise.NoiseSignal.scaled`: bias and amplitudes, a
        ramp's slope, a uniform's bound, an RMS, σ), its frequencies × ``frequency_scale``
        (phases, seeds and weights as given)."""
        n, a, f = self.noise, self.scale, self.frequency_scale
        if a == 1.0 and f == 1.0:
            return n
        return n.scaled(a).frequency_scaled(f)

    @property
    def spec(self) -> NoiseSpec:
        return NoiseSpec(self.applied, self.channel, self.name)

    @property
    def design_frequencies(self) -> tuple[float, ...] | None:
        """The -nt compensators' design frequencies [Hz]: the nominal ones (whatever the
        run's ``frequency_scale``) × ``design_frequency_scale``; a harmonic case's every listed
        frequency, another family's ``design_frequencies`` (a chirp's start frequency)."""
        n = self.noise
        nominal = n.frequencies if isinstance(n, HarmonicNoise) else n.design_frequencies
        freqs = tuple(f * self.design_frequency_scale for f in nominal)
        return freqs or None

    def canonical(self) -> dict[str, Any]:
        """The case as the flat dict its runs' ``run_id`` hashes (field order irrelevant): a
        harmonic noise's keys flat, as in every earlier version (their ids stay), another
        family's under ``signal``."""
        n = self.noise
        return {
            "name": self.name,
            "channel": self.channel,
            **(n.canonical() if isinstance(n, HarmonicNoise) else {"signal": n.canonical()}),
            "velocity_limit": self.velocity_limit,
            "t_max": self.t_max,
            "design_frequency_scale": self.design_frequency_scale,
            "solvers": self.solvers,
            # only when swept away from nominal: the ids of unswept runs stay as they were
            **({"noise_scale": self.scale} if self.scale != 1.0 else {}),
            **({"frequency_scale": self.frequency_scale} if self.frequency_scale != 1.0 else {}),
        }


_DEFAULT_SETTINGS = RolloutSettings()


def _limit_keys(st: RolloutSettings) -> dict[str, Any]:
    """The real-controller limits of ``st`` that differ from the defaults (only those enter
    ``run_id``, so the ids of suites without them are unchanged)."""
    out = {}
    for key in _LIMITS:
        v = getattr(st, key)
        if v != getattr(_DEFAULT_SETTINGS, key):
            out[key] = v
    return out


@dataclass(frozen=True)
class RunConfig:
    """One closed-loop run: references to the suite's objects, a seed and a solver.

    Attributes:
        suite: the suite's name.
        robot, path, noise: the suite's robot, path and noise case.
        seed: seeds the controller's initial state and the start jitter.
        solver: solver name.
        settings: the suite's rollout settings with the noise case's ``t_max`` applied.
        profile: the solver settings profile.
        failure_policy: ``hold`` | ``stop`` (QP solvers' failed steps).
        q0_jitter: std [rad] of the seeded start perturbation.
        velocity_sweep: the swept symmetric joint limit [rad/s] (None: not swept).
        sweep_axis: the one axis of :data:`SWEEP_AXES` this run moves away from the nominal
            point ("" : the nominal point; docs/design.md §7).
    """

    suite: str
    robot: RobotSpec
    path: PathSpec
    noise: NoiseCase
    seed: int
    solver: str
    settings: RolloutSettings
    profile: Profile
    failure_policy: str = "hold"
    q0_jitter: float = 0.0
    velocity_sweep: float | None = None
    sweep_axis: str = ""

    @property
    def velocity_limit(self) -> float | tuple[float, ...] | None:
        """The run's symmetric joint limit [rad/s]: the swept one, else the noise case's, else
        the robot spec's (None: the robot's own per-joint limits)."""
        if self.velocity_sweep is not None:
            return self.velocity_sweep
        nv = self.noise.velocity_limit
        return nv if nv is not None else self.robot.velocity_limit

    def canonical(self) -> dict[str, Any]:
        """The configuration ``run_id`` hashes (the flat layout of every earlier version, so
        that ids of unchanged suites stay the same)."""
        st = self.settings
        return {
            "suite": self.suite,
            "robot": self.robot.name,
            "path": asdict(self.path),
            "noise": self.noise.canonical(),
            "seed": self.seed,
            "solver": self.solver,
            "profile": self.profile.name,
            # the settings the solver's adapter gets (not only the profile's name): editing
            # one moves the ids of that solver's runs only (docs/design.md §7)
            "solver_settings": run_settings(self.solver, self.profile),
            "epsilon": st.epsilon,
            "control_dt": st.control_dt,
            "t_max": st.t_max,
            "k_max": st.k_max,
            "rho": st.rho,
            "feedback_gain": st.feedback_gain,
            "orientation": st.orientation,
            "q0": self.robot.q0,
            "velocity_limit": self.velocity_limit,
            "failure_policy": self.failure_policy,
            "q0_jitter": self.q0_jitter,
            **self.robot.canonical(),
            **_limit_keys(st),
        }

    @property
    def run_id(self) -> str:
        """12 hex digits of the SHA-256 of the canonical JSON of the configuration."""
        blob = json.dumps(self.canonical(), sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]

    @property
    def keys(self) -> dict[str, Any]:
        """The run's configuration columns of ``runs.csv``: its keys and its swept values
        (docs/design.md §6, §7)."""
        return {
            "run_id": self.run_id,
            "suite": self.suite,
            "robot": self.robot.name,
            "path": self.path.name,
            "noise": self.noise.name,
            "channel": self.noise.channel,
            "seed": self.seed,
            "solver": self.solver,
            "profile": self.profile.name,
            "sweep_axis": self.sweep_axis,
            "noise_scale": self.noise.scale,
            "frequency_scale": self.noise.frequency_scale,
            "epsilon": self.settings.epsilon,
            "control_dt": self.settings.control_dt,
            "feedback_gain": self.settings.feedback_gain,
            "plant": self.settings.plant,
            "torque_limit": self.settings.torque_limit,
        }

    def velocity_limits(self, robot: Robot) -> np.ndarray:
        """The symmetric joint velocity limits of this run [rad/s], per joint."""
        v = robot.velocity_limit if self.velocity_limit is None else self.velocity_limit
        return np.broadcast_to(np.asarray(v, dtype=float), (robot.nq,)).copy()

    def start_pose(self, robot: Robot) -> np.ndarray:
        """The start configuration [rad]: the robot's (or the suite's) nominal pose, perturbed
        by a normal jitter of std ``q0_jitter`` seeded by the run's seed, within the position
        limits. Whether the path can start from it is checked when the run starts."""
        q0 = self.robot.q0
        q = robot.q0.copy() if q0 is None else np.asarray(q0, dtype=float)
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

    @property
    def enabled(self) -> bool:
        """True when the suite has snapshot tasks."""
        return bool(self.solvers and (self.rollout_instances or self.random_instances))


@dataclass(frozen=True)
class SweepSpec:
    """The top-level ``[sweep]``: values of :data:`SUITE_SWEEP_KEYS`, swept one at a time.

    Attributes:
        axes: (key, values) in file order (epsilon [s], control_dt [s], feedback_gain [1/s],
            velocity_limit [rad/s]).
        solvers: only these of the suite's solvers are swept (None: all).
        noise: only these noise cases are swept (None: all).
    """

    axes: tuple[tuple[str, tuple[float, ...]], ...] = ()
    solvers: tuple[str, ...] | None = None
    noise: tuple[str, ...] | None = None

    def applies(self, noise: str, solver: str) -> bool:
        """True when the runs of noise case ``noise`` and ``solver`` are swept."""
        return (self.solvers is None or solver in self.solvers) and (
            self.noise is None or noise in self.noise
        )


@dataclass(frozen=True)
class BreakdownSpec:
    """``[breakdown]``: a run *holds* when it is valid with both metrics at most these
    (docs/design.md §6; inf: no threshold)."""

    pos_err_max_m: float = math.inf
    vel_violation_max: float = math.inf
