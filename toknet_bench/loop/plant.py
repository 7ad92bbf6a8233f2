"""The dynamic plant (docs/design.md §5, "Plants"): the robot as its rigid-body model, driven
by a joint-velocity servo that tracks the controller's command.

A control period [t, t + dt] is N = ⌈dt / :data:`SUBSTEP`⌉ substeps of h = dt/N (10 of 0.1 ms
in a 1 ms period). At each substep the servo (a digital drive, its torque held over the
substep) computes the computed torque of its velocity loop, with the gain K_v =
:data:`SERVO_GAIN`, and saturates it at the effort limits τ_max:

    τ = M(q)·K_v(q̇_c − q̇) + h(q, q̇) = RNEA(q, q̇, K_v(q̇_c − q̇)),   τ_sat = clip(τ, ±τ_max);

the body then moves by its forward dynamics and one semi-implicit Euler step:

    q̈ = ABA(q, q̇, τ_sat),   q̇ ← q̇ + h·q̈,   q ← q + h·q̇.

The servo's command q̇_c is the controller's applied velocity of the period, Δθ/dt (the
motion the kinematic plant would apply), held over the period; under actuation noise plus the
noise φ(t) at each substep's start (the noise adds to the servo's command). The plant starts at
rest; the controller sees the state that results.

Why semi-implicit Euler: it costs one ABA (and the servo's RNEA) per substep, where RK4 costs
four (the step budget: a dynamic-plant step within 3× a kinematic one); it is symplectic, so
an unforced undamped body keeps its energy within O(h) of the start, without drift
(tests/test_dynamics.py); and under the unsaturated servo the computed torque makes q̈ =
K_v(q̇_c − q̇) whatever M(q) (ABA(q, q̇, RNEA(q, q̇, a)) = a), so the velocity error contracts by
exactly (1 − K_v h) per substep: monotone for K_v h < 1 (0.2 here). The servo's stated error
follows: at a period's end the error is c = (1 − K_v h)^N (0.107) times the error at its start,
so a command whose changes between periods are at most Δ [rad/s] is tracked within
c·Δ/(1 − c) (0.12 Δ) at every period's end while no joint saturates (:func:`servo_bound`).

RNEA and ABA are the compiled kernels of :mod:`toknet_bench.problem.dynamics` (pinocchio's
algorithms on the model's chain, held to pinocchio's own in the tests): the whole period is
one compiled call.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..problem.dynamics import Chain, aba_kernel, rnea_kernel, workspace
from ..problem.noise import ActuationNoise, NoiseChannel
from ..problem.robots import Robot

#: The velocity servo's gain K_v [1/s] (a 0.5 ms time constant).
SERVO_GAIN = 2000.0
#: The plant's longest substep [s] (10 per 1 ms control period).
SUBSTEP = 1e-4


def substeps(dt: float, substep: float = SUBSTEP) -> int:
    """Substeps N of a control period ``dt`` [s]: ⌈dt / substep⌉ (at least 1)."""
    return max(1, math.ceil(dt / substep - 1e-9))


def servo_bound(jump: float, dt: float, gain: float = SERVO_GAIN,
                substep: float = SUBSTEP) -> float:
    """The servo's stated error [rad/s]: the most |q̇_c − q̇| at a period's end while no joint
    saturates, for a command whose changes between periods are at most ``jump`` [rad/s]:
    c·jump/(1 − c), c = (1 − K_v h)^N (N substeps of h = dt/N)."""
    n = substeps(dt, substep)
    c = (1.0 - gain * dt / n) ** n
    return c * jump / (1.0 - c)


@numba.njit(cache=True)
def _period(c, w, q, v, vcmd, offsets, gain, h, N, tmax,
            state):  # pragma: no cover - compiled
    """One control period of the plant: N substeps of ``h`` [s] from (``q`` [rad], ``v``
    [rad/s]) under the servo command ``vcmd`` [rad/s] (+ ``offsets[k]`` at substep k; (0, n):
    none), the torque saturated at ±``tmax`` [N·m]. ``state`` rows get q and q̇ at the end,
    the extremes of q̇ over the period, the servo's mean torque and its largest |τ| [N·m],
    and scratch. Returns
    (the substeps where a joint saturated, max_j |q̇_c − q̇| at the end [rad/s])."""
    n = q.shape[0]
    qq, vv, lo, hi, tau_mean, ad, tau, qdd, peak = (state[0], state[1], state[2], state[3],
                                                   state[4], state[5], state[6], state[7],
                                                   state[8])
    noisy = offsets.shape[0] > 0
    for j in range(n):
        qq[j], vv[j], lo[j], hi[j], tau_mean[j], peak[j] = q[j], v[j], v[j], v[j], 0.0, 0.0
    saturated = 0
    err = 0.0
    for k in range(N):
        for j in range(n):
            target = vcmd[j] + offsets[k, j] if noisy else vcmd[j]
            ad[j] = gain * (target - vv[j])
        rnea_kernel(c, w, qq, vv, ad, tau)
        hit = False
        for j in range(n):
            if tau[j] > tmax[j]:
                tau[j], hit = tmax[j], True
            elif tau[j] < -tmax[j]:
                tau[j], hit = -tmax[j], True
            tau_mean[j] += tau[j] / N
            peak[j] = max(peak[j], abs(tau[j]))
        saturated += hit
        aba_kernel(c, w, qq, vv, tau, qdd)
        for j in range(n):
            vv[j] += h * qdd[j]
            qq[j] += h * vv[j]
            if vv[j] < lo[j]:
                lo[j] = vv[j]
            if vv[j] > hi[j]:
                hi[j] = vv[j]
    for j in range(n):
        target = vcmd[j] + offsets[N - 1, j] if noisy else vcmd[j]
        err = max(err, abs(target - vv[j]))
    return saturated, err


class DynamicPlant:
    """The robot's rigid-body model under the velocity servo (module docstring), one control
    period at a time, for up to ``steps`` periods; it keeps the joint velocity q̇ [rad/s]
    between periods (rest at the start) and, per period, its tracking error at the end
    (:attr:`errors` [rad/s]), its substeps with a saturated joint (:attr:`saturations`), the
    servo's mean torque (:attr:`torques` [N·m]) and largest |τ| (:attr:`peaks` [N·m]) per
    joint; :attr:`saturated` substeps of :attr:`total`, the largest error :attr:`err_max`."""

    def __init__(self, robot: Robot, dt: float, steps: int, gain: float = SERVO_GAIN,
                 substep: float = SUBSTEP) -> None:
        n = robot.nq
        self.n, self.dt, self.gain = n, float(dt), float(gain)
        self.N = substeps(dt, substep)
        self.h = self.dt / self.N
        self.chain, self.ws = Chain.of(robot.model).flat(), workspace(n)
        self.tmax = np.asarray(robot.effort_limit, dtype=float).copy()
        self.v = np.zeros(n)
        self.state = np.zeros((9, n))
        self.saturated = self.total = 0
        self.err_max = 0.0
        self.errors, self.saturations = np.zeros(steps), np.zeros(steps, dtype=np.int64)
        self.torques, self.peaks = np.zeros((steps, n)), np.zeros((steps, n))
        self._no_noise = np.empty((0, n))

    def advance(self, i: int, q: np.ndarray, vcmd: np.ndarray, t: float,
                channel: NoiseChannel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Period ``i``, [t, t + dt] [s], from θ = ``q`` [rad] under the servo command
        ``vcmd`` [rad/s] (actuation noise of ``channel`` added at each substep): the applied
        Δθ [rad] and the extremes of q̇ over the period [rad/s]."""
        offsets = self._no_noise
        if isinstance(channel, ActuationNoise):
            times = t + self.h * np.arange(self.N)
            offsets = np.outer(np.asarray(channel.noise.value(times), float), channel.weights)
        sat, err = _period(self.chain, self.ws, q, self.v, vcmd, offsets, self.gain, self.h,
                           self.N, self.tmax, self.state)
        st = self.state
        self.v = st[1].copy()
        self.saturated += sat
        self.total += self.N
        self.errors[i], self.saturations[i] = err, sat
        self.torques[i], self.peaks[i] = st[4], st[8]
        if not err <= self.err_max:  # (NaN propagates)
            self.err_max = err
        return st[0] - q, st[2].copy(), st[3].copy()

    @property
    def saturated_share(self) -> float:
        """The share of substeps where some joint's torque was at its limit [-] (NaN before
        any)."""
        return self.saturated / self.total if self.total else math.nan
