"""The per-step limits of (5) in a closed loop (docs/design.md §5).

Each limit is a small class behind :class:`Limit` (pink's ``Limit`` is the model: there a limit
gives the inequalities G Δq ≤ h of a step; here every limit is a box on the command
[θ̇; k], so a limit narrows the step's :class:`Box`):

* :class:`VelocityBox`: θ̇ ∈ [v⁻, v⁺] [rad/s], k ∈ [0, k_max] (the fixed box of (5));
* :class:`PositionDamper`: θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] [rad/s];
* :class:`AccelerationLimit`: θ̇ ∈ [θ̇_prev − a·dt, θ̇_prev + a·dt] [rad/s];
* :class:`KRateLimit`: k ∈ [k_prev − r·dt, k_prev + r·dt] [-].

:class:`StepBounds` composes them, from the previously applied command, decides whether (5) is
feasible under the step's box and what the step's controller gets.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from .formulation import KinematicQP
from .reference import closed_form


class Box:
    """A step's box of (5): θ̇ ∈ [``lo``, ``hi``] [rad/s], k ∈ [``k_lo``, ``k_hi``] [-];
    ``empty``: some joint's interval came out empty (a limit clipped it)."""

    __slots__ = ("lo", "hi", "k_lo", "k_hi", "empty")

    def __init__(self, lo: np.ndarray, hi: np.ndarray, k_lo: float, k_hi: float) -> None:
        self.lo, self.hi, self.k_lo, self.k_hi, self.empty = lo, hi, k_lo, k_hi, False


class Limit(ABC):
    """One per-step limit on the command [θ̇ [rad/s]; k [-]] of (5).

    ``relaxable``: the limit may be dropped (in part, :meth:`relax`) on a step whose box
    leaves (5) infeasible."""

    relaxable: bool = False

    @abstractmethod
    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        """Intersect ``box`` with this limit at θ = ``q`` [rad], after the applied command
        θ̇_prev = ``prev`` [rad/s], k_prev [-]."""

    def relax(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        """What is kept of this limit on a relaxed step (default: all of it)."""
        self.narrow(box, q, prev, k_prev)


class VelocityBox(Limit):
    """θ̇ ∈ [``lower``, ``upper``] [rad/s] and k ∈ [0, ``k_max``] [-]: the fixed box of (5),
    the first limit of a step (it sets the box)."""

    def __init__(self, lower: np.ndarray, upper: np.ndarray, k_max: float) -> None:
        self.lower, self.upper, self.k_max = lower, upper, float(k_max)

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        box.lo, box.hi, box.k_lo, box.k_hi = self.lower, self.upper, 0.0, self.k_max


class PositionDamper(Limit):
    """The joint position limits θ ∈ [θ_min, θ_max] [rad] as pink's velocity damper:
    θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] [rad/s], γ ∈ (0, 1] [-]; kept inside the velocity
    box [``lower``, ``upper``] [rad/s] when θ is outside its limits by more than the velocity
    limit allows to recover in one step."""

    def __init__(self, qmin: np.ndarray, qmax: np.ndarray, gain: float, dt: float,
                 lower: np.ndarray, upper: np.ndarray) -> None:
        self.qmin, self.qmax, self.g = qmin, qmax, gain / dt
        self.lower, self.upper = lower, upper

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        dlo = np.maximum(box.lo, self.g * (self.qmin - q))
        dhi = np.minimum(box.hi, self.g * (self.qmax - q))
        box.lo, box.hi = np.minimum(dlo, self.upper), np.maximum(dhi, self.lower)


class AccelerationLimit(Limit):
    """|θ̇ − θ̇_prev| ≤ a·dt (a [rad/s²] per joint, dt [s]): pink's finite-difference
    acceleration bound. A joint whose interval comes out empty (the acceleration box lies
    outside the other limits': a hard stop would be needed) gets the acceleration box's end
    nearest the other box (the nearest command a bounded deceleration can reach)."""

    relaxable = True

    def __init__(self, acceleration: float | Sequence[float], dt: float, n: int) -> None:
        self.da = np.broadcast_to(np.asarray(acceleration, float) * dt, (n,)).copy()

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        alo, ahi = prev - self.da, prev + self.da
        lo2, hi2 = np.maximum(box.lo, alo), np.minimum(box.hi, ahi)
        bad = lo2 > hi2
        if bad.any():
            box.empty = True
            near = np.where(alo > box.hi, alo, ahi)  # the accel box's end nearest the box
            lo2, hi2 = np.where(bad, near, lo2), np.where(bad, near, hi2)
        box.lo, box.hi = lo2, hi2

    def relax(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        """Dropped on a relaxed step."""


class KRateLimit(Limit):
    """|k − k_prev| ≤ r·dt (r [1/s], dt [s]); k_lo = k_hi where k_prev lies above the box's
    k_max."""

    relaxable = True

    def __init__(self, rate: float, dt: float) -> None:
        self.dk = float(rate) * dt

    def narrow(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        box.k_lo = max(box.k_lo, k_prev - self.dk)
        box.k_hi = min(box.k_hi, k_prev + self.dk)
        if box.k_lo > box.k_hi:  # k_prev above a lowered k_max
            box.k_lo = box.k_hi

    def relax(self, box: Box, q: np.ndarray, prev: np.ndarray, k_prev: float) -> None:
        """Only the upper bound k ≤ k_prev + r·dt is kept on a relaxed step."""
        box.k_hi = min(box.k_hi, k_prev + self.dk)


class StepBounds:
    """The per-step box of (5): the composition of its :class:`Limit` s, in order, from the
    previously applied command ``[θ̇_prev; k_prev]`` (rest, 0, at the start), docs/design.md
    §5.

    θ̇⁻ = max(v⁻, θ̇_prev − a·dt, γ(θ_min − θ)/dt), θ̇⁺ = min(v⁺, θ̇_prev + a·dt,
    γ(θ_max − θ)/dt); k ∈ [max(0, k_prev − r·dt), min(k_max, k_prev + r·dt)]. A step whose
    box leaves (5) infeasible (the task equality cannot be met within a·dt of θ̇_prev, e.g. at
    a corner of the square) drops the acceleration and k-rate lower bounds for that step (the
    velocity/position box and k ≥ 0 stay), except for a controller that
    ``tolerates_infeasible`` (the networks keep the box: their projection never fails, the
    equality gives). An empty interval and an infeasible step count as a hard stop (trace
    column ``hard_stop``, metric ``hard_stops``).
    """

    def __init__(self, limits: Sequence[Limit], n: int) -> None:
        self.limits = tuple(limits)
        self.check = any(lim.relaxable for lim in self.limits)  # feasibility can be lost
        self.prev, self.k_prev = np.zeros(n), 0.0

    @classmethod
    def build(cls, lower: np.ndarray, upper: np.ndarray, dt: float, k_max: float,
              acceleration: float | Sequence[float] | None = None,
              position: tuple[np.ndarray, np.ndarray, float] | None = None,
              k_rate: float = math.inf) -> StepBounds:
        """The bounds of a rollout: the velocity box [rad/s] and ``k_max``, then the position
        damper (``position``: θ_min, θ_max [rad], γ), the acceleration limit a [rad/s²] and
        the k rate limit r [1/s] where given (dt [s])."""
        n = len(upper)
        limits: list[Limit] = [VelocityBox(lower, upper, k_max)]
        if position is not None:
            limits.append(PositionDamper(*position, dt, lower, upper))
        if acceleration is not None:
            limits.append(AccelerationLimit(acceleration, dt, n))
        if math.isfinite(k_rate):
            limits.append(KRateLimit(k_rate, dt))
        return cls(limits, n)

    def box(self, q: np.ndarray) -> tuple[tuple, bool]:
        """((θ̇⁻, θ̇⁺, k_min, k_max, k_prev), empty) of the step at θ = ``q`` [rad] (the
        controller's view); ``empty``: some joint's interval was empty (clipped)."""
        b = Box(self.prev, self.prev, 0.0, 0.0)
        for lim in self.limits:
            lim.narrow(b, q, self.prev, self.k_prev)
        return (b.lo, b.hi, b.k_lo, b.k_hi, self.k_prev), b.empty

    def relaxed(self, q: np.ndarray) -> tuple:
        """The box without the acceleration and k-rate lower bounds (for an infeasible step)."""
        b = Box(self.prev, self.prev, 0.0, 0.0)
        for lim in self.limits:
            lim.relax(b, q, self.prev, self.k_prev)
        return (b.lo, b.hi, b.k_lo, b.k_hi, self.k_prev)

    def feasible(self, qp: KinematicQP) -> bool:
        """Whether (5) has a feasible point under ``qp``'s box (closed form, ~µs for m = 3)."""
        if not self.check:
            return True
        return closed_form(qp)[1] in ("optimal", "unbounded")

    def step(self, problems, keep_box: bool, q_seen: np.ndarray, data: tuple,
             out: np.ndarray | None) -> tuple[np.ndarray, KinematicQP, KinematicQP, bool]:
        """The step's QPs (``problems(*data, box, out)``: :func:`~toknet_bench.rollout.
        problem_builder`'s) under the step's box and whether the step is a hard stop: the box
        was empty, or left (5) infeasible — then a controller that does not ``keep_box``
        gets the relaxed box (the networks keep it: their projection never fails)."""
        box, hard = self.box(q_seen)
        rd, qp, qp_true = problems(*data, box, out)
        if not self.feasible(qp):
            hard = True
            if not keep_box:
                rd, qp, qp_true = problems(*data, self.relaxed(q_seen), out)
        return rd, qp, qp_true, hard

    def applied(self, w: np.ndarray) -> None:
        """Remember the step's applied command ``[θ̇; k]`` (a non-finite one is ignored)."""
        n = self.prev.shape[0]
        if np.isfinite(w).all():
            self.prev, self.k_prev = np.array(w[:n], dtype=float), float(w[n])
