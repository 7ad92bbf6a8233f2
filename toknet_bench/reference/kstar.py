"""The exact reference ``k*``: the linear program equivalent to formulation (5).

On the feasible set ``Υw = b`` the quadratic term of (5) is the constant ½‖b‖², so (5) has the
optimal ``k`` of the LP ``max k s.t. Jθ̇ − k ṙ_d = b, θ̇⁻ ≤ θ̇ ≤ θ̇⁺, 0 ≤ k ≤ k_max``
(docs/design.md §1; ``0`` is ``k_min`` when the step bounds k from below, §5). Three exact
methods solve it:

- ``closed-form`` (:func:`fast_optimal_k`, m = 3): the largest ``k`` with ``kṙ_d + b`` in the
  zonotope ``Z = {Jθ̇ : θ̇⁻ ≤ θ̇ ≤ θ̇⁺}``, from Z's facets (compiled, about a microsecond). It
  falls back to ``daqp`` when Z is not full-dimensional (rank-deficient or nearly flat J),
  for m = 6 and for n > :data:`CLOSED_FORM_MAX_JOINTS` joints, and says so. It returns k
  only, no ``w``.
- ``daqp``: DAQP's active-set method, with ``w*`` snapped to an optimal vertex.
- ``highs``: HiGHS's dual simplex.

:func:`check_reference` runs two of them (DAQP and HiGHS by default) and compares their k*.
The regularization ρ of (5) does not enter: k* is the LP's optimum, the value against which a
regularized solver's optimality loss is measured (docs/design.md §1).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from functools import cache

import daqp
import highspy
import numba
import numpy as np

from ..errors import ToknetError
from ..problem.formulation import KinematicQP, _neg_chi

METHODS = ("closed-form", "daqp", "highs")
#: Feasibility tolerance of the DAQP and HiGHS methods [same units as the constraint].
EXACT_TOL = 1e-10
#: The closed form falls back to DAQP when Z is flatter than this: the largest
#: |det(gᵢ, gⱼ, gₗ)| over generator triples, divided by (max ‖gₗ‖)³, is below it [-].
FLAT_TOL = 1e-9
#: The closed form enumerates Z's facet normals, n² pairs of columns at O(n) each: past this
#: many joints DAQP's LP is the faster exact method and the closed form falls back to it
#: (best of 5 on chain-N's start pose, one core: closed form 31 µs, DAQP 50 µs at n = 28;
#: 83 and 53 µs at n = 40; 29 ms and 2.2 ms at n = 224).
CLOSED_FORM_MAX_JOINTS = 32
#: DAQP's proximal-iterate tolerance for an LP with rows (its default 1e-6 stopped 2e-7 to
#: 2e-6 relative short of HiGHS's k* on torque-limited Panda steps; at 1e-12 the two agree
#: to ~1e-16, measured on those steps).
ROWS_ETA_PROX = 1e-12
_DAQP_EQ = 5  # DAQP's "equality constraint" sense flag
_OPTIMAL, _UNBOUNDED, _INFEASIBLE, _FALLBACK = 0, 1, 2, 3
_STATUS = ("optimal", "unbounded", "infeasible")


@dataclass(frozen=True)
class ReferenceSolution:
    """Result of one exact LP solve.

    Attributes:
        k: optimal speed factor k* (``inf`` when unbounded, ``nan`` when infeasible or on error).
        w: a feasible optimal ``[θ̇; k*]`` (n+1,), ``None`` unless ``status == "optimal"``.
        status: ``optimal`` | ``unbounded`` | ``infeasible`` | ``error``.
        method: the method that produced ``k``: ``closed-form``, ``daqp`` or ``highs``.
        message: the solver's status text.
        time_s: wall time of the call [s].
        fell_back: the ``closed-form`` route was asked for but DAQP produced ``k`` (degenerate
            Z or m = 6; see :func:`fast_optimal_k`).

    The ``closed-form`` route returns ``w = None`` (it computes k only).
    """

    k: float
    w: np.ndarray | None
    status: str
    method: str
    message: str
    time_s: float
    fell_back: bool = False


@dataclass(frozen=True)
class ReferenceCheck:
    """Two exact methods on one LP and whether their k* agree."""

    first: ReferenceSolution
    second: ReferenceSolution
    rel_diff: float
    agree: bool


def _trivial_solution(qp: KinematicQP, method: str, t0: float) -> ReferenceSolution | None:
    """The LP's solution when ṙ_d = 0 with k_max = inf (unbounded if θ̇ can meet b at all),
    else None (not that case)."""
    if math.isfinite(qp.k_max) or qp.rdot_d.any():  # .any(): some ṙ_d entry ≠ 0
        return None
    if not np.any(qp.b != 0) and (qp.lower <= 0).all() and (qp.upper >= 0).all():
        return ReferenceSolution(
            math.inf,
            None,
            "unbounded",
            method,
            "rdot_d = 0 and k_max = inf: k is unbounded",
            time.perf_counter() - t0,
        )
    # b ≠ 0: feasibility decides; solve with k pinned to 0 to learn it
    pinned = KinematicQP(qp.J, qp.rdot_d, qp.lower, qp.upper, qp.b, k_max=1.0)
    sol = solve_reference(pinned, method)
    status = "unbounded" if sol.status == "optimal" else sol.status
    k = math.inf if status == "unbounded" else math.nan
    return ReferenceSolution(k, None, status, method, sol.message, time.perf_counter() - t0)


@numba.njit(cache=True)
def _clip(w, lb, ub):  # pragma: no cover - compiled
    """``np.clip(w, lb, ub)``, bit for bit (NaN kept, ±0 as numpy's ``x > lo ? x : lo`` gives)."""
    out = np.empty(w.shape[0])
    for i in range(w.shape[0]):
        t = w[i] if (math.isnan(w[i]) or w[i] > lb[i]) else lb[i]
        out[i] = t if (math.isnan(t) or t < ub[i]) else ub[i]
    return out


@numba.njit(cache=True)
def _purify(U, lb, ub, b, w, tol, feas_tol):  # pragma: no cover - compiled
    """Compiled core of :func:`_polish_vertex`: (the vertex, True), or (``w`` unchanged,
    False) where no certified vertex is found; either clipped into [lb, ub] (a new array)."""
    v, ok = _vertex(U, lb, ub, b, w, tol, feas_tol)
    return _clip(v, lb, ub), ok


@numba.njit(cache=True)
def _vertex(U, lb, ub, b, w, tol, feas_tol):  # pragma: no cover - compiled
    """The purification itself; returns (vertex, ok), ``w`` itself when not ok."""
    m, N = U.shape
    v = np.minimum(np.maximum(w.copy(), lb), ub)
    fixed = np.zeros(N, dtype=np.bool_)
    for i in range(N):
        if v[i] - lb[i] <= tol * max(1.0, abs(lb[i])):
            v[i] = lb[i]
            fixed[i] = True
        elif np.isfinite(ub[i]) and ub[i] - v[i] <= tol * max(1.0, abs(ub[i])):
            v[i] = ub[i]
            fixed[i] = True
    for _ in range(N):
        free = np.flatnonzero(~fixed)
        nf = free.size
        if nf <= m:
            break
        sub = np.ascontiguousarray(U[:, free])
        full = np.zeros((nf, nf))  # pad to square so the SVD yields the whole null space
        full[:m, :] = sub
        d = np.linalg.svd(full)[2][nf - 1]
        if free[nf - 1] == N - 1 and d[nf - 1] < 0:  # never decrease k
            d = -d
        best, j = np.inf, -1
        for jj in range(nf):
            i = free[jj]
            if d[jj] > 1e-14:
                room = (ub[i] - v[i]) / d[jj]
            elif d[jj] < -1e-14:
                room = (lb[i] - v[i]) / d[jj]
            else:
                continue
            if room < best:
                best, j = room, jj
        if j < 0 or not np.isfinite(best):
            return w, False
        for jj in range(nf):
            v[free[jj]] += best * d[jj]
        i = free[j]
        v[i] = ub[i] if d[j] > 0 else lb[i]
        fixed[i] = True
    free = np.flatnonzero(~fixed)
    if free.size != m:
        return w, False
    fx = np.flatnonzero(fixed)
    cols = np.ascontiguousarray(U[:, free])
    rhs = b - np.ascontiguousarray(U[:, fx]) @ v[fx]
    if abs(np.linalg.det(cols)) < 1e-14:
        return w, False
    v[free] = np.linalg.solve(cols, rhs)
    c = np.zeros(N)
    c[N - 1] = -1.0  # minimize −k
    y = np.linalg.solve(np.ascontiguousarray(cols.T), c[free])
    reduced = c - U.T @ y
    for i in range(N):
        if fixed[i]:
            if v[i] <= lb[i] and reduced[i] < -tol:
                return w, False
            if v[i] >= ub[i] and reduced[i] > tol:
                return w, False
        if v[i] < lb[i] - feas_tol or v[i] > ub[i] + feas_tol:
            return w, False
    if v[N - 1] < w[N - 1]:
        return w, False
    return np.minimum(np.maximum(v, lb), ub), True


@numba.njit(cache=True, inline="always")
def _support_sums(C, H, cnt, J, upper, lower, fw, sym, flat):  # pragma: no cover - compiled
    """For the ``cnt`` unit normals c in ``C``'s rows 0-2: ``H[0]`` += h(c) = Σₗ max(aθ̇⁺ₗ,
    aθ̇⁻ₗ), ``H[1]`` += h(−c) = −Σₗ min(aθ̇⁺ₗ, aθ̇⁻ₗ) (a = cᵀJₗ, summed in the order of l), and
    ``H[2]`` (fⱼ on entry) becomes fⱼ · maxₗ |a|·fₗ: the pair's largest |det(gᵢ, gⱼ, gₗ)| over
    ‖cᵢⱼ‖fᵢ. The loop over l is the outer one, so that the normals' sums run side by side
    (independent chains, the same bits as one normal at a time). ``sym``: θ̇⁻ = −θ̇⁺, where
    a·θ̇⁻ₗ = −(a·θ̇⁺ₗ) exactly, so both sums are Σₗ |aθ̇⁺ₗ|, summed once (the same bits).
    ``flat`` False: Z is known to be full-dimensional already; ``H[2]`` is left as it is."""
    for p in range(cnt):
        H[3, p] = 0.0  # maxₗ |a|·fₗ
    if sym:
        for l in range(J.shape[1]):
            j0, j1, j2, u, f = J[0, l], J[1, l], J[2, l], upper[l], fw[l]
            for p in range(cnt):
                a = C[0, p] * j0 + C[1, p] * j1 + C[2, p] * j2
                H[0, p] += abs(a * u)
                if flat:
                    v = abs(a) * f
                    H[3, p] = v if v > H[3, p] else H[3, p]
        for p in range(cnt):
            H[1, p] = H[0, p]
            H[2, p] *= H[3, p]
        return
    for l in range(J.shape[1]):
        j0, j1, j2, u, w, f = J[0, l], J[1, l], J[2, l], upper[l], lower[l], fw[l]
        for p in range(cnt):
            a = C[0, p] * j0 + C[1, p] * j1 + C[2, p] * j2
            au, al = a * u, a * w
            big = au >= al  # max and min as selects (the same values: no NaN here)
            H[0, p] += au if big else al
            H[1, p] -= al if big else au
            if flat:
                v = abs(a) * f
                H[3, p] = v if v > H[3, p] else H[3, p]
    for p in range(cnt):
        H[2, p] *= H[3, p]


@numba.njit(cache=True)
def zonotope_k(J, rdot, lower, upper, b, k_max, flat_tol, k_min):  # pragma: no cover
    """Compiled core of :func:`fast_optimal_k` for a 3-row J; returns (k, code).

    Every unit normal c = (Jᵢ × Jⱼ)/‖Jᵢ × Jⱼ‖ (both signs) gives the half-space
    ``cᵀx ≤ h(c) = Σₗ max(cᵀJₗθ̇⁺ₗ, cᵀJₗθ̇⁻ₗ)`` containing Z, hence the linear condition
    ``k cᵀṙ_d ≤ h(c) − cᵀb`` on k. For a full-dimensional Z these normals include every facet
    normal, so the conditions are exact: k ranges over an interval [lo, hi] ∩ [k_min, k_max].
    Pairs involving a zero generator (a zero column or θ̇⁺ₗ = θ̇⁻ₗ) or two parallel columns are
    skipped; a flat Z (flatness below ``flat_tol``) returns code ``_FALLBACK``, and so does a
    J of more than :data:`CLOSED_FORM_MAX_JOINTS` columns (without computing anything).
    """
    n = J.shape[1]
    if n > CLOSED_FORM_MAX_JOINTS:
        return math.nan, _FALLBACK
    work = np.empty((11, n))  # one allocation for the rows below
    sym = True  # a box symmetric about 0 (_support_sums)
    for l in range(n):
        sym = sym and lower[l] == -upper[l]
    cn = work[0]  # column norms
    gw = work[1]  # generator norms ‖Jₗ‖(θ̇⁺ₗ − θ̇⁻ₗ)/2
    fw = work[2]  # gwₗ/‖Jₗ‖ (0 for a zero generator): |det(gᵢ, gⱼ, gₗ)| = ‖cᵢⱼ‖|a|fᵢfⱼfₗ
    zscale = 0.0
    gmax = 0.0
    for l in range(n):
        cn[l] = math.sqrt(J[0, l] ** 2 + J[1, l] ** 2 + J[2, l] ** 2)
        gw[l] = 0.5 * cn[l] * (upper[l] - lower[l])
        fw[l] = gw[l] / cn[l] if gw[l] > 0.0 else 0.0
        gmax = max(gmax, gw[l])
        zscale += cn[l] * max(abs(lower[l]), abs(upper[l]))
    rn = math.sqrt(rdot[0] ** 2 + rdot[1] ** 2 + rdot[2] ** 2)
    bn = math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)
    tol = 1e-12 * (zscale + bn)  # distance tolerance [m/s]
    lo, hi = k_min, k_max
    feasible = True
    flat = 0.0
    C = work[3:7]  # one i's unit normals c = cᵢⱼ/‖cᵢⱼ‖ (rows 0-2) and ‖cᵢⱼ‖ (row 3)
    H = work[7:11]  # their h(c), h(−c), fⱼ·maxₗ |a|·fₗ and work (_support_sums)
    for i in range(n):
        if gw[i] == 0.0:
            continue
        cnt = 0
        for j in range(i + 1, n):
            if gw[j] == 0.0:
                continue
            c0 = J[1, i] * J[2, j] - J[2, i] * J[1, j]
            c1 = J[2, i] * J[0, j] - J[0, i] * J[2, j]
            c2 = J[0, i] * J[1, j] - J[1, i] * J[0, j]
            norm = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
            if norm == 0.0:
                continue
            C[0, cnt], C[1, cnt], C[2, cnt], C[3, cnt] = c0 / norm, c1 / norm, c2 / norm, norm
            fw_j = fw[j]
            H[0, cnt], H[1, cnt], H[2, cnt] = 0.0, 0.0, fw_j  # (row 2 keeps fⱼ until the end)
            cnt += 1
        check = flat < flat_tol * gmax**3  # the flatness test still open
        _support_sums(C, H, cnt, J, upper, lower, fw, sym, check)
        for p in range(cnt):
            c0, c1, c2 = C[0, p], C[1, p], C[2, p]
            hp, hm = H[0, p], H[1, p]
            if check:
                flat = max(flat, C[3, p] * fw[i] * H[2, p])
            cr = c0 * rdot[0] + c1 * rdot[1] + c2 * rdot[2]
            cb = c0 * b[0] + c1 * b[1] + c2 * b[2]
            for sign in (1.0, -1.0):
                slack = (hp - cb) if sign > 0 else (hm + cb)  # h(±c) − (±c)ᵀb
                r = sign * cr
                if abs(r) <= 1e-14 * rn:  # ṙ_d along the facet: no bound on k
                    if slack < -tol:
                        feasible = False
                elif r > 0.0:
                    hi = min(hi, slack / r)
                else:
                    lo = max(lo, slack / r)
    if gmax == 0.0 or flat < flat_tol * gmax**3:
        return math.nan, _FALLBACK
    if not feasible or (rn > 0.0 and lo > hi + tol / rn):
        return math.nan, _INFEASIBLE
    if math.isinf(hi):
        return math.inf, _UNBOUNDED
    return max(hi, k_min), _OPTIMAL


def fast_optimal_k(
    J: np.ndarray,
    rdot_d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    b: np.ndarray | None = None,
    k_max: float = math.inf,
    k_min: float = 0.0,
) -> tuple[float, str, bool]:
    """k* by the closed form, for the control loop's hot path; returns (k, status, fell_back).

    ``k``: the largest k in [k_min, k_max] (0 ≤ k_min ≤ k_max) with
    ``kṙ_d + b ∈ Z = {Jθ̇ : θ̇⁻ ≤ θ̇ ≤ θ̇⁺}`` (``inf`` when unbounded, ``nan`` when infeasible);
    ``status``: ``optimal`` | ``unbounded`` | ``infeasible`` (| ``error`` from DAQP);
    ``fell_back``: DAQP computed it because J has 6 rows, more than
    :data:`CLOSED_FORM_MAX_JOINTS` columns, or Z is not full-dimensional (J of rank < 3, or
    Z flatter than :data:`FLAT_TOL`).
    Zero columns, parallel columns, asymmetric limits, b ≠ 0, ṙ_d = 0 and finite ``k_max`` are
    handled exactly. Inputs are float arrays of matching shapes (J (m, n) [m/rad], ṙ_d and b
    (m,) [m/s], limits (n,) [rad/s]) and are not validated; :func:`optimal_k` validates.
    """
    if b is None:
        b = np.zeros(J.shape[0])
    if J.shape[0] == 3:
        k, code = zonotope_k(J, rdot_d, lower, upper, b, float(k_max), FLAT_TOL, float(k_min))
        if code != _FALLBACK:
            return k, _STATUS[code], False
    sol = solve_reference(KinematicQP(J, rdot_d, lower, upper, b, k_max, k_min=k_min), "daqp")
    return sol.k, sol.status, True


def _solve_closed_form(qp: KinematicQP) -> ReferenceSolution:
    t0 = time.perf_counter()
    k, status, fell_back = fast_optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper, qp.b, qp.k_max,
                                          qp.k_min)
    method = "daqp" if fell_back else "closed-form"
    text = f"{status} (closed form fell back to DAQP)" if fell_back else status
    return ReferenceSolution(k, None, status, method, text, time.perf_counter() - t0, fell_back)


def _polish_vertex(qp: KinematicQP, w: np.ndarray) -> np.ndarray:
    """Move an LP solution to an optimal vertex (purification, as in a crossover step), then
    clip it into the box (a new array).

    DAQP's proximal-point LP iterations can stop ~1e-9 relative short of the optimum, off a
    vertex. While more variables are free than there are equalities, step along a null-space
    direction of the free columns that does not decrease k until a bound becomes active; then
    solve the m equalities for the free variables exactly. The vertex is kept only if it is
    feasible and its reduced costs certify optimality; otherwise ``w`` is kept. Either is
    clipped into [lb, ub] as ``np.clip`` does (DAQP's own iterate can sit ~1e-15 outside).
    """
    return _purify(np.ascontiguousarray(qp.upsilon), qp.lb, qp.ub, qp.b,
                   np.ascontiguousarray(w, dtype=float), 1e-9, EXACT_TOL)[0]


def _norm(x: np.ndarray) -> np.float64:
    """``np.linalg.norm(x)`` (the 2-norm; Frobenius for a matrix) by its own operations, √(x·x)
    of x raveled in memory order, without its Python overhead [the units of x]."""
    x = x.ravel(order="K")
    return np.sqrt(x.dot(x))


@cache
def _daqp_sense(n1: int, m: int) -> np.ndarray:
    """DAQP's constraint senses: n1 bounds (0, inequality), then m equality rows; read-only,
    copied for each call (DAQP takes writable buffers)."""
    sense = np.zeros(n1 + m, dtype=np.int32)
    sense[n1:] = _DAQP_EQ
    sense.flags.writeable = False
    return sense


def _solve_daqp(qp: KinematicQP) -> ReferenceSolution:
    t0 = time.perf_counter()
    n1 = qp.n + 1
    upper = np.concatenate((qp.ub, qp.b))
    if not math.isfinite(qp.k_max):
        # DAQP's proximal LP iterations need finite bounds. k‖ṙ_d‖ = ‖Jθ̇ − b‖ bounds k by
        # (‖J‖_F‖θ̇‖_max + ‖b‖)/‖ṙ_d‖ (as ‖J‖₂ ≤ ‖J‖_F); twice that can never be active.
        vmax = _norm(np.maximum(np.abs(qp.lower), np.abs(qp.upper)))
        k_bound = (_norm(qp.J) * vmax + _norm(qp.b)) / _norm(qp.rdot_d)
        upper[n1 - 1] = 2.0 * k_bound + 1.0
    x, _, flag, _ = daqp.solve(
        None, _neg_chi(n1).copy(), np.ascontiguousarray(qp.upsilon), upper,
        np.concatenate((qp.lb, qp.b)), _daqp_sense(n1, qp.m).copy(), primal_tol=EXACT_TOL,
        iter_limit=10000,
    )
    dt = time.perf_counter() - t0
    if flag == 1:
        # snap to the vertex; clip what DAQP returns into the box (a ≤ 1e-10 move)
        w = _polish_vertex(qp, x)
        return ReferenceSolution(float(w[-1]), w, "optimal", "daqp", "optimal", dt)
    if flag == -1:
        return ReferenceSolution(
            math.nan, None, "infeasible", "daqp", "infeasible (exitflag -1)", dt
        )
    if flag == -3:
        return ReferenceSolution(math.inf, None, "unbounded", "daqp", "unbounded (exitflag -3)", dt)
    return ReferenceSolution(math.nan, None, "error", "daqp", f"DAQP exitflag {flag}", dt)


@cache
def _highs() -> highspy.Highs:
    """One quiet HiGHS instance per process, reused (each call passes a fresh model)."""
    sys.stdout.flush()
    saved = os.dup(1)  # HiGHS prints a banner from its constructor, before options apply
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    h.setOptionValue("output_flag", False)
    h.setOptionValue("solver", "simplex")
    h.setOptionValue("presolve", "off")  # m ≤ 6 dense rows: presolve finds nothing to remove
    # and took half the check's time (118 µs of it at chain-28)
    h.setOptionValue("primal_feasibility_tolerance", EXACT_TOL)
    h.setOptionValue("dual_feasibility_tolerance", EXACT_TOL)
    h.setOptionValue("time_limit", HIGHS_TIME_LIMIT)
    return h


@cache
def _highs_pattern(m: int, n1: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The constant part of the LP passed to HiGHS for an (m, n1) Υ, read-only: the column
    starts (n1+1,) and row indices (m·n1,) of a dense column-wise matrix, and the integrality
    of n1 continuous columns (all 0, ``kContinuous``)."""
    arrays = (np.arange(0, m * n1 + 1, m, dtype=np.int32),
              np.tile(np.arange(m, dtype=np.int32), n1), np.zeros(n1, dtype=np.int32))
    for a in arrays:
        a.flags.writeable = False
    return arrays


_COLWISE, _MINIMIZE = int(highspy.MatrixFormat.kColwise), int(highspy.ObjSense.kMinimize)
_H_OPTIMAL, _H_INFEASIBLE = highspy.HighsModelStatus.kOptimal, highspy.HighsModelStatus.kInfeasible
_H_UNBOUNDED = (highspy.HighsModelStatus.kUnbounded,
                highspy.HighsModelStatus.kUnboundedOrInfeasible)


def _solve_highs(qp: KinematicQP) -> ReferenceSolution:
    """HiGHS's simplex on ``min −k s.t. Υw = b, lb ≤ w ≤ ub`` (Υ dense, column-wise), the LP
    passed as arrays (``Highs.passModel``'s pointer form: the data a ``HighsLp`` would carry,
    plus an all-continuous integrality)."""
    t0 = time.perf_counter()
    n1, m = qp.n + 1, qp.m
    h = _highs()
    start, index, continuous = _highs_pattern(m, n1)
    ub = qp.ub
    h.passModel(n1, m, m * n1, _COLWISE, _MINIMIZE, 0.0, _neg_chi(n1), qp.lb,
                np.where(np.isfinite(ub), ub, highspy.kHighsInf), qp.b, qp.b, start, index,
                qp.upsilon.T.ravel(), continuous)
    run_highs(h)
    return _highs_result(h, time.perf_counter() - t0)


def _solve_highs_rows(qp: KinematicQP) -> ReferenceSolution:
    """HiGHS's simplex on ``min −k s.t. Υw = b, G w ≤ h_G, lb ≤ w ≤ ub`` (the LP of a QP with
    rows, :attr:`KinematicQP.G`; rows [Υ; G] dense, column-wise)."""
    t0 = time.perf_counter()
    n1, m, r = qp.n + 1, qp.m, qp.G.shape[0]
    h = _highs()
    A = np.vstack((qp.upsilon, qp.G))
    inf = highspy.kHighsInf
    row_lo = np.concatenate((qp.b, np.full(r, -inf)))
    row_hi = np.concatenate((qp.b, np.where(np.isfinite(qp.h_G), qp.h_G, inf)))
    rows = m + r
    start, index, continuous = _highs_pattern(rows, n1)
    ub = qp.ub
    h.passModel(n1, rows, rows * n1, _COLWISE, _MINIMIZE, 0.0, _neg_chi(n1), qp.lb,
                np.where(np.isfinite(ub), ub, inf), row_lo, row_hi, start, index,
                A.T.ravel(), continuous)
    _run_without_presolve(h)
    return _highs_result(h, time.perf_counter() - t0)


def _run_without_presolve(h: highspy.Highs) -> None:
    """:func:`run_highs` with HiGHS's presolve off (a step's LP with rows is small and dense:
    presolve cost ~160 of its ~220 µs on the Panda, measured), then its default back."""
    h.setOptionValue("presolve", "off")
    try:
        run_highs(h)
    finally:
        h.setOptionValue("presolve", "choose")


#: HiGHS's time limit per solve [s].
HIGHS_TIME_LIMIT = 10.0


def run_highs(h: highspy.Highs) -> None:
    """``h.run()`` within :data:`HIGHS_TIME_LIMIT` of this solve. HiGHS's ``time_limit``
    counts against the instance's run clock, which adds up over every ``run`` of the one
    process-wide instance (``getRunTime``; highspy has no call that zeroes it): after 10 s
    of HiGHS time in one process every later solve stopped at once with "Time limit
    reached" (measured: a dynamics suite worker's torque-limited runs). The limit is moved
    to the clock's reading plus the per-solve limit before each solve."""
    h.setOptionValue("time_limit", h.getRunTime() + HIGHS_TIME_LIMIT)
    h.run()


def rows_feasible(lb: np.ndarray, ub: np.ndarray, G: np.ndarray, h_G: np.ndarray) -> bool:
    """Whether some w has lb ≤ w ≤ ub and G w ≤ h_G (HiGHS's simplex on a zero objective;
    the box and the rows of a step, without its equality)."""
    n1, r = G.shape[1], G.shape[0]
    h = _highs()
    inf = highspy.kHighsInf
    start, index, continuous = _highs_pattern(r, n1)
    h.passModel(n1, r, r * n1, _COLWISE, _MINIMIZE, 0.0, np.zeros(n1), lb,
                np.where(np.isfinite(ub), ub, inf), np.full(r, -inf),
                np.where(np.isfinite(h_G), h_G, inf), start, index, G.T.ravel(), continuous)
    _run_without_presolve(h)
    return h.getModelStatus() == _H_OPTIMAL


def _highs_result(h: highspy.Highs, dt: float) -> ReferenceSolution:
    """The :class:`ReferenceSolution` of the model HiGHS ``h`` just solved (``dt`` [s])."""
    status = h.getModelStatus()
    text = h.modelStatusToString(status)
    if status == _H_OPTIMAL:
        w = np.array(h.getSolution().col_value, dtype=float)
        return ReferenceSolution(float(w[-1]), w, "optimal", "highs", text, dt)
    if status == _H_INFEASIBLE:
        return ReferenceSolution(math.nan, None, "infeasible", "highs", text, dt)
    if status in _H_UNBOUNDED:
        return ReferenceSolution(math.inf, None, "unbounded", "highs", text, dt)
    return ReferenceSolution(math.nan, None, "error", "highs", text, dt)


def _solve_daqp_rows(qp: KinematicQP) -> ReferenceSolution:
    """DAQP's LP on ``min −k s.t. Υw = b, G w ≤ h_G, lb ≤ w ≤ ub`` (a finite k bound as in
    :func:`_solve_daqp` when k_max = inf; no vertex polish: the purification knows bounds
    and equalities only; instead the proximal iterations run to :data:`ROWS_ETA_PROX`)."""
    t0 = time.perf_counter()
    n1, m, r = qp.n + 1, qp.m, qp.G.shape[0]
    ub = qp.ub.copy()
    if not math.isfinite(qp.k_max):
        vmax = _norm(np.maximum(np.abs(qp.lower), np.abs(qp.upper)))
        ub[n1 - 1] = 2.0 * (_norm(qp.J) * vmax + _norm(qp.b)) / _norm(qp.rdot_d) + 1.0
    sense = np.zeros(n1 + m + r, dtype=np.int32)
    sense[n1:n1 + m] = _DAQP_EQ
    A = np.ascontiguousarray(np.vstack((qp.upsilon, qp.G)))
    upper = np.concatenate((ub, qp.b, np.minimum(qp.h_G, 1e30)))
    lower = np.concatenate((qp.lb, qp.b, np.full(r, -1e30)))
    x, _, flag, _ = daqp.solve(None, _neg_chi(n1).copy(), A, upper, lower, sense,
                               primal_tol=EXACT_TOL, iter_limit=10000, eta_prox=ROWS_ETA_PROX)
    dt = time.perf_counter() - t0
    if flag == 1:
        w = np.clip(x, qp.lb, qp.ub)
        return ReferenceSolution(float(w[-1]), w, "optimal", "daqp", "optimal", dt)
    if flag == -1:
        return ReferenceSolution(math.nan, None, "infeasible", "daqp", "infeasible (exitflag -1)",
                                 dt)
    if flag == -3:
        return ReferenceSolution(math.inf, None, "unbounded", "daqp", "unbounded (exitflag -3)", dt)
    return ReferenceSolution(math.nan, None, "error", "daqp", f"DAQP exitflag {flag}", dt)


def keep_closed_form(qp: KinematicQP, k: float, code: int) -> None:
    """Keep a :func:`zonotope_k` result ``(k, code)`` of ``qp``'s LP (computed by the caller's
    compiled code on ``qp``'s own arrays) as its :func:`closed_form`; a fallback code keeps
    nothing (:func:`closed_form` then computes it, by DAQP)."""
    if code != _FALLBACK:
        qp.__dict__["_closed_form"] = (k, _STATUS[code], False)


def closed_form(qp: KinematicQP) -> tuple[float, str, bool]:
    """``(k*, status, fell_back)`` of ``qp``'s LP by :func:`fast_optimal_k` (the closed form;
    DAQP where it falls back), computed once and kept on the QP: the loop's k* tracker, the
    per-step check of a QP solver's answer and the step box's feasibility test all read this
    one value."""
    d = qp.__dict__
    value = d.get("_closed_form")
    if value is None and qp.G is not None:  # rows: the closed form does not apply
        sol = _solve_highs_rows(qp)
        value = d["_closed_form"] = (sol.k, sol.status, False)
    if value is None:
        value = d["_closed_form"] = fast_optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper, qp.b,
                                                   qp.k_max, qp.k_min)
    return value


def solve_reference(qp: KinematicQP, method: str = "daqp") -> ReferenceSolution:
    """Exact k* of ``qp``'s LP by one method of :data:`METHODS`; never raises on the LP.

    ``daqp`` and ``highs`` return an optimal ``w``; ``closed-form`` returns k only (``w`` is
    ``None``) and falls back to DAQP where :func:`fast_optimal_k` does (``fell_back``).
    """
    if method not in METHODS:
        raise ToknetError(f"unknown reference method {method!r}; known: {', '.join(METHODS)}")
    if qp.G is not None:  # rows G w ≤ h_G: the LP by HiGHS or DAQP (no closed form)
        return _solve_daqp_rows(qp) if method == "daqp" else _solve_highs_rows(qp)
    if method == "closed-form":
        return _solve_closed_form(qp)
    trivial = _trivial_solution(qp, method, time.perf_counter())  # ṙ_d = 0 with k_max = inf
    if trivial is not None:
        return trivial
    return _solve_daqp(qp) if method == "daqp" else _solve_highs(qp)


def relative_difference(a: float, b: float) -> float:
    """|a − b| / max(|a|, |b|), 0 when both are equal (including both inf), inf if one is NaN."""
    if a == b:
        return 0.0
    if math.isnan(a) or math.isnan(b) or math.isinf(a) or math.isinf(b):
        return math.inf
    scale = max(abs(a), abs(b))
    return abs(a - b) / scale if scale > 0 else 0.0


def compare_solutions(
    a: ReferenceSolution, b: ReferenceSolution, rtol: float = 1e-9
) -> tuple[float, bool]:
    """(relative difference of the two k*, agree): agree when the statuses match and, when both
    are optimal, k* differ by at most ``rtol`` relative; a status mismatch is ``inf``."""
    if a.status != b.status:
        return math.inf, False
    rel = relative_difference(a.k, b.k) if a.status == "optimal" else 0.0
    return rel, rel <= rtol


def check_reference(
    qp: KinematicQP, rtol: float = 1e-9, methods: tuple[str, str] = ("daqp", "highs")
) -> ReferenceCheck:
    """Solve by two independent exact methods and compare their k* (:func:`compare_solutions`).

    A ``closed-form`` first method that falls back is DAQP, still independent of ``highs``.
    """
    if methods[0] == methods[1]:
        raise ToknetError(f"check_reference needs two different methods, got {methods}")
    first, second = solve_reference(qp, methods[0]), solve_reference(qp, methods[1])
    rel, agree = compare_solutions(first, second, rtol)
    return ReferenceCheck(first, second, rel, agree)


def optimal_k(
    J: np.ndarray,
    rdot_d: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    b: np.ndarray | None = None,
    k_max: float = math.inf,
    method: str = "closed-form",
) -> float:
    """k* of formulation (5): ``inf`` if unbounded, ``nan`` if infeasible or on solver error.

    By the closed form by default (DAQP where it falls back). Arguments are validated (shapes,
    NaN/inf, lower ≤ upper) and raise :class:`ToknetError`. For w*, the status and the
    method, use :func:`solve_reference` on a :class:`KinematicQP`.
    """
    return solve_reference(KinematicQP(J, rdot_d, lower, upper, b, k_max), method).k
