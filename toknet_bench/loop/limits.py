"""The per-step limits of (5) in a closed loop (docs/design.md §5).

Each limit is a small class behind :class:`Limit` (pink's ``Limit`` is the model: there a limit
gives the inequalities G Δq ≤ h of a step; here every limit is a box on the command
[θ̇; k], so a limit narrows the step's :class:`Box`):

* :class:`VelocityBox`: θ̇ ∈ [v⁻, v⁺] [rad/s], k ∈ [0, k_max] (the fixed box of (5));
* :class:`PositionDamper`: θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] [rad/s], and under an
  acceleration limit the braking-distance bound |θ̇| ≤ √(2a·(distance to the limit));
* :class:`AccelerationLimit`: θ̇ ∈ [θ̇_prev − a·dt, θ̇_prev + a·dt] [rad/s];
* :class:`KRateLimit`: k ∈ [k_prev − r·dt, k_prev + r·dt] [-];
* :class:`TorqueLimit`: the motor limit |M(θ̇ − θ̇_prev)/dt + h| ≤ τ_max: for a controller
  that takes general rows (a QP solver: :attr:`Box.rows`) as the 2n rows G w ≤ h_G of that
  polytope, for one that can only project onto a box (the networks, toppra-track) as the
  largest per-joint box inside it.

:class:`StepBounds` composes them, from the previously applied command, decides whether (5) is
feasible under the step's box and what the step's controller gets: (5), or on an infeasible
step :class:`BoxLeastSquares`, the box-keeping fallback (a QP solver's; the networks keep (5)
under the box).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import qpsolvers

from ..problem.dynamics import torque_box, torque_rows
from ..problem.formulation import KinematicQP
from ..reference.kstar import closed_form, rows_feasible


@dataclass(slots=True)
class Box:
    """A step's constraints on the command w = [θ̇; k] of (5), as the rollout passes them to the
    step's QP: θ̇ ∈ [``lo``, ``hi``] [rad/s], k ∈ [``k_lo``, ``k_hi``] [-], and ``k_prev`` [-]
    (the previous applied k: the k smoothing term's centre). ``empty``: some joint's interval
    came out empty (a limit clipped it; the step is a hard stop). ``rows``: the step's
    controller takes general rows (a QP solver); then a limit beyond a box may set ``G``,
    ``h_G``: rows G w ≤ h_G on w (:class:`TorqueLimit`), which the step's QPs carry
    (:meth:`StepBounds.step`).

    The :class:`Limit` s narrow it in place, in order; the problem builder reads it by name
    (:func:`~toknet_bench.loop.rollout.problem_builder`). Limits beyond a box (general rows
    G w ≤ h, e.g. torque limits) belong here as further named fields with defaults: its
    readers need not change."""

    lo: np.ndarray
    hi: np.ndarray
    k_lo: float
    k_hi: float
    k_prev: float = 0.0
    empty: bool = False
    rows: bool = False
    G: np.ndarray | None = None
    h_G: np.ndarray | None = None


class BoundedStep(NamedTuple):
    """:meth:`StepBounds.step`'s result: the step's r_d(s) [m], the controller's QP, the true
    state's QP, and whether the step is a hard stop (``hard``)."""

    rd: np.ndarray
    qp: KinematicQP
    qp_true: KinematicQP
    hard: bool


class Limit(ABC):
    """One per-step limit on the command [θ̇ [rad/s]; k [-]] of (5).

    ``moving``: the limit follows the previous command (it can leave (5) infeasible)."""

    moving: bool = False

    @abstractmethod
    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        """Intersect ``box`` with this limit at θ = ``q`` [rad], after the applied command
        θ̇_prev = ``prev`` [rad/s], k_prev [-]."""

    def moved(self, velocity: np.ndarray) -> None:  # noqa: B027 - a no-op by default
        """The last period's mean applied joint velocity Δθ/dt [rad/s] (a limit that needs
        it keeps it)."""


class VelocityBox(Limit):
    """θ̇ ∈ [``lower``, ``upper``] [rad/s] and k ∈ [0, ``k_max``] [-]: the fixed box of (5),
    the first limit of a step (it sets the box)."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, k_max: float) -> None:
        self.lower, self.upper, self.k_max = lower, upper, float(k_max)

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        box.lo, box.hi, box.k_lo, box.k_hi = self.lower, self.upper, 0.0, self.k_max


class PositionDamper(Limit):
    """The joint position limits θ ∈ [θ_min, θ_max] [rad] as pink's velocity damper:
    θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] [rad/s], γ ∈ (0, 1] [-]. Under an acceleration
    limit a [rad/s²] (``braking``) also pink's braking-distance bound (Flacco 2015, Del Prete
    2018): −√(2a(θ − θ_min)) ≤ θ̇ ≤ √(2a(θ_max − θ)) [rad/s], the speed from which a bounded
    deceleration stops at the limit (distances below 0 count as 0). Kept inside the velocity
    box [``lower``, ``upper``] [rad/s] when θ is outside its limits by more than the velocity
    limit allows to recover in one step."""

    def __init__(self, qmin: np.ndarray, qmax: np.ndarray, gain: float, dt: float,
                 lower: np.ndarray, upper: np.ndarray,
                 braking: float | Sequence[float] | None = None) -> None:
        self.qmin, self.qmax, self.g = qmin, qmax, gain / dt
        self.lower, self.upper = lower, upper
        self.two_a = None if braking is None else 2.0 * np.asarray(braking, float)

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        dlo = np.maximum(box.lo, self.g * (self.qmin - q))
        dhi = np.minimum(box.hi, self.g * (self.qmax - q))
        if self.two_a is not None:
            dlo, dhi = np.maximum(dlo, -braking_speed(self.two_a, q - self.qmin)), np.minimum(
                dhi, braking_speed(self.two_a, self.qmax - q))
        box.lo, box.hi = np.minimum(dlo, self.upper), np.maximum(dhi, self.lower)


def braking_speed(two_a: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """√(2a·max(d, 0)) [rad/s]: the largest speed from which the deceleration a [rad/s²]
    (``two_a`` = 2a) stops within the distance d [rad] (inf for an unlimited joint)."""
    return np.sqrt(two_a * np.maximum(distance, 0.0))


class AccelerationLimit(Limit):
    """|θ̇ − θ̇_prev| ≤ a·dt (a [rad/s²] per joint, dt [s]): pink's finite-difference
    acceleration bound. A joint whose interval comes out empty (the acceleration box lies
    outside the other limits': a hard stop would be needed) gets the acceleration box's end
    nearest the other box (the nearest command a bounded deceleration can reach)."""

    moving = True

    def __init__(self, acceleration: float | Sequence[float], dt: float, n: int) -> None:
        self.da = np.broadcast_to(np.asarray(acceleration, float) * dt, (n,)).copy()

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        intersect(box, prev - self.da, prev + self.da)


def intersect(box: Box, lo: np.ndarray, hi: np.ndarray) -> None:
    """Narrow ``box``'s θ̇ interval to [``lo``, ``hi``] [rad/s] (a moving limit's box): a joint
    whose interval comes out empty gets the end of [lo, hi] nearest the box's (the nearest
    command the limit allows) and marks the box ``empty`` (a hard stop)."""
    lo2, hi2 = np.maximum(box.lo, lo), np.minimum(box.hi, hi)
    bad = lo2 > hi2
    if bad.any():
        box.empty = True
        near = np.where(lo > box.hi, lo, hi)  # the limit's end nearest the box
        lo2, hi2 = np.where(bad, near, lo2), np.where(bad, near, hi2)
    box.lo, box.hi = lo2, hi2


class TorqueLimit(Limit):
    """The motor limit over the coming period, |M(θ)(θ̇ − θ̇_prev)/dt + h(θ, θ̇_prev)| ≤ τ_max
    [N·m] (linearized at the step's state; M, h: the robot's pinocchio model), as the largest
    per-joint box inside that polytope of its shape
    (:func:`~toknet_bench.problem.dynamics.torque_box`: centred at the zero-torque command,
    ~30 µs a step for 7 joints). θ̇_prev is the last period's mean applied velocity Δθ/dt
    (:meth:`moved`), so that a command held over the period (a QP solver's) keeps the
    torque a run's trace records, τ = RNEA(θ, θ̇_prev, (θ̇ − θ̇_prev)/dt), within τ_max; a
    network's command varies within the period, and its mean velocity is in the box where
    its path is. A joint whose interval comes out empty gets the torque box's end nearest the
    other limits' (as :class:`AccelerationLimit`).

    For a controller that takes rows (``box.rows``: the QP solvers) the limit is the
    polytope itself, :func:`~toknet_bench.problem.dynamics.torque_rows`'s 2n rows (scaled to
    rad/s), set on the box (``G``, ``h_G``) instead of narrowing it; :meth:`narrow_box` is
    the box form for a step whose rows leave no command in the other limits' box."""

    moving = True

    def __init__(self, robot: object, dt: float) -> None:
        self.robot, self.dt = robot, float(dt)
        self.velocity = np.zeros(robot.nq)  # the last period's Δθ/dt [rad/s] (rest first)

    def moved(self, velocity: np.ndarray) -> None:
        if np.isfinite(velocity).all():
            self.velocity = np.array(velocity, dtype=float)

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        if box.rows:
            box.G, box.h_G = torque_rows(self.robot, q, self.velocity, self.dt)
            return
        self.narrow_box(box, q)

    def narrow_box(self, box: Box, q: np.ndarray) -> None:
        """The box form: narrow ``box`` to the largest torque box at θ = ``q`` [rad]."""
        centre, half = torque_box(self.robot, q, self.velocity, self.dt)
        intersect(box, centre - half, centre + half)


class KRateLimit(Limit):
    """|k − k_prev| ≤ r·dt (r [1/s], dt [s]); k_lo = k_hi where k_prev lies above the box's
    k_max."""

    moving = True

    def __init__(self, rate: float, dt: float) -> None:
        self.dk = float(rate) * dt

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        box.k_lo = max(box.k_lo, k_prev - self.dk)
        box.k_hi = min(box.k_hi, k_prev + self.dk)
        if box.k_lo > box.k_hi:  # k_prev above a lowered k_max
            box.k_lo = box.k_hi


class BoxLeastSquares(KinematicQP):
    """The box-keeping fallback of a step whose box leaves (5) infeasible (docs/design.md §5):
    the least-squares equality over the step's box,

        min_w ½‖Υw − b‖² + (δ/2)‖w − w_prev‖²   s.t.  lb ≤ w ≤ ub,

    w = [θ̇; k] [rad/s; -], Υ = [J, −ṙ_d], the same J, ṙ_d, b, θ̇ box and k ∈ [k_min, k_max]
    (k ≥ 0) as (5) (ρ and σ are not used). The term δ = :attr:`DELTA` [m²/rad²] makes the QP
    strictly convex (ΥᵀΥ is singular for n + 1 > m: DAQP and quadprog need a definite P) and
    picks, among the (near-)least-squares points, the one nearest the previous applied command
    w_prev (:attr:`anchor`), so the fallback does not chatter in J's null space. It is a
    :class:`KinematicQP` of the step's data (the loop records and checks it as one) whose
    :meth:`to_problem` is this QP; a solver tells it by :attr:`least_squares`
    (:meth:`~toknet_bench.solvers.QPSolver.solve`)."""

    least_squares = True
    #: The proximal weight δ [m²/rad²]: small against ΥᵀΥ's scale (‖J‖² ~ 0.1–1 m²/rad²,
    #: ‖ṙ_d‖² ~ 1e-3–1e-2 m²/s²), so the residual it costs is ~δ‖w − w_prev‖ / σ_min².
    DELTA = 1e-6

    @classmethod
    def of(cls, qp: KinematicQP, anchor: np.ndarray) -> BoxLeastSquares:
        """The fallback of ``qp`` (its data and box), anchored at w_prev = ``anchor``."""
        d = qp.__dict__
        ls = cls.trusted(d["J"], d["rdot_d"], d["lower"], d["upper"], d["b"], d["k_max"],
                         d["rho"], d["pos_error"], d["k_min"], d["sigma"], d["k_prev"],
                         d.get("G"), d.get("h_G"))
        ls.__dict__["anchor"] = anchor
        return ls

    @property
    def anchor(self) -> np.ndarray:
        """w_prev = [θ̇_prev; k_prev] [rad/s; -], the proximal term's centre."""
        return self.__dict__["anchor"]

    def least_squares_objective(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, q) = (ΥᵀΥ + δI, −Υᵀb − δ·w_prev), new arrays."""
        U = self.upsilon
        P = U.T @ U + self.DELTA * np.eye(U.shape[1])
        return P, -(U.T @ self.b) - self.DELTA * self.anchor

    def to_problem(self) -> qpsolvers.Problem:
        """The fallback as a ``qpsolvers.Problem``: bounds (and the step's rows G w ≤ h_G, where
        it has them: the motor limit stays a constraint), no equality."""
        P, q = self.least_squares_objective()
        G, h = (None, None) if self.G is None else (self.G.copy(), self.h_G.copy())
        return qpsolvers.Problem(P, q, G, h, None, None, self.lb, self.ub)


def with_rows(qp: KinematicQP, G: np.ndarray, h_G: np.ndarray) -> KinematicQP:
    """``qp`` (built by the loop, :meth:`KinematicQP.trusted`) with the rows G w ≤ h_G: the
    same object, its rows set and a k* kept without them dropped (its k* is the LP's with
    them, :func:`~toknet_bench.reference.kstar.closed_form`)."""
    d = qp.__dict__
    d["G"], d["h_G"] = G, h_G
    d.pop("_closed_form", None)
    return qp


class StepBounds:
    """The per-step box of (5): the composition of its :class:`Limit` s, in order, from the
    previously applied command ``[θ̇_prev; k_prev]`` (rest, 0, at the start), docs/design.md
    §5.

    θ̇⁻ = max(v⁻, θ̇_prev − a·dt, γ(θ_min − θ)/dt, −√(2a(θ − θ_min))), θ̇⁺ = min(v⁺,
    θ̇_prev + a·dt, γ(θ_max − θ)/dt, √(2a(θ_max − θ))); k ∈ [max(0, k_prev − r·dt), min(k_max,
    k_prev + r·dt)]. A step whose box leaves (5) infeasible (the task equality cannot be met
    within a·dt of θ̇_prev, e.g. at a corner of the square) keeps its box: a QP solver gets
    the fallback :class:`BoxLeastSquares` of that box, a controller that
    ``tolerates_infeasible`` (the networks) gets (5) under the box (their projection never
    fails, the equality gives). Such a step is counted in :attr:`fallbacks` (metric
    ``fallback_steps``); it and a step with an empty interval are hard stops (trace column
    ``hard_stop``, metric ``hard_stops``).
    """

    def __init__(self, limits: Sequence[Limit], n: int) -> None:
        self.limits = tuple(limits)
        self.check = any(lim.moving for lim in self.limits)  # feasibility can be lost
        self.prev, self.k_prev = np.zeros(n), 0.0
        #: Steps whose box left (5) infeasible (the fallback's).
        self.fallbacks = 0
        #: Whether the step's controller takes general rows (a QP solver: :meth:`step`).
        self.rows = False

    @classmethod
    def build(cls, lower: np.ndarray, upper: np.ndarray, dt: float, k_max: float,
              acceleration: float | Sequence[float] | None = None,
              position: tuple[np.ndarray, np.ndarray, float] | None = None,
              k_rate: float = math.inf, torque: object = None,
              rows: bool = False) -> StepBounds:
        """The bounds of a rollout: the velocity box [rad/s] and ``k_max``, then the position
        damper (``position``: θ_min, θ_max [rad], γ; with the braking bound under an
        acceleration limit), the acceleration limit a [rad/s²], the k rate limit r [1/s] and
        the torque limit of the robot ``torque`` where given (dt [s]); ``rows``: the
        controller takes general rows (:meth:`step`)."""
        n = len(upper)
        limits: list[Limit] = [VelocityBox(lower, upper, k_max)]
        if position is not None:
            limits.append(PositionDamper(*position, dt, lower, upper, braking=acceleration))
        if acceleration is not None:
            limits.append(AccelerationLimit(acceleration, dt, n))
        if math.isfinite(k_rate):
            limits.append(KRateLimit(k_rate, dt))
        if torque is not None:
            limits.append(TorqueLimit(torque, dt))
        bounds = cls(limits, n)
        bounds.rows = rows
        return bounds

    def box(self, q: np.ndarray, rows: bool = False) -> Box:
        """The step's :class:`Box` at θ = ``q`` [rad] (the controller's view): θ̇⁻, θ̇⁺, k_min,
        k_max, k_prev and whether some joint's interval was empty (clipped); ``rows``: the
        controller takes general rows (:attr:`Box.rows`)."""
        b = Box(self.prev, self.prev, 0.0, 0.0, self.k_prev, rows=rows)
        for lim in self.limits:
            lim.narrow(b, q, self.prev, self.k_prev)
        return b

    def feasible(self, qp: KinematicQP) -> bool:
        """Whether (5) has a feasible point under ``qp``'s box (closed form, ~µs for m = 3;
        with rows, the status of their LP by HiGHS)."""
        if not self.check:
            return True
        return closed_form(qp)[1] in ("optimal", "unbounded")

    def step(self, problems, keep_box: bool, q_seen: np.ndarray, data: tuple,
             out: np.ndarray | None) -> BoundedStep:
        """The step's QPs (``problems(*data, box, out)``: :func:`~toknet_bench.loop.rollout.
        problem_builder`'s) under the step's box and whether the step is a hard stop: the box
        was empty, or left (5) infeasible — then a controller that does not ``keep_box``
        gets the box's :class:`BoxLeastSquares` fallback (the networks keep (5) under the
        box: their projection never fails). The true state's QP stays (5) (its k*: NaN).

        :attr:`rows`: the controller takes general rows (a QP solver): the box's rows (the torque
        limit's) go into both QPs (:func:`with_rows`), feasibility is their LP's, and the
        fallback keeps them; where the rows leave no command in the box at all
        (:func:`~toknet_bench.reference.kstar.rows_feasible`), the step falls back to the box
        form of the limit (:meth:`TorqueLimit.narrow_box`) and is a hard stop."""
        box = self.box(q_seen, self.rows)
        rd, qp, qp_true = problems(*data, box, out)
        if box.G is not None:
            qp, qp_true = self._with_rows(problems, data, out, q_seen, box, qp, qp_true)
        if self.feasible(qp):
            return BoundedStep(rd, qp, qp_true, box.empty)
        self.fallbacks += 1
        if not keep_box:
            qp = BoxLeastSquares.of(qp, np.append(self.prev, self.k_prev))
        return BoundedStep(rd, qp, qp_true, True)

    def _with_rows(self, problems, data: tuple, out: np.ndarray | None, q_seen: np.ndarray,
                   box: Box, qp: KinematicQP, qp_true: KinematicQP) -> tuple:
        """The step's QPs (qp, qp_true) with the box's rows; where their LP is infeasible and
        the rows and the box have no common point at all, rebuilt under the torque box
        instead (``box.empty`` set: a hard stop)."""
        rowed = with_rows(qp, box.G, box.h_G)
        true = rowed if qp_true is qp else with_rows(qp_true, box.G, box.h_G)
        if self.feasible(rowed) or rows_feasible(qp.lb, qp.ub, box.G, box.h_G):
            return rowed, true
        box.G = box.h_G = None
        box.empty = True
        for lim in self.limits:
            if isinstance(lim, TorqueLimit):
                lim.narrow_box(box, q_seen)
        return problems(*data, box, out)[1:]

    def applied(self, w: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Remember the step's applied command ``[θ̇; k]`` (a non-finite one is ignored) and
        the period's mean applied joint ``velocity`` Δθ/dt [rad/s] (:meth:`Limit.moved`)."""
        n = self.prev.shape[0]
        if np.isfinite(w).all():
            self.prev, self.k_prev = np.array(w[:n], dtype=float), float(w[n])
        if velocity is not None:
            for lim in self.limits:
                lim.moved(velocity)
