"""Formulation (5) of docs/design.md §1: the per-step time-optimal QP in ``w = [θ̇; k]``.

    minimize    ½ wᵀ ΥᵀΥ w − χᵀ w          Υ = [J, −ṙ_d],  χ = [0_n; 1]
    subject to  Υ w = b,   θ̇⁻ ≤ θ̇ ≤ θ̇⁺,   k_min ≤ k ≤ k_max

plus the options of docs/design.md §1: a feedback term ``b``, a finite ``k_max``, a lower bound
``k_min`` ≥ 0 (0 in the paper; > 0 under ``k_rate_limit``), a Tikhonov regularization
``(ρ/2)‖w‖²`` and a smoothing term ``(σ/2)(k − k_prev)²`` (σ = 0 in the paper).
``m`` is 3 (position rows) or 6 (orientation rows appended).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numba
import numpy as np
import qpsolvers

from ..errors import ToknetError


def _vector(name: str, value: object, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite-or-inf float vector, or raise naming ``name``."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise ToknetError(f"{name} must be a 1-D vector, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ToknetError(f"{name} must have length {size}, got {arr.shape[0]}")
    if np.isnan(arr).any():
        raise ToknetError(f"{name} contains NaN")
    return arr


class _cached:  # noqa: N801 - used as a decorator, like functools.cached_property
    """A property computed on first access and stored in the instance's ``__dict__`` (which
    then answers every later access): ``functools.cached_property`` without the lock it takes
    on Python 3.11 (~1 µs per first access; a control step reads five of them)."""

    def __init__(self, fn) -> None:
        self.fn, self.name, self.__doc__ = fn, fn.__name__, fn.__doc__

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        value = obj.__dict__[self.name] = self.fn(obj)
        return value


def _stack(v: np.ndarray, x: float) -> np.ndarray:
    """``[v; x]``, a new (len(v) + 1,) float array (``np.append`` without its overhead)."""
    out = np.empty(v.shape[0] + 1)
    out[:-1], out[-1] = v, x
    return out


_NEG_CHI: dict[int, np.ndarray] = {}
#: Sets an attribute past the frozen dataclass's ``__setattr__``.
_set = object.__setattr__


def _neg_chi(size: int) -> np.ndarray:
    """The shared read-only ``−χ`` of length ``size`` (copy it before use)."""
    q = _NEG_CHI.get(size)
    if q is None:
        chi = np.zeros(size)
        chi[-1] = 1.0
        q = _NEG_CHI[size] = -chi
        q.flags.writeable = False
    return q


def _finite(name: str, arr: np.ndarray) -> np.ndarray:
    if not np.isfinite(arr).all():
        raise ToknetError(f"{name} contains NaN or inf")
    return arr


@numba.njit(cache=True)
def _upsilon(J: np.ndarray, rdot_d: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """``Υ = [J, −ṙ_d]``, a new (m, n+1) C-contiguous array (:func:`upsilon_into`)."""
    U = np.empty((J.shape[0], J.shape[1] + 1))
    upsilon_into(J, rdot_d, U)
    return U


@numba.njit(cache=True, inline="always")
def upsilon_into(J, rdot_d, U):  # pragma: no cover - compiled
    """``U[:] = Υ = [J, −ṙ_d]`` (copies and negations: the bits of numpy's ``U[:, :-1],
    U[:, -1] = J, -rdot_d``)."""
    m, n = J.shape
    for i in range(m):
        for j in range(n):
            U[i, j] = J[i, j]
        U[i, n] = -rdot_d[i]


@numba.njit(cache=True)
def _hessian(U: np.ndarray, rho: float, sigma: float) -> np.ndarray:  # pragma: no cover
    """P = ΥᵀΥ + ρI, plus σ at [k, k], a new array (:func:`hessian_into`)."""
    P = np.empty((U.shape[1], U.shape[1]))
    hessian_into(U, rho, sigma, P)
    return P


@numba.njit(cache=True, inline="always")
def hessian_into(U, rho, sigma, P):  # pragma: no cover - compiled
    """``P[:] = ΥᵀΥ + ρI``, plus σ at [k, k]: each entry ``Σᵢ Υᵢₐ Υᵢᵦ`` summed over the rows
    in order, P exactly symmetric (the loop's compiled step and every QP's
    :attr:`KinematicQP.hessian` are this one code: the same bits)."""
    m, n1 = U.shape
    for a in range(n1):
        for b in range(a, n1):
            v = 0.0
            for i in range(m):
                v += U[i, a] * U[i, b]
            P[a, b] = v
            P[b, a] = v
    if rho > 0:
        for a in range(n1):
            P[a, a] += rho
    if sigma > 0:
        P[n1 - 1, n1 - 1] += sigma


def _linear(size: int, sigma: float, k_prev: float) -> np.ndarray:
    """q = −χ of length ``size`` (its signed zeros), minus σ·k_prev at k, a new array."""
    q = _neg_chi(size).copy()
    if sigma > 0:
        q[-1] -= sigma * k_prev
    return q


@dataclass(frozen=True)
class KinematicQP:
    """The data of one control step; everything a solver of (5) or a network needs.

    Treat it and the arrays it returns (``upsilon``, ``lb``, ``ub``, ``chi`` are cached) as
    read-only.

    Attributes:
        J: end-effector Jacobian, (m, n), position rows first, world-aligned [m/rad].
        rdot_d: nominal end-effector velocity ``dr_d/ds``, (m,) [m/s].
        lower, upper: joint velocity limits θ̇⁻, θ̇⁺, (n,) [rad/s].
        b: equality right-hand side, (m,) [m/s] (0 in the paper; ``K_p (r_d − r)`` with feedback).
        k_max: upper bound on the speed factor k [-] (``inf`` in the paper).
        rho: Tikhonov regularization weight ρ ≥ 0 of the optional ``(ρ/2)‖w‖²`` term.
        pos_error: ``r_d(s) − r(θ)``, (m,) [m], used by the feedback comparison network (32).
        k_min: lower bound on k [-], 0 ≤ k_min ≤ k_max (0 in the paper).
        sigma: smoothing weight σ ≥ 0 of the optional ``(σ/2)(k − k_prev)²`` term.
        k_prev: the previous step's k [-], the smoothing term's anchor.
        G, h_G: optional general inequality rows ``G w ≤ h_G`` on ``w = [θ̇; k]``, (r, n+1)
            and (r,) (the torque limit's polytope under ``torque_limit``, rows in rad/s:
            :func:`~toknet_bench.problem.dynamics.torque_rows`); ``None``: no rows, (5) as
            above.
    """

    #: False: (5) itself; True on the box-keeping fallback of an infeasible step
    #: (:class:`toknet_bench.loop.limits.BoxLeastSquares`, another QP on the same data).
    least_squares = False

    J: np.ndarray
    rdot_d: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    b: np.ndarray = field(default=None)  # type: ignore[assignment]
    k_max: float = math.inf
    rho: float = 0.0
    pos_error: np.ndarray = field(default=None)  # type: ignore[assignment]
    k_min: float = 0.0
    sigma: float = 0.0
    k_prev: float = 0.0
    G: np.ndarray | None = None
    h_G: np.ndarray | None = None

    def __post_init__(self) -> None:
        J = np.asarray(self.J, dtype=float)
        if J.ndim != 2:
            raise ToknetError(f"J must be a 2-D matrix, got shape {J.shape}")
        m, n = J.shape
        _finite("J", J)
        rdot = _finite("rdot_d", _vector("rdot_d", self.rdot_d, m))
        lower = _vector("lower", self.lower, n)
        upper = _vector("upper", self.upper, n)
        if (lower > upper).any():
            i = int(np.argmax(lower > upper))
            raise ToknetError(f"lower > upper at joint {i}: {lower[i]} > {upper[i]}")
        b = np.zeros(m) if self.b is None else _finite("b", _vector("b", self.b, m))
        e = (
            np.zeros(m)
            if self.pos_error is None
            else _finite("pos_error", _vector("pos_error", self.pos_error, m))
        )
        k_max = float(self.k_max)
        if math.isnan(k_max) or k_max <= 0:
            raise ToknetError(f"k_max must be > 0 (inf allowed), got {self.k_max}")
        rho = float(self.rho)
        if not math.isfinite(rho) or rho < 0:
            raise ToknetError(f"rho must be a finite number >= 0, got {self.rho}")
        k_min, sigma, k_prev = float(self.k_min), float(self.sigma), float(self.k_prev)
        if not (math.isfinite(k_min) and 0.0 <= k_min <= k_max):
            raise ToknetError(f"k_min must be finite with 0 <= k_min <= k_max, got {self.k_min}")
        if not (math.isfinite(sigma) and sigma >= 0 and math.isfinite(k_prev)):
            raise ToknetError(f"sigma must be finite >= 0 and k_prev finite, got "
                              f"{self.sigma}, {self.k_prev}")
        for name, value in (
            ("J", J),
            ("rdot_d", rdot),
            ("lower", lower),
            ("upper", upper),
            ("b", b),
            ("pos_error", e),
            ("k_max", k_max),
            ("rho", rho),
            ("k_min", k_min),
            ("sigma", sigma),
            ("k_prev", k_prev),
        ):
            object.__setattr__(self, name, value)
        _check_rows(self)

    @classmethod
    def trusted(
        cls, J: np.ndarray, rdot_d: np.ndarray, lower: np.ndarray, upper: np.ndarray,
        b: np.ndarray, k_max: float, rho: float, pos_error: np.ndarray,
        k_min: float = 0.0, sigma: float = 0.0, k_prev: float = 0.0,
        G: np.ndarray | None = None, h_G: np.ndarray | None = None,
    ) -> KinematicQP:
        """Build without validation, for the control loop's hot path (float arrays of the
        right shapes, checked once by the caller)."""
        qp = object.__new__(cls)
        _set(qp, "__dict__", {"J": J, "rdot_d": rdot_d, "lower": lower, "upper": upper,
                              "b": b, "k_max": k_max, "rho": rho, "pos_error": pos_error,
                              "k_min": k_min, "sigma": sigma, "k_prev": k_prev})
        if G is not None:  # rows present (without them G, h_G are the class's None)
            qp.__dict__.update(G=G, h_G=h_G)
        return qp

    def copy(self) -> KinematicQP:
        """The same QP on copies of its arrays, without the cached derived ones (for work
        deferred past the step that built it: the loop's buffers may be reused)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        return KinematicQP.trusted(**{k: v.copy() if isinstance(v, np.ndarray) else v
                                      for k, v in d.items()})

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.J.shape[1]

    @property
    def m(self) -> int:
        """Number of task rows (3 or 6)."""
        return self.J.shape[0]

    @_cached
    def upsilon(self) -> np.ndarray:
        """``Υ = [J, −ṙ_d]``, (m, n+1), C-contiguous."""
        return _upsilon(self.J, self.rdot_d)

    @_cached
    def lb(self) -> np.ndarray:
        """Lower bounds on ``w``: ``[θ̇⁻; k_min]``."""
        return _stack(self.lower, self.k_min)

    @_cached
    def ub(self) -> np.ndarray:
        """Upper bounds on ``w``: ``[θ̇⁺; k_max]``."""
        return _stack(self.upper, self.k_max)

    @_cached
    def chi(self) -> np.ndarray:
        """``χ = [0_n; 1]``."""
        chi = np.zeros(self.n + 1)
        chi[-1] = 1.0
        return chi

    @_cached
    def hessian(self) -> np.ndarray:
        """The objective's P = ΥᵀΥ + ρI, plus σ at [k, k] (a fresh array, (n+1, n+1))."""
        return _hessian(self.upsilon, self.rho, self.sigma)

    @_cached
    def linear(self) -> np.ndarray:
        """The objective's q = −χ (``[−0; …; −0; −1]``, the bits of ``-chi``), minus σ·k_prev
        at k, (n+1,), a fresh array."""
        return _linear(self.J.shape[1] + 1, self.sigma, self.k_prev)

    def objective(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(P, q, Υ)`` (:attr:`hessian`, :attr:`linear`, :attr:`upsilon`, the same cached
        arrays) in one call: a QP solver's per-step data without three property lookups
        (docs/design.md §5, "Step budget")."""
        d = self.__dict__
        U = d.get("upsilon")
        if U is None:
            U = d["upsilon"] = _upsilon(d["J"], d["rdot_d"])
        P = d.get("hessian")
        if P is None:
            P = d["hessian"] = _hessian(U, d["rho"], d["sigma"])
        q = d.get("linear")
        if q is None:
            q = d["linear"] = _linear(U.shape[1], d["sigma"], d["k_prev"])
        return P, q, U

    def to_problem(self) -> qpsolvers.Problem:
        """Formulation (5) as a ``qpsolvers.Problem`` (P = :attr:`hessian`, q = :attr:`linear`,
        A = Υ; with rows, G = :attr:`G`, h = :attr:`h_G`)."""
        if self.G is not None:
            return qpsolvers.Problem(self.hessian.copy(), self.linear.copy(), self.G.copy(),
                                     self.h_G.copy(), self.upsilon, self.b.copy(), self.lb,
                                     self.ub)
        return qpsolvers.Problem(self.hessian.copy(), self.linear.copy(), None, None,
                                 self.upsilon, self.b.copy(), self.lb, self.ub)

    def residuals(self, w: np.ndarray) -> tuple[float, float]:
        """Return (bound violation, ‖Υw − b‖∞) of a candidate ``w``; NaN → inf. Computed from
        J, ṙ_d and the bounds directly (no Υ, lb, ub built, compiled): the loop calls it every
        step. With rows, the bound violation includes theirs, max(G w − h_G)⁺ [rad/s]."""
        if type(w) is not np.ndarray or w.dtype != np.float64:
            w = np.asarray(w, dtype=float)
        J = self.J
        if w.shape != (J.shape[1] + 1,):
            return math.inf, math.inf
        if not J.flags.c_contiguous:
            J = np.ascontiguousarray(J)
        res = _residuals(J, self.rdot_d, self.b, self.lower, self.upper, float(self.k_min),
                         float(self.k_max), w)
        if self.G is not None:
            return max(res[0], self.row_violation(w)), res[1]
        return res

    def row_violation(self, w: np.ndarray) -> float:
        """max(G w − h_G)⁺ of a candidate ``w`` [the rows' units; rad/s for the torque rows]
        (0.0 without rows, inf for a non-finite or misshapen ``w``)."""
        if self.G is None:
            return 0.0
        w = np.asarray(w, dtype=float)
        if w.shape != (self.G.shape[1],) or not np.isfinite(w).all():
            return math.inf
        return float(max(0.0, np.max(self.G @ w - self.h_G, initial=0.0)))


def _check_rows(qp: KinematicQP) -> None:
    """Validate and set ``qp``'s rows G (r, n+1), h_G (r,): both or neither, G finite, h_G
    without NaN (+inf: a row that never binds); raises :class:`ToknetError` naming the field."""
    G, h = qp.G, qp.h_G
    if G is None and h is None:
        return
    if G is None or h is None:
        raise ToknetError("G and h_G must be given together")
    G = _finite("G", np.asarray(G, dtype=float))
    if G.ndim != 2 or G.shape[1] != qp.n + 1:
        raise ToknetError(f"G must have shape (r, {qp.n + 1}), got {G.shape}")
    h = _vector("h_G", h, G.shape[0])
    _set(qp, "G", G)
    _set(qp, "h_G", h)


@numba.njit(cache=True)
def _residuals(J, rdot, b, lower, upper, k_min, k_max, w):  # pragma: no cover - compiled
    """Compiled core of :meth:`KinematicQP.residuals`: (bound violation, ‖Jθ̇ − kṙ_d − b‖∞);
    (inf, inf) when ``w`` is not finite."""
    m, n = J.shape
    for x in w:
        if not math.isfinite(x):
            return math.inf, math.inf
    k = w[n]
    bound = max(0.0, k_min - k, k - k_max)
    for j in range(n):
        bound = max(bound, lower[j] - w[j], w[j] - upper[j])
    Jth = np.dot(J, w[:n])  # BLAS, as numpy's J @ θ̇: the same bits
    eq = 0.0
    for i in range(m):
        eq = max(eq, abs(Jth[i] - k * rdot[i] - b[i]))
    return bound, eq
