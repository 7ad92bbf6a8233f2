"""Robot models: a pinocchio model, its end-effector frame and its joint limits.

Built from a modified-DH table (the paper's 7-joint arm, ``paper-arm``) or from a URDF
(the robots that ``example-robot-data`` ships). Both go through one code path: a
``pinocchio.Model`` whose kinematics give ``position(q)`` [m] and ``jacobian(q)`` [m/rad].
"""

from __future__ import annotations

import importlib.metadata
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ToknetError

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


class Robot:
    """A serial manipulator for kinematic control.

    Attributes:
        name: robot name.
        model: the pinocchio model (``nq == nv``: revolute/prismatic joints only).
        frame: end-effector frame name.
        velocity_limit: symmetric joint velocity limits θ̇⁺ = −θ̇⁻, (n,) [rad/s].
        lower_position, upper_position: joint position limits, (n,) [rad] (±inf when unknown).
        q0: nominal start configuration, (n,) [rad].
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
    ) -> None:
        if model.nq != model.nv:
            raise ToknetError(
                f"robot {name!r}: only joints with nq == nv are supported "
                f"(model has nq={model.nq}, nv={model.nv}; continuous joints?)"
            )
        if not model.existFrame(frame):
            raise ToknetError(f"robot {name!r}: frame {frame!r} not found in the model")
        n = model.nq
        self.name = name
        self.model = model
        self.data = model.createData()
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self.velocity_limit = _limit_vector(f"robot {name!r}: velocity_limit", velocity_limit, n)
        if (self.velocity_limit <= 0).any():
            raise ToknetError(f"robot {name!r}: velocity_limit must be > 0 for every joint")
        lo = np.full(n, -np.inf) if lower_position is None else np.asarray(lower_position, float)
        hi = np.full(n, np.inf) if upper_position is None else np.asarray(upper_position, float)
        self.lower_position, self.upper_position = lo.copy(), hi.copy()
        self.q0 = np.zeros(n) if q0 is None else _limit_vector(f"robot {name!r}: q0", q0, n)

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
        """End-effector position r(q) in the world frame, (3,) [m]."""
        q = self._check_q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id).translation.copy()

    def jacobian(self, q: np.ndarray, orientation: bool = False) -> np.ndarray:
        """World-aligned end-effector Jacobian: (3, n) [m/rad], or (6, n) with angular rows."""
        return self.kinematics(q, orientation)[1]

    def kinematics(
        self, q: np.ndarray, orientation: bool = False, check: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) [m] and Jacobian (3 or 6, n) in one pass (the control loop's call;
        ``check=False`` skips validating ``q``, for callers that guarantee a finite (n,) array)."""
        if check:
            q = self._check_q(q)
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        r = pin.updateFramePlacement(self.model, self.data, self.frame_id).translation.copy()
        return r, (J if orientation else J[:3]).copy()

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A uniform random configuration within the position limits (±π where unbounded)."""
        lo = np.where(np.isfinite(self.lower_position), self.lower_position, -math.pi)
        hi = np.where(np.isfinite(self.upper_position), self.upper_position, math.pi)
        return rng.uniform(np.maximum(lo, -math.pi), np.minimum(hi, math.pi))

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n={self.nq}, frame={self.frame!r})"


def _limit_vector(name: str, value: object, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ToknetError(f"{name} must have length {n}, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ToknetError(f"{name} contains NaN or inf")
    return arr.copy()


def dh_model(dh: Sequence[Sequence[float]]) -> pin.Model:
    """A pinocchio model of revolute-z joints from a modified-DH table.

    Each row is ``(α_{i−1} [rad], a_{i−1} [m], d_i [m], θ offset [rad])``; joint i is placed
    by ``Rx(α)·Tx(a)·Rz(offset)·Tz(d)`` in its parent and rotates about its own z axis.
    """
    rows = np.asarray(dh, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 4 or rows.shape[0] == 0:
        raise ToknetError(f"DH table must have rows (alpha, a, d, offset), got shape {rows.shape}")
    if not np.isfinite(rows).all():
        raise ToknetError("DH table contains NaN or inf")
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
        model.appendBodyToJoint(parent, pin.Inertia.FromSphere(1.0, 0.05), pin.SE3.Identity())
    model.addFrame(pin.Frame("ee", parent, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model


def robot_from_dh(
    name: str,
    dh: Sequence[Sequence[float]],
    velocity_limit: float | Sequence[float],
    q0: Sequence[float] | None = None,
) -> Robot:
    """A robot from a modified-DH table; its end-effector frame is ``ee`` at the last joint."""
    model = dh_model(dh)
    return Robot(
        name,
        model,
        "ee",
        _limit_vector(f"robot {name!r}: velocity_limit", velocity_limit, model.nq),
        q0,
    )


def robot_from_urdf(
    urdf: str | Path,
    frame: str,
    name: str | None = None,
    lock: Sequence[str] = (),
    q0: Sequence[float] | None = None,
    velocity_limit: float | Sequence[float] | None = None,
) -> Robot:
    """A robot from a URDF file: end-effector ``frame`` by name, joints in ``lock`` fixed at 0.

    Velocity and position limits come from the URDF unless ``velocity_limit`` overrides them.
    """
    path = Path(urdf)
    if not path.is_file():
        raise ToknetError(f"URDF file not found: {path}")
    try:
        full = pin.buildModelFromUrdf(str(path))
    except Exception as exc:  # pinocchio raises RuntimeError/ValueError on malformed files
        raise ToknetError(f"cannot parse URDF {path}: {str(exc).splitlines()[0]}") from None
    unknown = [j for j in lock if not full.existJointName(j)]
    if unknown:
        raise ToknetError(f"URDF {path.name}: joints to lock not found: {', '.join(unknown)}")
    if lock:
        ids = [full.getJointId(j) for j in lock]
        model = pin.buildReducedModel(full, ids, pin.neutral(full))
    else:
        model = full
    if not model.existFrame(frame):
        raise ToknetError(f"URDF {path.name}: end-effector frame {frame!r} not found")
    vel = model.velocityLimit if velocity_limit is None else velocity_limit
    return Robot(
        name or path.stem,
        model,
        frame,
        _limit_vector(f"URDF {path.name}: velocity_limit", vel, model.nq),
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


def robot_names() -> list[str]:
    """Names accepted by :func:`load_robot`."""
    return ["paper-arm", *URDF_ROBOTS]


@cache
def _load(name: str) -> Robot:
    if name == "paper-arm":
        return robot_from_dh("paper-arm", PAPER_ARM_DH, 0.3, PAPER_ARM_Q0)
    spec = URDF_ROBOTS.get(name)
    if spec is None:
        raise ToknetError(f"unknown robot {name!r}; known robots: {', '.join(robot_names())}")
    return robot_from_urdf(
        example_robot_data_dir() / spec.urdf, spec.frame, name, spec.lock, spec.q0
    )


def load_robot(name: str) -> Robot:
    """A named robot (``paper-arm``, ``panda``, ``ur3``, ``ur5``, ``ur10``, ``xarm7``, ``z1``).

    Each call returns a fresh object (own pinocchio data), so robots can be used concurrently.
    """
    base = _load(name)
    return Robot(
        base.name,
        base.model,
        base.frame,
        base.velocity_limit,
        base.q0,
        base.lower_position,
        base.upper_position,
    )
