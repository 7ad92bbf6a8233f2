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

import logging
import math

import numpy as np
import pandas as pd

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
            f = PchipInterpolator(ss, way, axis=0)
            self._f = (f, f.derivative(), f.derivative(2))

        def __call__(self, path_positions, order: int = 0) -> np.ndarray:
            return self._f[order](path_positions)

        @property
        def dof(self) -> int:
            return way.shape[1]

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([ss[0], ss[-1]])

    return _Pchip()


def _joint_path(trace: pd.DataFrame, n: int) -> np.ndarray:
    """The θ samples [rad] of the trace, (steps, n)."""
    return trace[[f"theta_{j}" for j in range(n)]].to_numpy(float)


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
    trace: pd.DataFrame,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray | float | None = None,
    grid: int = GRID,
) -> float:
    """Minimum traversal time [s] of the trace's joint path under ``velocity_limits`` (n,)
    [rad/s] and, when given, ``acceleration_limits`` [rad/s²]; NaN when the path does not move
    or TOPP-RA fails."""
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    logging.getLogger("toppra").setLevel(logging.ERROR)
    n = len(velocity_limits)
    th = _joint_path(trace, n)
    if len(th) < 2 or not np.isfinite(th).all():
        return math.nan
    # the state after the last period (zero-order hold of the last command)
    last = trace[[f"thetadot_{j}" for j in range(n)]].to_numpy(float)[-1]
    if np.isfinite(last).all():
        th = np.vstack([th, th[-1] + last * (trace["t"].iloc[-1] - trace["t"].iloc[-2])])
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
    v = np.asarray(velocity_limits, dtype=float)
    cons = [constraint.JointVelocityConstraint(np.column_stack([-v, v]))]
    if acceleration_limits is not None:
        a = np.broadcast_to(np.asarray(acceleration_limits, dtype=float), (n,))
        scheme = constraint.DiscretizationType.Interpolation
        cons.append(constraint.JointAccelerationConstraint(np.column_stack([-a, a]),
                                                           discretization_scheme=scheme))
    inst = algo.TOPPRA(cons, path, gridpoints=ss, parametrizer="ParametrizeConstAccel")
    cmd = trace[[f"thetadot_{j}" for j in range(n)]].to_numpy(float)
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
        traj = inst.compute_trajectory(start, end)
        if traj is not None:
            return float(traj.duration)
    return math.nan
