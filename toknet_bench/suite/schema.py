"""The schema of suite files (docs/design.md §7): strict pydantic models of every table and
key, their types, ranges and defaults, and their JSON Schema (``toknet-bench schema``).

What needs more than the file itself (a URDF's bytes, a robot's joint count, the solver
names, the cross-references, the step caps, reachability) is checked by ``suite.py``. Bad
input gives one line ``file: key: message`` (:func:`validate`).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    WrapValidator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from ..errors import ToknetError
from ..loop.rollout import RolloutSettings
from ..problem.noise import CHANNELS
from ..problem.paths import PATH_KINDS
from ..problem.robots import robot_name_problem, robot_names
from ..results.judge import TaskTolerances

#: A suite name is a file name: it names the default results folder ``reports/<name>``.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*")
#: The keys a top-level ``[sweep]`` table may sweep (each a list of values).
SUITE_SWEEP_KEYS = ("epsilon", "control_dt", "feedback_gain", "velocity_limit")
#: The tasks a run can have: ``position`` (m = 3) and ``pose`` (m = 6, docs/design.md §1).
TASKS = ("position", "pose")
#: Most snapshot instances of one kind per instance set.
MAX_SNAPSHOT_INSTANCES = 10_000


def _fail(message: str) -> PydanticCustomError:
    return PydanticCustomError("suite", message)


class _Msg:
    """Replace the errors of the value itself (not of its entries) by ``text, got <value>``
    (``whole``: the entries' errors too)."""

    def __init__(self, text: str, *, whole: bool = False) -> None:
        self.text, self.whole = text, whole

    def __get_pydantic_core_schema__(self, source: Any, handler: Any) -> Any:
        return WrapValidator(self._wrap).__get_pydantic_core_schema__(source, handler)

    def _wrap(self, value: Any, handler: Any) -> Any:
        try:
            return handler(value)
        except ValidationError as exc:
            if self.whole or any(not _where(e["loc"]) for e in exc.errors()):
                got = "a table" if isinstance(value, dict) else repr(value)
                raise _fail(self.text.replace("{got}", got) if "{got}" in self.text
                            else f"{self.text}, got {got}") from None
            raise


def _distinct(values: Any) -> Any:
    """Each entry once (strings as given; numbers by value)."""
    if isinstance(values, list):
        dup = next((x for i, x in enumerate(values) if x in values[:i]), None)
        if dup is not None:
            raise _fail(f"{dup:g} is listed twice" if isinstance(dup, float)
                        else f"{dup!r} is listed twice")
    return values


def _once(seeds: list[int]) -> list[int]:
    if len(set(seeds)) != len(seeds):
        raise _fail(f"each seed must be listed once, got {seeds!r}")
    return seeds


def _is_nested(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and isinstance(v[0], list)


def _either(one: Any, many: Any, is_many: Any = lambda v: isinstance(v, list)) -> Any:
    """``one`` value or a list ``many``, told apart by ``is_many(input)`` (so that an error
    names the one that was meant)."""
    return Annotated[
        Annotated[many, Tag("<list>")] | Annotated[one, Tag("<one>")],
        Discriminator(lambda v: "<list>" if is_many(v) else "<one>"),
    ]


def _below(pair: list[float]) -> list[float]:
    if not pair[0] < pair[1]:
        raise _fail(f"lower {pair[0]:g} must be below upper {pair[1]:g}")
    return pair


Text = Annotated[str, Field(min_length=1), _Msg("must be a non-empty string")]
Number = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Flag = Annotated[bool, _Msg("must be true or false")]
Numbers = Annotated[list[Number], _Msg("must be a list of numbers")]


def _names(what: str) -> Any:
    return Annotated[list[Text], _Msg(f"must be a list of {what}"), AfterValidator(_distinct)]


def _swept(item: Any) -> Any:
    return Annotated[list[item], Field(min_length=1),
                     _Msg("must be a non-empty list of the swept values"),
                     AfterValidator(_distinct)]


def _choice(what: str, known: tuple[str, ...]) -> Any:
    return Annotated[Literal[known],
                     _Msg(f"unknown {what} {{got}} (known: {', '.join(known)})")]


Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
Pair = Annotated[list[Annotated[float, Field(allow_inf_nan=True)]],
                 Field(min_length=2, max_length=2), _Msg("must be [lower, upper] [rad]"),
                 AfterValidator(_below)]
#: A real-controller limit (docs/design.md §5), suite-wide or per noise case.
AccelerationLimit = Annotated[
    _either(Positive, Annotated[list[Positive], Field(min_length=1)]),
    Field(description="joint acceleration limit [rad/s²], one or one per joint (default: "
                      "none; a noise case's overrides the suite's)"),
]
KRateLimit = Annotated[float, Field(gt=0, description="most |Δk|/dt [1/s] (default inf: none; "
                                                      "a noise case's overrides the suite's)")]
KSmoothing = Annotated[NonNegative, Field(
    description="weight σ of the smoothing term (σ/2)(k − k_prev)² of (5) [-] (default 0: "
                "none; a noise case's overrides the suite's)")]
VelocityLimit = Annotated[
    _either(Positive, list[Positive]),
    Field(description="joint velocity limit [rad/s], one or one per joint"),
]
EffortLimit = Annotated[
    _either(Positive, list[Positive]),
    Field(description="joint torque limits tau_max [N·m] ([N] for a prismatic joint), one or "
                      "one per joint (default: the URDF's <limit effort>; a DH table has none)"),
]
TorqueLimit = Annotated[
    bool, _Msg("must be true or false"),
    Field(description="the motor limit |M (qdot - qdot_prev)/dt + h| <= tau_max [N·m] in each "
                      "step (the robot's effort limits): the QP solvers and exact get its 2n "
                      "rows G w <= h_G, the networks and toppra-track the largest per-joint "
                      "box inside them"),
]
#: How the robot follows the command (docs/design.md §5, "Plants").
PLANTS = ("kinematic", "dynamic")
Plant = Annotated[
    Literal[PLANTS], _Msg(f"unknown plant {{got}} (known: {', '.join(PLANTS)})"),
    Field(description="how the robot follows the command: kinematic (the joints move exactly "
                      "as commanded) | dynamic (the rigid-body model, ABA at 0.1 ms substeps, "
                      "under a velocity servo saturated at the effort limits)"),
]


class _Table(BaseModel):
    """A TOML table: unknown and missing keys are named with the keys it allows."""

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _keys(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            raise _fail(f"must be a table, got {type(data).__name__}")
        allowed = sorted(cls.model_fields)
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            raise _fail(f"unknown key {unknown[0]!r} (allowed: {', '.join(allowed)})")
        for key, f in cls.model_fields.items():
            if f.is_required() and key not in data:
                raise _fail(f"missing key {key!r} ({f.description})" if f.description
                            else f"missing key {key!r}")
        return data


class PathTable(_Table):
    """A ``[[paths]]`` entry."""

    name: Text = Field(description="the path's name (runs.csv `path`)")
    kind: _choice("path kind", PATH_KINDS) = Field(description="the path's shape "
                                                   "(docs/design.md §4)")
    size: Positive | None = Field(None, description="radius (circle) or side (square) [m]")
    duration: Positive = Field(description="nominal duration S of the path [s]")
    plane: Annotated[
        _either(str, list[Numbers]), _Msg('must be like "xy" or two axes')
    ] = Field("xy", description='two axis letters ("xy") or two 3-vectors, orthonormalized '
                                "[-]")
    waypoints: Annotated[
        list[Annotated[Vec3, _Msg("must be an [x, y, z] offset [m]")]],
        _Msg("must be a list of [x, y, z] offsets"),
    ] | None = Field(None, description="a polyline's [x, y, z] offsets from the start [m]")

    @model_validator(mode="after")
    def _needs(self) -> PathTable:
        key = "waypoints" if self.kind == "polyline" else "size"
        if getattr(self, key) is None:
            raise _fail(f"missing key {key!r} ({PathTable.model_fields[key].description})")
        return self


Seed = Annotated[int, Field(ge=0), _Msg("must be an integer >= 0")]
Beta = Annotated[float, Field(ge=0, le=2, allow_inf_nan=False),
                 _Msg("must be in [0, 2] (0 white, 1 pink, 2 brown)")]
Band = Annotated[list[Annotated[float, Field(gt=0, allow_inf_nan=False)]],
                 Field(min_length=2, max_length=2),
                 _Msg("must be [f_lo, f_hi] with 0 < f_lo < f_hi [Hz]"), AfterValidator(_below)]
#: The description of every noise table's ``kind``.
_KIND = ("the noise family: harmonic (the default), constant, ramp, uniform, colored, chirp, "
         "random-walk (docs/design.md §3 \"Noise families\")")
#: What a noise's units are: its channel's (docs/design.md §3).
_UNITS = ("channel units: state [w per s: rad/s² on θ̇, 1/s on k], actuation [rad/s], "
          "measurement [rad]")


class HarmonicSignal(_Table):
    """A harmonic noise φ₀ + Σ Aᵢ sin(2π fᵢ t + ψᵢ) (``kind = "harmonic"``, the default)."""

    model_config = ConfigDict(**_Table.model_config, title="harmonic noise")

    kind: Literal["harmonic"] = Field("harmonic", description=_KIND)
    preset: Text | None = Field(None, description="one of the paper's presets: none, base, "
                                "level1, level2, level3 (the keys below override it)")
    bias: Number | None = Field(None, description=f"constant bias φ₀ [{_UNITS}]")
    amplitudes: Numbers | None = Field(None, description="amplitudes Aᵢ [channel units]")
    frequencies: Numbers | None = Field(None, description="frequencies fᵢ [Hz]")
    phases: Numbers | None = Field(None, description="phases ψᵢ [rad]")


class ConstantSignal(_Table):
    """A constant noise φ₀ (``kind = "constant"``)."""

    model_config = ConfigDict(**_Table.model_config, title="constant noise")

    kind: Literal["constant"] = Field(description=_KIND)
    bias: Number = Field(description=f"the constant φ₀ [{_UNITS}]")


class RampSignal(_Table):
    """A ramp φ₀ + c·t (``kind = "ramp"``)."""

    model_config = ConfigDict(**_Table.model_config, title="ramp noise")

    kind: Literal["ramp"] = Field(description=_KIND)
    bias: Number = Field(0.0, description="φ₀ at t = 0 [channel units]")
    slope: Number = Field(description="slope c [channel units/s]")


class UniformSignal(_Table):
    """Bounded uniform random noise held over a sample period (``kind = "uniform"``)."""

    model_config = ConfigDict(**_Table.model_config, title="uniform noise")

    kind: Literal["uniform"] = Field(description=_KIND)
    bound: NonNegative = Field(description="bound B: φ uniform on [−B, B] [channel units]")
    period: Positive = Field(description="sample period: each value held this long [s]")
    seed: Seed = Field(0, description="seed of the realization")


class ColoredSignal(_Table):
    """Coloured Gaussian noise, PSD ∝ 1/f^β over a band (``kind = "colored"``)."""

    model_config = ConfigDict(**_Table.model_config, title="colored noise")

    kind: Literal["colored"] = Field(description=_KIND)
    rms: NonNegative = Field(description="RMS over the realization's period [channel units]")
    beta: Beta = Field(description="β of PSD ∝ 1/f^β [-] (0 white, 1 pink, 2 brown)")
    band: Band = Field(description="[f_lo, f_hi] [Hz]")
    seed: Seed = Field(0, description="seed of the realization")


class ChirpSignal(_Table):
    """A linear chirp A sin(2π(f₀t + ḟt²/2) + ψ + σ_ψ W(t)) (``kind = "chirp"``)."""

    model_config = ConfigDict(**_Table.model_config, title="chirp noise")

    kind: Literal["chirp"] = Field(description=_KIND)
    amplitude: Number = Field(description="amplitude A [channel units]")
    frequency: NonNegative = Field(description="start frequency f₀ [Hz]")
    rate: Number = Field(0.0, description="frequency rate ḟ [Hz/s]")
    phase: Number = Field(0.0, description="phase ψ at t = 0 [rad]")
    phase_walk: NonNegative = Field(0.0, description="random-walk phase σ_ψ [rad/√s] (0: none)")
    seed: Seed = Field(0, description="seed of the phase walk")


class RandomWalkSignal(_Table):
    """A random-walk bias σ W(t), W(0) = 0 (``kind = "random-walk"``)."""

    model_config = ConfigDict(**_Table.model_config, title="random-walk noise")

    kind: Literal["random-walk"] = Field(description=_KIND)
    sigma: NonNegative = Field(description="σ [channel units/√s]")
    seed: Seed = Field(0, description="seed of the realization")


#: The noise families by kind (their tables; a sum is a case's ``terms``).
SIGNALS: dict[str, type[_Table]] = {
    "harmonic": HarmonicSignal, "constant": ConstantSignal, "ramp": RampSignal,
    "uniform": UniformSignal, "colored": ColoredSignal, "chirp": ChirpSignal,
    "random-walk": RandomWalkSignal,
}
NOISE_KINDS = tuple(SIGNALS)


class _UnknownKind(BaseModel):
    """What an entry of an unknown ``kind`` is checked as: its ``kind``, which fails."""

    model_config = ConfigDict(strict=True, extra="ignore", frozen=True)
    kind: _choice("noise kind", NOISE_KINDS)


def _kind_of(v: Any) -> str:
    """The union tag of a noise table: ``<kind>`` (``<harmonic>`` without a kind)."""
    kind = v.get("kind", "harmonic") if isinstance(v, dict) else "harmonic"
    return f"<{kind}>" if isinstance(kind, str) and kind in SIGNALS else "<unknown>"


def _by_kind(models: dict[str, Any], tag: Any = _kind_of) -> Any:
    """The tables of ``models`` (by kind) told apart by ``tag`` (an unknown kind fails on
    its ``kind`` key)."""
    return Annotated[
        Union[tuple(Annotated[m, Tag(k if k.startswith("<") else f"<{k}>")]  # noqa: UP007
                    for k, m in models.items())
              + (Annotated[_UnknownKind, Tag("<unknown>")],)],
        Discriminator(tag),
    ]


#: A ``terms`` entry: one family's table.
Term = _by_kind(SIGNALS)


class _CaseKeys(_Table):
    """The keys of a ``[[noise]]`` case that every kind shares (docs/design.md §3)."""

    name: Text = Field(description="the case's name (runs.csv `noise`)")
    channel: _choice("channel", CHANNELS) = Field(
        "state", description="where the noise enters (docs/design.md §3)")
    weights: Numbers | None = Field(None, description="component j gets weights[j]·φ(t) [-] "
                                    "(n + 1 entries for state, n otherwise; default ones)")
    velocity_limit: Positive | None = Field(
        None, description="symmetric joint limit of the case's runs [rad/s] (default: the "
                          "robot entry's, else the robot's)")
    t_max: Positive | None = Field(None, description="allocated time of the case's runs [s] "
                                   "(default: the suite's)")
    design_frequency_scale: Positive = Field(
        1.0, description="the -nt compensators' design frequencies over the noise's [-] "
                         "(1.1: designed 10 % off)")
    solvers: _names("solver names") | None = Field(
        None, description="only these of the suite's solvers run the case (default: all)")
    scale: _swept(Positive) | None = Field(
        None, description="sweep: multipliers of the noise's size (amplitudes and bias; a "
                          "family's slope, bound, RMS or sigma) [-]")
    frequency_scale: _swept(Positive) | None = Field(
        None, description="sweep: multipliers of the frequencies [-] (the -nt compensators "
                          "keep nominal × design_frequency_scale)")
    acceleration_limit: AccelerationLimit | None = None
    k_rate_limit: KRateLimit | None = None
    k_smoothing: KSmoothing | None = None
    plant: Plant | None = None
    torque_limit: TorqueLimit | None = None


class SumCase(_CaseKeys):
    """A noise case that sums ``terms``, each one family's table."""

    model_config = ConfigDict(**_Table.model_config, title="sum of noises case")

    terms: Annotated[list[Term], Field(min_length=1),
                     _Msg("must be a non-empty list of noise tables")] = Field(
        description="the summed noises, e.g. [{ kind = \"ramp\", … }, { kind = \"harmonic\", … }]")


#: A ``[[noise]]`` case of each kind: the shared keys and the family's own.
CASES: dict[str, type[_Table]] = {
    k: type(f"{m.__name__.removesuffix('Signal')}Case", (_CaseKeys, m),
            {"__doc__": f"A ``[[noise]]`` case of kind {k!r}: {m.__doc__}",
             "__module__": __name__,
             "model_config": ConfigDict(**_Table.model_config, title=f"{k} noise case")})
    for k, m in SIGNALS.items()
}


def _case_kind(v: Any) -> str:
    return "<sum>" if isinstance(v, dict) and "terms" in v else _kind_of(v)


NoiseTable = _by_kind({**CASES, "<sum>": SumCase}, _case_kind)


class _RobotTable(_Table):
    q0: Numbers | None = Field(None, description="start configuration, one angle per joint, "
                               "within the position limits [rad] (default: the robot's)")
    velocity_limit: VelocityLimit | None = None
    paths: _names("path names") | None = Field(
        None, description="only these of the suite's paths for this robot (default: all)")
    solvers: _names("solver names") | None = Field(
        None, description="only these of the suite's solvers for this robot (default: all)")
    position_limits: Annotated[
        _either(Pair, list[Pair], _is_nested),
        Field(description="[lower, upper] for every joint or one pair per joint [rad] "
                          "(inf, -inf: unlimited; default: the robot's)"),
    ] | None = None
    tool_offset: Annotated[Vec3, _Msg("must be [x, y, z] [m]")] | None = Field(
        None, description="the end-effector point in the last joint's frame [m] "
                          "(docs/design.md §4)")
    effort_limit: EffortLimit | None = None


class LinkTable(_Table):
    """A DH robot's ``links`` entry: the inertial data of the body joint i moves, in joint i's
    frame (docs/design.md §5, "Dynamics")."""

    model_config = ConfigDict(**_Table.model_config, title="DH link")

    mass: Positive = Field(description="mass [kg]")
    com: Annotated[Vec3, _Msg("must be [x, y, z] [m]")] = Field(
        description="centre of mass [m] in the joint's frame")
    inertia: Annotated[list[Number], Field(min_length=6, max_length=6),
                       _Msg("must be [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] [kg·m²]")] = Field(
        description="inertia about the centre of mass [kg·m²], [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] "
                    "in the joint frame's axes")


def _robot_name(name: str) -> str:
    problem = robot_name_problem(name)
    if problem is not None:
        raise _fail(problem)
    return name


#: A bundled robot's name: one of :func:`robot_names` or ``chain-N`` (N from 3 to 256).
RobotName = Annotated[
    str, _Msg("must be a robot name"), AfterValidator(_robot_name),
    Field(json_schema_extra={"pattern": "^(" + "|".join(robot_names()) + "|chain-[0-9]+)$"}),
]


class NamedRobot(_RobotTable):
    """A bundled robot with the suite's overrides."""

    model_config = ConfigDict(title="bundled robot")

    name: RobotName = Field(
        description="a bundled robot (toknet-bench list robots), or chain-N with N from 3 to "
                    "256")


class UrdfRobot(_RobotTable):
    """A robot of a URDF file (a path relative to the suite file's folder)."""

    model_config = ConfigDict(title="URDF robot")

    urdf: Text = Field(description="the URDF file: absolute, ~, or relative to the suite "
                       "file's folder (its SHA-256 enters run_id)")
    frame: Text = Field(description="the URDF's end-effector frame")
    locked_joints: _names("joint names") = Field((), description="joints fixed at 0")
    name: Text | None = Field(None, description="the robot's name, not a bundled robot's "
                              "(default: the file's stem)")


class DhRobot(_RobotTable):
    """A robot of a modified-DH table."""

    model_config = ConfigDict(title="DH robot")

    dh: Annotated[
        list[Annotated[list[Number], Field(min_length=4, max_length=4),
                       _Msg("must be a row of 4 numbers [alpha, a, d, offset]")]],
        Field(min_length=1, description="modified-DH rows [α_{i−1} rad, a_{i−1} m, d_i m, "
                                        "offset rad] (docs/design.md §4)"),
        _Msg("must be a non-empty list of [alpha, a, d, offset] rows"),
    ]
    name: Text = Field(description="the robot's name, not a bundled robot's")
    velocity_limit: VelocityLimit = Field(description="[rad/s]; a DH table has none")
    links: Annotated[list[LinkTable], Field(min_length=1),
                     _Msg("must be an array of tables ([[robots.links]]), one per joint")
                     ] | None = Field(None, description="one per joint: the bodies' inertial "
                                                        "data (without them: no dynamics)")

    @model_validator(mode="before")
    @classmethod
    def _one_source(cls, data: Any) -> Any:
        if isinstance(data, dict) and "urdf" in data:
            raise _fail("give either 'urdf' or 'dh', not both")
        return data


def _robot_kind(v: Any) -> str:
    if isinstance(v, str):  # its errors read robots[i].name, as a table's
        return "name"
    return next((f"<{k}>" for k in ("dh", "urdf") if isinstance(v, dict) and k in v), "<named>")


RobotEntry = Annotated[
    Annotated[RobotName, Tag("name")]
    | Annotated[NamedRobot, Tag("<named>")]
    | Annotated[UrdfRobot, Tag("<urdf>")]
    | Annotated[DhRobot, Tag("<dh>")],
    Discriminator(_robot_kind),
]


Count = Annotated[int, Field(ge=0, le=MAX_SNAPSHOT_INSTANCES),
                  _Msg(f"must be an integer from 0 to {MAX_SNAPSHOT_INSTANCES}")]


class SnapshotTable(_Table):
    """``[snapshots]``: open-loop instance sets (docs/design.md §5)."""

    rollout_instances: Count = Field(0, description="states of the exact rollout per "
                                     "instance set, at evenly spaced steps")
    random_instances: Count = Field(0, description="random states per instance set")
    solvers: _names("solver names") | None = Field(
        None, description="only these of the suite's solvers (default: all)")
    budget_eps: Positive = Field(5e4, description="a network's settling budget [ε of "
                                 "simulated time]")


class SweepTable(_Table):
    """``[sweep]``: values swept one at a time (docs/design.md §7)."""

    epsilon: _swept(Positive) | None = Field(None, description="swept ε [s]")
    control_dt: _swept(Positive) | None = Field(None, description="swept control periods [s]")
    feedback_gain: _swept(NonNegative) | None = Field(None, description="swept feedback gains "
                                                      "[1/s]")
    velocity_limit: _swept(Positive) | None = Field(None, description="swept velocity limits "
                                                    "[rad/s]")
    solvers: _names("solver names") | None = Field(
        None, description="only these solvers are swept (default: all)")
    noise: _names("noise case names") | None = Field(
        None, description="only these noise cases are swept (default: all)")

    @model_validator(mode="after")
    def _sweeps(self) -> SweepTable:
        if self.model_fields_set and all(getattr(self, k) is None for k in SUITE_SWEEP_KEYS):
            raise _fail(f"sweeps nothing (give one of: {', '.join(SUITE_SWEEP_KEYS)})")
        return self


NonNegativeOrInf = Annotated[float, Field(ge=0)]
_TASK = TaskTolerances()


class BreakdownTable(_Table):
    """``[breakdown]``: thresholds of a run that *holds* (docs/design.md §6; inf: none)."""

    pos_err_max_m: NonNegativeOrInf = Field(
        math.inf, description="a run holds with pos_err_max_m at most this [m] (default inf)")
    vel_violation_max: NonNegativeOrInf = Field(
        math.inf, description="a run holds with vel_violation_max at most this [rad/s] "
                              "(default inf)")


class TaskTable(_Table):
    """``[task]``: the task tolerances on the applied motion (toknet_bench.results.judge)."""

    position: NonNegative | None = Field(
        None, description=f"max position error [m] (default {_TASK.position:g})")
    velocity_excess: NonNegative | None = Field(
        None, description="max excess of an applied joint velocity over its limit [rad/s] "
                          f"(default {_TASK.velocity_excess:g})")
    acceleration_excess: NonNegative | None = Field(
        None, description="max excess of an applied joint acceleration over its limit "
                          f"[rad/s²] (default {_TASK.acceleration_excess:g})")
    orientation: NonNegative | None = Field(
        None, description="max angle between a pose task's end-effector orientation and its "
                          f"start orientation [rad] (default {_TASK.orientation:g})")
    torque_excess: NonNegative | None = Field(
        None, description="max excess of a joint torque over its effort limit [N·m] (default "
                          f"{_TASK.torque_excess:g}; judged where the robot has dynamics and "
                          "effort limits)")


class SuiteFile(_Table):
    """A suite file (``problems/*.toml``; README "Suite files", docs/design.md §7)."""

    model_config = ConfigDict(title="toknet-bench suite")

    name: Annotated[Text, Field(json_schema_extra={"pattern": SAFE_NAME.pattern})] | None = (
        Field(None, description="names the results folder (default: the file's name)"))
    description: Annotated[str, _Msg("must be a string")] = Field(
        "", description="what the suite is for (the report, toknet-bench list suites)")
    robots: Annotated[list[RobotEntry], Field(min_length=1),
                      _Msg("must be a non-empty list of robot names or tables")] = Field(
        ["paper-arm"], description="bundled robot names or robot tables (below)")
    paths: Annotated[list[PathTable], Field(min_length=1),
                     _Msg("must be a non-empty array of tables ([[paths]])")] = Field(
        description="the desired paths ([[paths]] tables)")
    noise: Annotated[list[NoiseTable], Field(min_length=1),
                     _Msg("must be a non-empty array of tables ([[noise]])")] = Field(
        [{"name": "none"}], validate_default=True,
        description="the noise cases ([[noise]] tables)")
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1),
                     _Msg("must be a non-empty list of integers >= 0", whole=True),
                     AfterValidator(_once)] = Field(
        [0], description="one run per seed: the networks' random initial state, q0_jitter")
    solvers: Annotated[
        _either(Literal["all"], Annotated[list[Text], Field(min_length=1)]),
        _Msg('must be a non-empty list of solver names or "all"', whole=True),
        AfterValidator(_distinct),
    ] = Field(["exact"], description='solver names, or "all": every registered solver '
                                     "(toknet-bench list solvers)")
    profile: Text = Field("default", description="a bundled profile or a .toml file")
    epsilon: Positive = Field(1e-4, description="ε of the networks and the state lag [s]")
    control_dt: Positive = Field(1e-3, description="control period [s], at most t_max")
    t_max: Positive = Field(12.0, description="allocated time T_max [s]")
    k_max: Annotated[float, Field(gt=0)] = Field(math.inf, description="most k [-] "
                                                 "(default inf: unbounded)")
    rho: NonNegative = Field(0.0, description="weight ρ of the proximal term (ρ/2)‖w‖² of (5) "
                                              "[-]")
    feedback_gain: NonNegative = Field(0.0, description="position feedback gain K_p of "
                                       "b = K_p (r_d − r) [1/s] (0: none)")
    orientation: Flag = Field(False, description="m = 6: the orientation rows too (angular "
                              "velocity 0); the same as tasks = [\"pose\"]")
    tasks: Annotated[
        list[Annotated[Literal[TASKS], _Msg(f"unknown task {{got}} (known: {', '.join(TASKS)})")]],
        Field(min_length=1), _Msg("must be a non-empty list of tasks"), AfterValidator(_distinct),
    ] | None = Field(None, description='the task of each run, each a run of its own: "position" '
                     '(m = 3, the end effector\'s position) and/or "pose" (m = 6: its position '
                     'and its start orientation, held); default ["position"]')
    snapshots: SnapshotTable = Field(SnapshotTable(), description="open-loop instances "
                                     "([snapshots] table)")
    failure_policy: Annotated[Literal["hold", "stop"], _Msg('must be "hold" or "stop"')] = Field(
        "hold", description="after a failed solve: hold the last valid command, or stop "
                            "(w = 0)")
    q0_jitter: NonNegative = Field(0.0, description="std of a seeded normal perturbation of "
                                   "the start pose, per seed [rad]")
    sweep: SweepTable = Field(SweepTable(), description="values swept one at a time ([sweep] "
                              "table)")
    breakdown: BreakdownTable = Field(BreakdownTable(), description="thresholds of a run that "
                                      "holds ([breakdown] table)")
    task: TaskTable = Field(TaskTable(), description="the task tolerances ([task] table)")
    acceleration_limit: AccelerationLimit | None = None
    position_limits: Flag | None = Field(None, description="keep the robots' position limits "
                                         "by the velocity damper (default false)")
    position_gain: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] | None = Field(
        None, description=f"the damper's gain γ [-] (default {RolloutSettings.position_gain})")
    k_rate_limit: KRateLimit | None = None
    k_smoothing: KSmoothing | None = None
    plant: Plant | None = None
    torque_limit: TorqueLimit | None = None

    @model_validator(mode="after")
    def _one_task_key(self) -> SuiteFile:
        if self.tasks is not None and "orientation" in self.model_fields_set:
            raise _fail("give either 'orientation' or 'tasks', not both")
        return self


def _where(loc: tuple) -> str:
    """``robots[0].q0`` from pydantic's location (the union tags ``<...>`` left out)."""
    parts = [p for p in loc if not (isinstance(p, str) and p.startswith("<"))]
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in parts).lstrip(".")


_TEMPLATES = {
    "float_type": "must be a number",
    "int_type": "must be an integer",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "list_type": "must be a list",
    "finite_number": "must be a finite number",
    "greater_than": "must be > {gt:g}",
    "greater_than_equal": "must be >= {ge:g}",
    "less_than_equal": "must be <= {le:g}",
    "too_short": "must have at least {min_length} entries",
    "too_long": "must have at most {max_length} entries",
}


def _message(error: dict) -> str:
    """One pydantic error as ``key: message``."""
    where = _where(error["loc"]) or "top level"
    if error["type"] == "suite":
        return f"{where}: {error['msg']}"
    ctx = error.get("ctx", {})
    empty = error["type"] == "too_short" and ctx.get("min_length") == 1
    template = "must not be empty" if empty else _TEMPLATES.get(error["type"])
    what = template.format(**ctx) if template else error["msg"]
    return f"{where}: {what}, got {error['input']!r}"


def validate(data: Any, source: str) -> SuiteFile:
    """The suite file ``data`` (parsed TOML) as a :class:`SuiteFile`; raises ToknetError
    ``source: key: message`` naming the first problem."""
    try:
        return SuiteFile.model_validate(data)
    except ValidationError as exc:
        raise ToknetError(f"{source}: {_message(exc.errors()[0])}") from None


def json_schema() -> dict[str, Any]:
    """The JSON Schema of suite files, for editors (taplo / Even Better TOML): TOML has no
    null, so the optional keys' null branches and defaults are left out, and JSON no inf: a
    default holding either (a table's, whose keys state their own) is left out too."""

    def plain(value: Any) -> bool:
        if isinstance(value, dict):
            return all(plain(v) for v in value.values())
        if isinstance(value, list):
            return all(plain(v) for v in value)
        return value is not None and not (isinstance(value, float) and math.isinf(value))

    unknown = {"$ref": f"#/$defs/{_UnknownKind.__name__}"}  # the parser's, not a file's

    def clean(node: Any) -> Any:
        if isinstance(node, list):
            return [clean(x) for x in node if x not in ({"type": "null"}, unknown)]
        if not isinstance(node, dict):
            return node
        out = {k: clean(v) for k, v in node.items() if k != "default" or plain(v)}
        if "anyOf" in out and len(out["anyOf"]) == 1:
            out |= out.pop("anyOf")[0]
        return out

    schema = clean(SuiteFile.model_json_schema())
    schema.get("$defs", {}).pop(_UnknownKind.__name__, None)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}
