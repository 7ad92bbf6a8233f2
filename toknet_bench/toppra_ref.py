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

import numpy as np
import pandas as pd

from .metrics import TraceColumns

#: Most grid points along the path (the spline's knots and TOPP-RA's grid).
GRID = 1000


def preload() -> None:
    """Import toppra (slow: ~1.3 s) ahead of the runs, e.g. before forking workers."""
    import toppra.algorithm  # noqa: F401
    import toppra.constraint  # noqa: F401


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


@functools.cache
def _toppra_class() -> type:
    """``toppra.algorithm.TOPPRA`` whose backward pass (the controllable sets) and forward pass
    make the same solver calls in the same order with less Python around each: the same
    results, bit for bit (tests/test_toppra_ref.py), in about a third of the time."""
    import toppra.algorithm as algo

    _cache_solver_lookup()

    class _TOPPRA(algo.TOPPRA):
        def compute_controllable_sets(self, sdmin: float, sdmax: float) -> np.ndarray:
            """K[i] = [lowest, highest] controllable squared path speed at grid point i, from
            the end's [sdmin², sdmax²] backwards (rows after a NaN stage stay 0, as
            toppra's)."""
            sw, n = self.solver_wrapper, self._N
            K = np.zeros((n + 1, 2))
            K[n] = [sdmin**2, sdmax**2]
            g_up = np.zeros(sw.get_no_vars())
            g_up[0], g_up[1] = 1e-9, -1.0
            g_down = -g_up
            solve, nan, isnan = sw.solve_stagewise_optim, math.nan, math.isnan
            next_lo, next_hi = float(K[n, 0]), float(K[n, 1])
            los, his = [], []  # stages n-1, n-2, ...
            sw.setup_solver()
            for i in range(n - 1, -1, -1):
                hi = solve(i, None, g_up, nan, nan, next_lo, next_hi)[1]
                lo = solve(i, None, g_down, nan, nan, next_lo, next_hi)[1]
                if lo < 0:
                    lo = 0.0
                los.append(lo)
                his.append(hi)
                if isnan(lo) or isnan(hi):
                    break
                next_lo, next_hi = lo, hi
            else:
                sw.close_solver()
            done = len(los)
            K[n - done : n, 0], K[n - done : n, 1] = los[::-1], his[::-1]
            return K

        def compute_parameterization(self, sd_start: float, sd_end: float,
                                     return_data: bool = False):
            """toppra's ``compute_parameterization``: the controllable sets, then the forward
            pass from ``sd_start`` [rad/s], each stage to the highest speed controllable at the
            next (retrying a failed stage from a speed reduced as toppra does); the same solver
            calls in the same order and the same float operations on Python floats, without
            its per-stage NumPy indexing and logging. Sets ``problem_data`` (``K``,
            ``sd_vec``, ``sdd_vec``, ``return_code``) and returns ``(sdd_vec, sd_vec, v_vec)``
            (and ``K`` with ``return_data``) as toppra's."""
            from toppra.algorithm import ParameterizationReturnCode as Code
            from toppra.constants import MAX_TRIES, SMALL, TINY

            if sd_end < 0 or sd_start < 0:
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
            sw, n = self.solver_wrapper, self._N
            deltas, lo, hi = sw.get_deltas().tolist(), K[:, 0].tolist(), K[:, 1].tolist()
            g = np.zeros(sw.get_no_vars())
            g[1] = -1.0
            solve, isnan = sw.solve_stagewise_optim, math.isnan
            xs, us = [x] + [math.nan] * n, [0.0] * n
            v_vec = np.zeros((n, sw.get_no_vars() - 2))
            tries, i = 0, 0
            sw.setup_solver()
            while i < n:
                x = xs[i]
                res = None
                if not isnan(x):
                    g[0] = -2 * deltas[i]
                    res = solve(i, None, g, x, x, lo[i + 1], hi[i + 1])
                if res is None or isnan(res[0]):
                    if tries >= MAX_TRIES:
                        break  # xs[i + 1:] stay NaN
                    xs[i] = max(x - TINY, 0.999 * x)
                    tries += 1
                    continue
                tries = 0
                u = float(res[0])
                us[i] = u
                x_next = x + 2 * deltas[i] * u
                x_next = max(x_next - TINY, 0.9999 * x_next)
                xs[i + 1] = min(hi[i + 1], max(lo[i + 1], x_next))
                if len(res) > 2:
                    v_vec[i] = res[2:]
                i += 1
            sw.close_solver()
            sd_vec, sdd_vec = np.sqrt(np.array(xs)), np.array(us)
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
    or TOPP-RA fails. ``trace`` may be given as its :class:`TraceColumns` (read once)."""
    from toppra.algorithm import ParameterizationReturnCode

    logging.getLogger("toppra").setLevel(logging.ERROR)
    n = len(velocity_limits)
    trace = trace if isinstance(trace, TraceColumns) else TraceColumns(trace)
    th = _joint_path(trace, n)
    if len(th) < 2 or not np.isfinite(th).all():
        return math.nan
    cmd = _joint_path(trace, n, "thetadot")
    # the state after the last period (zero-order hold of the last command)
    last = cmd[-1]
    if np.isfinite(last).all():
        t = trace["t"]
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
