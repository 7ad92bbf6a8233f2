"""The TOPP-RA reference of a run (docs/design.md §6): the minimum traversal time of the run's
own realized joint path under the run's joint velocity (and acceleration) limits, with the
run's boundary speeds: the joint speed ‖θ̇‖ of its first command at the start (rest with
acceleration limits, the full speed without) and of its last at the end.

The joint path is the trace's θ samples, parameterized by their cumulative joint-space arc
length σ [rad] and subsampled at equal arc-length steps to at most ``GRID`` points, through
which an interpolant is built: a shape-preserving C¹ cubic (PCHIP) under velocity limits only
(the path has kinks where the exact θ̇ jumps between vertices; only its first derivative
matters), a cubic spline (``toppra.SplineInterpolator``) under acceleration limits (the path's
curvature matters, and the limits make it smooth). TOPP-RA (Pham & Pham 2018,
the ``toppra`` package) then finds the time-optimal σ(t) on that spline (ending at rest when
the run's final speed is not reachable under the acceleration limits). It bounds the time of
any parameterization of *this* joint path; another joint path through the same task path
(other null-space motion) may be faster, which this reference does not cover. With 1000 grid
points its time is within 1e-3 of the exact solver's on the paper's circle and square.
"""

from __future__ import annotations

import functools
import logging
import math

import numba
import numpy as np
import pandas as pd

from .metrics import TraceColumns

#: Most grid points along the path (the spline's knots and TOPP-RA's grid).
GRID = 1000


def preload() -> None:
    """Import toppra (slow: ~1.3 s) and load the compiled passes (numba's disk cache) ahead of
    the runs, e.g. before forking workers: one reference of a 5-sample path."""
    import toppra.algorithm  # noqa: F401
    import toppra.constraint  # noqa: F401

    t = np.linspace(0.0, 0.004, 5)
    toppra_time(pd.DataFrame({"t": t, "theta_0": t, "thetadot_0": np.ones(5)}), np.ones(1))


def _geometric_path(ss: np.ndarray, way: np.ndarray):
    """A C¹ shape-preserving (PCHIP) interpolant of ``way`` over ``ss`` as a toppra path: a
    cubic spline through the samples of a joint path with kinks (the exact solver's θ̇ jumps
    between vertices) overshoots between them, a PCHIP does not."""
    from scipy.interpolate import PchipInterpolator
    from toppra.interpolator import AbstractGeometricPath

    class _Pchip(AbstractGeometricPath):
        def __init__(self) -> None:
            self._f = {0: PchipInterpolator(ss, way, axis=0)}  # derivatives made when asked

        def __call__(self, path_positions, order: int = 0) -> np.ndarray:
            if order not in self._f:
                self._f[order] = self._f[0].derivative(order)
            return self._f[order](path_positions)

        @property
        def dof(self) -> int:
            return way.shape[1]

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([ss[0], ss[-1]])

    return _Pchip()


def _joint_path(trace: pd.DataFrame | TraceColumns, n: int, name: str = "theta") -> np.ndarray:
    """The samples of the trace's ``name_0 … name_{n-1}`` columns, (steps, n): θ [rad] by
    default, ``thetadot`` [rad/s] for the commands."""
    cols = trace if isinstance(trace, TraceColumns) else TraceColumns(trace)
    return np.column_stack([cols[f"{name}_{j}"] for j in range(n)])


def _cache_solver_lookup() -> None:
    """Make toppra's ``solverwrapper.available_solvers`` answer from a per-process cache: every
    ``ReachabilityAlgorithm`` asks it, and it searches ``sys.path`` for qpOASES and CVXPY each
    time (``importlib.util.find_spec``: ~4 ms a run, with this environment's path), to pick
    the same solver wrapper (seidel, the first listed) every time."""
    import toppra.solverwrapper as wrappers

    found = wrappers.available_solvers(output_msg=False)
    wrappers.available_solvers = lambda output_msg=True: found


# -- toppra's seidel solver wrapper, compiled ---------------------------------------------------
#
# ``toppra.solverwrapper.cy_seidel_solverwrapper`` (toppra 0.6.10, as TOPPRA builds it, with
# ``solve_lp1d``) solves each stage's LP in C, but a Python call per stage costs more than the
# LP: a run's backward and forward passes make ~3000 of them. The functions below are that
# wrapper's stage solve, carried over operation for operation (the same comparisons,
# products and sums in the same order, no fused multiply-add, its warm-start state kept the
# same way), so that a whole pass is one compiled call with the same results bit for bit
# (tests/test_toppra_ref.py compares them with the wrapper's, stage by stage and per run).

#: The wrapper's own constants: the bounds on u and x [-], the 1-D sub-problems' bound and
#: its tolerances TINY, SMALL (not ``toppra.constants``').
_VAR_MIN, _VAR_MAX, _LP_INF, _LP_TINY, _LP_SMALL = -1e8, 1e8, 1e10, 1e-10, 1e-8


@numba.njit(cache=True, inline="always")  # into the passes: a third of their time
def _lp1d(v0: float, nrows: int, a: np.ndarray, b: np.ndarray, low: float,
          high: float) -> tuple[bool, float, int]:  # pragma: no cover - compiled
    """The wrapper's ``cy_solve_lp1d``: max v0·x s.t. a[k] x + b[k] ≤ 0 (k < nrows), low ≤ x ≤
    high; ``(feasible, x, active row)`` (−1/−2: the low/high bound)."""
    cur_min, act_min, cur_max, act_max = low, -1, high, -2
    for k in range(nrows):
        if a[k] > _LP_TINY:
            x = -b[k] / a[k]
            if x < cur_max:
                cur_max, act_max = x, k
        elif a[k] < -_LP_TINY:
            x = -b[k] / a[k]
            if x > cur_min:
                cur_min, act_min = x, k
    if cur_min > cur_max:
        return False, math.nan, 0
    if abs(v0) < _LP_TINY or v0 < 0:
        return True, cur_min, act_min
    return True, cur_max, act_max


@numba.njit(cache=True, inline="always")  # into the passes: a third of their time
def _lp2d(v0: float, v1: float, a: np.ndarray, b: np.ndarray, c: np.ndarray, low0: float,
          low1: float, high0: float, high1: float, active: np.ndarray, index_map: np.ndarray,
          a_1d: np.ndarray, b_1d: np.ndarray):  # pragma: no cover - compiled
    """The wrapper's ``cy_solve_lp2d`` (Seidel's incremental algorithm): max v·x s.t. a x₀ +
    b x₁ + c ≤ 0, low ≤ x ≤ high, the rows ``active`` tried first; ``(feasible, x₀, x₁,
    active₀, active₁)``."""
    nrows = a.shape[0]
    if low0 > high0 or low1 > high1:
        return False, 0.0, 0.0, 0, 0
    x0, ac0 = (high0, -2) if v0 > _LP_TINY else (low0, -1)
    x1, ac1 = (high1, -4) if v1 > _LP_TINY else (low1, -3)
    p, q = active[0], active[1]
    if 0 <= p < nrows and 0 <= q < nrows and p != q:
        index_map[0], index_map[1] = q, p
        row = 2
        for i in range(nrows):
            if i != p and i != q:
                index_map[row] = i
                row += 1
    else:
        for i in range(nrows):
            index_map[i] = i
    for k in range(nrows):
        i = index_map[k]
        if a[i] * x0 + b[i] * x1 + c[i] < _LP_TINY:
            continue
        ac0 = i
        # the constraint's line through the origin's projection, direction (−b, a)
        den = a[i] * a[i] + b[i] * b[i]
        zp0, zp1 = -a[i] * c[i] / den, -b[i] * c[i] / den
        d0, d1 = -b[i], a[i]
        w0 = d0 * v0 + d1 * v1
        n1d = 4 + k
        for j in range(n1d):
            if j == k:
                aj, bj, cj = -1.0, 0.0, low0
            elif j == k + 1:
                aj, bj, cj = 1.0, 0.0, -high0
            elif j == k + 2:
                aj, bj, cj = 0.0, -1.0, low1
            elif j == k + 3:
                aj, bj, cj = 0.0, 1.0, -high1
            else:
                m = index_map[j]
                aj, bj, cj = a[m], b[m], c[m]
            denom = d0 * aj + d1 * bj
            if denom > _LP_TINY:
                a_1d[j], b_1d[j] = 1.0, (cj + zp1 * bj + zp0 * aj) / denom
            elif denom < -_LP_TINY:
                a_1d[j], b_1d[j] = -1.0, -(cj + zp1 * bj + zp0 * aj) / denom
            elif cj + zp1 * bj + zp0 * aj > _LP_SMALL:  # parallel and infeasible
                return False, 0.0, 0.0, 0, 0
            else:
                a_1d[j], b_1d[j] = 0.0, -1.0
        ok, t, act = _lp1d(w0, n1d, a_1d, b_1d, -_LP_INF, _LP_INF)
        if not ok or act < 0:  # (a bound of the 1-D problem: the wrapper's failure too)
            return False, 0.0, 0.0, 0, 0
        x0, x1 = zp0 + t * d0, zp1 + t * d1
        ac1 = index_map[act] if act < k else k - act - 1
    return True, x0, x1, ac0, ac1


@numba.njit(cache=True, inline="always")  # into the passes: a third of their time
def _stage(A: np.ndarray, B: np.ndarray, C: np.ndarray, low: np.ndarray, high: np.ndarray,
           deltas: np.ndarray, active: np.ndarray, index_map: np.ndarray, a_1d: np.ndarray,
           b_1d: np.ndarray, i: int, g0: float, g1: float, x_min: float, x_max: float,
           xn_min: float, xn_max: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """The wrapper's ``solve_stagewise_optim(i, None, [g0, g1], x_min, x_max, xn_min,
    xn_max)``: ``(u, x)`` minimizing g·(u, x) at stage i (NaN, NaN when infeasible). Rows 0, 1
    of ``A``/``B``/``C`` at stage i are the next stage's bounds (rewritten here); ``active``
    (2, 2) holds the upper (g1 > 0) and lower solver's warm start, updated as the wrapper's."""
    n = deltas.shape[0]
    low0, low1, high0, high1 = low[i, 0], low[i, 1], high[i, 0], high[i, 1]
    if not math.isnan(x_min):
        low1 = low1 if low1 > x_min else x_min
    if not math.isnan(x_max):
        high1 = high1 if high1 < x_max else x_max
    if i < n and not math.isnan(xn_min):
        A[i, 0], B[i, 0], C[i, 0] = -2 * deltas[i], -1.0, xn_min
    else:
        A[i, 0], B[i, 0], C[i, 0] = 0.0, 0.0, -1.0
    if i < n and not math.isnan(xn_max):
        A[i, 1], B[i, 1], C[i, 1] = 2 * deltas[i], 1.0, -xn_max
    else:
        A[i, 1], B[i, 1], C[i, 1] = 0.0, 0.0, -1.0
    s = 0 if g1 > 0 else 1
    if x_min == x_max:  # x fixed: the 1-D LP in u (``solve_lp1d``)
        nc = A.shape[1]
        for k in range(nc):
            a_1d[k], b_1d[k] = A[i, k], B[i, k] * x_min + C[i, k]
        ok, u, act = _lp1d(-g0, nc, a_1d, b_1d, low0, high0)
        if not ok:
            return math.nan, math.nan
        active[s, 0] = act
        return u, x_min
    ok, x0, x1, ac0, ac1 = _lp2d(-g0, -g1, A[i], B[i], C[i], low0, low1, high0, high1,
                                 active[s], index_map, a_1d, b_1d)
    if not ok:
        return math.nan, math.nan
    active[s, 0], active[s, 1] = ac0, ac1
    return x0, x1


@numba.njit(cache=True)
def _controllable(A, B, C, low, high, deltas, active, index_map, a_1d, b_1d, x_lo: float,
                  x_hi: float) -> np.ndarray:  # pragma: no cover - compiled
    """toppra's controllable sets: K (N+1, 2), K[i] = [lowest, highest] controllable squared
    path speed at grid point i, from K[N] = [x_lo, x_hi] backwards (each stage's highest, then
    its lowest, clipped at 0; the rows before a NaN stage stay 0)."""
    n = deltas.shape[0]
    K = np.zeros((n + 1, 2))
    K[n, 0], K[n, 1] = x_lo, x_hi
    for i in range(n - 1, -1, -1):
        lo1, hi1 = K[i + 1, 0], K[i + 1, 1]
        hi = _stage(A, B, C, low, high, deltas, active, index_map, a_1d, b_1d, i, 1e-9, -1.0,
                    math.nan, math.nan, lo1, hi1)[1]
        lo = _stage(A, B, C, low, high, deltas, active, index_map, a_1d, b_1d, i, -1e-9, 1.0,
                    math.nan, math.nan, lo1, hi1)[1]
        K[i, 0], K[i, 1] = (0.0 if lo < 0 else lo), hi
        if math.isnan(lo) or math.isnan(hi):
            break
    return K


@numba.njit(cache=True)
def _forward(A, B, C, low, high, deltas, active, index_map, a_1d, b_1d, x0: float,
             K: np.ndarray, tiny: float, max_tries: int):  # pragma: no cover - compiled
    """toppra's forward pass from the squared speed ``x0``: each stage to the highest speed
    controllable at the next (``x + 2Δu``, less toppra's ``tiny`` margin, clipped to K), a
    failed stage retried from a speed reduced as toppra does, up to ``max_tries`` times in a
    row (then the rest stay NaN); ``(xs (N+1,), us (N,))``."""
    n = deltas.shape[0]
    xs, us = np.full(n + 1, math.nan), np.zeros(n)
    xs[0] = x0
    tries, i = 0, 0
    while i < n:
        x = xs[i]
        u = math.nan
        if not math.isnan(x):
            u = _stage(A, B, C, low, high, deltas, active, index_map, a_1d, b_1d, i,
                       -2 * deltas[i], -1.0, x, x, K[i + 1, 0], K[i + 1, 1])[0]
        if math.isnan(u):
            if tries >= max_tries:
                break
            a, b = x - tiny, 0.999 * x  # Python's max(a, b): b only when b > a
            xs[i] = b if b > a else a
            tries += 1
            continue
        tries = 0
        us[i] = u
        nxt = x + 2 * deltas[i] * u
        a, b = nxt - tiny, 0.9999 * nxt
        nxt = b if b > a else a
        nxt = nxt if nxt > K[i + 1, 0] else K[i + 1, 0]  # min(hi, max(lo, nxt))
        xs[i + 1] = nxt if nxt < K[i + 1, 1] else K[i + 1, 1]
        i += 1
    return xs, us


def _seidel_state(constraints: list, sw: object) -> tuple:
    """The arrays of the seidel wrapper ``sw`` built for ``constraints``, as its constructor
    fills them from ``sw.params`` (rows 0, 1 left for the next stage's bounds): A, B, C (N+1,
    nC), the bounds on (u, x) (N+1, 2) each, Δs (N,), and the warm start and scratch."""
    params = sw.params
    rows = [(p[3].shape[0] if c.identical else p[3].shape[1]) if p[0] is not None else 0
            for c, p in zip(constraints, params, strict=True)]
    n1, nc = sw.get_no_stages() + 1, 2 + sum(rows)
    A, B, C = np.zeros((n1, nc)), np.zeros((n1, nc)), np.zeros((n1, nc))
    low, high = np.ones((n1, 2)) * _VAR_MIN, np.ones((n1, 2)) * _VAR_MAX
    cur = 2
    for c, (a, b, cc, F, h, ubound, xbound), m in zip(constraints, params, rows, strict=True):
        if a is not None:
            if c.identical:
                A[:, cur:cur + m], B[:, cur:cur + m] = a.dot(F.T), b.dot(F.T)
                C[:, cur:cur + m] = cc.dot(F.T) - h
            else:
                for i in range(n1):
                    A[i, cur:cur + m], B[i, cur:cur + m] = np.dot(F[i], a[i]), np.dot(F[i], b[i])
                    C[i, cur:cur + m] = np.dot(F[i], cc[i]) - h[i]
            cur += m
        for col, bound in ((0, ubound), (1, xbound)):
            if bound is not None:  # the wrapper's max(low, bound_lo) and min(high, bound_hi)
                lo, hi = low[:, col], high[:, col]
                low[:, col] = np.where(lo > bound[:, 0], lo, bound[:, 0])
                high[:, col] = np.where(hi < bound[:, 1], hi, bound[:, 1])
    deltas = np.array(sw.get_deltas(), dtype=float)
    return (A, B, C, low, high, deltas, np.zeros((2, 2), dtype=np.int64),
            np.zeros(nc, dtype=np.int64), np.zeros(nc + 4), np.zeros(nc + 4))


@functools.cache
def _toppra_class() -> type:
    """``toppra.algorithm.TOPPRA`` whose backward pass (the controllable sets) and forward pass
    run compiled (:func:`_controllable`, :func:`_forward` on the seidel wrapper's arrays):
    the same solver steps in the same order, the same results bit for bit
    (tests/test_toppra_ref.py), in a small part of the time. Another solver wrapper (none is
    installed before seidel) runs toppra's own passes."""
    import toppra.algorithm as algo
    from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

    _cache_solver_lookup()

    class _TOPPRA(algo.TOPPRA):
        _seidel: tuple | None = None

        def _state(self) -> tuple | None:
            """The compiled passes' arrays (their warm start kept across calls, as the
            wrapper's), None for another wrapper."""
            if self._seidel is None and isinstance(self.solver_wrapper, seidelWrapper):
                self._seidel = _seidel_state(self.constraints, self.solver_wrapper)
            return self._seidel

        def compute_controllable_sets(self, sdmin: float, sdmax: float) -> np.ndarray:
            """K[i] = [lowest, highest] controllable squared path speed at grid point i, from
            the end's [sdmin², sdmax²] backwards (rows after a NaN stage stay 0, as
            toppra's)."""
            st = self._state()
            if st is None:
                return super().compute_controllable_sets(sdmin, sdmax)
            assert sdmin <= sdmax and 0 <= sdmin
            return _controllable(*st, sdmin**2, sdmax**2)

        def compute_parameterization(self, sd_start: float, sd_end: float,
                                     return_data: bool = False):
            """toppra's ``compute_parameterization``: the controllable sets, then the forward
            pass from ``sd_start`` [rad/s] (:func:`_forward`). Sets ``problem_data`` (``K``,
            ``sd_vec``, ``sdd_vec``, ``return_code``) and returns ``(sdd_vec, sd_vec, v_vec)``
            (and ``K`` with ``return_data``) as toppra's."""
            from toppra.algorithm import ParameterizationReturnCode as Code
            from toppra.constants import MAX_TRIES, SMALL, TINY

            st = self._state()
            if sd_end < 0 or sd_start < 0 or st is None:
                return super().compute_parameterization(sd_start, sd_end, return_data)
            data = self._problem_data
            K = self.compute_controllable_sets(sd_end, sd_end)
            x = sd_start**2
            if np.isnan(K).any() or x + SMALL < K[0, 0] or K[0, 1] + SMALL < x:
                data.return_code = Code.FailUncontrollable
                if not np.isnan(K).any():
                    data.K = K
                return (None, None, None, K) if return_data else (None, None, None)
            data.K = K
            xs, us = _forward(*st, x, K, TINY, MAX_TRIES)
            v_vec = np.zeros((self._N, self.solver_wrapper.get_no_vars() - 2))
            sd_vec, sdd_vec = np.sqrt(xs), us
            data.sd_vec, data.sdd_vec = sd_vec, sdd_vec
            data.return_code = Code.ErrUnknown if np.isnan(sd_vec).any() else Code.Ok
            return (sdd_vec, sd_vec, v_vec, K) if return_data else (sdd_vec, sd_vec, v_vec)

    return _TOPPRA


@functools.lru_cache(maxsize=32)
def _constraints(velocity: tuple[float, ...], accel: tuple[float, ...] | None) -> tuple:
    """toppra's joint velocity constraint for the limits ``velocity`` [rad/s] (and, when given,
    its acceleration constraint for ``accel`` [rad/s²], interpolation scheme), made once per
    limits and process: they hold only the limits (toppra's constructors format them into
    text, ~1 ms)."""
    import toppra.constraint as constraint

    v = np.array(velocity)
    cons = [constraint.JointVelocityConstraint(np.column_stack([-v, v]))]
    if accel is not None:
        a = np.array(accel)
        scheme = constraint.DiscretizationType.Interpolation
        cons.append(constraint.JointAccelerationConstraint(np.column_stack([-a, a]),
                                                           discretization_scheme=scheme))
    return tuple(cons)


def _start_speed_bound(velocity: object, path: object, s0: float) -> float:
    """A path speed [rad/s] above which TOPP-RA certainly rejects a start at ``s0``: every
    controllable squared speed there lies below the velocity constraint's bound
    ``x ≤ min_j (v_j / |θ'_j(s0)|)²`` (its LP keeps that box), so a start a margin above it
    fails TOPP-RA's start check (``x_start > K[0, 1] + 1e-10``). Skipping such tries saves a
    backward pass each and leaves the result as it was."""
    xbound = velocity.compute_constraint_params(path, np.array([s0]))[-1]
    x_max = float(xbound[0, 1])
    return math.sqrt(x_max * (1.0 + 1e-6) + 1e-9) if math.isfinite(x_max) else math.inf


def toppra_time(
    trace: pd.DataFrame | TraceColumns,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray | float | None = None,
    grid: int = GRID,
) -> float:
    """Minimum traversal time [s] of the trace's joint path under ``velocity_limits`` (n,)
    [rad/s] and, when given, ``acceleration_limits`` [rad/s²]; NaN when the path does not move
    or TOPP-RA fails. ``trace`` may be given as its :class:`TraceColumns`."""
    from toppra.algorithm import ParameterizationReturnCode

    logging.getLogger("toppra").setLevel(logging.ERROR)
    n = len(velocity_limits)
    cols = trace if isinstance(trace, TraceColumns) else TraceColumns(trace)
    th = _joint_path(cols, n)
    if len(th) < 2 or not np.isfinite(th).all():
        return math.nan
    cmd = _joint_path(cols, n, "thetadot")
    # the state after the last period (zero-order hold of the last command)
    last = cmd[-1]
    if np.isfinite(last).all():
        t = cols["t"]
        th = np.vstack([th, th[-1] + last * (t[-1] - t[-2])])
    seg = np.linalg.norm(np.diff(th, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0:
        return math.nan
    keep = np.concatenate([[True], seg > 1e-12 * max(1.0, arc[-1])])
    th, arc = th[keep], arc[keep]
    targets = np.linspace(0.0, arc[-1], min(grid, len(arc)))
    idx = np.unique(np.searchsorted(arc, targets).clip(0, len(arc) - 1))
    idx[-1] = len(arc) - 1
    ss, way = arc[idx], th[idx]
    if acceleration_limits is None:
        path = _geometric_path(ss, way)
    else:
        import toppra

        path = toppra.SplineInterpolator(ss, way)
    accel = None
    if acceleration_limits is not None:
        accel = tuple(np.broadcast_to(np.asarray(acceleration_limits, dtype=float), (n,)).tolist())
    cons = _constraints(tuple(np.asarray(velocity_limits, dtype=float).tolist()), accel)
    # the grid as a list: toppra checks it is increasing point by point (the same floats)
    inst = _toppra_class()(list(cons), path, gridpoints=ss.tolist(),
                           parametrizer="ParametrizeConstAccel")
    # 1e-6 below the run's own speeds: they lie on the boundary of the feasible set
    shrink = 1.0 - 1e-6
    sd_start = shrink * float(np.linalg.norm(cmd[0])) if np.isfinite(cmd[0]).all() else 0.0
    sd_end = shrink * float(np.linalg.norm(last)) if np.isfinite(last).all() else 0.0
    # the spline's end tangents differ slightly from the samples': step down until feasible
    tries = [(f * sd_start, f * sd_end) for f in (1.0, 0.999, 0.99, 0.9)] + [(0.0, 0.0)]
    top = _start_speed_bound(cons[0], path, ss[0])
    for start, end in tries:
        if start > top:  # TOPP-RA would find the start uncontrollable: skip its ~10 ms
            continue
        inst.compute_parameterization(start, end)
        if inst.problem_data.return_code == ParameterizationReturnCode.Ok:
            return _duration(inst.problem_data.gridpoints, inst.problem_data.sd_vec)
    return math.nan


def _duration(gridpoints: np.ndarray, speeds: np.ndarray) -> float:
    """Duration [s] of the constant-acceleration parameterization through path speeds
    ``speeds`` [rad/s] at ``gridpoints`` [rad]: the sum, in order, of 2 Δs / (ṡ_i + ṡ_{i+1}),
    as ``toppra.parametrizer.ParametrizeConstAccel`` computes it (without building the
    trajectory)."""
    ss, v = np.asarray(gridpoints, dtype=float), np.asarray(speeds, dtype=float)
    assert np.all(v >= 0), "negative path speeds"  # as ParametrizeConstAccel asserts
    return float(np.cumsum(2 * np.diff(ss) / (v[:-1] + v[1:]))[-1]) if len(ss) > 1 else 0.0
