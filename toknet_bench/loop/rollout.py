"""Closed-loop rollout (docs/design.md §5): a controller drives a simulated robot along a path.

At each control step (period ``control_dt``): read θ (through the measurement channel), build
J, r, r_d(s), ṙ_d(s) and b; ask the controller for its command over the period; integrate θ
and s; record a trace row. Stop when s ≥ S (completed), t ≥ T_max (t_max_reached) or on NaN,
divergence or repeated solver failures (failed).

The pieces :func:`simulate` loops over:

* a :class:`~toknet_bench.problem.noise.NoiseChannel` (state, actuation, measurement or the
  noise-free base), built by :func:`~toknet_bench.problem.noise.make_channel`;
* :func:`problem_builder`: the QPs of (5) of one step;
* a :class:`~toknet_bench.loop.limits.StepBounds`: the step's box under the per-step limits
  (acceleration, position damper, k rate) and what an infeasible step gets;
* a :class:`KStarTracker`: the exact optimum k* at the true state every step (the closed form,
  DAQP where it falls back), checked by DAQP and HiGHS on every ``check_every``-th step,
  independently of the controller's answer;
* a :class:`~toknet_bench.loop.trace.TraceRecorder`: preallocated per-step buffers → the trace
  DataFrame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..errors import ToknetError, UnreachablePathError
from ..problem.dynamics import (
    check_dynamics,
    dynamics_missing,
    effort_missing,
    joint_torques,
    torque_figures,
)
from ..problem.formulation import KinematicQP
from ..problem.noise import MeasurementNoise, NoiseChannel, NoiseSpec, make_channel
from ..problem.paths import Path
from ..problem.robots import Robot
from ..reference.kstar import (
    ReferenceSolution,
    check_reference,
    closed_form,
    compare_solutions,
    keep_closed_form,
    solve_reference,
)
from .controllers import Controller, StepOutput
from .fast import FastStep, step_vectors
from .limits import Box, StepBounds
from .metrics import run_metrics
from .plant import DynamicPlant
from .trace import TraceRecorder

#: Path progress within this of S counts as done (float accumulation of ds) [s].
_S_TOL = 1e-9
#: The plants a rollout drives (docs/design.md §5, "Plants").
PLANTS = ("kinematic", "dynamic")
#: Whether a rollout takes the compiled step (:mod:`toknet_bench.loop.fast`) where it applies
#: (False: every step by the general route; tests/test_fast.py compares the two).
FAST_ROUTE = True


@dataclass(frozen=True)
class RolloutSettings:
    """Closed-loop settings.

    Attributes:
        control_dt: control period [s] (default 1 ms).
        t_max: allocated time T_max [s].
        epsilon: ε [s] of the networks and of the state-noise lag of QP solvers.
        k_max: upper bound on k (inf in the paper).
        rho: regularization weight ρ of (5) (0 in the paper).
        feedback_gain: K_p [1/s] of the position feedback b = K_p (r_d − r) (0 in the paper).
        orientation: keep the orientation (m = 6, desired angular velocity 0).
        check_every: cross-check k* with HiGHS every this many steps (≥ 1 % by default).
        max_consecutive_failures: solver failures in a row that end the run as failed.
        divergence_limit: |θ| [rad] beyond which the run has diverged (failed).
        acceleration_limit: a [rad/s²] (scalar or one per joint; None = none): each step
            θ̇ ∈ [θ̇_prev − a·dt, θ̇_prev + a·dt] ∩ the velocity box (docs/design.md §5).
        position_limits: turn the robot's joint position limits into the velocity damper
            θ̇ ∈ [γ(θ_min − θ)/dt, γ(θ_max − θ)/dt] (docs/design.md §5).
        position_gain: the damper's γ ∈ (0, 1] [-] (0.5, pink's default).
        k_rate_limit: r [1/s]: |k − k_prev| ≤ r·dt (inf = none).
        k_smoothing: σ ≥ 0: adds (σ/2)(k − k_prev)² to the objective (0 = none).
        plant: ``"kinematic"`` (the joints move exactly as commanded) | ``"dynamic"`` (the
            rigid-body model under a velocity servo, :mod:`toknet_bench.loop.plant`).
        torque_limit: the motor limit |M(θ̇ − θ̇_prev)/dt + h| ≤ τ_max in each step
            (:class:`~toknet_bench.loop.limits.TorqueLimit`; the robot's effort limits): rows
            G w ≤ h_G for a controller that ``takes_rows``, else a box inside them.
    """

    control_dt: float = 1e-3
    t_max: float = 12.0
    epsilon: float = 1e-4
    k_max: float = math.inf
    rho: float = 0.0
    feedback_gain: float = 0.0
    orientation: bool = False
    check_every: int = 100
    max_consecutive_failures: int = 50
    divergence_limit: float = 1e3
    acceleration_limit: float | tuple[float, ...] | None = None
    position_limits: bool = False
    position_gain: float = 0.5
    k_rate_limit: float = math.inf
    k_smoothing: float = 0.0
    plant: str = "kinematic"
    torque_limit: bool = False

    def __post_init__(self) -> None:
        for name in ("control_dt", "t_max", "epsilon", "divergence_limit"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ToknetError(f"{name} must be a finite number > 0, got {v!r}")
        if math.isnan(self.k_max) or self.k_max <= 0:
            raise ToknetError(f"k_max must be > 0 (inf allowed), got {self.k_max!r}")
        for name in ("rho", "feedback_gain"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ToknetError(f"{name} must be a finite number >= 0, got {v!r}")
        for name in ("check_every", "max_consecutive_failures"):
            if int(getattr(self, name)) < 1:
                raise ToknetError(f"{name} must be an integer >= 1")
        a = self.acceleration_limit
        if a is not None:
            arr = np.atleast_1d(np.asarray(a, dtype=float))
            if arr.ndim != 1 or not (np.isfinite(arr).all() and (arr > 0).all()):
                raise ToknetError(f"acceleration_limit must be finite and > 0, got {a!r}")
        if not (math.isfinite(self.position_gain) and 0 < self.position_gain <= 1):
            raise ToknetError(f"position_gain must be in (0, 1], got {self.position_gain!r}")
        if math.isnan(self.k_rate_limit) or self.k_rate_limit <= 0:
            raise ToknetError(f"k_rate_limit must be > 0 (inf allowed), got {self.k_rate_limit!r}")
        if not (math.isfinite(self.k_smoothing) and self.k_smoothing >= 0):
            raise ToknetError(f"k_smoothing must be a finite number >= 0, got {self.k_smoothing!r}")
        if self.plant not in PLANTS:
            raise ToknetError(f"unknown plant {self.plant!r}; known: {', '.join(PLANTS)}")

    @property
    def time_varying_box(self) -> bool:
        """Whether the bounds of (5) change per step (acceleration/position limits, k rate
        limit or smoothing), docs/design.md §5."""
        return (self.acceleration_limit is not None or self.position_limits
                or math.isfinite(self.k_rate_limit) or self.k_smoothing > 0
                or self.torque_limit)


@dataclass
class RolloutResult:
    """Run metrics (docs/design.md §6 names), the per-step trace and the per-step wall times
    [s] of the loop (:attr:`TraceRecorder.timings`: ``step``, ``kstar``, ``controller``,
    ``harness``; not part of the trace)."""

    metrics: dict
    trace: pd.DataFrame
    timings: dict[str, np.ndarray] = field(default_factory=dict)


# -- the loop's parts ------------------------------------------------------------------------


def problem_builder(
    path: Path, lower: np.ndarray, upper: np.ndarray, st: RolloutSettings, m: int
) -> Callable[..., tuple[np.ndarray, KinematicQP, KinematicQP]]:
    """The QPs of (5) at one control step (docs/design.md §1, §5): a function
    ``at(s, J, r, J_true, r_true, box=None, out=None) -> (r_d, qp, qp_true)`` giving r_d(s)
    (3,) [m] at progress ``s`` [s] (clamped to S), the controller's QP from its view (``J``,
    ``r`` [m]) and the QP at the true state (the same object when ``J is J_true``). ``box``:
    the step's :class:`~toknet_bench.loop.limits.Box` (:meth:`StepBounds.box`), else the
    fixed limits. ``out`` (m = 3): a (4, 3) array that receives the controller's QP's r_d,
    ṙ_d, e = r_d − r and b (a row of :attr:`TraceRecorder.VEC`).

    For m = 3 and a path with a compiled sample (:attr:`Path.table`), while s < S, one
    compiled call (:func:`~toknet_bench.loop.fast.step_vectors`) gives each QP's vectors (rows
    of ``out``) and its closed-form k* (kept on the QP,
    :func:`~toknet_bench.reference.kstar.keep_closed_form`): the operations of the route
    below, the same bits (docs/design.md §5, "Step budget")."""
    S, kp, rho, sigma = float(path.S), st.feedback_gain, st.rho, st.k_smoothing
    zeros_m, zeros3 = np.zeros(m), np.zeros(3)
    sample, trusted, empty = path.sample, KinematicQP.trusted, np.empty
    fixed = Box(lower, upper, 0.0, float(st.k_max))
    kind, table = path.table if m == 3 and path.table is not None else (-1, None)

    def boxed(J: np.ndarray, rdot: np.ndarray, b: np.ndarray, pos_e: np.ndarray,
              box: Box) -> KinematicQP:
        return trusted(J, rdot, box.lo, box.hi, b, box.k_hi, rho, pos_e, box.k_lo, sigma,
                       box.k_prev)

    def qp(J: np.ndarray, r: np.ndarray, rd: np.ndarray, rdot: np.ndarray,
           box: Box) -> KinematicQP:
        e = rd - r
        pos_e = np.concatenate([e, zeros3]) if m == 6 else e
        return boxed(J, rdot, kp * pos_e if kp > 0 else zeros_m, pos_e, box)

    def compiled(s: float, J: np.ndarray, r: np.ndarray, box: Box, v: np.ndarray):
        k, code = step_vectors(kind, table, s, r, kp, J, box.lo, box.hi, float(box.k_hi),
                                float(box.k_lo), v)
        if code < 0:
            return None
        step_qp = boxed(J, v[1], v[3], v[2], box)
        keep_closed_form(step_qp, k, code)
        return step_qp

    def at(s: float, J: np.ndarray, r: np.ndarray, J_true: np.ndarray, r_true: np.ndarray,
           box: Box | None = None, out: np.ndarray | None = None):
        bx = fixed if box is None else box
        if table is not None and s < S:
            v = empty((4, 3)) if out is None else out
            step_qp = compiled(s, J, r, bx, v)
            if step_qp is not None:  # (s in [0, S): then the true state's QP is compiled too)
                true_qp = step_qp if J is J_true else compiled(s, J_true, r_true, bx,
                                                                empty((4, 3)))
                return v[0], step_qp, true_qp
        rd, vd = sample(min(s, S))
        rdot = np.concatenate([vd, zeros3]) if m == 6 else vd
        step_qp = qp(J, r, rd, rdot, bx)
        if out is not None:
            out[0], out[1], out[2], out[3] = rd, rdot, step_qp.pos_error, step_qp.b
        return rd, step_qp, step_qp if J is J_true else qp(J_true, r_true, rd, rdot, bx)

    return at


class KStarTracker:
    """The exact k* at the true state every step, cross-checked on every ``check_every``-th
    step (docs/design.md §1, §5, §8).

    k* is the closed form (:func:`~toknet_bench.reference.kstar.closed_form`, cached on the QP,
    so a QP solver's per-step check reuses it), or DAQP where the closed form falls back (m = 6, a
    flat zonotope; counted in ``kstar_fallbacks``). A check solves the LP by DAQP and by
    HiGHS and compares them; it is a disagreement when they disagree, or when the k* used
    (the closed form, unless it fell back to DAQP) disagrees with DAQP's (> 1e-9 relative
    or another status). ``kstar_check_max_rel_diff`` is the largest DAQP–HiGHS difference.

    The checks of the scheduled steps run together in :meth:`finish` (the rollout calls it
    when its loop ends, inside its wall time), on copies of those steps' QPs: the same LPs,
    so the same figures, with caches warm from check to check instead of cold in the loop.
    """

    def __init__(self, check_every: int) -> None:
        self.check_every = int(check_every)
        self.checks = self.disagreements = self.fallbacks = 0
        self.worst = 0.0
        self._step = 0
        self._due: list[tuple[KinematicQP, float, str, bool]] = []

    def k_star(self, qp: KinematicQP) -> float:
        """k* of ``qp`` (NaN unless optimal); every ``check_every``-th call's QP is kept for a
        check by :meth:`finish`."""
        k, status, fell_back = closed_form(qp)
        return self.observe(k, status, fell_back, qp.copy)

    def observe(self, k: float, status: str, fell_back: bool,
                copy: Callable[[], KinematicQP]) -> float:
        """Count one step's closed form ``(k, status, fell_back)`` (:func:`closed_form`'s) and
        return the k* it uses (:meth:`used`); on every ``check_every``-th step ``copy()`` gives
        the step's QP (on copies of its arrays) to keep for :meth:`finish`."""
        self.fallbacks += fell_back
        if self._step % self.check_every == 0:
            self._due.append((copy(), k, status, fell_back))
        self._step += 1
        return self.used(k, status)

    @staticmethod
    def used(k: float, status: str) -> float:
        """The k* a step uses: ``k`` when the LP is optimal, else NaN."""
        return k if status == "optimal" else math.nan

    def finish(self) -> None:
        """Check the QPs kept since the last call: DAQP against HiGHS, and the k* used
        against DAQP's."""
        for qp, k, status, fell_back in self._due:
            chk = check_reference(qp)
            agree = chk.agree
            if not fell_back:
                used = ReferenceSolution(k, None, status, "closed-form", status, 0.0)
                agree = compare_solutions(used, chk.first)[1] and agree
            self.checks += 1
            self.disagreements += not agree
            if math.isfinite(chk.rel_diff):
                self.worst = max(self.worst, chk.rel_diff)
        self._due.clear()

    def summary(self) -> dict:
        """The metrics ``kstar_checks``, ``kstar_disagreements``, ``kstar_check_max_rel_diff``,
        ``kstar_fallbacks`` (the checks still due are run first)."""
        self.finish()
        return {
            "kstar_checks": self.checks,
            "kstar_disagreements": self.disagreements,
            "kstar_check_max_rel_diff": self.worst,
            "kstar_fallbacks": self.fallbacks,
        }


def _bounds(robot: Robot, lower: np.ndarray, upper: np.ndarray,
            st: RolloutSettings, controller: Controller | None = None) -> StepBounds:
    """The rollout's per-step limits (docs/design.md §5) from its settings; general rows (the
    torque limit's polytope) where the ``controller`` :attr:`~Controller.takes_rows`."""
    pos = ((robot.lower_position, robot.upper_position, st.position_gain)
           if st.position_limits else None)
    return StepBounds.build(lower, upper, float(st.control_dt), st.k_max,
                            st.acceleration_limit, pos, st.k_rate_limit,
                            robot if st.torque_limit else None,
                            bool(getattr(controller, "takes_rows", False)))


#: Points of a path tested against the robot's reach (and its corners) [-].
REACH_SAMPLES = 2001


def reach(robot: Robot) -> tuple[np.ndarray, float]:
    """``(center, radius)`` [m]: every end-effector position lies within ``radius`` of
    ``center``, the origin of the chain's first joint (fixed to the base). A revolute joint
    turns about an axis through its own origin, so the distance from it to the next joint's
    origin (or to the end-effector) is that placement's length whatever θ; a prismatic joint
    adds its largest travel (inf when unlimited). The radius is the sum of these lengths
    (the triangle inequality): an upper bound on the reach, reached by a stretched chain."""
    model = robot.model
    frame = model.frames[robot.frame_id]
    chain = list(model.supports[frame.parentJoint])[1:]
    center = np.array(model.jointPlacements[chain[0]].translation)
    radius = float(np.linalg.norm(frame.placement.translation))
    for i, j in enumerate(chain):
        if i + 1 < len(chain):
            radius += float(np.linalg.norm(model.jointPlacements[chain[i + 1]].translation))
        if model.joints[j].shortname().startswith("JointModelP"):  # prismatic
            q = model.joints[j].idx_q
            radius += max(abs(robot.lower_position[q]), abs(robot.upper_position[q]))
    return center, radius


def check_in_reach(robot: Robot, path: Path) -> None:
    """Raise :class:`~toknet_bench.errors.UnreachablePathError` when a point of ``path`` (at
    ``REACH_SAMPLES`` equal steps of s and its corners) lies beyond :func:`reach`: no joint
    motion gets there, so no run can complete; the message names the farthest point."""
    center, radius = reach(robot)
    s = np.unique(np.concatenate([np.linspace(0.0, float(path.S), REACH_SAMPLES),
                                  np.asarray(path.corners(), float)]))
    points = np.asarray(path.position(s), float).reshape(len(s), 3)
    dist = np.linalg.norm(points - center, axis=1)
    i = int(np.argmax(dist))
    if dist[i] > radius * (1.0 + 1e-9) + 1e-12:
        x, y, z = points[i]
        cx, cy, cz = center
        raise UnreachablePathError(
            f"leaves the reach of robot {robot.name!r}: its farthest point ({x:.4g}, {y:.4g}, "
            f"{z:.4g}) m at s = {s[i]:.4g} s is {dist[i]:.4g} m from the first joint at "
            f"({cx:.4g}, {cy:.4g}, {cz:.4g}) m; the arm reaches {radius:.4g} m at most"
        )


def check_reachable(
    robot: Robot, path: Path, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    orientation: bool = False,
) -> None:
    """Raise :class:`ToknetError` when the path cannot be done: a point beyond the robot's
    reach (:func:`check_in_reach`, an :class:`~toknet_bench.errors.UnreachablePathError`), or
    k* = 0 or infeasible at q0 (of the pose task's (5) with ``orientation``)."""
    check_in_reach(robot, path)
    r, J = robot.kinematics(q0, orientation)
    v = path.velocity(0.0)
    qp = KinematicQP(J, np.concatenate([v, np.zeros(3)]) if orientation else v, lower, upper)
    sol = solve_reference(qp)
    if sol.status != "optimal" or not sol.k > 1e-9:
        raise ToknetError(
            f"path infeasible for robot {robot.name!r} with these limits: k* = {sol.k:g} "
            f"({sol.status}) at the start"
        )


def _start_and_limits(
    robot: Robot, q0: np.ndarray | None, velocity_limit: np.ndarray | float | None
) -> tuple[np.ndarray, np.ndarray]:
    """The validated start θ [rad] and upper joint velocity limits [rad/s]."""
    n = robot.nq
    q = np.array(robot.q0 if q0 is None else q0, dtype=float)
    if q.shape != (n,) or not np.isfinite(q).all():
        raise ToknetError(f"q0 must be a finite vector of length {n}")
    vmax = robot.velocity_limit if velocity_limit is None else velocity_limit
    upper = np.broadcast_to(np.asarray(vmax, dtype=float), (n,)).copy()
    if not (np.isfinite(upper).all() and (upper > 0).all()):
        raise ToknetError(f"velocity_limit must be finite and > 0, got {vmax!r}")
    return q, upper


def _checked_start(robot: Robot, path: Path, q0: np.ndarray | None,
                   velocity_limit: np.ndarray | float | None,
                   st: RolloutSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The start θ [rad] and the velocity box [rad/s], checked: the path can start from there
    (:func:`check_reachable`) and the robot has the dynamics the settings ask for
    (:func:`~toknet_bench.problem.dynamics.check_dynamics`)."""
    q, upper = _start_and_limits(robot, q0, velocity_limit)
    check_reachable(robot, path, q, -upper, upper, st.orientation)
    check_dynamics(robot, q, st.plant, st.torque_limit)
    return q, -upper, upper


def _verdict(
    i: int, q: np.ndarray, s: float, consecutive: int, out: StepOutput | None,
    st: RolloutSettings
) -> tuple[str, str] | None:
    """("failed", reason) when step ``i`` leaves θ or s diverged/non-finite (|θ| is checked
    every 10 steps and after a failed step: a network whose state is no longer finite fails
    its step) or ends ``max_consecutive_failures`` failures in a row, else None (the loop
    calls it on every 10th step, on a failed step and when s is not finite; ``out`` None: a
    step of the compiled route, a success)."""
    qmax = np.abs(q).max() if i % 10 == 0 or not (out is None or out.ok) else 0.0
    if not (qmax < st.divergence_limit and math.isfinite(s)):  # NaN fails the comparison
        if qmax >= st.divergence_limit:
            return "failed", f"diverged: |theta| > {st.divergence_limit:g} rad"
        return "failed", "state became NaN/inf"
    if consecutive >= st.max_consecutive_failures:
        return "failed", f"{consecutive} consecutive solver failures; last: {out.reason}"
    return None


def _pose_error(robot: Robot, rec: TraceRecorder, pose: bool) -> dict[str, float]:
    """A pose task's ``orient_err_max_rad``: the largest angle [rad] between the end
    effector's orientation at the true θ of the step starts and the end and at the first of
    them; NaN for a position task."""
    thetas = rec.TH[: rec.count + 1]
    err = float(np.nanmax(robot.orientation_errors(thetas, thetas[0]))) if pose else math.nan
    return {"orient_err_max_rad": err}


def _final_error(robot: Robot, path: Path, q_start: np.ndarray, q: np.ndarray, s: float,
                 frac: float | None) -> float:
    """‖r_d − r(θ)‖ [m] at the run's end, for the error metrics: with ``frac`` (a completed
    run: the fraction of its last period at which s reached S, that of ``task_time_s``) at
    that instant, r_d(S) against θ = ``q_start`` + frac·(``q`` − ``q_start``) (the last
    period's start and end states [rad], interpolated as s is; exact for a command held over
    the period), not after the step overshot S; else (``frac`` None) at the state ``q``
    after the last period, against r_d(min(``s``, S)). NaN when θ is not finite."""
    if frac is not None:
        q = q_start + frac * (q - q_start)
        s = float(path.S)
    if not np.isfinite(q).all():
        return math.nan
    return float(np.linalg.norm(path.position(min(s, float(path.S))) - robot.position(q)))


def _with_noise(trace: pd.DataFrame, channel: NoiseChannel, dt: float) -> pd.DataFrame:
    """``trace`` with the noise as applied per component, ``noise_<j>``
    (:meth:`~toknet_bench.problem.noise.NoiseChannel.applied`; none without noise)."""
    applied = channel.applied(trace["t"].to_numpy(), dt)
    if applied is None:
        return trace
    return trace.assign(**{f"noise_{j}": applied[:, j] for j in range(applied.shape[1])})


def simulate(
    robot: Robot,
    path: Path,
    controller: Controller,
    settings: RolloutSettings | None = None,
    noise: NoiseSpec | None = None,
    q0: np.ndarray | None = None,
    seed: int = 0,
    velocity_limit: np.ndarray | float | None = None,
    tolerance: float = 1e-6,
) -> RolloutResult:
    """Run one closed-loop rollout and return its metrics and trace.

    Args:
        robot: the manipulator (its ``q0`` is the start unless ``q0`` is given).
        path: desired path; should start at ``robot.position(q0)``.
        controller: any :class:`~toknet_bench.loop.controllers.Controller`.
        settings: loop settings (defaults: 1 ms, 12 s, ε = 1e-4).
        noise: noise and channel (default none).
        q0: start configuration [rad].
        seed: seeds the controller's random initial state.
        velocity_limit: symmetric joint velocity limit(s) [rad/s] overriding the robot's.
        tolerance: the profile's tolerance [-] of the validity check (docs/design.md §6).
    """
    st = settings or RolloutSettings()
    q, lower, upper = _checked_start(robot, path, q0, velocity_limit, st)
    n, m, orient = robot.nq, 6 if st.orientation else 3, st.orientation
    dt, S = float(st.control_dt), float(path.S)
    max_steps, channel = math.ceil(st.t_max / dt - 1e-9), make_channel(noise or NoiseSpec(), n, dt)
    plant = DynamicPlant(robot, dt, max_steps) if st.plant == "dynamic" else None
    problems = problem_builder(path, lower, upper, st, m)
    bounds = _bounds(robot, lower, upper, st, controller) if st.time_varying_box else None
    kstar = KStarTracker(st.check_every)
    rec = TraceRecorder(max_steps, n, m, dt, feedback=st.feedback_gain > 0)
    controller.prepare(robot, path, q, lower, upper, st)
    controller.reset(n, m, np.random.default_rng(seed))
    kinematics, clock = robot.kinematics_function(orient), time.perf_counter
    state_noise = channel.state_noise
    kind = type(channel)  # a channel with the base class's measure and actuate: both skipped
    transparent = kind.measure is NoiseChannel.measure and kind.actuate is NoiseChannel.actuate
    stamp, VEC = rec.stamps.append, rec.VEC
    fast = FastStep.build(robot, path, controller, q, lower, upper, st, channel, plant,
                          bounds, rec, kstar) if FAST_ROUTE else None
    t, s, consecutive = 0.0, 0.0, 0
    status, reason, task_time, frac = "t_max_reached", "", math.nan, None
    wall0 = clock()
    for i in range(max_steps):
        h0 = clock()
        done = None if fast is None else fast.step(i, q, s, h0)
        if done is not None:  # the compiled route did the step (loop/fast.py)
            (ds, h1, h2, h3), q_next, out = done, rec.TH[i + 1], None
        else:
            r_true, J_true = kinematics(q)
            q_seen = q if transparent else channel.measure(q, t)
            r, J = (r_true, J_true) if q_seen is q else kinematics(q_seen)
            vec = None if VEC is None else VEC[i]  # the row's r_d, ṙ_d, e, b: the builder's
            if bounds is None:
                rd, qp, qp_true = problems(s, J, r, J_true, r_true, None, vec)
            else:
                rd, qp, qp_true, rec.HARD[i] = bounds.step(
                    problems, controller.tolerates_infeasible, q_seen, (s, J, r, J_true, r_true),
                    vec)
            h1 = clock()
            k_star = kstar.k_star(qp_true)  # first: a QP solver's answer check reuses this k*
            h2 = clock()
            out = controller.step(qp, t, dt, state_noise)
            h3 = clock()
            if plant is not None:  # the servo tracks the command; actuation noise joins it
                dtheta, lo, hi = plant.advance(i, q, out.dtheta / dt, t, channel)
            elif transparent:  # NoiseChannel.actuate, without the call
                dtheta, lo, hi = out.dtheta, out.thetadot_min, out.thetadot_max
            else:
                dtheta, lo, hi = channel.actuate(out, t, dt)
            q_next = rec.record(s, q, dtheta, r_true, None if vec is not None else rd, k_star,
                                qp, out, lo, hi)
            if bounds is not None:
                bounds.applied(out.w, dtheta / dt)
            ds = out.ds
        ok = out is None or out.ok
        consecutive = 0 if ok else consecutive + 1
        s_prev, q, s, t = s, q_next, s + ds, (i + 1) * dt
        stamp((h0, h1, h2, h3, clock()))  # the harness ends at the last reading
        if i % 10 == 0 or not ok or not math.isfinite(s):
            verdict = _verdict(i, q, s, consecutive, out, st)
            if verdict is not None:
                status, reason = verdict
                break
        if s >= S - _S_TOL:
            status, frac, task_time = "completed", *_completion(S, s_prev, ds, i, dt)
            break
    loop_end = clock()
    kstar.finish()  # the scheduled k* checks, inside the rollout's wall time
    wall = time.perf_counter() - wall0
    rec.time_steps(loop_end)
    return _result(robot, path, st, rec, kstar, channel, plant, bounds, lower, upper, q, s, t,
                   status, reason, task_time, frac, wall, tolerance)


def _completion(S: float, s_prev: float, ds: float, i: int, dt: float) -> tuple[float, float]:
    """``(frac, task_time_s)`` of the step ``i`` that reached S [s] from ``s_prev`` by ``ds``:
    the fraction of its period at which s reached S, and the time then [s]."""
    frac = min(max((S - s_prev) / ds if ds > 0 else 1.0, 0.0), 1.0)
    return frac, i * dt + frac * dt


def _result(robot: Robot, path: Path, st: RolloutSettings, rec: TraceRecorder,
            kstar: KStarTracker, channel: NoiseChannel, plant: DynamicPlant | None,
            bounds: StepBounds | None, lower: np.ndarray, upper: np.ndarray, q: np.ndarray,
            s: float, t: float, status: str, reason: str, task_time: float,
            frac: float | None, wall: float, tolerance: float) -> RolloutResult:
    """The rollout's result from its loop's end state (:func:`simulate`)."""
    dt, orient = float(st.control_dt), st.orientation
    final_err = _final_error(robot, path, rec.TH[rec.count - 1] if rec.count else q, q, s, frac)
    columns, figures = dynamics_figures(robot, rec.TH[: rec.count + 1], dt, plant)
    trace = _with_noise(rec.frame(lower, upper, st.k_max, columns), channel, dt)
    # Under measurement noise the controller's QP is not the true state's: k ≤ k*(1 + tol)
    # against the true k* is then no validity criterion (docs/design.md §6).
    metrics = run_metrics(trace, status, task_time, final_err, wall, control_dt=dt,
                          tolerance=tolerance, check_k=not isinstance(channel, MeasurementNoise),
                          acceleration_limit=st.acceleration_limit, final_theta=q)
    metrics.update(hard_stops=int(rec.HARD[: rec.count].sum()), **_pose_error(robot, rec, orient),
                   fallback_steps=0 if bounds is None else bounds.fallbacks, reason=reason,
                   **kstar.summary(), harness_overhead_us_median=rec.harness_median_us(),
                   step_time_median_s=rec.step_median_s(),
                   s_final=float(s), t_final=float(t), **figures)
    return RolloutResult(metrics, trace, rec.step_timings())


def dynamics_figures(robot: Robot, theta: np.ndarray, dt: float,
                     plant: DynamicPlant | None) -> tuple[dict, dict]:
    """A run's torque and its plant's figures: the trace columns and the metrics
    (docs/design.md §6). The torque: under the kinematic plant the torque the applied motion
    ``theta`` needs (the period starts and the final state [rad], periods of ``dt`` [s]:
    :func:`~toknet_bench.problem.dynamics.joint_torques`), under the dynamic plant the torque
    its servo applied (saturated at the effort limits; its period mean, and its largest |τ|
    over the substeps for the figures). Columns: ``tau_<j>`` [N·m] for a robot with dynamics;
    under the dynamic plant ``vel_tracking_err`` [rad/s] and ``saturated_substeps``. Metrics:
    ``torque_ratio_max``, ``torque_excess_max`` [N·m], ``torque_reason``,
    ``vel_tracking_err_max`` [rad/s], ``torque_saturated_share`` (NaN under the kinematic
    plant) and ``plant``."""
    columns: dict[str, np.ndarray] = {}
    why = dynamics_missing(robot)
    ratio = excess = math.nan
    steps = len(theta) - 1
    if not why and steps > 0:
        tau = joint_torques(robot, theta, dt) if plant is None else plant.torques[:steps]
        columns = {f"tau_{j}": tau[:, j].copy() for j in range(robot.nq)}
        peaks = np.abs(tau) if plant is None else plant.peaks[:steps]
        ratio, excess = torque_figures(peaks, robot.effort_limit)
        why = effort_missing(robot) if math.isnan(ratio) else ""
    figures = {"torque_ratio_max": ratio, "torque_excess_max": excess, "torque_reason": why,
               "vel_tracking_err_max": math.nan, "torque_saturated_share": math.nan,
               "plant": "kinematic" if plant is None else "dynamic"}
    if plant is not None:
        columns.update(vel_tracking_err=plant.errors[:steps].copy(),
                       saturated_substeps=plant.saturations[:steps].copy())
        figures.update(vel_tracking_err_max=plant.err_max,
                       torque_saturated_share=plant.saturated_share)
    return columns, figures
