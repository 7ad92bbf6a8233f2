"""The six continuous-time solvers (paper's recurrent networks) and the lag model.

Every class integrates its ODE with the compiled RK4 kernel of :mod:`.kernels`, one kernel
call per control period, with the QP data held over the period. Their state (w, λ and the
compensator states) persists across calls: the network is never reset between steps.

========================  ======  ===========  =====================================
name                      eq.     w            ξ
========================  ======  ===========  =====================================
``rnn``                   (9)     [θ̇; k]       w − P_Ω(w − (ΥᵀΥw − χ + Υᵀλ + ρw))
``rnn-nt``                (11)    [θ̇; k]       same, with the harmonic compensator
``pdnn-minnorm``          (31)    θ̇ (k ≡ 1)    θ̇ − P_Ω(Jᵀλ),  ελ̇ = ṙ_d + b − Jθ̇
``pdnn-feedback``         (32)    θ̇ (k ≡ 1)    θ̇ − P_Ω(K_p Jᵀ(r_d − r) + Jᵀλ), ελ̇ = ṙ_d + b − JJᵀλ
``pdnn-*-nt``             —       θ̇ (k ≡ 1)    same, with the compensator (their own ξ)
========================  ======  ===========  =====================================

``b`` is 0 in the paper; when a run enables position feedback in (5) the comparison networks
track ``ṙ_d + b`` like (5) does. ``K_p`` (keyword ``kp``, default 1 as in the paper) scales the
built-in feedback of (32).

Noise (``state`` channel, eq. 10) enters every component of w: ``ẇ = (−ξ + φ̂)/ε + φ(t)``, any
family (:mod:`..problem.noise_families`): its harmonics and bias in closed form, the rest read
from a table of its values at every RK4 stage time of the period (:func:`_forcing`).

**Step rule** (``h=None``): ``h = min(ε/(20·max(1, s² + s)), 1/(40 f_max), 0.25/|λ_c|)`` with
``s = ‖M‖_F`` (M = Υ for rnn, J for pdnn, a cheap bound on the network's stiffness), ``f_max``
the highest noise or design frequency [Hz] and ``|λ_c|`` the fastest mode of the compensator's
error system; then rounded down so that a whole number of steps fills the control period.
With ε = 1e-4 this is ε/20 = 5 µs for the paper arm (200 RK4 steps per 1-ms period); RK4 with
it matches ``solve_ivp`` (Radau, rtol 1e-10) to ~1e-6 relative over 2 ms, and to 1e-7 with
h = 2 µs (the projection's kinks cost RK4 its full order: ~h²·³ observed).

**Initial state** (``reset``): θ̇ = 0, k ~ U(0, 1), λ ~ U(−1, 1) from the given generator,
compensator states 0. **Design frequencies** ``None``: resolved at the first ``advance`` from
the noise passed (its harmonics with non-zero amplitude; none → a bias-only compensator with
μ₀ alone), again after every ``reset``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ToknetError
from ..problem.formulation import KinematicQP
from ..problem.noise import HarmonicNoise, NoiseSignal, grid_values, stage_values
from . import kernels, rk4
from .gains import (
    KAPPA,
    POINTS_PER_PERIOD,
    STEPS_PER_EPS,
    Gains,
    base_step,
    decay_rates,
    tune_gains,
)

__all__ = [
    "Advance",
    "NetworkSolver",
    "RNN",
    "RNNNT",
    "PDNNMinNorm",
    "PDNNFeedback",
    "PDNNMinNormNT",
    "PDNNFeedbackNT",
    "LagFilter",
    "NETWORKS",
]

_EMPTY = np.empty(0)
#: The closed-form part of a noise that has none.
_SILENT = HarmonicNoise()


@dataclass
class Advance:
    """What one control period of a continuous solver gives the simulator.

    Attributes:
        dtheta: ∫ θ̇ dt over the period, (n,) [rad].
        ds: ∫ k dt over the period [s] (k ≡ 1 for pdnn-*: ds = dt).
        w: command [θ̇; k] at the period's end, (n+1,) [rad/s; -].
        thetadot_min, thetadot_max: extremes of the applied θ̇ over the fine steps, (n,) [rad/s].
        lam: λ at the period's end, (m,).
        fine_steps: RK4 steps taken.
    """

    dtheta: np.ndarray
    ds: float
    w: np.ndarray
    thetadot_min: np.ndarray
    thetadot_max: np.ndarray
    lam: np.ndarray
    fine_steps: int


def _period(dt: float) -> float:
    """The control period as a float [s]; raises unless finite and > 0."""
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ToknetError(f"dt must be a finite number > 0, got {dt}")
    return dt


def _positive(name: str, value: float | None) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ToknetError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ToknetError(f"{name} must be a finite number > 0, got {value}")
    return v


_NOISE_CACHE: dict[tuple[int, int, int], tuple] = {}


def _forcing(noise: NoiseSignal | None, size: int, full: int) -> tuple[tuple, NoiseSignal | None]:
    """The kernel's :class:`~.rk4.Forcing` (as a plain tuple, its table empty) of the part of
    ``noise`` the kernels take in closed form, and the rest (None: none), which
    :func:`_with_table` tabulates per call (:meth:`~..problem.noise.NoiseSignal.kernel_parts`),
    for a w of length ``size``; ``full`` = len of [θ̇; k]. Cached per noise object (the
    families are frozen): one control period costs µs."""
    key = (id(noise), size, full)
    hit = _NOISE_CACHE.get(key)
    if hit is not None and hit[0] is noise:
        return hit[1]
    rest = None
    if noise is None or noise.is_zero:
        out = rk4.Forcing(0.0, _EMPTY, _EMPTY, _EMPTY, np.zeros(size), _EMPTY)
    else:
        if noise.weights is not None and len(noise.weights) == full and size == full - 1:
            wt = np.asarray(noise.weights[:size], dtype=float)  # k ≡ 1 networks: drop k's weight
        else:
            wt = noise.weight_vector(size)
        closed, rest = noise.kernel_parts()
        if closed is None:
            closed = _SILENT
        out = rk4.Forcing(
            float(closed.bias),
            np.ascontiguousarray(closed.amplitudes, dtype=float),
            2.0 * math.pi * np.asarray(closed.frequencies, dtype=float),
            np.ascontiguousarray(closed.phases, dtype=float),
            np.ascontiguousarray(wt, dtype=float),
            _EMPTY,
        )
    if len(_NOISE_CACHE) > 64:
        _NOISE_CACHE.clear()
    value = (tuple(out), rest)
    _NOISE_CACHE[key] = (noise, value)
    return value


def _with_table(nz: tuple, rest: NoiseSignal | None, t0: float, h: float, nsteps: int) -> tuple:
    """``nz`` with its table: ``rest`` at every RK4 stage time of ``nsteps`` steps of ``h``
    [s] from ``t0`` [s] (:func:`~..problem.noise.stage_values`; ``nz`` itself without rest)."""
    if rest is None:
        return nz
    return (*nz[:5], stage_values(rest, t0, h, nsteps))


class NetworkSolver:
    """Base class of the continuous-time solvers (see the module docstring for the table).

    Args:
        epsilon: convergence scale ε [s] (paper: 1e-4).
        design_frequencies: the compensator's internal-model frequencies [Hz]; ``None`` =
            the frequencies of the noise passed to the first :meth:`advance` (the paper's
            assumption that they are known). Ignored by networks without compensator.
        c0, c1: compensator gains; ``None`` = :func:`~.gains.tune_gains` for ε and the design
            frequencies.
        h: fine integration step [s]; ``None`` = the automatic rule (module docstring).
        kp: position-feedback gain of (32) [1/s] (default 1, as the paper).
        init_k: upper end of the uniform random initial k [-] (default 1; k(0) ~ U(0, init_k)).
        init_lambda: half-width of the uniform random initial λ (default 1).
    """

    name: str = "network"
    kind: int = rk4.RNN
    compensated: bool = False
    has_k: bool = True

    _KNOWN = ("kp", "init_k", "init_lambda")

    def __init__(
        self,
        epsilon: float = 1e-4,
        design_frequencies: tuple[float, ...] | None = None,
        c0: float | None = None,
        c1: float | None = None,
        h: float | None = None,
        **kw: float,
    ) -> None:
        for key in kw:
            if key not in self._KNOWN:
                raise ToknetError(
                    f"{self.name}: unknown option {key!r}; known: epsilon, design_frequencies, "
                    f"c0, c1, h, {', '.join(self._KNOWN)}"
                )
        self.epsilon = _positive("epsilon", epsilon)
        if design_frequencies is not None:
            fs = tuple(float(f) for f in np.atleast_1d(np.asarray(design_frequencies, float)))
            if any(not math.isfinite(f) or f <= 0 for f in fs):
                raise ToknetError(f"design_frequencies must be finite and > 0 Hz, got {fs}")
            design_frequencies = fs
        self._design_user: tuple[float, ...] | None = design_frequencies
        self.design_frequencies: tuple[float, ...] | None = design_frequencies
        self._c0_user = _positive("c0", c0)
        self._c1_user = _positive("c1", c1)
        self.h = _positive("h", h)
        self.kp = float(kw.get("kp", 1.0))
        if not math.isfinite(self.kp):
            raise ToknetError(f"kp must be finite, got {self.kp}")
        self.init_k = _positive("init_k", kw.get("init_k", 1.0))
        self.init_lambda = _positive("init_lambda", kw.get("init_lambda", 1.0))
        self.gains: Gains | None = None
        self._x: np.ndarray | None = None
        self._n = self._m = 0
        self._p = 0
        self._om2 = _EMPTY
        self._accel: np.ndarray | float | None = None
        self._rate = _EMPTY

    # -- acceleration limit ------------------------------------------------------------------
    def limit_acceleration(self, acceleration: float | Sequence[float] | None) -> None:
        """Bound the joints' acceleration in :meth:`advance` (docs/design.md §2 "Acceleration
        limit"): |θ̈_j| = |ẇ_j| ≤ a_j at every RK4 stage, ``acceleration`` a [rad/s²] (scalar
        or one per joint; None: none). k's rate stays free. The rollout sets it from its
        ``acceleration_limit`` (:meth:`~toknet_bench.loop.controllers.Controller.prepare`);
        snapshots solve (5) without it."""
        if acceleration is not None:
            a = np.asarray(acceleration, dtype=float)
            if a.ndim > 1 or not (np.isfinite(a).all() and (a > 0).all()):
                raise ToknetError(f"acceleration must be finite and > 0, got {acceleration!r}")
            acceleration = float(a) if a.ndim == 0 else a.copy()
        self._accel, self._rate = acceleration, _EMPTY

    def _rates(self) -> np.ndarray:
        """The kernel's :attr:`~.rk4.Network.rate` for w: (N,) [rad/s²], a per joint and inf
        for k; empty without an acceleration limit (the unlimited loops)."""
        if self._accel is None:
            return _EMPTY
        if self._rate.shape[0] != self.N:
            n = self._n
            try:
                r = np.broadcast_to(np.asarray(self._accel, dtype=float), (n,))
            except ValueError:
                raise ToknetError(f"{self.name}: acceleration limit has {np.size(self._accel)} "
                                  f"entries for {n} joints") from None
            self._rate = np.ascontiguousarray(np.append(r, np.inf) if self.has_k else r)
        return self._rate

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def N(self) -> int:
        """Size of the network's w (n+1 with k, n for the k ≡ 1 networks)."""
        return self._n + 1 if self.has_k else self._n

    # -- state ----------------------------------------------------------------------------------
    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        """Seeded random initial k ~ U(0, init_k) and λ ~ U(−init_lambda, init_lambda), θ̇ = 0,
        compensator states 0 (as the paper)."""
        if n < 1 or m < 1:
            raise ToknetError(f"n and m must be >= 1, got n={n}, m={m}")
        self._n, self._m = int(n), int(m)
        N = self.N
        x = np.zeros(N + m)
        if self.has_k:
            x[n] = rng.uniform(0.0, self.init_k)
        x[N:N + m] = rng.uniform(-self.init_lambda, self.init_lambda, m)
        self._x = x
        self.gains = None
        self._p = 0
        self._om2 = _EMPTY
        self.design_frequencies = self._design_user
        if self.compensated and self.design_frequencies is not None:
            self._setup_compensator(self.design_frequencies)

    def _setup_compensator(self, freqs: tuple[float, ...]) -> None:
        """Resolve the design frequencies and gains, and allocate μ₀, μᵢ, ηᵢ (zeros)."""
        self.design_frequencies = tuple(freqs)
        p = len(freqs)
        self._p = p
        self._om2 = (2.0 * math.pi * np.asarray(freqs, dtype=float)) ** 2
        if self._c0_user is not None and (self._c1_user is not None or p == 0):
            c0, c1 = self._c0_user, self._c1_user or 0.0
        else:
            g = tune_gains(self.epsilon, freqs, self.h)
            c0 = self._c0_user if self._c0_user is not None else g.c0
            c1 = self._c1_user if self._c1_user is not None else g.c1
        self.gains = Gains(c0, c1, decay_rates(self.epsilon, freqs, c0, c1)[1])
        N, m = self.N, self._m
        x = np.zeros(N + m + N + 2 * p * N)
        x[: N + m] = self._x[: N + m]
        self._x = x

    def _require(self, qp: KinematicQP, noise: NoiseSignal | None) -> None:
        if self._x is None:
            raise ToknetError(f"{self.name}: call reset(n, m, rng) before advance/snapshot")
        if qp.n != self._n or qp.m != self._m:
            raise ToknetError(
                f"{self.name}: QP has n={qp.n}, m={qp.m} but the network was reset for "
                f"n={self._n}, m={self._m}"
            )
        if self.compensated and self.gains is None:
            self._setup_compensator(() if noise is None else noise.design_frequencies)

    def state(self) -> dict[str, np.ndarray]:
        """Copies of w ([θ̇; k], with k = 1 for pdnn-*), λ and the compensator states
        μ₀ (N,), μ (p, N), η (p, N) (empty when off)."""
        if self._x is None:
            raise ToknetError(f"{self.name}: no state before reset()")
        N, m, p = self.N, self._m, self._p
        x = self._x
        comp = x.shape[0] > N + m
        out = {"w": self._w_full(), "lam": x[N:N + m].copy()}
        if comp:
            out["mu0"] = x[N + m:N + m + N].copy()
            out["mu"] = x[2 * N + m:2 * N + m + p * N].reshape(p, N).copy()
            out["eta"] = x[2 * N + m + p * N:].reshape(p, N).copy()
        else:
            out["mu0"] = np.zeros(0)
            out["mu"] = np.zeros((0, N))
            out["eta"] = np.zeros((0, N))
        return out

    def load_state(self, state: dict[str, np.ndarray]) -> None:
        """Set w and λ (and the compensator states when given) from a :meth:`state` dict."""
        if self._x is None:
            raise ToknetError(f"{self.name}: call reset(n, m, rng) before load_state")
        N, m = self.N, self._m
        w = np.asarray(state["w"], dtype=float)
        if w.shape[0] not in (N, self._n + 1):
            raise ToknetError(f"state w must have length {self._n + 1}, got {w.shape[0]}")
        lam = np.asarray(state["lam"], dtype=float)
        if lam.shape != (m,):
            raise ToknetError(f"state lam must have length {m}, got {lam.shape}")
        self._x[:N] = w[:N]
        self._x[N:N + m] = lam
        if self._x.shape[0] > N + m:
            comp = self._x[N + m:]
            comp[:] = 0.0
            if "mu0" in state and np.size(state["mu0"]) == N:
                p = self._p
                comp[:N] = np.ravel(state["mu0"])
                if np.size(state.get("mu", ())) == p * N:
                    comp[N:N + p * N] = np.ravel(state["mu"])
                    comp[N + p * N:] = np.ravel(state["eta"])

    def _w_full(self) -> np.ndarray:
        N = self.N
        w = self._x[:N].copy()
        return w if self.has_k else np.append(w, 1.0)

    # -- data for the kernel ----------------------------------------------------------------------
    def _network(self, qp: KinematicQP, comp: bool, limited: bool = False) -> tuple:
        """The kernel's :class:`~.rk4.Network` for this QP (M, v, g0 per :mod:`.kernels`),
        as a plain tuple (cheaper to build and to pass); ``limited``: with the acceleration limit
        (:meth:`limit_acceleration`)."""
        if self.kind == rk4.RNN:
            M, v, g0, lb, ub = qp.upsilon, qp.b, qp.chi, qp.lb, qp.ub
        else:
            M, v, lb, ub = qp.J, qp.rdot_d + qp.b, qp.lower, qp.upper
            if self.kind == rk4.MINNORM:
                g0 = np.zeros(qp.n)
            else:
                g0 = self.kp * (qp.J.T @ qp.pos_error)
        c = [np.ascontiguousarray(a, dtype=float) for a in (M, v, g0, lb, ub)]
        g = self.gains if comp else None
        return (*c, float(qp.rho), self.epsilon, g.c0 if g else 0.0, g.c1 if g else 0.0,
                self._om2, self._rates() if limited else _EMPTY)

    def step_size(self, qp: KinematicQP, noise: NoiseSignal | None, until: float = 0.0) -> float:
        """The fine step h [s] the automatic rule gives for this QP and noise up to time
        ``until`` [s] (a chirp's frequency grows; or the user's h)."""
        if self.h is not None:
            return self.h
        M = qp.upsilon if self.kind == rk4.RNN else qp.J
        s = float(np.linalg.norm(M))
        h = self.epsilon / (STEPS_PER_EPS * max(1.0, s * s + s))
        fmax = 0.0 if noise is None else noise.frequency_bound(until)
        if self.compensated and self.design_frequencies:
            fmax = max(fmax, max(self.design_frequencies))
        if fmax > 0:
            h = min(h, 1.0 / (POINTS_PER_PERIOD * fmax))
        if self.compensated and self.gains is not None and self.gains.fastest_mode > 0:
            h = min(h, KAPPA / self.gains.fastest_mode)
        return h

    def _run(
        self,
        qp: KinematicQP,
        t0: float,
        h: float,
        nsteps: int,
        noise: NoiseSignal | None,
        check_every: int = 0,
        tol: float = 0.0,
        k_ref: float = math.nan,
        limited: bool = False,
    ) -> tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """``nsteps`` RK4 steps of ``h`` [s] from ``t0`` [s] on the state (see
        :func:`.kernels.integrate`), with the acceleration limit when ``limited``; returns (steps
        taken or −1, (acc, mn, mx, res) as in :class:`~.rk4.Tally`; res is empty unless
        ``check_every > 0``)."""
        N, n, x = self.N, self._n, self._x
        comp = x.shape[0] > N + self._m
        mn = x[:n].copy()
        # plain tuples in the field order of kernels.Span / Tally (a third of the named cost)
        span = (float(t0), float(h), int(nsteps), int(check_every), float(tol), float(k_ref))
        out = (np.zeros(N), mn, mn.copy(), np.full(3, math.inf) if check_every > 0 else _EMPTY)
        nz, rest = _forcing(noise, N, n + 1)
        steps = kernels.integrate(self.kind, comp, self._network(qp, comp, limited),
                                  _with_table(nz, rest, t0, h, nsteps), x, span, out)
        return steps, out

    # -- public API -------------------------------------------------------------------------------
    def advance(
        self, qp: KinematicQP, t0: float, dt: float, noise: NoiseSignal | None
    ) -> Advance:
        """Integrate one control period [t0, t0+dt] [s] with the QP data held.

        Non-finite states are not raised: the returned arrays carry NaN and the runner
        classifies the run as failed. :meth:`limit_acceleration` bounds θ̇'s rate.
        """
        self._require(qp, noise)
        dt = _period(dt)
        nsteps = max(1, math.ceil(dt / self.step_size(qp, noise, t0 + dt) - 1e-9))
        steps, (acc, mn, mx, _) = self._run(qp, t0, dt / nsteps, nsteps, noise, limited=True)
        n, N = self._n, self.N
        if steps < 0:
            acc[:] = np.nan
        return Advance(
            dtheta=acc[:n].copy(),
            ds=float(acc[n]) if self.has_k else dt,
            w=self._w_full(),
            thetadot_min=mn,
            thetadot_max=mx,
            lam=self._x[N:N + self._m].copy(),
            fine_steps=nsteps,
        )

    def snapshot(
        self,
        qp: KinematicQP,
        tol: float,
        budget_eps: float = 5e4,
        k_star: float | None = None,
    ) -> dict:
        """Snapshot mode: integrate the noise-free network on the frozen ``qp`` from the current
        state (after :meth:`reset`: a cold start; reset with seed 0 if never reset) until its
        fixed-point residuals (bound violation of w, ‖ελ̇‖∞, ‖ξ‖∞, checked every ε) are all
        ≤ ``tol``, or ``budget_eps``·ε of simulated time has passed.

        Args:
            k_star: the exact optimum; when given (networks with k), settling also requires
                ``|k − k*| ≤ tol·k*`` — small residuals alone do not bound the k-gap on
                near-degenerate LPs (‖ξ‖∞ ≤ 1e-6 left k-gaps of ~1e-5 on the paper arm).

        Returns a dict: ``settled`` (bool), ``status`` ("settled" | "budget" | "diverged"),
        ``settle_time_s``, ``settle_time_eps`` (NaN when not settled), ``fine_steps``, ``k``,
        ``primal_residual`` (max of bound violation and ‖ελ̇‖∞, for rnn ‖Υw − b‖∞),
        ``dual_residual`` (‖ξ‖∞). The solver keeps the final state (so the next call
        warm-starts from it).
        """
        tol = float(tol)
        if not (tol >= 0 and math.isfinite(tol)):
            raise ToknetError(f"tol must be a finite number >= 0, got {tol}")
        budget_eps = _positive("budget_eps", budget_eps)
        if self._x is None or (qp.n, qp.m) != (self._n, self._m):
            self.reset(qp.n, qp.m, np.random.default_rng(0))
        self._require(qp, None)
        per_eps = max(1, round(self.epsilon / self.step_size(qp, None)))
        h = self.epsilon / per_eps
        nsteps = max(1, math.ceil(budget_eps * per_eps))
        k_ref = math.nan
        if k_star is not None and self.has_k and math.isfinite(k_star) and k_star > 0:
            k_ref = float(k_star)
        steps, (_, _, _, res) = self._run(qp, 0.0, h, nsteps, None, per_eps, tol, k_ref)
        k_ok = k_ref != k_ref or abs(self._x[self._n] - k_ref) <= tol * k_ref
        settled = 0 <= steps and max(res) <= tol and k_ok
        status = "diverged" if steps < 0 else ("settled" if settled else "budget")
        taken = steps if steps >= 0 else nsteps
        return {
            "settled": bool(settled),
            "status": status,
            "settle_time_s": taken * h if settled else math.nan,
            "settle_time_eps": taken * h / self.epsilon if settled else math.nan,
            "fine_steps": int(taken),
            "k": float(self._w_full()[-1]),
            "primal_residual": float(max(res[0], res[1])),
            "dual_residual": float(res[2]),
        }


class RNN(NetworkSolver):
    """Time-optimal primal-dual network, paper eq. (9)."""

    name = "rnn"
    kind = rk4.RNN


class RNNNT(RNN):
    """Noise-tolerant time-optimal network, paper eq. (11)."""

    name = "rnn-nt"
    compensated = True


class PDNNMinNorm(NetworkSolver):
    """Comparison network (31): minimum velocity norm, k ≡ 1."""

    name = "pdnn-minnorm"
    kind = rk4.MINNORM
    has_k = False


class PDNNFeedback(NetworkSolver):
    """Comparison network (32): with position feedback ``K_p Jᵀ(r_d − r)``, k ≡ 1."""

    name = "pdnn-feedback"
    kind = rk4.FEEDBACK
    has_k = False


class PDNNMinNormNT(PDNNMinNorm):
    """(31) with the harmonic-noise compensator (its own ξ), as the paper runs it."""

    name = "pdnn-minnorm-nt"
    compensated = True


class PDNNFeedbackNT(PDNNFeedback):
    """(32) with the harmonic-noise compensator (its own ξ), as the paper runs it."""

    name = "pdnn-feedback-nt"
    compensated = True


class LagFilter:
    """First-order lag of a discrete solver's command under ``state`` noise (docs/design.md §3):

        ẇ = (w_QP − w)/ε + φ(t)         (no compensator)

    so QP solvers and networks meet the noise identically. ``reset`` sets w = 0 (θ̇ = 0,
    k = 0); with ``start_at_target=True`` w jumps to the first target instead. The lag is
    linear with harmonic forcing, so it is solved exactly (:func:`.kernels.lag_exact`:
    closed-form w(t) and ∫w; θ̇ extremes sampled at the networks' step rule
    :func:`~.gains.base_step`); the part of another family that is not harmonic, exactly for
    its linear interpolant between those sample times (:func:`.kernels._lag_table`).
    """

    def __init__(self, epsilon: float = 1e-4, start_at_target: bool = False) -> None:
        self.epsilon = _positive("epsilon", epsilon)
        self.start_at_target = bool(start_at_target)
        self._w: np.ndarray | None = None
        self._m = 0
        self._fresh = True

    def reset(self, n: int, m: int, rng: np.random.Generator | None = None) -> None:
        """w = 0 for [θ̇ (n); k]; ``m`` sizes the (always zero) ``Advance.lam``; ``rng`` unused."""
        if n < 1 or m < 1:
            raise ToknetError(f"n and m must be >= 1, got n={n}, m={m}")
        self._w = np.zeros(int(n) + 1)
        self._m = int(m)
        self._fresh = True

    def advance(
        self,
        qp: KinematicQP,
        t0: float,
        dt: float,
        noise: NoiseSignal | None,
        target: np.ndarray | None = None,
    ) -> Advance:
        """The lag over [t0, t0+dt] [s] toward ``target`` = w_QP (n+1) [rad/s; -]."""
        if self._w is None:
            raise ToknetError("lag: call reset(n, m, rng) before advance")
        if target is None:
            raise ToknetError("LagFilter.advance needs target=w_QP")
        target = np.ascontiguousarray(target, dtype=float)
        n = self._w.shape[0] - 1
        if (qp.n, qp.m) != (n, self._m):
            raise ToknetError(f"lag: QP has n={qp.n}, m={qp.m} but the lag was reset for "
                              f"n={n}, m={self._m}")
        if target.shape != (n + 1,):
            raise ToknetError(f"target must have length {n + 1}, got shape {target.shape}")
        if self._fresh and self.start_at_target:
            self._w[:] = target
        self._fresh = False
        dt = _period(dt)
        fmax = 0.0 if noise is None else noise.frequency_bound(t0 + dt)
        nsamples = max(1, math.ceil(dt / base_step(self.epsilon, fmax) - 1e-9))
        mn = self._w[:n].copy()
        acc, mx = np.zeros(n + 1), mn.copy()
        nz, rest = _forcing(noise, n + 1, n + 1)
        if rest is not None:  # the rest of φ at the lag's sample times (kernels._lag_table)
            nz = (*nz[:5], grid_values(rest, t0, dt / nsamples, nsamples))
        kernels.lag_exact(self.epsilon, target, nz, self._w, float(t0), dt, nsamples,
                          (acc, mn, mx, _EMPTY))
        return Advance(
            dtheta=acc[:n].copy(), ds=float(acc[n]), w=self._w.copy(), thetadot_min=mn,
            thetadot_max=mx, lam=np.zeros(self._m), fine_steps=nsamples,
        )


NETWORKS: dict[str, type[NetworkSolver]] = {
    cls.name: cls
    for cls in (RNN, RNNNT, PDNNMinNorm, PDNNFeedback, PDNNMinNormNT, PDNNFeedbackNT)
}
"""The six continuous-time solvers by their CLI names."""
