"""``toppra-track``: plan, then track (docs/design.md §5), the baseline a practitioner picks.

Before the run (:meth:`ToppraTrack.prepare`):

1. *Nominal joint path*: the minimum-norm IK path θ_p(s) through the task path r_d(s), s ∈
   [0, S]: θ_p' = J⁺(θ_p) (r_d'(s) + K_c (r_d(s) − r(θ_p))) from θ(0), integrated by RK4 at
   ``PLAN_SAMPLES`` equal steps per smooth piece of the path (its corners are samples), with
   J⁺ the damped least-squares inverse Jᵀ(JJᵀ + λ²I)⁻¹ (λ = ``DAMPING`` m; K_c = ``K_IK``
   holds the drift). Minimum-norm rates leave no null-space motion: the path is smooth (C¹
   cubic Hermite through the samples and their θ_p'), unlike the exact solver's vertex path;
   a corner of the task path is a corner of θ_p, rounded over one sample.
2. *Plan*: TOPP-RA (:func:`toknet_bench.reference.toppra.parameterize`) on θ_p under the velocity
   and acceleration limits and, under ``torque_limit``, the torque limits (toppra's
   ``JointTorqueConstraint``, pinocchio's RNEA), each lowered by ``MARGIN`` (the tracker's
   headroom), from rest to a free end speed, capped at the loop's ``k_max``: the planned
   speed ṡ_p(s) = k, and the plan in time s_p(t), ṡ_p(t).

In the loop (:meth:`ToppraTrack.step`), a least-squares tracking step over the step's own box
(the QP it is given: ``qp.lower``/``qp.upper`` hold the velocity, acceleration and position
limits of the step, ``qp.k_min``/``qp.k_max`` the k bounds), solved by DAQP (qpsolvers)::

    min  ‖J θ̇ − k ṙ_d − b − K_r e‖² + μ ‖θ̇ − θ̇_ref‖² + ν (k − k_ref)²   over the box

with k_ref = ṡ_p(t) + G_s (s_p(t) − s) ≥ 0 (the plan's speed, and its position in time), θ̇_ref
= θ_p'(s) k_ref + K_q (θ_p(s) − θ) (the planned joint velocity; θ is the controller's own
integral of its commands from θ(0)) and e = r_d − r. The task is a cost and the limits are
hard, so a step is never infeasible: where the box cannot follow, the path gives, not the
limit (the controller ``tolerates_infeasible``: the loop keeps its box). The plan ignores
position limits (the step's box keeps them); state noise is not lagged (the command is held);
there is no snapshot mode (the controller needs its plan).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from toppra.interpolator import AbstractGeometricPath

from ..errors import ToknetError
from ..problem.formulation import KinematicQP
from ..problem.noise import NoiseSignal
from .controllers import Controller, StepOutput

#: RK4 steps of the IK path per smooth piece of the task path [-].
PLAN_SAMPLES = 2000
#: Damping λ [m] of the least-squares inverse, and the IK drift gain K_c [1/s].
DAMPING, K_IK = 1e-3, 10.0
#: Fraction of the velocity and acceleration limits kept free by the plan [-].
MARGIN = 0.02
#: Weights of the tracking step: the task (1), the planned joint velocity μ, the planned k ν.
MU, NU = 1e-4, 1e-4
#: Gains: task position K_r [1/s], plan position in time G_s [1/s], joint position K_q [1/s].
K_R, G_S, K_Q = 10.0, 10.0, 5.0


def _ik_rate(kin, path, q: np.ndarray, s: float, s_end: float) -> np.ndarray:
    """θ_p'(s) [rad/s]: the damped minimum-norm joint rate along the task path at θ = ``q``
    (the path's velocity read just before ``s_end``, the end of the smooth piece)."""
    r, J = kin(q)
    target = path.velocity(min(s, s_end - 1e-9 * max(1.0, s_end))) + K_IK * (path.position(s) - r)
    JJt = J @ J.T + DAMPING**2 * np.eye(J.shape[0])
    return J.T @ np.linalg.solve(JJt, target)


def ik_path(robot, path, q0: np.ndarray, samples: int = PLAN_SAMPLES) -> tuple:
    """``(s, θ_p, θ_p')``: the nominal joint path at its samples s [s] (increasing, the path's
    corners among them), θ_p [rad] and θ_p' [rad/s] (a corner's: the mean of its sides)."""
    kin = robot.kinematics_function(False)
    edges = np.unique(np.concatenate([[0.0], np.asarray(path.corners(), float), [path.S]]))
    s_all, th_all, d_all = [0.0], [np.asarray(q0, float)], []
    q = th_all[0]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        steps = max(2, math.ceil(samples * (b - a) / path.S))
        h = (b - a) / steps
        d_all.append(_ik_rate(kin, path, q, a, b) if not d_all else
                     0.5 * (d_all.pop() + _ik_rate(kin, path, q, a, b)))
        for i in range(steps):
            s = a + i * h
            k1 = _ik_rate(kin, path, q, s, b)
            k2 = _ik_rate(kin, path, q + 0.5 * h * k1, s + 0.5 * h, b)
            k3 = _ik_rate(kin, path, q + 0.5 * h * k2, s + 0.5 * h, b)
            k4 = _ik_rate(kin, path, q + h * k3, s + h, b)
            q = q + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            s_all.append(b if i == steps - 1 else s + h)
            th_all.append(q)
            d_all.append(_ik_rate(kin, path, q, s + h, b))
    return np.array(s_all), np.array(th_all), np.array(d_all)


class _HermitePath(AbstractGeometricPath):
    """A toppra geometric path: the C¹ cubic Hermite interpolant of the IK samples."""

    def __init__(self, s: np.ndarray, th: np.ndarray, dth: np.ndarray) -> None:
        self._f = {0: CubicHermiteSpline(s, th, dth, axis=0)}
        self._ends = np.array([s[0], s[-1]])

    def __call__(self, path_positions, order: int = 0) -> np.ndarray:
        if order not in self._f:
            self._f[order] = self._f[0].derivative(order)
        return self._f[order](path_positions)

    @property
    def dof(self) -> int:
        return self._f[0].c.shape[-1]

    @property
    def path_interval(self) -> np.ndarray:
        return self._ends


def plan_in_time(ss: np.ndarray, sd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, u)``: the times [s] the plan reaches the grid points ``ss`` at speeds ``sd``
    (constant path acceleration between them, TOPP-RA's own model) and those accelerations
    u [1/s] per segment."""
    x = sd**2
    u = np.diff(x) / (2 * np.diff(ss))
    seg = 2 * np.diff(ss) / np.maximum(sd[:-1] + sd[1:], 1e-300)
    return np.concatenate([[0.0], np.cumsum(seg)]), u


class ToppraTrack(Controller):
    """Plan with TOPP-RA on the minimum-norm IK path, then track it (module docstring)."""

    name = "toppra-track"
    tolerates_infeasible = True
    solves_formulation = False  # a least-squares tracking step, not (5): solver_valid is n/a

    def __init__(self, samples: int = PLAN_SAMPLES, margin: float = MARGIN) -> None:
        if samples < 2 or not 0.0 <= margin < 1.0:
            raise ToknetError(f"toppra-track: samples ≥ 2 and 0 ≤ margin < 1, got "
                              f"{samples}, {margin}")
        self.samples, self.margin = int(samples), float(margin)
        self.plan: dict | None = None
        self._s, self._theta = 0.0, None

    def prepare(self, robot, path, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                settings) -> None:
        """Plan the run (module docstring): the IK path from ``q0`` [rad] and its TOPP-RA
        speeds under the velocity box [``lower``, ``upper``] [rad/s], ``settings``'s
        acceleration limit and (``torque_limit``) the robot's effort limits, all lowered by
        the margin."""
        from ..reference.toppra import parameterize, torque_constraint

        ss, th, dth = ik_path(robot, path, q0, self.samples)
        geo = _HermitePath(ss, th, dth)
        v = (1.0 - self.margin) * np.minimum(-np.asarray(lower, float), np.asarray(upper, float))
        a = settings.acceleration_limit
        acc = None if a is None else (1.0 - self.margin) * np.broadcast_to(
            np.asarray(a, float), v.shape)
        torque = None
        if getattr(settings, "torque_limit", False):
            torque = torque_constraint(robot, (1.0 - self.margin) * robot.effort_limit)
        rest = acc is not None or torque is not None
        sd = parameterize(geo, ss, v, acc, sd_start=0.0 if rest else None, torque=torque)
        if sd is None:
            raise ToknetError("toppra-track: TOPP-RA found no parameterization of the IK path")
        # at most the loop's k_max: a plan the step's k bound cannot follow is no plan
        sd = np.minimum(sd, float(getattr(settings, "k_max", math.inf)))
        t, u = plan_in_time(ss, sd)
        self.plan = {"geo": geo, "ss": ss, "sd": sd, "t": t, "u": u, "q0": np.array(q0, float)}

    @property
    def planned_time(self) -> float:
        """The plan's duration [s] (NaN before :meth:`prepare`)."""
        return math.nan if self.plan is None else float(self.plan["t"][-1])

    def planned_speed(self, t: float) -> tuple[float, float]:
        """``(s_p(t), ṡ_p(t))``: the plan's path position [s] and speed [-] at time t [s]."""
        p = self.plan
        ts, ss, sd, u = p["t"], p["ss"], p["sd"], p["u"]
        if t >= ts[-1]:
            return float(ss[-1]) + float(sd[-1]) * (t - ts[-1]), float(sd[-1])
        i = int(np.searchsorted(ts, t, side="right")) - 1
        tau = t - ts[i]
        return float(ss[i] + sd[i] * tau + 0.5 * u[i] * tau**2), float(sd[i] + u[i] * tau)

    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        if self.plan is None:
            raise ToknetError("toppra-track: no plan (the loop calls prepare() before reset())")
        self._s, self._theta = 0.0, self.plan["q0"].copy()

    def step(
        self, qp: KinematicQP, t: float, dt: float, state_noise: NoiseSignal | None
    ) -> StepOutput:
        t0 = time.perf_counter()
        w, status = self._tracking_command(qp, t)
        elapsed = time.perf_counter() - t0
        n = qp.J.shape[1]
        thd, k = w[:n], float(w[n])
        self._s += k * dt
        self._theta = self._theta + thd * dt
        return StepOutput(thd * dt, k * dt, w, thd, thd, None, True, status, "", elapsed, 0.0,
                          None, "", w)

    def _tracking_command(self, qp: KinematicQP, t: float) -> tuple[np.ndarray, str]:
        """The tracking step's ``[θ̇; k]`` within the box and the solver's status."""
        import qpsolvers

        geo, n, m = self.plan["geo"], qp.J.shape[1], qp.J.shape[0]
        s_p, sd_p = self.planned_speed(t)
        s = min(self._s, float(self.plan["ss"][-1]))
        k_ref = max(0.0, sd_p + G_S * (s_p - self._s))
        thd_ref = geo(s, 1) * k_ref + K_Q * (geo(s) - self._theta)
        e = qp.pos_error if qp.pos_error is not None else np.zeros(m)
        b = qp.b if qp.b is not None else np.zeros(m)
        A = np.zeros((m + n + 1, n + 1))
        A[:m, :n], A[:m, n] = qp.J, -qp.rdot_d
        A[m:m + n, :n] = math.sqrt(MU) * np.eye(n)
        A[-1, n] = math.sqrt(NU)
        c = np.concatenate([b + K_R * e, math.sqrt(MU) * thd_ref, [math.sqrt(NU) * k_ref]])
        lb = np.append(qp.lower, max(0.0, qp.k_min))
        ub = np.append(qp.upper, max(max(0.0, qp.k_min), qp.k_max))
        w = qpsolvers.solve_qp(A.T @ A, -A.T @ c, lb=lb, ub=ub, solver="daqp")
        if w is None or not np.isfinite(w).all():  # never left without a command in the box
            return np.clip(np.append(thd_ref, k_ref), lb, ub), "fallback: clipped reference"
        return np.clip(w, lb, ub), "ok"
