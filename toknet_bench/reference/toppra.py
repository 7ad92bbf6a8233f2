"""The TOPP-RA reference of a run (docs/design.md §6): the minimum traversal time of the run's
own realized joint path under the run's joint velocity (and acceleration) limits, from the
run's own start, with the end speed free.

The path (:func:`_run_path`) is the run's motion itself, over the run's time: C¹, through the
state at every period's midpoint with that period's mean velocity Δθ/dt, at constant joint
acceleration between midpoints. Along it the run is the parameterization ṡ = 1: within the
velocity limits, and within the acceleration limits wherever its steps' |Δθ̇|/dt are. TOPP-RA
(Pham & Pham 2018, the ``toppra`` package, its seidel LP) finds the time-optimal s(t) on a
grid of the path's knots (every knot up to ``GRID``, else ``GRID`` of them equal joint arc
length apart): from the run's own state at its first midpoint (ṡ = 1, reached from rest in
dt/2, which the figure adds) to any end speed the velocity limits allow (the run ends
moving). One backward and one forward pass: no tolerance-dependent retry, the same for every
trace.

Precision: given the trace, the figure is deterministic and smooth in it (a 1e-15 relative
change of θ moves it by < 1e-9 relative, the accelerations being second differences over
dt²; tests/test_toppra_ref.py). TOPP-RA checks the constraints at the grid points only, so the
figure is a relaxation of the continuous problem on this path: with every knot a grid point,
only within the periods. The path ends where the run was at its task time (inside its last
period). A run that keeps its limits has ``time_ratio_toppra`` ≥ 1 − 5e-5: ṡ = 1 is
feasible, and toppra's forward pass lowers each stage's squared speed by ≤ 1e-4. It bounds
only *this* joint path; another joint path through the same task path (other null-space
motion) may be faster, which this reference does not cover.

Under torque limits (:func:`toppra_torque_reference`, ``toppra_time_torque_s``) the same path
and grid get toppra's ``JointTorqueConstraint`` too, with pinocchio's RNEA as the inverse
dynamics (gravity included, no friction; collocation, toppra's default), from rest at the
first midpoint (the run's own jump to ṡ = 1 within dt/2 is no motion a torque-limited motor
makes) plus that half period: at least ``toppra_time_s`` (more constraints, a lower start).

Under a finite ``k_max`` (the suite's bound on the path speed k = ds/dt, which caps the loop and
toppra-track's plan) both references honour it too: along the run's path the desired path
advances at the run's own k(t) (the trace's ``k``, Δs/dt per period), so a reparameterization
of path speed ṡ advances it at k(t)·ṡ, and the bound is ṡ ≤ k_max / k(t) at each grid point
(:func:`speed_cap`, a velocity-type constraint beside the joint velocity limits: TOPP-RA
plans the accelerations and torques with it, no cap applied afterwards).
"""

from __future__ import annotations

import functools
import logging
import math

import numpy as np
import pandas as pd

from ..columns import TraceColumns

#: Most grid points along the path (TOPP-RA's grid: every knot of a run up to 20 s at 1 ms).
GRID = 20000


def preload() -> None:
    """Import toppra (slow: ~1.3 s) ahead of the runs, e.g. before forking workers."""
    import toppra.algorithm  # noqa: F401
    import toppra.constraint  # noqa: F401


def _run_path(theta: np.ndarray, dt: float, end: float | None = None):
    """The run's joint path as a toppra path over its own time ``s`` [s], C¹ and exact for
    the run's motion: ``theta`` (K+2, n) holds the states at the period starts and after the
    last period, ``dt`` [s] the period. Each period's mean velocity v_k = Δθ_k/dt [rad/s] is
    put at its midpoint s = (k + ½) dt, where the path passes through the run's own position
    θ_k + v_k dt/2; between midpoints the joint acceleration is constant, (v_{k+1} − v_k)/dt
    [rad/s²]; the last half period keeps v_K to the final state. Along it the run is the
    parameterization ṡ = 1: its joint velocities are those of its periods (and convex
    combinations of two adjacent ones), its accelerations the finite differences |Δθ̇|/dt of
    its steps: it is feasible for TOPP-RA whenever the run kept its limits (docs/design.md
    §6). The path starts at the first midpoint: a run from rest reaches it after dt/2. It ends
    after the last period, or at ``end`` [s] inside it; the knots returned end there."""
    from toppra.interpolator import AbstractGeometricPath

    v = np.diff(theta, axis=0) / dt  # (K+1, n)
    vel = np.vstack([v, v[-1:]])  # at the knots
    pos = np.vstack([theta[:-1] + 0.5 * dt * v, theta[-1:]])
    knots = np.concatenate([(np.arange(len(v)) + 0.5) * dt, [len(v) * dt]])
    acc = np.vstack([np.diff(v, axis=0) / dt, np.zeros((1, theta.shape[1]))])
    grid = knots
    if end is not None and knots[0] < end < knots[-1]:
        grid = np.append(knots[knots < end], end)

    class _Path(AbstractGeometricPath):
        def __call__(self, path_positions, order: int = 0) -> np.ndarray:
            x = np.asarray(path_positions, dtype=float)
            i = np.searchsorted(knots, x, side="right").clip(1, len(knots) - 1) - 1
            tau = (x - knots[i])[..., None]
            if order == 0:
                return pos[i] + tau * (vel[i] + 0.5 * tau * acc[i])
            if order == 1:
                return vel[i] + tau * acc[i]
            if order == 2:
                return acc[i]
            return np.zeros_like(pos[i])

        @property
        def dof(self) -> int:
            return theta.shape[1]

        @property
        def path_interval(self) -> np.ndarray:
            return np.array([grid[0], grid[-1]])

    return _Path(), grid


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
            pass from ``sd_start`` [rad/s] (:meth:`forward_pass`). Sets ``problem_data``
            (``K``, ``sd_vec``, ``sdd_vec``, ``return_code``) and returns ``(sdd_vec, sd_vec,
            v_vec)`` (and ``K`` with ``return_data``) as toppra's."""
            from toppra.algorithm import ParameterizationReturnCode as Code
            from toppra.constants import SMALL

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
            sdd_vec, sd_vec, v_vec = _forward_pass(self, K, x)
            return (sdd_vec, sd_vec, v_vec, K) if return_data else (sdd_vec, sd_vec, v_vec)

    return _TOPPRA


def _forward_pass(alg: object, K: np.ndarray, x: float) -> tuple:
    """The forward pass of toppra's TOPPRA ``alg`` through the controllable sets ``K`` from
    the squared path speed ``x`` [rad²/s²]: each stage to the highest speed controllable at
    the next (retrying a failed stage from a speed reduced as toppra does); the same solver
    calls in the same order and the same float operations on Python floats, without its
    per-stage NumPy indexing and logging. Sets ``problem_data``'s ``sd_vec``, ``sdd_vec``
    and ``return_code``; returns ``(sdd_vec, sd_vec, v_vec)``."""
    from toppra.algorithm import ParameterizationReturnCode as Code
    from toppra.constants import MAX_TRIES, TINY

    data = alg._problem_data
    sw, n = alg.solver_wrapper, alg._N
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
    return sdd_vec, sd_vec, v_vec


def speed_cap(trace: TraceColumns, k_max: float) -> object:
    """The bound ṡ ≤ k_max / k(s) [-] on the path speed of a run's own path (module docstring)
    as a function of its parameter s [s] (the run's time; k(s): the trace's ``k`` of the period
    holding s, ≤ 0 read as no bound), or None when ``k_max`` is infinite."""
    if not math.isfinite(k_max):
        return None
    k = np.asarray(trace["k"], dtype=float)
    dt = float(trace["t"][1] - trace["t"][0])
    bound = np.where(k > 0, k_max / np.where(k > 0, k, 1.0), 1e12)

    def cap(x: np.ndarray) -> np.ndarray:
        return bound[np.clip((np.asarray(x, float) / dt).astype(int), 0, len(bound) - 1)]

    return cap


def _capped(velocity: object, cap: object) -> object:
    """toppra's joint velocity constraint ``velocity`` with its squared speed bound at each
    grid point lowered to cap(s)² (:func:`speed_cap`)."""
    import toppra.constraint as constraint

    class _Capped(constraint.JointVelocityConstraint):
        def compute_constraint_params(self, path, gridpoints):
            params = list(super().compute_constraint_params(path, gridpoints))
            xbound = params[-1]
            xbound[:, 1] = np.minimum(xbound[:, 1], cap(np.asarray(gridpoints)) ** 2)
            return tuple(params)

    return _Capped(velocity.vlim)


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


def _squared_speed_bound(velocity: object, path: object, s: float) -> float:
    """The highest squared path speed [rad²/s²] the velocity constraint ``velocity`` allows at
    ``s`` [rad]: ``min_j (v_j / |θ'_j(s)|)²`` (toppra's own box of the constraint)."""
    xbound = velocity.compute_constraint_params(path, np.array([s]))[-1]
    return float(xbound[0, 1])


def toppra_time(
    trace: pd.DataFrame | TraceColumns,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray | float | None = None,
    grid: int = GRID,
    task_time: float | None = None,
) -> float:
    """Minimum traversal time [s] of the trace's joint path under ``velocity_limits`` (n,)
    [rad/s] and, when given, ``acceleration_limits`` [rad/s²]; NaN when the path does not move
    or TOPP-RA fails (:func:`toppra_reference` says why). ``trace`` may be given as its
    :class:`TraceColumns` (read once). With ``task_time`` [s] (the run's, inside its last
    period) the path ends where the run was then, else after the last period."""
    return toppra_reference(trace, velocity_limits, acceleration_limits, grid, task_time)[0]


def toppra_reference(
    trace: pd.DataFrame | TraceColumns,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray | float | None = None,
    grid: int = GRID,
    task_time: float | None = None,
    k_max: float = math.inf,
) -> tuple[float, str]:
    """(:func:`toppra_time`, why it is NaN: '' when it is not); under a finite ``k_max`` [-]
    with the path speed cap (module docstring, :func:`speed_cap`). The reasons: the trace has
    fewer than 2 steps or a non-finite joint path, the path does not move, or a TOPP-RA stage
    LP found no solution (:func:`_parameterize`: where, and how many joints are at their
    acceleration limit there)."""
    # from the run's own state at its first midpoint (ṡ = 1), reached from rest in dt/2
    return _reference(trace, velocity_limits, acceleration_limits, grid, task_time, k_max, 1.0)


def toppra_torque_reference(
    trace: pd.DataFrame | TraceColumns,
    robot: object,
    velocity_limits: np.ndarray,
    acceleration_limits: np.ndarray | float | None = None,
    grid: int = GRID,
    task_time: float | None = None,
    k_max: float = math.inf,
) -> tuple[float, str]:
    """(``toppra_time_torque_s`` [s], why it is NaN): :func:`toppra_reference`'s path and grid
    under its limits (the path speed cap under a finite ``k_max``) and the torque limits of
    ``robot`` (its effort limits, pinocchio's RNEA:
    :func:`torque_constraint`), from rest at the path's start (its first midpoint) plus the
    half period before it (module docstring)."""
    return _reference(trace, velocity_limits, acceleration_limits, grid, task_time, k_max, 0.0,
                      torque_constraint(robot))


def _reference(trace: pd.DataFrame | TraceColumns, velocity_limits: np.ndarray,
               acceleration_limits: np.ndarray | float | None, grid: int,
               task_time: float | None, k_max: float, sd_start: float,
               torque: object = None) -> tuple[float, str]:
    """TOPP-RA's time [s] on the run's path (:func:`_run_grid`) from ṡ = ``sd_start`` at its
    first midpoint, plus the half period before it, under the limits, the path speed cap of
    ``k_max`` and the ``torque`` constraint where given; and why it is NaN ('' when not)."""
    built, why = _run_grid(trace, len(velocity_limits), grid, task_time)
    if built is None:
        return math.nan, why
    path, ss, dt = built
    cols = trace if isinstance(trace, TraceColumns) else TraceColumns(trace)
    speeds, why = _parameterize(path, ss, velocity_limits, acceleration_limits,
                                sd_start=sd_start, torque=torque, cap=speed_cap(cols, k_max))
    return (math.nan, why) if speeds is None else (0.5 * dt + _duration(ss, speeds), "")


def _run_grid(trace: pd.DataFrame | TraceColumns, n: int, grid: int,
              task_time: float | None) -> tuple[tuple | None, str]:
    """((the run's toppra path, its grid [s], the period dt [s]), '') of a trace, or (None,
    why not): fewer than 2 steps, a non-finite joint path, or a path that does not move."""
    trace = trace if isinstance(trace, TraceColumns) else TraceColumns(trace)
    th = _joint_path(trace, n)
    cmd = _joint_path(trace, n, "thetadot")
    if len(th) < 2:
        return None, "fewer than 2 steps"
    if not np.isfinite(th).all() or not np.isfinite(cmd[-1]).all():
        return None, "the joint path is not finite"
    t = trace["t"]
    dt = float(t[1] - t[0])
    # the state after the last period (zero-order hold of the last command)
    th = np.vstack([th, th[-1] + cmd[-1] * dt])
    path, knots = _run_path(th, dt, task_time)
    # the grid: at most ``grid`` knots, at equal steps of the joint arc length between them
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path(knots), axis=0),
                                                          axis=1))])
    if arc[-1] <= 0:
        return None, "the joint path does not move"
    targets = np.linspace(0.0, arc[-1], min(grid, len(arc)))
    idx = np.unique(np.searchsorted(arc, targets).clip(0, len(arc) - 1))
    idx[0], idx[-1] = 0, len(arc) - 1
    return (path, knots[np.unique(idx)], dt), ""


def torque_constraint(robot: object, effort_limits: np.ndarray | None = None) -> object:
    """toppra's ``JointTorqueConstraint`` for ``robot`` (a
    :class:`~toknet_bench.problem.robots.Robot`): |τ| ≤ τ_max (``effort_limits`` [N·m],
    default the robot's), τ = pinocchio's RNEA(q, q̇, q̈) (gravity included), no dry friction,
    collocation (toppra's default)."""
    import pinocchio as pin
    import toppra.constraint as constraint

    model, data = robot.model, robot.model.createData()
    tau = np.asarray(robot.effort_limit if effort_limits is None else effort_limits, float)

    def inverse_dynamics(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return pin.rnea(model, data, q, v, a).copy()  # (pinocchio returns its own buffer)

    return constraint.JointTorqueConstraint(inverse_dynamics, np.column_stack([-tau, tau]),
                                            np.zeros(len(tau)))


def parameterize(path: object, gridpoints: np.ndarray, velocity_limits: np.ndarray,
                 acceleration_limits: np.ndarray | float | None = None,
                 sd_start: float | None = None, torque: object = None,
                 sd_end: float | None = None) -> np.ndarray | None:
    """The time-optimal path speeds ṡ [1/1 of the path parameter] at ``gridpoints`` of the
    toppra path ``path`` under the symmetric joint ``velocity_limits`` (n,) [rad/s] and, when
    given, ``acceleration_limits`` [rad/s²] and the torque constraint ``torque``
    (:func:`torque_constraint`), from the path speed ``sd_start`` (None: the highest
    controllable one) to the end speed ``sd_end`` (None: any the velocity limits allow); None
    when TOPP-RA fails. One backward pass (the controllable sets) and one forward pass,
    toppra's own."""
    return _parameterize(path, gridpoints, velocity_limits, acceleration_limits, sd_start,
                         torque, sd_end)[0]


def _parameterize(path: object, gridpoints: np.ndarray, velocity_limits: np.ndarray,
                  acceleration_limits: np.ndarray | float | None = None,
                  sd_start: float | None = None, torque: object = None,
                  sd_end: float | None = None, cap: object = None) -> tuple[np.ndarray | None, str]:
    """(:func:`parameterize`, why it is None: '' when it is not); ``cap``: a path speed bound
    (:func:`speed_cap`) joining the velocity constraint."""
    from toppra.algorithm import ParameterizationReturnCode

    logging.getLogger("toppra").setLevel(logging.ERROR)
    n = len(velocity_limits)
    accel = None
    if acceleration_limits is not None:
        accel = tuple(np.broadcast_to(np.asarray(acceleration_limits, dtype=float), (n,)).tolist())
    cons = _constraints(tuple(np.asarray(velocity_limits, dtype=float).tolist()), accel)
    if torque is not None:
        cons = (*cons, torque)
    if cap is not None:
        cons = (_capped(cons[0], cap), *cons[1:])
    ss = np.asarray(gridpoints, dtype=float)
    # the grid as a list: toppra checks it is increasing point by point (the same floats)
    inst = _toppra_class()(list(cons), path, gridpoints=ss.tolist(),
                           parametrizer="ParametrizeConstAccel")
    if sd_end is None:  # the end free: any speed the velocity limits allow there
        x_end = _squared_speed_bound(cons[0], path, ss[-1])
        K = inst.compute_controllable_sets(0.0, math.sqrt(max(x_end, 0.0)))
    else:
        K = inst.compute_controllable_sets(sd_end, sd_end)
    failed = np.flatnonzero(np.isnan(K).any(axis=1))
    if failed.size:  # the backward pass stops at the stage that found no solution
        return None, _stage_failure("backward", path, ss, int(failed[-1]), accel)
    x0 = float(K[0, 1]) if sd_start is None else min(sd_start**2, float(K[0, 1]))
    _forward_pass(inst, K, x0)
    data = inst.problem_data
    if data.return_code != ParameterizationReturnCode.Ok:
        stage = int(np.flatnonzero(np.isnan(data.sd_vec))[0]) - 1
        return None, _stage_failure("forward", path, ss, max(stage, 0), accel)
    return data.sd_vec, ""


def _stage_failure(which: str, path: object, gridpoints: np.ndarray, stage: int,
                   accel: tuple[float, ...] | None) -> str:
    """Why TOPP-RA failed: its ``which`` pass found no solution of the LP of grid point
    ``stage`` of ``gridpoints`` [s], with how many joints of ``path`` are at their
    acceleration limit ``accel`` [rad/s²] there at ṡ = 1 (|θ''| ≥ (1 − 1e-9) a: several at
    once make the stage LP degenerate, and toppra's seidel solver, as its cvxpy one, then
    finds no solution of a stage that has one; docs/design.md §6)."""
    s = float(gridpoints[stage])
    text = (f"TOPP-RA's {which} pass found no solution at s = {s:.4f} s (grid point {stage} "
            f"of {len(gridpoints)})")
    if accel is None:
        return text
    at = np.abs(path(np.array([s]), 2)[0]) >= (1.0 - 1e-9) * np.asarray(accel)
    return text + f", {int(at.sum())} joints at their acceleration limit there"


def _duration(gridpoints: np.ndarray, speeds: np.ndarray) -> float:
    """Duration [s] of the constant-acceleration parameterization through path speeds
    ``speeds`` [rad/s] at ``gridpoints`` [rad]: the sum, in order, of 2 Δs / (ṡ_i + ṡ_{i+1}),
    as ``toppra.parametrizer.ParametrizeConstAccel`` computes it (without building the
    trajectory)."""
    ss, v = np.asarray(gridpoints, dtype=float), np.asarray(speeds, dtype=float)
    assert np.all(v >= 0), "negative path speeds"  # as ParametrizeConstAccel asserts
    return float(np.cumsum(2 * np.diff(ss) / (v[:-1] + v[1:]))[-1]) if len(ss) > 1 else 0.0
