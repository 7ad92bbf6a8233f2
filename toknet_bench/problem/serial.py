"""Compiled kinematics of a serial chain of one-dof joints (docs/design.md §4, "Compiled
kinematics"): the end-effector position r(θ) [m] and its world-aligned Jacobian J (6, n)
[m/rad; rad/rad] in one compiled pass, from the pinocchio model's own joint placements.

The chain is the end-effector frame's supporting joints (``model.supports``), each a revolute
or prismatic joint about an axis of its own frame (pinocchio's ``JointModelR{X,Y,Z}``,
``P{X,Y,Z}``, ``RevoluteUnaligned``, ``PrismaticUnaligned``; every DH table, the URDF arms and
the mobile base). Joint i's frame is ``oMᵢ = oMᵢ₋₁ · placementᵢ · motionᵢ(θ)``, the frame's
``oM_f = oM_k · placement_f``; a revolute joint's column is ``[zᵢ × (r − oᵢ); zᵢ]``, a
prismatic one's ``[zᵢ; 0]`` (zᵢ its world axis, oᵢ its origin), the joints off the chain
give zero columns: what pinocchio's ``computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)`` gives,
to rounding (tests/test_serial.py: 1e-12 on random states, J against finite differences). A
model with any other joint has no :class:`SerialChain` (:func:`serial_chain` gives None) and
keeps pinocchio's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

#: pinocchio's one-dof joints about an axis of their own frame: (prismatic, axis or None =
#: the joint model's ``axis``).
_JOINTS: dict[str, tuple[bool, tuple[float, float, float] | None]] = {
    "JointModelRX": (False, (1.0, 0.0, 0.0)),
    "JointModelRY": (False, (0.0, 1.0, 0.0)),
    "JointModelRZ": (False, (0.0, 0.0, 1.0)),
    "JointModelPX": (True, (1.0, 0.0, 0.0)),
    "JointModelPY": (True, (0.0, 1.0, 0.0)),
    "JointModelPZ": (True, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (False, None),
    "JointModelPrismaticUnaligned": (True, None),
}


#: A :attr:`SerialChain.spec` row: its placement's rotation (9, row-major) and translation
#: (3), then the joint's unit axis in its own frame (3), 1.0 for a prismatic joint, its index
#: in θ.
SPEC_WIDTH = 17


@dataclass(frozen=True)
class SerialChain:
    """A chain's data for :func:`serial_into`: ``spec`` (k + 1, :data:`SPEC_WIDTH`), one row
    per chain joint (its placement in its parent's frame, axis, kind and column of J), then
    the end-effector frame's placement in its joint's frame (the rest of that row unused);
    ``n`` the model's number of joints (J's columns)."""

    spec: np.ndarray
    n: int

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(r, J)`` at θ = ``q`` (n,) [rad]: new arrays, r (3,) [m], J (6, n)."""
        return serial_kinematics(self.spec, q)


def _row(m: pin.SE3, axis=(0.0, 0.0, 0.0), prismatic: bool = False, column: int = -1) -> list:
    """A :attr:`SerialChain.spec` row."""
    return [*np.asarray(m.rotation, float).ravel(), *np.asarray(m.translation, float),
            *axis, float(prismatic), float(column)]


def serial_chain(model: pin.Model, frame_id: int) -> SerialChain | None:
    """The :class:`SerialChain` of frame ``frame_id``'s supporting joints in ``model``; None
    when one of them is not a one-dof joint of :data:`_JOINTS` (pinocchio then computes)."""
    frame = model.frames[frame_id]
    rows = []
    for j in list(model.supports[frame.parentJoint])[1:]:
        joint = model.joints[j]
        spec = _JOINTS.get(joint.shortname())
        if spec is None or joint.nq != 1:
            return None
        axis = spec[1]
        if axis is None:
            axis = np.asarray(joint.extract().axis, float)
            axis = tuple(axis / np.linalg.norm(axis))
        rows.append(_row(model.jointPlacements[j], axis, spec[0], joint.idx_q))
    rows.append(_row(frame.placement))
    return SerialChain(np.ascontiguousarray(rows, dtype=float), model.nq)


@numba.njit(cache=True, inline="always")
def serial_into(spec, q, r, J):  # pragma: no cover - compiled
    """Write r(θ) (3,) [m] into ``r`` and the world-aligned J into ``J`` (6, n; its columns
    off the chain zeroed) for θ = ``q`` (:attr:`SerialChain.spec`; module docstring). A
    joint's world origin waits in its column's rows 0-2 until r is known."""
    k = spec.shape[0] - 1
    for c in range(J.shape[1]):
        for a in range(6):
            J[a, c] = 0.0
    R = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    p = (0.0, 0.0, 0.0)
    for i in range(k):
        T = spec[i]
        R, p = _place(R, p, T)
        u0, u1, u2, x = T[12], T[13], T[14], q[int(T[16])]
        z0 = R[0] * u0 + R[1] * u1 + R[2] * u2  # the axis in the world (a rotation about it
        z1 = R[3] * u0 + R[4] * u1 + R[5] * u2  # leaves it where it is)
        z2 = R[6] * u0 + R[7] * u1 + R[8] * u2
        c = int(T[16])
        if T[15] != 0.0:  # prismatic: the origin moves along the axis; column [z; 0]
            p = (p[0] + z0 * x, p[1] + z1 * x, p[2] + z2 * x)
            J[0, c], J[1, c], J[2, c] = z0, z1, z2
            continue
        co, si = math.cos(x), math.sin(x)  # Rodrigues: cos x I + sin x [u]× + (1 − cos x) uuᵀ
        t = 1.0 - co
        M = (co + t * u0 * u0, t * u0 * u1 - si * u2, t * u0 * u2 + si * u1,
             t * u1 * u0 + si * u2, co + t * u1 * u1, t * u1 * u2 - si * u0,
             t * u2 * u0 - si * u1, t * u2 * u1 + si * u0, co + t * u2 * u2)
        R = _mul(R, M)
        J[0, c], J[1, c], J[2, c] = p[0], p[1], p[2]
        J[3, c], J[4, c], J[5, c] = z0, z1, z2
    R, p = _place(R, p, spec[k])
    r[0], r[1], r[2] = p[0], p[1], p[2]
    for i in range(k):
        c = int(spec[i, 16])
        if spec[i, 15] == 0.0:  # revolute: [z × (r − o); z]
            z0, z1, z2 = J[3, c], J[4, c], J[5, c]
            d0, d1, d2 = p[0] - J[0, c], p[1] - J[1, c], p[2] - J[2, c]
            J[0, c] = z1 * d2 - z2 * d1
            J[1, c] = z2 * d0 - z0 * d2
            J[2, c] = z0 * d1 - z1 * d0


@numba.njit(cache=True, inline="always")
def _mul(A, B):  # pragma: no cover - compiled
    """The 3 × 3 product of two row-major 9-tuples."""
    return (A[0] * B[0] + A[1] * B[3] + A[2] * B[6], A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
            A[0] * B[2] + A[1] * B[5] + A[2] * B[8], A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
            A[3] * B[1] + A[4] * B[4] + A[5] * B[7], A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
            A[6] * B[0] + A[7] * B[3] + A[8] * B[6], A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
            A[6] * B[2] + A[7] * B[5] + A[8] * B[8])


@numba.njit(cache=True, inline="always")
def _place(R, p, T):  # pragma: no cover - compiled
    """``(R, p) · T`` for a placement row ``T`` (:data:`SPEC_WIDTH`): (R·R_T, p + R·p_T)."""
    q = (p[0] + R[0] * T[9] + R[1] * T[10] + R[2] * T[11],
         p[1] + R[3] * T[9] + R[4] * T[10] + R[5] * T[11],
         p[2] + R[6] * T[9] + R[7] * T[10] + R[8] * T[11])
    return _mul(R, (T[0], T[1], T[2], T[3], T[4], T[5], T[6], T[7], T[8])), q


@numba.njit(cache=True)
def serial_kinematics(spec, q):  # pragma: no cover - compiled
    """``(r, J)``: new arrays (3,) [m] and (6, n) of :func:`serial_into` at θ = ``q``."""
    r = np.empty(3)
    J = np.empty((6, q.shape[0]))
    serial_into(spec, q, r, J)
    return r, J
