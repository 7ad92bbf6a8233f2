"""Robot models: a pinocchio model, its end-effector frame and its joint limits.

Built from a modified-DH table (the paper's 7-joint arm, ``paper-arm``, or any table) or from
a URDF (the robots that ``example-robot-data`` ships, or any file). Both go through one code
path: a ``pinocchio.Model`` whose kinematics give ``position(q)`` [m] and ``jacobian(q)``
[m/rad]. A URDF's links also give the rigid-body dynamics (masses, centres of mass, inertias)
and its joints' effort limits (:mod:`.dynamics`); a DH table has none unless its links are
given (``links``). Meshes (``package://`` URIs included) are never opened. Continuous
joints become revolute joints without position limits (one angle [rad] each, as for every
other joint); joints with more than one degree of freedom are an error.

Position limits: every robot has ``lower_position``/``upper_position`` [rad]: a URDF's own,
or ±inf (unlimited) for a DH table unless given (the paper gives none for its arm).

The paper arm as its table reads: d₇ = 0 and a₅ = a₆ = 0 (rows 6 and 7), so the end-effector
point ``ee`` lies on the axes of joints 6 and 7. Their position-Jacobian columns are exactly
zero at every configuration (checked in ``tests/test_robots.py``): for a position task the arm
is a 5-joint positioner. A flange, :meth:`Robot.with_tool_offset`, moves the end-effector off
those axes: an offset with a component along z₇ (the last frame's z) makes column 6 non-zero;
joint 7 also moves the point only when the offset has an x₇ or y₇ component (a point on
z₇ is on joint 7's axis).
"""

from __future__ import annotations

import importlib.metadata
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..errors import ToknetError
from .chains import (
    CHAIN_MAX,
    CHAIN_MIN,
    MOBILE_BASE_VELOCITY_LIMIT,
    chain_dh,
    chain_q0,
    chain_size,
    chain_tool,
    chain_velocity_limit,
    mobile_base,
)
from .serial import SerialChain, serial_chain, serial_kinematics

#: The paper's Table 1 (modified DH): (α_{i−1} [rad], a_{i−1} [m], d_i [m], θ offset [rad]).
PAPER_ARM_DH: tuple[tuple[float, float, float, float], ...] = (
    (0.0, 0.0, 0.082, 0.0),
    (math.pi / 2, 0.040, 0.0, 0.0),
    (0.0, -0.260, 0.0, math.pi / 2),
    (math.pi / 2, 0.0765, 0.206, 0.0),
    (math.pi / 2, 0.0, 0.0, 0.0),
    (math.pi / 2, 0.0, 0.138, 0.0),
    (math.pi / 2, 0.0, 0.0, 0.0),
)


class RobotError(ToknetError):
    """A bad robot definition; ``key`` names the input it comes from (a suite's robot-table
    key: ``urdf``, ``frame``, ``locked_joints``, ``dh``, ``velocity_limit``, ``q0``,
    ``position_limits``, ``tool_offset``, ``links``, ``effort_limit``, ``plant``,
    ``torque_limit``)."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(message)
        self.key = key


class Robot:
    """A serial manipulator for kinematic control.

    Attributes:
        name: robot name.
        model: the pinocchio model (``nq == nv``: one-dof joints, revolute [rad] or prismatic
            [m]; units below are for revolute joints).
        frame: end-effector frame name.
        velocity_limit: symmetric joint velocity limits θ̇⁺ = −θ̇⁻, (n,) [rad/s].
        lower_position, upper_position: joint position limits, (n,) [rad] (±inf: unlimited;
            a URDF's own limits, none for a DH table unless given).
        q0: nominal start configuration, (n,) [rad].
        effort_limit: joint torque limits τ_max, (n,) [N·m] (force [N] for a prismatic
            joint; inf: none). A URDF's ``<limit effort>`` (0 or missing: none); none for a
            DH table unless given.
    """

    def __init__(
        self,
        name: str,
        model: pin.Model,
        frame: str,
        velocity_limit: Sequence[float] | np.ndarray,
        q0: Sequence[float] | np.ndarray | None = None,
        lower_position: Sequence[float] | np.ndarray | None = None,
        upper_position: Sequence[float] | np.ndarray | None = None,
        effort_limit: Sequence[float] | np.ndarray | None = None,
    ) -> None:
        for i in range(1, model.njoints):
            j = model.joints[i]
            if j.nq != 1 or j.nv != 1:
                raise RobotError(
                    "urdf",
                    f"robot {name!r}: joint {model.names[i]!r} ({j.shortname()}) has nq={j.nq}, "
                    f"nv={j.nv}; only one-dof joints (revolute, continuous, prismatic) are "
                    "supported",
                )
        if not model.existFrame(frame):
            raise RobotError("frame", f"robot {name!r}: frame {frame!r} not found in the model")
        n = model.nq
        self.name = name
        self.model = model
        self._data: pin.Data | None = None  # :attr:`data`, made on first use
        self._kinematics: dict[bool, Callable] = {}  # kinematics_function's, per orientation
        self._serial: SerialChain | None | bool = False  # :attr:`serial` (False: not made yet)
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.velocity_limit = _vector("velocity_limit", name, velocity_limit, n)
        if (self.velocity_limit <= 0).any():
            raise RobotError(
                "velocity_limit", f"robot {name!r}: velocity_limit must be > 0 for every joint"
            )
        lo = -np.inf if lower_position is None else lower_position
        hi = np.inf if upper_position is None else upper_position
        lo = _vector("position_limits", name, lo, n, allow_inf=True)
        hi = _vector("position_limits", name, hi, n, allow_inf=True)
        bad = np.flatnonzero(~(lo < hi))
        if bad.size:
            i = int(bad[0])
            raise RobotError(
                "position_limits",
                f"robot {name!r}: joint {i + 1}: lower position limit {lo[i]:g} is not below "
                f"the upper {hi[i]:g}",
            )
        self.lower_position, self.upper_position = lo, hi
        self.q0 = np.zeros(n) if q0 is None else _vector("q0", name, q0, n)
        self.effort_limit = _effort(name, model, effort_limit)

    def __getstate__(self) -> dict:
        """Pickled without :meth:`kinematics_function`'s functions and the pinocchio data
        (both rebuilt on use)."""
        return {**self.__dict__, "_kinematics": {}, "_data": None, "_serial": False}

    @property
    def data(self) -> pin.Data:
        """The robot's own pinocchio data, made on first use: its size grows as n³ (663 MB,
        1.3 s to make for 224 joints), so a robot that never calls pinocchio has none."""
        if self._data is None:
            self._data = self.model.createData()
        return self._data

    @property
    def nq(self) -> int:
        """Number of joints n."""
        return self.model.nq

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise ToknetError(f"q must have shape ({self.nq},), got {q.shape}")
        if not np.isfinite(q).all():
            raise ToknetError("q contains NaN or inf")
        return q

    def position(self, q: np.ndarray) -> np.ndarray:
        """End-effector position r(q) in the world frame, (3,) [m] (:meth:`kinematics`'s)."""
        q = self._check_q(q)
        if self.serial is not None:  # the compiled kinematics, as the loop's
            return self.kinematics_function(False)(q)[0]
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).translation.copy()

    def rotation(self, q: np.ndarray) -> np.ndarray:
        """End-effector orientation R(q) in the world frame, (3, 3)."""
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).rotation.copy()

    def orientation_errors(self, qs: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        """The angle [rad] between the end effector's orientation at each row of ``qs``
        (k, n) and at ``q_ref``: ‖log₃(R(q) R(q_ref)ᵀ)‖ (NaN for a row that is not finite)."""
        R_ref = self.rotation(q_ref)
        out = np.full(len(qs), np.nan)
        for i, q in enumerate(np.asarray(qs, dtype=float)):
            if np.isfinite(q).all():
                out[i] = np.linalg.norm(pin.log3(self.rotation(q) @ R_ref.T))
        return out

    def jacobian(self, q: np.ndarray, orientation: bool = False) -> np.ndarray:
        """World-aligned end-effector Jacobian: (3, n) [m/rad], or (6, n) with angular rows."""
        return self.kinematics(q, orientation)[1]

    def kinematics(
        self, q: np.ndarray, orientation: bool = False, check: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and Jacobian (3 or 6, n) in one pass (``check=False`` skips
        validating ``q``, for callers that guarantee a finite (n,) array). Both are new
        C-contiguous arrays each call (J: pinocchio's new 6-row array, or a view of its first 3
        rows). The control loop calls :meth:`kinematics_function`'s function, the same code."""
        if check:
            q = self._check_q(q)
        return self.kinematics_function(orientation)(q)

    def kinematics_function(
        self, orientation: bool = False
    ) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """:meth:`kinematics` without the check, as a function of θ [rad] alone (kept per
        ``orientation``): the compiled :class:`~toknet_bench.problem.serial.SerialChain`'s
        where the model has one (:attr:`serial`), else pinocchio's, its arguments bound once."""
        fn = self._kinematics.get(orientation)
        if fn is None:
            rows, chain = 6 if orientation else 3, self.serial
            if chain is not None:
                spec, compiled = chain.spec, serial_kinematics

                def fn(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                    r, J = compiled(spec, q)
                    return r, J if orientation else J[:3]
            else:
                model, data, fid = self.model, self.data, self.frame_id
                jacobian, placement = pin.computeFrameJacobian, pin.updateFramePlacement
                frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

                def fn(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                    J = jacobian(model, data, q, fid, frame)[:rows]
                    r = placement(model, data, fid).translation.copy()
                    return r, J if J.flags.c_contiguous else J.copy()

            self._kinematics[orientation] = fn
        return fn

    @property
    def serial(self) -> SerialChain | None:
        """The model's compiled kinematics (:func:`~toknet_bench.problem.serial.serial_chain`;
        None when a joint of the end effector's chain is of another kind), made on first use."""
        if self._serial is False:
            self._serial = serial_chain(self.model, self.frame_id)
        return self._serial

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform random configuration within the position limits (±π where unbounded)."""
        lo = np.where(np.isfinite(self.lower_position), self.lower_position, -math.pi)
        hi = np.where(np.isfinite(self.upper_position), self.upper_position, math.pi)
        return rng.uniform(np.maximum(lo, -math.pi), np.minimum(hi, math.pi))

    def replace(self, **changes: object) -> Robot:
        """A copy with its own pinocchio data and any of ``name``, ``velocity_limit``, ``q0``,
        ``lower_position``, ``upper_position``, ``effort_limit`` replaced (the model is
        shared)."""
        fields: dict[str, object] = {
            "name": self.name,
            "velocity_limit": self.velocity_limit,
            "q0": self.q0,
            "lower_position": self.lower_position,
            "upper_position": self.upper_position,
            "effort_limit": self.effort_limit,
        }
        unknown = set(changes) - set(fields)
        if unknown:
            raise TypeError(f"Robot.replace: unknown fields {sorted(unknown)}")
        fields.update(changes)
        return Robot(model=self.model, frame=self.frame, **fields)  # type: ignore[arg-type]

    def with_tool_offset(self, offset: Sequence[float] | np.ndarray) -> Robot:
        """A copy whose end-effector is the point ``offset`` [m] in the end-effector frame
        (a flange or tool), as a new frame ``<frame>_tool`` of a copied model."""
        p = _vector("tool_offset", self.name, offset, 3)
        model = pin.Model(self.model)
        f = model.frames[self.frame_id]
        name = f"{self.frame}_tool"
        while model.existFrame(name):
            name += "_"
        placement = f.placement * pin.SE3(np.eye(3), p)
        model.addFrame(
            pin.Frame(name, f.parentJoint, self.frame_id, placement, pin.FrameType.OP_FRAME)
        )
        return Robot(
            self.name,
            model,
            name,
            self.velocity_limit,
            self.q0,
            self.lower_position,
            self.upper_position,
            self.effort_limit,
        )

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.nq}, frame={self.frame!r})"


def _vector(key: str, robot: str, value: object, n: int, allow_inf: bool = False) -> np.ndarray:
    """``value`` (a scalar for every joint, or n numbers) as an (n,) array; ``key`` names it."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotError(key, f"robot {robot!r}: {key} must be numbers, got {value!r}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise RobotError(
            key, f"robot {robot!r}: {key} must have {n} entries, got shape {arr.shape}"
        )
    if np.isnan(arr).any() or (not allow_inf and np.isinf(arr).any()):
        raise RobotError(key, f"robot {robot!r}: {key} contains NaN or inf")
    return arr.copy()


#: Joint effort limits at or above this [N·m] mean none (pinocchio's default is DBL_MAX).
_NO_EFFORT = 1e300


def _effort(robot: str, model: pin.Model, value: object) -> np.ndarray:
    """The effort limits (n,) [N·m]: ``value`` (a scalar or n numbers, each > 0; inf: none),
    else the model's own (0, missing or pinocchio's DBL_MAX default: none, inf)."""
    n = model.nq
    if value is None:
        lim = np.asarray(model.effortLimit, dtype=float).copy()
        return np.where((lim > 0) & (lim < _NO_EFFORT), lim, np.inf)
    lim = _vector("effort_limit", robot, value, n, allow_inf=True)
    if (lim <= 0).any():
        raise RobotError("effort_limit",
                         f"robot {robot!r}: effort_limit must be > 0 for every joint")
    return lim


#: A link's inertial data: (mass [kg], centre of mass (3,) [m] in the joint's frame, inertia
#: about the centre of mass (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg·m²] in that frame's axes).
LinkInertia = tuple[float, Sequence[float], Sequence[float]]


def link_inertia(robot: str, i: int, link: LinkInertia) -> pin.Inertia:
    """The pinocchio inertia of link ``i`` (0-based) of a DH table from ``link``; raises
    :class:`RobotError` (key ``links``) naming what is wrong (mass ≤ 0, an inertia that is
    not positive semi-definite or breaks the triangle inequality)."""
    where = f"robot {robot!r}: links[{i}]"
    try:
        mass, com, inertia = link
        mass = float(mass)
        com = np.asarray(com, dtype=float).reshape(3)
        ixx, iyy, izz, ixy, ixz, iyz = np.asarray(inertia, dtype=float).reshape(6)
    except (TypeError, ValueError):
        raise RobotError("links", f"{where} must be (mass, [x, y, z], [Ixx, Iyy, Izz, Ixy, "
                                  "Ixz, Iyz])") from None
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if not (math.isfinite(mass) and mass > 0 and np.isfinite(com).all()
            and np.isfinite(I).all()):
        raise RobotError("links", f"{where}: mass must be > 0 and every entry finite")
    eig = np.linalg.eigvalsh(I)
    tol = 1e-12 * max(1.0, float(np.abs(eig).max()))
    if eig[0] < -tol or eig[2] > eig[0] + eig[1] + tol:
        raise RobotError("links", f"{where}: the inertia about the centre of mass is not "
                         f"physical (principal moments {eig[0]:g}, {eig[1]:g}, {eig[2]:g} "
                         "kg·m²: each must be >= 0 and at most the sum of the other two)")
    return pin.Inertia(mass, com, I)


def dh_model(dh: Sequence[Sequence[float]], links: Sequence[LinkInertia] | None = None,
             name: str = "dh") -> pin.Model:
    """A pinocchio model of revolute-z joints from a modified-DH table.

    Each row is ``(α_{i−1} [rad], a_{i−1} [m], d_i [m], θ offset [rad])``; joint i is placed
    by ``Rx(α)·Tx(a)·Rz(offset)·Tz(d)`` in its parent and rotates about its own z axis. The
    frame ``ee`` is the last joint's frame. ``links``: one :data:`LinkInertia` per joint, the
    body it moves (in joint i's frame); without them the bodies have no inertia (no
    dynamics: :func:`~toknet_bench.problem.dynamics.dynamics_missing`). ``name``: the robot's,
    for the messages.
    """
    try:
        rows = np.asarray(dh, dtype=float)
    except (TypeError, ValueError):
        raise RobotError("dh", "DH table must be rows of 4 numbers (alpha, a, d, offset)") from None
    if rows.ndim != 2 or rows.shape[1] != 4 or rows.shape[0] == 0:
        raise RobotError(
            "dh", f"DH table must have rows (alpha, a, d, offset), got shape {rows.shape}"
        )
    if not np.isfinite(rows).all():
        raise RobotError("dh", "DH table contains NaN or inf")
    if links is not None and len(links) != rows.shape[0]:
        raise RobotError("links", f"robot {name!r}: links must have one entry per joint "
                                  f"({rows.shape[0]}), got {len(links)}")
    model = pin.Model()
    parent = 0
    for i, (alpha, a, d, offset) in enumerate(rows, start=1):
        placement = (
            pin.SE3(pin.utils.rotate("x", alpha), np.zeros(3))
            * pin.SE3(np.eye(3), np.array([a, 0.0, 0.0]))
            * pin.SE3(pin.utils.rotate("z", offset), np.zeros(3))
            * pin.SE3(np.eye(3), np.array([0.0, 0.0, d]))
        )
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i}")
        body = pin.Inertia.Zero() if links is None else link_inertia(name, i - 1, links[i - 1])
        model.appendBodyToJoint(parent, body, pin.SE3.Identity())
    model.addFrame(pin.Frame("ee", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model


def robot_from_dh(
    name: str,
    dh: Sequence[Sequence[float]],
    velocity_limit: float | Sequence[float],
    q0: Sequence[float] | None = None,
    tool_offset: Sequence[float] | None = None,
    lower_position: Sequence[float] | None = None,
    upper_position: Sequence[float] | None = None,
    links: Sequence[LinkInertia] | None = None,
    effort_limit: float | Sequence[float] | None = None,
) -> Robot:
    """A robot from a modified-DH table (:func:`dh_model`); its end-effector is the last
    joint's origin ``ee``, or the point ``tool_offset`` [m] in that frame
    (:meth:`Robot.with_tool_offset`). Position limits [rad]: none (±inf) unless given; link
    inertias (``links``) and effort limits [N·m]: none unless given."""
    robot = Robot(name, dh_model(dh, links, name), "ee", velocity_limit, q0, lower_position,
                  upper_position, effort_limit)
    return robot if tool_offset is None else robot.with_tool_offset(tool_offset)


def _kinematic_urdf(path: Path) -> tuple[pin.Model, list[str]]:
    """The URDF's kinematic model, with its continuous joints made revolute joints without
    position limits; and the names of those joints. Meshes are not read."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise RobotError("urdf", f"cannot parse URDF {path}: {exc}") from None
    continuous = []
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            continuous.append(joint.get("name", ""))
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", "0")  # placeholders: pinocchio's limits are set to ±inf below
            limit.set("upper", "0")
            limit.set("effort", limit.get("effort", "0"))
            limit.set("velocity", limit.get("velocity", "0"))
    try:
        model = pin.buildModelFromXML(ET.tostring(root, encoding="unicode"))
    except Exception as exc:  # pinocchio raises RuntimeError/ValueError on malformed files
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotError("urdf", f"cannot parse URDF {path}: {first}") from None
    lo, hi = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    for name in continuous:
        if model.existJointName(name):
            k = model.joints[model.getJointId(name)].idx_q
            lo[k], hi[k] = -np.inf, np.inf
    model.lowerPositionLimit, model.upperPositionLimit = lo, hi
    return model, continuous


def robot_from_urdf(
    urdf: str | Path,
    frame: str,
    name: str | None = None,
    lock: Sequence[str] = (),
    q0: Sequence[float] | None = None,
    velocity_limit: float | Sequence[float] | None = None,
) -> Robot:
    """A robot from a URDF file: end-effector ``frame`` by name, joints in ``lock`` fixed at 0.

    Velocity [rad/s] and position [rad] limits come from the URDF (continuous joints: no
    position limits); ``velocity_limit`` overrides the velocity limits, and is needed when a
    joint's ``<limit velocity>`` is missing or 0. Effort limits [N·m] and the links' inertias
    come from the URDF too (the locked joints' links merged into their parents').
    """
    path = Path(urdf)
    if not path.is_file():
        raise RobotError("urdf", f"URDF file not found: {path}")
    full, _ = _kinematic_urdf(path)
    unknown = [j for j in lock if not full.existJointName(j)]
    if unknown:
        joints = ", ".join(full.names[1:])
        raise RobotError(
            "locked_joints",
            f"URDF {path.name}: joints to lock not found: {', '.join(unknown)} (joints: {joints})",
        )
    if lock:
        ids = [full.getJointId(j) for j in lock]
        model = pin.buildReducedModel(full, ids, pin.neutral(full))
    else:
        model = full
    if not model.existFrame(frame):
        links = ", ".join(f.name for f in model.frames if f.type == pin.FrameType.BODY)
        raise RobotError(
            "frame", f"URDF {path.name}: end-effector frame {frame!r} not found (links: {links})"
        )
    if velocity_limit is None:
        joints = [(model.names[i], model.joints[i]) for i in range(1, model.njoints)]
        vmax = model.velocityLimit
        missing = [n for n, j in joints if not (vmax[j.idx_v : j.idx_v + j.nv] > 0).all()]
        if missing:
            raise RobotError(
                "velocity_limit",
                f"URDF {path.name}: joint {missing[0]!r} has no velocity limit "
                "(<limit velocity=...>); give velocity_limit [rad/s]",
            )
    vel = model.velocityLimit if velocity_limit is None else velocity_limit
    return Robot(
        name or path.stem,
        model,
        frame,
        vel,
        q0,
        model.lowerPositionLimit,
        model.upperPositionLimit,
    )


@cache
def example_robot_data_dir() -> Path:
    """The ``robots`` folder that the installed ``example-robot-data`` distribution ships."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise ToknetError("package example-robot-data is not installed") from None
    marker = "robots/panda_description/urdf/panda.urdf"
    for f in dist.files or ():
        if str(f).endswith(marker):
            return Path(dist.locate_file(f)).parents[2]
    raise ToknetError("example-robot-data is installed but ships no robots/ folder")


@dataclass(frozen=True)
class _UrdfSpec:
    urdf: str
    frame: str
    lock: tuple[str, ...]
    q0: tuple[float, ...]


#: Named URDF robots of example-robot-data: path under robots/, end-effector frame, joints
#: locked (grippers), nominal start pose [rad] away from singularities and joint limits.
URDF_ROBOTS: dict[str, _UrdfSpec] = {
    "panda": _UrdfSpec(
        "panda_description/urdf/panda.urdf",
        "panda_hand_tcp",
        ("panda_finger_joint1", "panda_finger_joint2"),
        (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    ),
    "ur3": _UrdfSpec(
        "ur_description/urdf/ur3_robot.urdf", "tool0", (), (0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
    ),
    "ur5": _UrdfSpec(
        "ur_description/urdf/ur5_robot.urdf", "tool0", (), (0.0, -1.571, 1.571, -1.571, -1.571, 0.0)
    ),
    "ur10": _UrdfSpec(
        "ur_description/urdf/ur10_robot.urdf",
        "tool0",
        (),
        (0.0, -1.571, 1.571, -1.571, -1.571, 0.0),
    ),
    "xarm7": _UrdfSpec(
        "xarm_description/urdf/xarm7.urdf", "link_eef", (), (0.0, -0.3, 0.0, 0.8, 0.0, 1.1, 0.0)
    ),
    "z1": _UrdfSpec(
        "z1_description/urdf/z1.urdf", "link06", ("jointGripper",), (0.0, 1.2, -1.2, 0.0, 0.0, 0.0)
    ),
}

#: The paper's arm: limits ±0.3 rad/s (Sec. 3.1), nominal pose chosen away from singularities.
PAPER_ARM_Q0: tuple[float, ...] = (0.0, -1.6, 1.4, -0.2, -1.9, -0.4, 0.0)


#: The generated robots (:mod:`.chains`) besides the chain family ``chain-N``.
GENERATED_ROBOTS = ("mobile-panda",)


def robot_names() -> list[str]:
    """The names :func:`load_robot` accepts, apart from the chain family ``chain-N``
    (N from 3 to 256, :func:`robot_name_problem`)."""
    return ["paper-arm", *URDF_ROBOTS, *GENERATED_ROBOTS]


def robot_name_problem(name: str) -> str | None:
    """None when :func:`load_robot` knows ``name`` (a bundled name or ``chain-N`` with N
    from 3 to 256), else what is wrong with it, in one line."""
    try:
        if name in robot_names() or chain_size(name) is not None:
            return None
    except ValueError as exc:
        return str(exc)
    return (f"unknown robot {name!r}; known robots: {', '.join(robot_names())}, "
            f"chain-N (N from {CHAIN_MIN} to {CHAIN_MAX})")


def _chain(name: str, n: int) -> Robot:
    """``chain-n`` (:mod:`.chains`): its DH table, tool point, limits and start pose."""
    return robot_from_dh(name, chain_dh(n), chain_velocity_limit(n), chain_q0(n),
                         chain_tool(n))


def _mobile_panda() -> Robot:
    """The Panda on the planar base (:func:`.chains.mobile_base`): the base's velocity limits
    and unlimited position, then the Panda's own; start: the base at the origin, the Panda at
    its nominal pose."""
    arm = _load("panda")
    model = mobile_base(arm.model)
    inf = np.full(3, np.inf)
    return Robot("mobile-panda", model, arm.frame,
                 np.concatenate([MOBILE_BASE_VELOCITY_LIMIT, arm.velocity_limit]),
                 np.concatenate([np.zeros(3), arm.q0]),
                 np.concatenate([-inf, arm.lower_position]),
                 np.concatenate([inf, arm.upper_position]))


@cache
def _load(name: str) -> Robot:
    problem = robot_name_problem(name)
    if problem is not None:
        raise ToknetError(problem)
    if name == "paper-arm":
        return robot_from_dh("paper-arm", PAPER_ARM_DH, 0.3, PAPER_ARM_Q0)
    if name == "mobile-panda":
        return _mobile_panda()
    n = chain_size(name)
    if n is not None:
        return _chain(name, n)
    spec = URDF_ROBOTS[name]
    return robot_from_urdf(
        example_robot_data_dir() / spec.urdf, spec.frame, name, spec.lock, spec.q0
    )


def load_robot(name: str) -> Robot:
    """A named robot: ``paper-arm``, ``panda``, ``ur3``, ``ur5``, ``ur10``, ``xarm7``, ``z1``,
    ``mobile-panda`` or ``chain-N`` (N from 3 to 256; :mod:`.chains`).

    Each call returns a fresh object (own pinocchio data), so robots can be used concurrently.
    """
    return _load(name).replace()
