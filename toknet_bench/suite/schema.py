"""The schema of suite files (docs/design.md §7): strict pydantic models of every table and
key, their types, ranges and defaults, and their JSON Schema (``toknet-bench schema``).

What needs more than the file itself (a URDF's bytes, a robot's joint count, the solver
names, the cross-references, the step caps, reachability) is checked by ``suite.py``. Bad
input gives one line ``file: key: message`` (:func:`validate`).
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any, Literal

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
from ..problem.noise import CHANNELS
from ..problem.paths import PATH_KINDS
from ..problem.robots import robot_names

#: A suite name is a file name: it names the default results folder ``reports/<name>``.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*")
#: The keys a top-level ``[sweep]`` table may sweep (each a list of values).
SUITE_SWEEP_KEYS = ("epsilon", "control_dt", "feedback_gain", "velocity_limit")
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
    Field(description="joint acceleration limit [rad/s²], one or one per joint"),
]
KRateLimit = Annotated[float, Field(gt=0, description="most |Δk|/dt [1/s] (inf: none)")]
KSmoothing = Annotated[NonNegative, Field(description="low-pass time constant of k [s]")]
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
                      "step's box (the largest per-joint box inside it; the robot's effort "
                      "limits)"),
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

    name: Text
    kind: _choice("path kind", PATH_KINDS)
    size: Positive | None = Field(None, description="radius or side [m]")
    duration: Positive = Field(description="time of the path [s]")
    plane: Annotated[
        _either(str, list[Numbers]), _Msg('must be like "xy" or two axes')
    ] = "xy"
    waypoints: Annotated[
        list[Annotated[Vec3, _Msg("must be an [x, y, z] offset [m]")]],
        _Msg("must be a list of [x, y, z] offsets"),
    ] | None = Field(None, description="a polyline's [x, y, z] offsets [m]")

    @model_validator(mode="after")
    def _needs(self) -> PathTable:
        key = "waypoints" if self.kind == "polyline" else "size"
        if getattr(self, key) is None:
            raise _fail(f"missing key {key!r} ({PathTable.model_fields[key].description})")
        return self


class NoiseTable(_Table):
    """A ``[[noise]]`` case (docs/design.md §3)."""

    name: Text
    preset: Text | None = None
    channel: _choice("channel", CHANNELS) = "state"
    bias: Number | None = None
    amplitudes: Numbers | None = None
    frequencies: Numbers | None = Field(None, description="[Hz]")
    phases: Numbers | None = Field(None, description="[rad]")
    weights: Numbers | None = None
    velocity_limit: Positive | None = Field(None, description="symmetric joint limit [rad/s]")
    t_max: Positive | None = Field(None, description="allocated time [s]")
    design_frequency_scale: Positive = 1.0
    solvers: _names("solver names") | None = None
    scale: _swept(Positive) | None = None
    frequency_scale: _swept(Positive) | None = None
    acceleration_limit: AccelerationLimit | None = None
    k_rate_limit: KRateLimit | None = None
    k_smoothing: KSmoothing | None = None
    plant: Plant | None = None
    torque_limit: TorqueLimit | None = None


class _RobotTable(_Table):
    q0: Numbers | None = Field(None, description="start configuration [rad]")
    velocity_limit: VelocityLimit | None = None
    paths: _names("path names") | None = None
    position_limits: Annotated[
        _either(Pair, list[Pair], _is_nested),
        Field(description="[lower, upper] or one per joint [rad]"),
    ] | None = None
    tool_offset: Annotated[Vec3, _Msg("must be [x, y, z] [m]")] | None = None
    effort_limit: EffortLimit | None = None


class LinkTable(_Table):
    """A DH robot's ``links`` entry: the inertial data of the body joint i moves, in joint i's
    frame (docs/design.md §5, "Dynamics")."""

    mass: Positive = Field(description="mass [kg]")
    com: Annotated[Vec3, _Msg("must be [x, y, z] [m]")] = Field(
        description="centre of mass [m] in the joint's frame")
    inertia: Annotated[list[Number], Field(min_length=6, max_length=6),
                       _Msg("must be [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] [kg·m²]")] = Field(
        description="inertia about the centre of mass [kg·m²], [Ixx, Iyy, Izz, Ixy, Ixz, Iyz] "
                    "in the joint frame's axes")


class NamedRobot(_RobotTable):
    """A bundled robot with the suite's overrides."""

    name: _choice("robot", tuple(robot_names()))


class UrdfRobot(_RobotTable):
    """A robot of a URDF file (a path relative to the suite file's folder)."""

    urdf: Text
    frame: Text = Field(description="the URDF's end-effector frame")
    locked_joints: _names("joint names") = ()
    name: Text | None = None


class DhRobot(_RobotTable):
    """A robot of a modified-DH table."""

    dh: Annotated[
        list[Annotated[list[Number], Field(min_length=4, max_length=4),
                       _Msg("must be a row of 4 numbers [alpha, a, d, offset]")]],
        Field(min_length=1), _Msg("must be a non-empty list of [alpha, a, d, offset] rows"),
    ]
    name: Text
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
    Annotated[_choice("robot", tuple(robot_names())), Tag("name")]
    | Annotated[NamedRobot, Tag("<named>")]
    | Annotated[UrdfRobot, Tag("<urdf>")]
    | Annotated[DhRobot, Tag("<dh>")],
    Discriminator(_robot_kind),
]


Count = Annotated[int, Field(ge=0, le=MAX_SNAPSHOT_INSTANCES),
                  _Msg(f"must be an integer from 0 to {MAX_SNAPSHOT_INSTANCES}")]


class SnapshotTable(_Table):
    """``[snapshots]``: open-loop instance sets (docs/design.md §5)."""

    rollout_instances: Count = 0
    random_instances: Count = 0
    solvers: _names("solver names") | None = None
    budget_eps: Positive = 5e4


class SweepTable(_Table):
    """``[sweep]``: values swept one at a time (docs/design.md §7)."""

    epsilon: _swept(Positive) | None = Field(None, description="[s]")
    control_dt: _swept(Positive) | None = Field(None, description="[s]")
    feedback_gain: _swept(NonNegative) | None = Field(None, description="[1/s]")
    velocity_limit: _swept(Positive) | None = Field(None, description="[rad/s]")
    solvers: _names("solver names") | None = None
    noise: _names("noise case names") | None = None

    @model_validator(mode="after")
    def _sweeps(self) -> SweepTable:
        if self.model_fields_set and all(getattr(self, k) is None for k in SUITE_SWEEP_KEYS):
            raise _fail(f"sweeps nothing (give one of: {', '.join(SUITE_SWEEP_KEYS)})")
        return self


NonNegativeOrInf = Annotated[float, Field(ge=0)]


class BreakdownTable(_Table):
    """``[breakdown]``: thresholds of a run that *holds* (docs/design.md §6; inf: none)."""

    pos_err_max_m: NonNegativeOrInf = Field(math.inf, description="[m]")
    vel_violation_max: NonNegativeOrInf = Field(math.inf, description="[rad/s]")


class TaskTable(_Table):
    """``[task]``: the task tolerances on the applied motion (toknet_bench.results.judge)."""

    position: NonNegative | None = Field(None, description="max position error [m]")
    velocity_excess: NonNegative | None = Field(None, description="[rad/s]")
    acceleration_excess: NonNegative | None = Field(None, description="[rad/s²]")
    torque_excess: NonNegative | None = Field(
        None, description="max joint torque over the effort limit [N·m] (default 0; judged "
                          "where the robot has dynamics and effort limits)")


class SuiteFile(_Table):
    """A suite file (``problems/*.toml``; README "Suite files", docs/design.md §7)."""

    model_config = ConfigDict(title="toknet-bench suite")

    name: Annotated[Text, Field(json_schema_extra={"pattern": SAFE_NAME.pattern})] | None = (
        Field(None, description="names the results folder (default: the file's name)"))
    description: Annotated[str, _Msg("must be a string")] = ""
    robots: Annotated[list[RobotEntry], Field(min_length=1),
                      _Msg("must be a non-empty list of robot names or tables")] = ["paper-arm"]
    paths: Annotated[list[PathTable], Field(min_length=1),
                     _Msg("must be a non-empty array of tables ([[paths]])")]
    noise: Annotated[list[NoiseTable], Field(min_length=1),
                     _Msg("must be a non-empty array of tables ([[noise]])")] = Field(
        [{"name": "none"}], validate_default=True)
    seeds: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=1),
                     _Msg("must be a non-empty list of integers >= 0", whole=True),
                     AfterValidator(_once)] = [0]
    solvers: Annotated[
        _either(Literal["all"], Annotated[list[Text], Field(min_length=1)]),
        _Msg('must be a non-empty list of solver names or "all"', whole=True),
        AfterValidator(_distinct),
    ] = ["exact"]
    profile: Text = Field("default", description="a bundled profile or a .toml file")
    epsilon: Positive = Field(1e-4, description="ε of the networks and the state lag [s]")
    control_dt: Positive = Field(1e-3, description="control period [s]")
    t_max: Positive = Field(12.0, description="allocated time [s]")
    k_max: Annotated[float, Field(gt=0)] = Field(math.inf, description="most k [-]")
    rho: NonNegative = 0.0
    feedback_gain: NonNegative = Field(0.0, description="[1/s]")
    orientation: Flag = False
    snapshots: SnapshotTable = SnapshotTable()
    failure_policy: Annotated[Literal["hold", "stop"], _Msg('must be "hold" or "stop"')] = "hold"
    q0_jitter: NonNegative = Field(0.0, description="std of the start perturbation [rad]")
    sweep: SweepTable = SweepTable()
    breakdown: BreakdownTable = BreakdownTable()
    task: TaskTable = TaskTable()
    acceleration_limit: AccelerationLimit | None = None
    position_limits: Flag | None = None
    position_gain: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] | None = None
    k_rate_limit: KRateLimit | None = None
    k_smoothing: KSmoothing | None = None
    plant: Plant | None = None
    torque_limit: TorqueLimit | None = None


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
    null, so the optional keys' null branches and defaults are left out, and JSON no inf."""

    def clean(node: Any) -> Any:
        if isinstance(node, list):
            return [clean(x) for x in node if x != {"type": "null"}]
        if not isinstance(node, dict):
            return node
        out = {k: clean(v) for k, v in node.items() if k != "default"
               or (v is not None and not (isinstance(v, float) and math.isinf(v)))}
        if "anyOf" in out and len(out["anyOf"]) == 1:
            out |= out.pop("anyOf")[0]
        return out

    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **clean(SuiteFile.model_json_schema())}
