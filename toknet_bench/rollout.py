"""Closed-loop rollout (DESIGN §5): a controller drives a simulated robot along a path.

At each control step (period ``control_dt``): read θ (with measurement noise), build J, r,
r_d(s), ṙ_d(s) and b; ask the controller for its command over the period; integrate θ and s;
record a trace row. Stop when s ≥ S (completed), t ≥ T_max (timeout) or on NaN, divergence
or repeated solver failures (failed). The exact optimum k* at the true state is computed at
every step by DAQP and checked by HiGHS on every ``check_every``-th step.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .controllers import Controller
from .errors import ToknetError
from .formulation import KinematicQP
from .metrics import run_metrics
from .noise import HarmonicNoise
from .paths import Path
from .reference import check_reference, solve_reference
from .robots import Robot

CHANNELS = ("state", "actuation", "measurement")
#: Path progress within this of S counts as done (float accumulation of ds) [s].
_S_TOL = 1e-9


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


@dataclass(frozen=True)
class NoiseSpec:
    """Where the noise goes and what it is (DESIGN §3).

    Attributes:
        noise: the harmonic noise (units of its channel).
        channel: ``state`` | ``actuation`` [rad/s] | ``measurement`` [rad].
        name: label for reports.
    """

    noise: HarmonicNoise = field(default_factory=HarmonicNoise)
    channel: str = "state"
    name: str = "none"

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise ToknetError(
                f"unknown noise channel {self.channel!r}; known: {', '.join(CHANNELS)}"
            )


@dataclass
class RolloutResult:
    """Run metrics (DESIGN §6 names) and the per-step trace."""

    metrics: dict
    trace: pd.DataFrame


def check_reachable(
    robot: Robot, path: Path, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> None:
    """Raise :class:`ToknetError` when the path cannot even start: k* = 0 or infeasible at q0."""
    r, J = robot.kinematics(q0)
    qp = KinematicQP(J, path.velocity(0.0), lower, upper)
    sol = solve_reference(qp)
    if sol.status != "optimal" or not sol.k > 1e-9:
        raise ToknetError(
            f"path infeasible for robot {robot.name!r} with these limits: k* = {sol.k:g} "
            f"({sol.status}) at the start"
        )


def simulate(
    robot: Robot,
    path: Path,
    controller: Controller,
    settings: RolloutSettings | None = None,
    noise: NoiseSpec | None = None,
    q0: np.ndarray | None = None,
    seed: int = 0,
    velocity_limit: np.ndarray | float | None = None,
) -> RolloutResult:
    """Run one closed-loop rollout and return its metrics and trace.

    Args:
        robot: the manipulator (its ``q0`` is the start unless ``q0`` is given).
        path: desired path; should start at ``robot.position(q0)``.
        controller: any :class:`~toknet_bench.controllers.Controller`.
        settings: loop settings (defaults: 1 ms, 12 s, ε = 1e-4).
        noise: noise and channel (default none).
        q0: start configuration [rad].
        seed: seeds the controller's random initial state.
        velocity_limit: symmetric joint velocity limit(s) [rad/s] overriding the robot's.
    """
    st = settings or RolloutSettings()
    ns = noise or NoiseSpec()
    n = robot.nq
    q = np.array(robot.q0 if q0 is None else q0, dtype=float)
    if q.shape != (n,) or not np.isfinite(q).all():
        raise ToknetError(f"q0 must be a finite vector of length {n}")
    vmax = robot.velocity_limit if velocity_limit is None else velocity_limit
    upper = np.broadcast_to(np.asarray(vmax, dtype=float), (n,)).copy()
    if not (np.isfinite(upper).all() and (upper > 0).all()):
        raise ToknetError(f"velocity_limit must be finite and > 0, got {vmax!r}")
    lower = -upper
    check_reachable(robot, path, q, lower, upper)

    m = 6 if st.orientation else 3
    dt, S = float(st.control_dt), float(path.S)
    max_steps = int(math.ceil(st.t_max / dt - 1e-9))
    phi = ns.noise
    state_noise = phi if ns.channel == "state" and not phi.is_zero else None
    act_noise = phi if ns.channel == "actuation" and not phi.is_zero else None
    meas_noise = phi if ns.channel == "measurement" and not phi.is_zero else None
    w_act = act_noise.weight_vector(n) if act_noise else None
    w_meas = meas_noise.weight_vector(n) if meas_noise else None
    act_samples = (
        np.linspace(0.0, dt, max(9, int(math.ceil(dt * act_noise.max_frequency * 16)) + 1))
        if act_noise
        else None
    )
    reuse_exact = controller.name == "exact" and meas_noise is None

    controller.reset(n, m, np.random.default_rng(seed))
    zeros_m, zeros3 = np.zeros(m), np.zeros(3)
    kp = st.feedback_gain

    # trace buffers (one row per control step: the state at its start, the command over it)
    T = np.empty(max_steps)
    Ss, K, Kcmd, Kstar = (np.full(max_steps, np.nan) for _ in range(4))
    TH = np.empty((max_steps, n))
    R, RD = np.empty((max_steps, 3)), np.empty((max_steps, 3))
    W = np.full((max_steps, n + 1), np.nan)  # command [θ̇; k] at each period's end
    LO, HI = np.empty((max_steps, n)), np.empty((max_steps, n))  # applied θ̇ extremes
    JS, VS, BS = np.empty((max_steps, m, n)), np.empty((max_steps, m)), np.zeros((max_steps, m))
    SOLVE, BUILD, ITERS = np.zeros(max_steps), np.zeros(max_steps), np.full(max_steps, np.nan)
    OK = np.zeros(max_steps, dtype=bool)
    STATUS: list[str] = []
    LAM = np.full((max_steps, m), np.nan)
    harness = np.zeros(max_steps)

    t, s = 0.0, 0.0
    status, reason, task_time = "timeout", "", math.nan
    consecutive = 0
    checks = disagreements = 0
    worst_check = 0.0
    steps = 0
    wall0 = time.perf_counter()
    for i in range(max_steps):
        h0 = time.perf_counter()
        r_true, J_true = robot.kinematics(q, st.orientation, check=False)
        if meas_noise is not None:
            q_meas = q + w_meas * meas_noise.value(t)
            r_meas, J = robot.kinematics(q_meas, st.orientation, check=False)
        else:
            r_meas, J = r_true, J_true
        sc = min(s, S)
        rd = path.position(sc)
        vd = path.velocity(sc)
        e_meas = rd - r_meas
        rdot = np.concatenate([vd, zeros3]) if m == 6 else vd
        pos_e = np.concatenate([e_meas, zeros3]) if m == 6 else e_meas
        b = kp * pos_e if kp > 0 else zeros_m
        qp = KinematicQP.trusted(J, rdot, lower, upper, b, st.k_max, st.rho, pos_e)
        if meas_noise is not None:
            e_true = rd - r_true
            pe_true = np.concatenate([e_true, zeros3]) if m == 6 else e_true
            qp_true = KinematicQP.trusted(
                J_true,
                rdot,
                lower,
                upper,
                kp * pe_true if kp > 0 else zeros_m,
                st.k_max,
                st.rho,
                pe_true,
            )
        else:
            qp_true = qp
        h1 = time.perf_counter()

        out = controller.step(qp, t, dt, state_noise)

        if reuse_exact and out.ok:
            k_star = float(out.w[-1])
        else:
            ref = solve_reference(qp_true)
            k_star = ref.k if ref.status == "optimal" else math.nan
        if i % st.check_every == 0:
            chk = check_reference(qp_true)
            checks += 1
            disagreements += not chk.agree
            if math.isfinite(chk.rel_diff):
                worst_check = max(worst_check, chk.rel_diff)
        h3 = time.perf_counter()

        dtheta = out.dtheta
        lo, hi = out.thetadot_min, out.thetadot_max
        if act_noise is not None:
            dtheta = dtheta + w_act * act_noise.integral(t, t + dt)
            vals = act_noise.value(t + act_samples)
            lo = lo + np.minimum(w_act * vals.min(), w_act * vals.max())
            hi = hi + np.maximum(w_act * vals.min(), w_act * vals.max())

        T[i], Ss[i] = t, s
        K[i] = out.ds / dt
        TH[i], R[i], RD[i] = q, r_true, rd
        Kstar[i] = k_star
        W[i], LO[i], HI[i], JS[i], VS[i] = out.w, lo, hi, J, rdot
        if kp > 0:
            BS[i] = b
        SOLVE[i], BUILD[i] = out.solve_time_s, out.build_time_s
        ITERS[i] = np.nan if out.iterations is None else out.iterations
        OK[i] = out.ok
        STATUS.append(out.status)
        if out.lam is not None and len(out.lam) == m:
            LAM[i] = out.lam
        steps = i + 1

        consecutive = 0 if out.ok else consecutive + 1
        s_prev = s
        q = q + dtheta
        s = s + out.ds
        t = (i + 1) * dt
        harness[i] = (h1 - h0) + (time.perf_counter() - h3)
        qmax = np.abs(q).max() if i % 10 == 0 else 0.0  # divergence: checked every 10 steps
        if not (qmax < st.divergence_limit and math.isfinite(s)):  # NaN fails the comparison
            status = "failed"
            reason = (
                f"diverged: |theta| > {st.divergence_limit:g} rad" if qmax >= st.divergence_limit
                else "state became NaN/inf"
            )
            break
        if consecutive >= st.max_consecutive_failures:
            status = "failed"
            reason = f"{consecutive} consecutive solver failures; last: {out.reason}"
            break
        if s >= S - _S_TOL:
            status = "completed"
            frac = (S - s_prev) / out.ds if out.ds > 0 else 1.0
            task_time = i * dt + min(max(frac, 0.0), 1.0) * dt
            break
    wall = time.perf_counter() - wall0

    # final state (after the last period) for the error metrics
    final_err = math.nan
    if np.isfinite(q).all():
        final_err = float(np.linalg.norm(path.position(min(s, S)) - robot.position(q)))
    sl = slice(0, steps)
    # command residual ‖Jθ̇ − kṙ_d − b‖∞ and applied-velocity bound violation, vectorized
    Wsl = W[sl]
    EQ = np.abs(np.einsum("tij,tj->ti", JS[sl], Wsl[:, :n]) - Wsl[:, n:] * VS[sl] - BS[sl]).max(
        axis=1
    )
    VIOL = np.maximum(0.0, np.maximum((lower - LO[sl]).max(axis=1), (HI[sl] - upper).max(axis=1)))
    Kcmd = Wsl[:, n]
    cols: dict[str, np.ndarray | list] = {
        "t": T[sl],
        "s": Ss[sl],
        "k": K[sl],
        "k_cmd": Kcmd,
        "k_star": Kstar[sl],
    }
    for j in range(n):
        cols[f"theta_{j}"] = TH[sl, j]
    for j in range(n):
        cols[f"thetadot_{j}"] = Wsl[:, j]
    for a, ax in enumerate("xyz"):
        cols[f"r_{ax}"] = R[sl, a]
    for a, ax in enumerate("xyz"):
        cols[f"rd_{ax}"] = RD[sl, a]
    cols["pos_err"] = np.linalg.norm(RD[sl] - R[sl], axis=1)
    cols["bound_violation"] = VIOL
    cols["eq_residual"] = EQ
    cols["solve_time_s"] = SOLVE[sl]
    cols["build_time_s"] = BUILD[sl]
    cols["iterations"] = ITERS[sl]
    cols["ok"] = OK[sl]
    cols["status"] = STATUS
    for j in range(m):
        cols[f"lam_{j}"] = LAM[sl, j]
    trace = pd.DataFrame(cols)
    metrics = run_metrics(trace, status, task_time, final_err, wall)
    metrics.update(
        reason=reason,
        kstar_checks=checks,
        kstar_disagreements=disagreements,
        kstar_check_max_rel_diff=worst_check,
        harness_overhead_us_median=float(np.median(harness[sl]) * 1e6) if steps else math.nan,
        s_final=float(s),
        t_final=float(t),
    )
    return RolloutResult(metrics, trace)
