"""A robot's rigid-body dynamics (docs/design.md §5, "Dynamics"): pinocchio's inverse dynamics
τ = RNEA(q, q̇, q̈), mass matrix M(q) (CRBA) and nonlinear effects h(q, q̇) = C(q, q̇)q̇ + g(q)
(gravity included), the effort limits and what a run needs of them.

The torque of a run's applied motion (:func:`joint_torques`) is pinocchio's RNEA. The dynamic
plant (:mod:`toknet_bench.loop.plant`) integrates many substeps per control period; pinocchio's
Python calls (~3-5 µs each) would cost it more than the control step itself, so it runs
compiled kernels of the same two algorithms, :func:`rnea_kernel` (Featherstone's recursive
Newton-Euler) and :func:`aba_kernel` (the articulated-body algorithm), on the model's
:class:`Chain`, in pinocchio's conventions (body frames, motion and force vectors linear part
first). tests/test_dynamics.py holds them to pinocchio's ``rnea`` and ``aba`` on every bundled
robot, and both to a hand-derived two-link arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import pinocchio as pin

from .robots import Robot, RobotError


def dynamics_missing(robot: Robot) -> str:
    """Why ``robot`` has no rigid-body dynamics ('' when it has): every joint must move a
    body with inertia, i.e. M(q0) positive definite (a DH table without ``links`` has
    none)."""
    model = robot.model
    if not any(inertia.mass > 0 for inertia in model.inertias):
        return f"{robot.name} has no inertial data (a DH table without links)"
    M = mass_matrix(robot, robot.q0)
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        return (f"{robot.name}'s mass matrix is not positive definite at its start pose (a joint "
                "moves no inertia)")
    return ""


def effort_missing(robot: Robot) -> str:
    """Why ``robot``'s torque cannot be judged against effort limits ('' when every joint has
    one)."""
    none = np.flatnonzero(~np.isfinite(robot.effort_limit))
    if not none.size:
        return ""
    joints = ", ".join(str(int(j) + 1) for j in none)
    return f"{robot.name} has no effort limit on joint(s) {joints}"


def mass_matrix(robot: Robot, q: np.ndarray) -> np.ndarray:
    """M(q), (n, n) [kg·m²], symmetric (pinocchio's CRBA fills the upper triangle)."""
    M = pin.crba(robot.model, robot.data, np.asarray(q, dtype=float))
    return np.triu(M) + np.triu(M, 1).T


def bias_torque(robot: Robot, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h(q, q̇) = C(q, q̇)q̇ + g(q), (n,) [N·m] (pinocchio's ``nonLinearEffects``)."""
    return pin.nonLinearEffects(robot.model, robot.data, np.asarray(q, float),
                                np.asarray(v, float)).copy()


def gravity_torque(robot: Robot, q: np.ndarray) -> np.ndarray:
    """g(q), (n,) [N·m]: the torque that holds ``q`` [rad] at rest."""
    return pin.computeGeneralizedGravity(robot.model, robot.data,
                                         np.asarray(q, float)).copy()


def inverse_dynamics(robot: Robot, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """τ = RNEA(q, q̇, q̈) = M(q)q̈ + h(q, q̇), (n,) [N·m] (pinocchio's)."""
    return pin.rnea(robot.model, robot.data, np.asarray(q, float), np.asarray(v, float),
                    np.asarray(a, float)).copy()


def joint_torques(robot: Robot, theta: np.ndarray, dt: float) -> np.ndarray:
    """The torque of an applied joint motion, (K, n) [N·m]: ``theta`` (K+1, n) [rad] holds the
    states at the K period starts and after the last period, ``dt`` [s] the period. As the
    ``accel_*`` columns take the motion: the period's velocity is its mean Δθ/dt, from rest
    (the velocity before the first period is 0), and its acceleration the change of that
    velocity over dt. Step i's torque is the one that makes that change at the period's start,

        τ_i = RNEA(θ_i, W_{i−1}, (W_i − W_{i−1})/dt) = M(θ_i)(W_i − W_{i−1})/dt + h(θ_i, W_{i−1}),

    W_i = (θ_{i+1} − θ_i)/dt, gravity included: the same linear map of W_i as the torque limit
    of the step (:mod:`toknet_bench.loop.limits`), so that a step that kept that limit keeps
    its τ_i within τ_max exactly."""
    theta = np.asarray(theta, dtype=float)
    K, n = theta.shape[0] - 1, theta.shape[1]
    W = np.diff(theta, axis=0) / dt
    prev = np.vstack([np.zeros((1, n)), W[:-1]])
    acc = (W - prev) / dt
    model, data, rnea = robot.model, robot.data, pin.rnea
    out = np.empty((K, n))
    for i in range(K):
        out[i] = rnea(model, data, theta[i], prev[i], acc[i])
    return out


def torque_figures(tau: np.ndarray, limit: np.ndarray) -> tuple[float, float]:
    """(``torque_ratio_max``, ``torque_excess_max`` [N·m]) of torques ``tau`` (K, n) [N·m]
    against ``limit`` (n,) [N·m]: max over steps and joints of |τ_j|/τ_max,j and of
    (|τ_j| − τ_max,j)⁺, over the joints with a finite limit (NaN: none has, or no step)."""
    finite = np.isfinite(limit)
    if not finite.any() or not len(tau):
        return math.nan, math.nan
    mag, lim = np.abs(tau[:, finite]), limit[finite]
    return float(np.max(mag / lim)), float(np.max(np.maximum(mag - lim, 0.0)))


def torque_box(robot: Robot, q: np.ndarray, v_prev: np.ndarray,
               dt: float) -> tuple[np.ndarray, np.ndarray]:
    """A per-joint box (centre, half-widths) [rad/s] of commands θ̇ inside the step's motor
    limit |M(q)(θ̇ − θ̇_prev)/dt + h(q, θ̇_prev)| ≤ τ_max (linearized at q [rad], θ̇_prev =
    ``v_prev`` [rad/s], period ``dt`` [s]; the effort limits τ_max [N·m]).

    Its shape is s_j = τ_max,j / M_jj (what joint j could do alone). It is centred at θ̇_prev
    (continuing the motion, which needs τ = h): half-widths r = α·dt·s with the largest scale
    that keeps every row, α = min_i (τ_max,i − |h_i|) / (|M| s)_i, so that |τ_i| ≤ |h_i| +
    Σ_j |M_ij| r_j / dt ≤ τ_max,i for every command in it. Where even continuing exceeds a
    limit (|h_i| ≥ τ_max,i) it is the largest box of the shape inside the polytope, centred
    at the zero-torque command c = θ̇_prev − dt·M⁻¹h (the polytope is symmetric about c),
    with α = min_i τ_max,i / (|M| s)_i. (The centre at θ̇_prev keeps the command that holds
    the arm against gravity in the box; the box about c, larger, need not contain it.) Cost:
    one CRBA, one RNEA, and the solve for c where used (pinocchio, numpy)."""
    q, v = np.asarray(q, dtype=float), np.asarray(v_prev, dtype=float)
    M = mass_matrix(robot, q)
    h = bias_torque(robot, q, v)
    tmax = robot.effort_limit
    shape = tmax / np.diag(M)
    reach = np.abs(M) @ shape
    alpha = float(np.min((tmax - np.abs(h)) / reach))
    if alpha > 0:
        return v.copy(), alpha * dt * shape
    centre = v - dt * np.linalg.solve(M, h)
    return centre, float(np.min(tmax / reach)) * dt * shape


def torque_rows(robot: Robot, q: np.ndarray, v_prev: np.ndarray,
                dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The step's motor limit |M(q)(θ̇ − θ̇_prev)/dt + h(q, θ̇_prev)| ≤ τ_max (linearized at q
    [rad], θ̇_prev = ``v_prev`` [rad/s], period ``dt`` [s]) as the 2n rows G w ≤ h_G on the
    command w = [θ̇; k] (a zero k column): G = [DM; −DM], h_G = [D(dt(τ_max − h) + Mθ̇_prev);
    D(dt(τ_max + h) − Mθ̇_prev)], each row scaled by D = diag(1/M_jj) so that its residual is
    in rad/s (a row's violation x [rad/s] is a torque excess M_jj·x/dt [N·m]). Returns
    (G (2n, n+1), h_G (2n,)), new arrays. Cost: one CRBA and one RNEA (pinocchio)."""
    q, v = np.asarray(q, dtype=float), np.asarray(v_prev, dtype=float)
    M = mass_matrix(robot, q)
    h = bias_torque(robot, q, v)
    tmax = robot.effort_limit
    n = M.shape[0]
    d = 1.0 / np.diag(M)
    DM = d[:, None] * M
    G = np.zeros((2 * n, n + 1))
    G[:n, :n], G[n:, :n] = DM, -DM
    Mv = M @ v
    h_G = np.concatenate((d * (dt * (tmax - h) + Mv), d * (dt * (tmax + h) - Mv)))
    return G, h_G


def check_dynamics(robot: Robot, q0: np.ndarray, plant: str, torque_limit: bool) -> None:
    """Raise :class:`~toknet_bench.problem.robots.RobotError` (one line naming the robot, the
    key and the problem) when a run cannot have the dynamics it asks for: a dynamic plant or
    a torque limit on a robot without inertias (key ``plant`` / ``torque_limit``), a torque
    limit without effort limits (``torque_limit``), or effort limits that cannot hold the
    start pose ``q0`` [rad] at rest against gravity (``effort_limit``)."""
    if plant == "kinematic" and not torque_limit:
        return
    key = "plant" if plant == "dynamic" else "torque_limit"
    missing = dynamics_missing(robot)
    if missing:
        what = 'plant = "dynamic"' if key == "plant" else "torque_limit = true"
        raise RobotError(key, f"robot {robot.name!r}: {what} needs the robot's dynamics: "
                              f"{missing}")
    if torque_limit:
        none = effort_missing(robot)
        if none:
            raise RobotError("torque_limit", f"robot {robot.name!r}: torque_limit = true needs "
                                             f"effort limits: {none}")
    g = gravity_torque(robot, q0)
    over = np.flatnonzero(np.abs(g) > robot.effort_limit)
    if over.size:
        j = int(over[0])
        raise RobotError("effort_limit", f"robot {robot.name!r}: joint {j + 1}'s effort limit "
                         f"{robot.effort_limit[j]:g} N·m cannot hold the start pose against "
                         f"gravity (it needs {abs(g[j]):.4g} N·m)")


# -- the compiled kernels (the dynamic plant's) ------------------------------------------------


@dataclass(frozen=True)
class Chain:
    """A serial chain of one-dof joints as arrays for the compiled kernels (n joints).

    Attributes:
        parent: parent joint (n,) (−1: the base).
        placement_R, placement_p: joint placements in their parents, (n, 3, 3) and (n, 3) [m].
        axis: joint axes in their own frames (n, 3) (unit).
        revolute: 1.0 revolute, 0.0 prismatic (n,).
        inertia: the bodies' spatial inertias in their joint frames (n, 6, 6) [kg, kg·m,
            kg·m²], linear part first.
        gravity: the world's gravity (3,) [m/s²].
    """

    parent: np.ndarray
    placement_R: np.ndarray
    placement_p: np.ndarray
    axis: np.ndarray
    revolute: np.ndarray
    inertia: np.ndarray
    gravity: np.ndarray

    @classmethod
    def of(cls, model: pin.Model) -> Chain:
        """The chain of a pinocchio model of one-dof joints (a tree is accepted: the kernels
        walk joints in index order, parents first)."""
        n = model.njoints - 1
        R, p = np.empty((n, 3, 3)), np.empty((n, 3))
        axis, rev, inertia = np.empty((n, 3)), np.empty(n), np.empty((n, 6, 6))
        q0 = pin.neutral(model)
        for i in range(n):
            jm = model.joints[i + 1]
            jd = jm.createData()
            jm.calc(jd, q0)
            S = np.asarray(jd.S).reshape(6)
            rev[i] = 1.0 if np.abs(S[3:]).max() > 0 else 0.0
            axis[i] = S[3:] if rev[i] else S[:3]
            placement = model.jointPlacements[i + 1]
            R[i], p[i] = placement.rotation, placement.translation
            inertia[i] = model.inertias[i + 1].matrix()
        parent = np.array([model.parents[i + 1] - 1 for i in range(n)], dtype=np.int64)
        return cls(parent, R, p, axis, rev, inertia, np.array(model.gravity.linear, float))

    def flat(self) -> np.ndarray:
        """The chain as the kernels take it: one float array (:func:`chain_views` reads it;
        one argument to dispatch instead of seven)."""
        return np.concatenate([[float(len(self.parent))], self.parent.astype(float),
                               self.placement_R.ravel(), self.placement_p.ravel(),
                               self.axis.ravel(), self.revolute, self.inertia.ravel(),
                               self.gravity])


@numba.njit(cache=True)
def chain_views(c):  # pragma: no cover - compiled
    """(parent, R, p, axis, revolute, inertia, gravity, n): views of :meth:`Chain.flat`'s
    array ``c`` (parent as floats)."""
    n = int(c[0])
    o = 1
    parent = c[o:o + n]
    o += n
    PR = c[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    Pp = c[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    axis = c[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    rev = c[o:o + n]
    o += n
    inertia = c[o:o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    return parent, PR, Pp, axis, rev, inertia, c[o:o + 3], n


@numba.njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@numba.njit(cache=True)
def _joint_frames(PR, Pp, axis, rev, q, R, p):  # pragma: no cover - compiled
    """Each joint's placement in its parent at q: R (n, 3, 3) = PR·Rot(axis, q) and p (n, 3)
    = Pp (+ PR·axis·q for a prismatic joint)."""
    n = q.shape[0]
    for i in range(n):
        x, y, z = axis[i, 0], axis[i, 1], axis[i, 2]
        if rev[i] > 0.5:
            c, s = math.cos(q[i]), math.sin(q[i])
            t = 1.0 - c
            j00, j01, j02 = t * x * x + c, t * x * y - s * z, t * x * z + s * y
            j10, j11, j12 = t * x * y + s * z, t * y * y + c, t * y * z - s * x
            j20, j21, j22 = t * x * z - s * y, t * y * z + s * x, t * z * z + c
            for r in range(3):
                a0, a1, a2 = PR[i, r, 0], PR[i, r, 1], PR[i, r, 2]
                R[i, r, 0] = a0 * j00 + a1 * j10 + a2 * j20
                R[i, r, 1] = a0 * j01 + a1 * j11 + a2 * j21
                R[i, r, 2] = a0 * j02 + a1 * j12 + a2 * j22
                p[i, r] = Pp[i, r]
        else:
            for r in range(3):
                for k in range(3):
                    R[i, r, k] = PR[i, r, k]
                p[i, r] = Pp[i, r] + (PR[i, r, 0] * x + PR[i, r, 1] * y + PR[i, r, 2] * z) * q[i]


@numba.njit(cache=True, inline="always")
def _act_inv_motion(R, p, m, out):  # pragma: no cover - compiled
    """out = X⁻¹·m for the placement (R, p): ω' = Rᵀω, v' = Rᵀ(v − p × ω)."""
    c0, c1, c2 = _cross(p[0], p[1], p[2], m[3], m[4], m[5])
    d0, d1, d2 = m[0] - c0, m[1] - c1, m[2] - c2
    for k in range(3):
        out[k] = R[0, k] * d0 + R[1, k] * d1 + R[2, k] * d2
        out[3 + k] = R[0, k] * m[3] + R[1, k] * m[4] + R[2, k] * m[5]


@numba.njit(cache=True, inline="always")
def _act_force(R, p, f, out):  # pragma: no cover - compiled
    """out += X*·f (a child's force in its parent): f' = Rf, n' = Rn + p × f'."""
    f0 = R[0, 0] * f[0] + R[0, 1] * f[1] + R[0, 2] * f[2]
    f1 = R[1, 0] * f[0] + R[1, 1] * f[1] + R[1, 2] * f[2]
    f2 = R[2, 0] * f[0] + R[2, 1] * f[1] + R[2, 2] * f[2]
    c0, c1, c2 = _cross(p[0], p[1], p[2], f0, f1, f2)
    out[0] += f0
    out[1] += f1
    out[2] += f2
    out[3] += R[0, 0] * f[3] + R[0, 1] * f[4] + R[0, 2] * f[5] + c0
    out[4] += R[1, 0] * f[3] + R[1, 1] * f[4] + R[1, 2] * f[5] + c1
    out[5] += R[2, 0] * f[3] + R[2, 1] * f[4] + R[2, 2] * f[5] + c2


@numba.njit(cache=True, inline="always")
def _cross_motion(a, b, out):  # pragma: no cover - compiled
    """out = a × b (motion on motion): (ω_a × v_b + v_a × ω_b, ω_a × ω_b)."""
    x0, x1, x2 = _cross(a[3], a[4], a[5], b[0], b[1], b[2])
    y0, y1, y2 = _cross(a[0], a[1], a[2], b[3], b[4], b[5])
    z0, z1, z2 = _cross(a[3], a[4], a[5], b[3], b[4], b[5])
    out[0], out[1], out[2] = x0 + y0, x1 + y1, x2 + y2
    out[3], out[4], out[5] = z0, z1, z2


@numba.njit(cache=True, inline="always")
def _cross_force(a, f, out):  # pragma: no cover - compiled
    """out += a ×* f (motion on force): (ω × f, ω × n + v × f)."""
    x0, x1, x2 = _cross(a[3], a[4], a[5], f[0], f[1], f[2])
    y0, y1, y2 = _cross(a[3], a[4], a[5], f[3], f[4], f[5])
    z0, z1, z2 = _cross(a[0], a[1], a[2], f[0], f[1], f[2])
    out[0] += x0
    out[1] += x1
    out[2] += x2
    out[3] += y0 + z0
    out[4] += y1 + z1
    out[5] += y2 + z2


@numba.njit(cache=True, inline="always")
def _motion_dot(axis, rev, f):  # pragma: no cover - compiled
    """Sᵀf: the joint's component of the force f (its axis on n for a revolute joint, on f
    for a prismatic one)."""
    o = 3 if rev > 0.5 else 0
    return axis[0] * f[o] + axis[1] * f[o + 1] + axis[2] * f[o + 2]


#: Floats of the kernels' scratch per joint, and besides.
_WS_PER_JOINT, _WS_FIXED = 9 + 3 + 4 * 6 + 36 + 6 + 2, 4 * 6 + 36


def workspace(n: int) -> np.ndarray:
    """The kernels' scratch for n joints, one array (:func:`_ws_views`; allocated once per
    plant: the kernels allocate nothing)."""
    return np.zeros(_WS_PER_JOINT * n + _WS_FIXED)


@numba.njit(cache=True)
def _ws_views(w, n):  # pragma: no cover - compiled
    """(R, p, V, A, F/C, PA, IA, U, D, u, small (4, 6), T (6, 6)): views of the scratch
    array ``w`` (:func:`workspace`)."""
    o = 0
    R = w[o:o + 9 * n].reshape((n, 3, 3))
    o += 9 * n
    p = w[o:o + 3 * n].reshape((n, 3))
    o += 3 * n
    V = w[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    A = w[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    F = w[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    PA = w[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    IA = w[o:o + 36 * n].reshape((n, 6, 6))
    o += 36 * n
    U = w[o:o + 6 * n].reshape((n, 6))
    o += 6 * n
    D = w[o:o + n]
    o += n
    u = w[o:o + n]
    o += n
    small = w[o:o + 24].reshape((4, 6))
    o += 24
    T = w[o:o + 36].reshape((6, 6))
    return R, p, V, A, F, PA, IA, U, D, u, small, T


@numba.njit(cache=True, inline="always")
def _mv6(M, x, out):  # pragma: no cover - compiled
    """out = M·x for a 6×6 M."""
    for r in range(6):
        acc = 0.0
        for k in range(6):
            acc += M[r, k] * x[k]
        out[r] = acc


@numba.njit(cache=True, inline="always")
def _joint_velocity(axis, rev, qd, out):  # pragma: no cover - compiled
    """out = S·q̇ (6,)."""
    o = 3 if rev > 0.5 else 0
    for k in range(6):
        out[k] = 0.0
    out[o], out[o + 1], out[o + 2] = axis[0] * qd, axis[1] * qd, axis[2] * qd


@numba.njit(cache=True, inline="always")
def _base_at_rest(gravity, base_v, base_a):  # pragma: no cover - compiled
    """The fixed base's spatial velocity 0 and acceleration −g (6,) [m/s, rad/s; m/s², rad/s²]:
    gravity enters both recursions as the base accelerating upwards (Featherstone)."""
    for k in range(6):
        base_v[k] = 0.0
        base_a[k] = 0.0
    base_a[0], base_a[1], base_a[2] = -gravity[0], -gravity[1], -gravity[2]


@numba.njit(cache=True)
def rnea_kernel(c, w, q, v, a, tau):  # pragma: no cover - compiled
    """τ = RNEA(q, q̇, q̈) into ``tau`` (n,) [N·m], gravity included (pinocchio's ``rnea``),
    for the chain ``c`` (:meth:`Chain.flat`) with the scratch ``w`` (:func:`workspace`)."""
    parent, PR, Pp, axis, rev, inertia, gravity, n = chain_views(c)
    R, p, V, A, F, _, _, _, _, _, small, _ = _ws_views(w, n)
    vj, tmp, base_v, base_a = small[0], small[1], small[2], small[3]
    _joint_frames(PR, Pp, axis, rev, q, R, p)
    _base_at_rest(gravity, base_v, base_a)
    for i in range(n):
        o = 3 if rev[i] > 0.5 else 0
        _joint_velocity(axis[i], rev[i], v[i], vj)
        j = int(parent[i])
        pv = base_v if j < 0 else V[j]
        pa = base_a if j < 0 else A[j]
        Vi, Ai, Fi = V[i], A[i], F[i]
        _act_inv_motion(R[i], p[i], pv, Vi)
        _act_inv_motion(R[i], p[i], pa, Ai)
        for k in range(6):
            Vi[k] += vj[k]
        _cross_motion(Vi, vj, tmp)
        for k in range(6):
            Ai[k] += tmp[k]
        for k in range(3):
            Ai[o + k] += axis[i, k] * a[i]
        _mv6(inertia[i], Vi, tmp)
        _mv6(inertia[i], Ai, Fi)
        _cross_force(Vi, tmp, Fi)
    for i in range(n - 1, -1, -1):
        tau[i] = _motion_dot(axis[i], rev[i], F[i])
        if parent[i] >= 0:
            _act_force(R[i], p[i], F[i], F[int(parent[i])])


@numba.njit(cache=True)
def _add_congruence(R, p, Ia, T, out):  # pragma: no cover - compiled
    """out += Xᵀ·Ia·X for the placement (R, p) (X: the motion transform parent → child,
    Xᵀ: its force transform child → parent), by blocks: with Ia = [[A, B], [Bᵀ, C]],
    A' = RARᵀ, B' = RBRᵀ, C' = RCRᵀ, P = [p]× and TR = B' − A'P,
    Xᵀ·Ia·X = [[A', TR], [TRᵀ, C' + P·TR − B'ᵀP]] (T: (6, 6) scratch)."""
    # T[:3, :3] = A', T[:3, 3:] = B', T[3:, 3:] = C' (R·M·Rᵀ of each block M of Ia)
    for blk in range(3):
        ro, co = (0, 0) if blk == 0 else ((0, 3) if blk == 1 else (3, 3))
        for r in range(3):
            m0 = R[r, 0] * Ia[ro, co] + R[r, 1] * Ia[ro + 1, co] + R[r, 2] * Ia[ro + 2, co]
            m1 = (R[r, 0] * Ia[ro, co + 1] + R[r, 1] * Ia[ro + 1, co + 1]
                  + R[r, 2] * Ia[ro + 2, co + 1])
            m2 = (R[r, 0] * Ia[ro, co + 2] + R[r, 1] * Ia[ro + 1, co + 2]
                  + R[r, 2] * Ia[ro + 2, co + 2])
            for k in range(3):
                T[ro + r, co + k] = m0 * R[k, 0] + m1 * R[k, 1] + m2 * R[k, 2]
    p0, p1, p2 = p[0], p[1], p[2]
    # TR into T[3:, :3]: row r of A'P is (row r of A') × p
    for r in range(3):
        c0, c1, c2 = _cross(T[r, 0], T[r, 1], T[r, 2], p0, p1, p2)
        T[3 + r, 0], T[3 + r, 1], T[3 + r, 2] = T[r, 3] - c0, T[r, 4] - c1, T[r, 5] - c2
        for k in range(3):
            out[r, k] += T[r, k]
            out[r, 3 + k] += T[3 + r, k]
            out[3 + k, r] += T[3 + r, k]
    # row r of B'ᵀP: (column r of B') × p
    b00, b01, b02 = _cross(T[0, 3], T[1, 3], T[2, 3], p0, p1, p2)
    b10, b11, b12 = _cross(T[0, 4], T[1, 4], T[2, 4], p0, p1, p2)
    b20, b21, b22 = _cross(T[0, 5], T[1, 5], T[2, 5], p0, p1, p2)
    for k in range(3):
        q0, q1, q2 = _cross(p0, p1, p2, T[3, k], T[4, k], T[5, k])  # column k of P·TR
        out[3, 3 + k] += T[3, 3 + k] + q0 - (b00 if k == 0 else (b01 if k == 1 else b02))
        out[4, 3 + k] += T[4, 3 + k] + q1 - (b10 if k == 0 else (b11 if k == 1 else b12))
        out[5, 3 + k] += T[5, 3 + k] + q2 - (b20 if k == 0 else (b21 if k == 1 else b22))


@numba.njit(cache=True)
def aba_kernel(c, w, q, v, tau, qdd):  # pragma: no cover - compiled
    """q̈ = ABA(q, q̇, τ) into ``qdd`` (n,) [rad/s²] (pinocchio's ``aba``): the forward
    dynamics of the torque ``tau`` [N·m], gravity included, for the chain ``c``
    (:meth:`Chain.flat`) with the scratch ``w`` (:func:`workspace`)."""
    parent, PR, Pp, axis, rev, inertia, gravity, n = chain_views(c)
    R, p, V, A, C, PA, IA, U, D, u, small, T = _ws_views(w, n)
    vj, pa, base_v, base_a = small[0], small[1], small[2], small[3]
    _joint_frames(PR, Pp, axis, rev, q, R, p)
    _base_at_rest(gravity, base_v, base_a)
    for i in range(n):
        _joint_velocity(axis[i], rev[i], v[i], vj)
        pv = base_v if parent[i] < 0 else V[int(parent[i])]
        _act_inv_motion(R[i], p[i], pv, V[i])
        for k in range(6):
            V[i, k] += vj[k]
        _cross_motion(V[i], vj, C[i])
        _mv6(inertia[i], V[i], pa)
        for k in range(6):
            PA[i, k] = 0.0
        _cross_force(V[i], pa, PA[i])
        for r in range(6):
            for k in range(6):
                IA[i, r, k] = inertia[i, r, k]
    for i in range(n - 1, -1, -1):
        o = 3 if rev[i] > 0.5 else 0
        for k in range(6):
            U[i, k] = IA[i, k, o] * axis[i, 0] + IA[i, k, o + 1] * axis[i, 1] \
                + IA[i, k, o + 2] * axis[i, 2]
        D[i] = _motion_dot(axis[i], rev[i], U[i])
        u[i] = tau[i] - _motion_dot(axis[i], rev[i], PA[i])
        j = int(parent[i])
        if j >= 0:
            Ia = IA[i]  # (reduced in place: row i is not read again)
            for r in range(6):
                for k in range(6):
                    Ia[r, k] -= U[i, r] * U[i, k] / D[i]
            _mv6(Ia, C[i], pa)
            for k in range(6):
                pa[k] += PA[i, k] + U[i, k] * u[i] / D[i]
            _add_congruence(R[i], p[i], Ia, T, IA[j])
            _act_force(R[i], p[i], pa, PA[j])
    for i in range(n):
        pa_ = base_a if parent[i] < 0 else A[int(parent[i])]
        _act_inv_motion(R[i], p[i], pa_, A[i])
        for k in range(6):
            A[i, k] += C[i, k]
        acc = 0.0
        for k in range(6):
            acc += U[i, k] * A[i, k]
        qdd[i] = (u[i] - acc) / D[i]
        o = 3 if rev[i] > 0.5 else 0
        for k in range(3):
            A[i, o + k] += axis[i, k] * qdd[i]
