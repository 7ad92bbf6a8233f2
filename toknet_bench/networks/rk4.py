"""The pieces of the compiled RK4 integrator that its three loops (:mod:`.kernels`) share:
the argument tuples (:class:`Network`, :class:`Forcing`, :class:`Span`, :class:`Tally`), the
fused loop's stage arrays (:class:`Scratch`), the network kinds, the forcing φ(t) and its
rotations, ξ and ẇ per kind (:func:`_f`), the residuals and stop tests, the compensator's
oscillator bank and the fused loop's stage (:func:`_stage`). The equations are in
:mod:`.kernels`' docstring and docs/design.md §2.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

RNN = 0
MINNORM = 1
FEEDBACK = 2

# fastmath subset that keeps inf/NaN semantics (k_max = inf is a bound; NaN detects divergence):
# FMA contraction, reciprocal instead of division, no signed-zero distinctions, reassociated
# sums (≈ +10 % here; results differ from strict order only in the last bits).
_OPTS = {
    "cache": True,
    "error_model": "numpy",
    "nogil": True,
    "fastmath": {"contract", "arcp", "nsz", "reassoc"},
}


class Network(NamedTuple):
    """The frozen ODE of one kernel call (module docstring for M, v, g0 per kind).

    Attributes:
        M: (m, N) [-]. v: (m,). g0, lb, ub: (N,), lb/ub the bounds of w [rad/s; -].
        rho: ρ of eq. (9) [-]. eps: ε [s]. c0 [1/s], c1: compensator gains.
        om2: compensator ωᵢ² (p,) [rad²/s²] (c0, c1, om2 unused without compensator).
        rate: (N,) the bound r on |ẇ| per component [rad/s² for θ̇; 1/s for k] (inf: none),
            read by the loops built with ``rate`` (:func:`_bound`); empty otherwise.
    """

    M: np.ndarray
    v: np.ndarray
    g0: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    rho: float
    eps: float
    c0: float
    c1: float
    om2: np.ndarray
    rate: np.ndarray


class Forcing(NamedTuple):
    """State noise ``wt·φ(t)``, ``φ(t) = bias + Σ amp·sin(om·t + ph) + table``, om [rad/s],
    wt (N,): the closed-form part and ``table``, the rest of φ at every RK4 stage time of the
    call, t₀ + i·h/2 (2·nsteps + 1 values; step s reads 2s, 2s + 1, 2s + 2; empty: none)."""

    bias: float
    amp: np.ndarray
    om: np.ndarray
    ph: np.ndarray
    wt: np.ndarray
    table: np.ndarray


class Span(NamedTuple):
    """``nsteps`` RK4 steps of ``h`` [s] from ``t0`` [s]; when ``check_every > 0`` the stop
    test every ``check_every`` steps: max(residuals) ≤ ``tol`` and, unless ``k_ref`` is NaN,
    ``|w[n] − k_ref| ≤ tol·k_ref``."""

    t0: float
    h: float
    nsteps: int
    check_every: int
    tol: float
    k_ref: float


class Tally(NamedTuple):
    """Outputs, updated in place: ``acc`` (N) += ∫w dt; ``mn``/``mx`` (n) the extremes of
    θ̇ = w[:n] over the step ends (callers initialize them; their length is n); ``res`` (3)
    the last residuals of :func:`_residuals`."""

    acc: np.ndarray
    mn: np.ndarray
    mx: np.ndarray
    res: np.ndarray


@njit(inline="always", **_OPTS)
def phi_scalar(t: float, bias: float, amp: np.ndarray, om: np.ndarray, ph: np.ndarray) -> float:
    """φ(t) = bias + Σ amp·sin(om·t + ph), om in [rad/s]."""
    s = bias
    for i in range(amp.shape[0]):
        s += amp[i] * math.sin(om[i] * t + ph[i])
    return s


@njit(inline="always", **_OPTS)
def _phi_start(nz, t, h):
    """The forcing's state at t for the loops' exact rotation (:func:`_phi_rotate`; 2 rotations
    a step instead of 2q sin() calls, drift ~1e-16 a step): ``(noisy, sn, cs, ch, sh, φ(t))``,
    the sin/cos of every harmonic's phase at t and of its half-step rotation ωh/2; φ(t) = 0
    when φ is identically zero (``noisy`` False)."""
    q = nz.amp.shape[0]
    noisy = q > 0 or nz.bias != 0.0
    sn, cs, ch, sh = np.empty(q), np.empty(q), np.empty(q), np.empty(q)
    for i in range(q):
        th = nz.om[i] * t + nz.ph[i]
        sn[i] = math.sin(th)
        cs[i] = math.cos(th)
        ch[i] = math.cos(0.5 * nz.om[i] * h)
        sh[i] = math.sin(0.5 * nz.om[i] * h)
    pa = phi_scalar(t, nz.bias, nz.amp, nz.om, nz.ph) if noisy else 0.0
    return noisy, sn, cs, ch, sh, pa


@njit(inline="always", **_OPTS)
def _phi_rotate(bias, amp, sn, cs, ch, sh):
    """Advance every phase by ωh/2 (exact angle addition) and return φ at the new time."""
    s = bias
    for i in range(amp.shape[0]):
        a = sn[i] * ch[i] + cs[i] * sh[i]
        cs[i] = cs[i] * ch[i] - sn[i] * sh[i]
        sn[i] = a
        s += amp[i] * a
    return s


@njit(inline="always", **_OPTS)
def _tabled(tab, step, pa, pb, pc):
    """φ at the three stage times of step ``step``: the closed form's ``pa, pb, pc`` plus the
    table's entries 2·step, 2·step + 1, 2·step + 2 (:class:`Forcing`)."""
    i = 2 * step
    return pa + tab[i], pb + tab[i + 1], pc + tab[i + 2]


@njit(inline="always", **_OPTS)
def _named(net_t, nz_t, span_t, out_t):
    """A loop's arguments as the named tuples (plain tuples cross the dispatcher: 2x cheaper
    to type than named ones)."""
    return Network(*net_t), Forcing(*nz_t), Span(*span_t), Tally(*out_t)


@njit(inline="always", **_OPTS)
def _add3(a, b):
    """a + b for 3-tuples."""
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


@njit(inline="always", **_OPTS)
def _axpy3(a, c, b):
    """a + c·b for 3-tuples (c a float)."""
    return a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2]


@njit(inline="always", **_OPTS)
def _rk4_3(a, c, k1, k2, k3, k4):
    """RK4's step a + c (k₁ + 2(k₂ + k₃) + k₄) for 3-tuples (c = h/6)."""
    return (a[0] + c * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
            a[1] + c * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
            a[2] + c * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]))


@njit(inline="always", **_OPTS)
def _axpy(a, c, b, out):
    """out ← a + c·b elementwise (c a float)."""
    for i in range(a.shape[0]):
        out[i] = a[i] + c * b[i]


@njit(inline="always", **_OPTS)
def _mul3(M, x):
    """M·x[:N] for M (3, N), as 3 floats."""
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for j in range(M.shape[1]):
        xj = x[j]
        t0 += M[0, j] * xj
        t1 += M[1, j] * xj
        t2 += M[2, j] * xj
    return t0, t1, t2


@njit(inline="always", **_OPTS)
def _clip(z, lo, hi):
    if z < lo:
        return lo
    if z > hi:
        return hi
    return z


@njit(inline="always", **_OPTS)
def _bound(v, r):
    """v within [−r, r] (r ≥ 0; inf: v itself; a NaN v stays NaN)."""
    return min(max(v, -r), r)


@njit(inline="always", **_OPTS)
def _extremes(x, mn, mx):
    """mn/mx (n) ← elementwise min/max with x[:n] (NaN leaves them unchanged)."""
    for j in range(mn.shape[0]):
        if x[j] < mn[j]:
            mn[j] = x[j]
        if x[j] > mx[j]:
            mx[j] = x[j]


@njit(inline="always", **_OPTS)
def _xi_rnn3(net, ie, x, dx):
    """ξ of eq. (9) into dx[:N], λ̇ into dx[N:N+3] (m = 3: one pass for Υw, one for Υᵀ(Υw+λ))."""
    M, N = net.M, net.M.shape[1]
    t0, t1, t2 = _mul3(M, x)
    dx[N] = (t0 - net.v[0]) * ie
    dx[N + 1] = (t1 - net.v[1]) * ie
    dx[N + 2] = (t2 - net.v[2]) * ie
    y0 = t0 + x[N]
    y1 = t1 + x[N + 1]
    y2 = t2 + x[N + 2]
    for j in range(N):
        g = M[0, j] * y0 + M[1, j] * y1 + M[2, j] * y2 + net.rho * x[j] - net.g0[j]
        dx[j] = x[j] - _clip(x[j] - g, net.lb[j], net.ub[j])


@njit(inline="always", **_OPTS)
def _xi_rnn(net, ie, x, dx, y):
    """ξ of eq. (9) into dx[:N], λ̇ into dx[N:N+m], any m (``y``: scratch ≥ m)."""
    M, m, N = net.M, net.M.shape[0], net.M.shape[1]
    for i in range(m):
        t = 0.0
        for j in range(N):
            t += M[i, j] * x[j]
        dx[N + i] = (t - net.v[i]) * ie
        y[i] = t + x[N + i]
    for j in range(N):
        g = net.rho * x[j] - net.g0[j]
        for i in range(m):
            g += M[i, j] * y[i]
        dx[j] = x[j] - _clip(x[j] - g, net.lb[j], net.ub[j])


@njit(inline="always", **_OPTS)
def _xi_pd3(feedback, net, ie, x, dx):
    """ξ of (31) (``feedback`` False) or (32) into dx[:N], λ̇ into dx[N:N+3] (m = 3, fused)."""
    M, N = net.M, net.M.shape[1]
    l0 = x[N]
    l1 = x[N + 1]
    l2 = x[N + 2]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for j in range(N):
        jl = M[0, j] * l0 + M[1, j] * l1 + M[2, j] * l2
        dx[j] = x[j] - _clip(jl + net.g0[j], net.lb[j], net.ub[j])
        u = jl if feedback else x[j]
        t0 += M[0, j] * u
        t1 += M[1, j] * u
        t2 += M[2, j] * u
    dx[N] = (net.v[0] - t0) * ie
    dx[N + 1] = (net.v[1] - t1) * ie
    dx[N + 2] = (net.v[2] - t2) * ie


@njit(inline="always", **_OPTS)
def _xi_pd(feedback, net, ie, x, dx, tmp):
    """ξ of (31)/(32) into dx[:N], λ̇ into dx[N:N+m], any m (``tmp``: scratch ≥ N)."""
    M, m, N = net.M, net.M.shape[0], net.M.shape[1]
    for j in range(N):
        g = 0.0
        for i in range(m):
            g += M[i, j] * x[N + i]
        tmp[j] = g
        dx[j] = x[j] - _clip(g + net.g0[j], net.lb[j], net.ub[j])
    for i in range(m):
        t = 0.0
        for j in range(N):
            t += M[i, j] * (tmp[j] if feedback else x[j])
        dx[N + i] = (net.v[i] - t) * ie


@njit(inline="always", **_OPTS)
def _xi(kind, fused, net, ie, x, dx, tmp):
    """ξ(x) into dx[:N] and λ̇ into dx[N:N+m] for ``kind`` (constant in each compiled loop)."""
    if kind == RNN:
        if fused:
            _xi_rnn3(net, ie, x, dx)
        else:
            _xi_rnn(net, ie, x, dx, tmp)
    elif fused:
        _xi_pd3(kind == FEEDBACK, net, ie, x, dx)
    else:
        _xi_pd(kind == FEEDBACK, net, ie, x, dx, tmp)


@njit(inline="always", **_OPTS)
def _f(kind, fused, comp, rate, net, ie, wt, phi, x, dx, tmp):
    """dx = f(x) at noise value φ: ξ (in dx[:N]) turned into ẇ, and, with ``comp``, the
    compensator of eq. (11): φ̂ in ẇ and μ₀', μᵢ', ηᵢ'. With ``rate``, ẇ within ±``net.rate``
    (:func:`_bound`), and μ₀' = ξ + ε(ẇ − ẇ_bounded) (docs/design.md §2 "Acceleration limit")."""
    _xi(kind, fused, net, ie, x, dx, tmp)
    m, N = net.M.shape[0], net.M.shape[1]
    if not comp:
        for j in range(N):
            dx[j] = wt[j] * phi - dx[j] * ie
            if rate:
                dx[j] = _bound(dx[j], net.rate[j])
        return
    p, eps, c0, c1, om2 = net.om2.shape[0], net.eps, net.c0, net.c1, net.om2
    i0 = N + m
    imu = i0 + N
    ieta = imu + p * N
    for j in range(N):
        xi = dx[j]
        smu = 0.0
        for k in range(p):
            smu += x[imu + k * N + j]
        phihat = -c0 * eps * x[j] - c0 * x[i0 + j] - eps * smu
        dx[j] = (phihat - xi) * ie + wt[j] * phi
        if rate:  # ẇ bounded; μ₀ takes the cut ε(ẇ − ẇ_bounded): εw + μ₀ as without the bound
            kept = _bound(dx[j], net.rate[j])
            xi += eps * (dx[j] - kept)
            dx[j] = kept
        dx[i0 + j] = xi
        base = c1 * (eps * x[j] + x[i0 + j])
        for k in range(p):
            dx[imu + k * N + j] = x[ieta + k * N + j] + base
            dx[ieta + k * N + j] = -om2[k] * x[imu + k * N + j]


@njit(**_OPTS)
def _residuals(net, x, dx, res):
    """Fixed-point residuals at x of the noise-free network whose ξ and λ̇ at x are in dx:
    res[0] = bound violation of w, res[1] = ‖ε λ̇‖∞ (primal/equality), res[2] = ‖ξ‖∞
    (stationarity); all 0 at an equilibrium. Not inlined: off the hot path."""
    m, N = net.M.shape[0], net.M.shape[1]
    bnd = 0.0
    st = 0.0
    for j in range(N):
        d = max(net.lb[j] - x[j], x[j] - net.ub[j])
        if d > bnd:
            bnd = d
        if abs(dx[j]) > st:
            st = abs(dx[j])
    eq = 0.0
    for i in range(m):
        d = abs(dx[N + i]) * net.eps
        if d > eq:
            eq = d
    res[0] = bnd
    res[1] = eq
    res[2] = st


@njit(**_OPTS)
def _settled(net, x, dx, span, res, n):
    """The stop test of :class:`Span` at x, ξ and λ̇ in dx (residuals into ``res``; w[n] = k)."""
    _residuals(net, x, dx, res)
    if max(res[0], res[1], res[2]) > span.tol:
        return False
    k_ref = span.k_ref
    return k_ref != k_ref or abs(x[n] - k_ref) <= span.tol * k_ref


@njit(inline="always", **_OPTS)
def _ended(kind, fused, net, ie, x, dx, tmp, span, out):
    """A loop's return once all its steps ran: −1 if x is not finite, else ``span.nsteps``,
    with the last residuals in ``out.res`` when the stop test is on (dx, tmp: scratch)."""
    if not np.all(np.isfinite(x)):
        return -1
    if span.check_every > 0:
        _xi(kind, fused, net, ie, x, dx, tmp)
        _residuals(net, x, dx, out.res)
    return span.nsteps


@njit(inline="always", **_OPTS)
def _due(span, step):
    """Whether the stop test of :class:`Span` runs after step ``step`` (0-based)."""
    return span.check_every > 0 and (step + 1) % span.check_every == 0


@njit(inline="always", **_OPTS)
def _stop_code(kind, fused, net, ie, x, dx, tmp, span, res, n, step):
    """The stop test after step ``step`` (:func:`_due`), with the full state in x: −1 if x is
    not finite, ``step + 1`` if it passes (residuals into ``res``), else 0 (go on)."""
    if not np.isfinite(x[0]):
        return -1
    _xi(kind, fused, net, ie, x, dx, tmp)  # noise-free ξ, λ̇ at x
    if _settled(net, x, dx, span, res, n):
        return step + 1
    return 0


@njit(inline="always", **_OPTS)
def _osc_setup(comp, om2, h):
    """A loop's compensator constants: RK4's oscillator map ``co`` (6, p) of
    :func:`_osc_coefs` and Σₖωₖ² (left unset and 0 without ``comp``)."""
    co = np.empty((6, om2.shape[0]))
    om2sum = 0.0
    if comp:
        _osc_coefs(om2, h, co)
        for k in range(om2.shape[0]):
            om2sum += om2[k]
    return co, om2sum


@njit(inline="always", **_OPTS)
def _osc_coefs(om2, h, co):
    """RK4's own one-step map of each compensator oscillator into ``co`` (6, p).

    RK4 applied to ``μ̇ = η + u, η̇ = −ω²μ`` (u = c₁(εw + μ₀) at the stage states u₁…u₄) is,
    exactly, with x = ωh, α = 1 − x²/2 + x⁴/24, β = h(1 − x²/6):

        μ' = αμ + βη + h/6 (u₁ + 2u₂ + 2u₃ + u₄) − (h x²/12)(u₁ + u₂)
        η' = αη − βω²μ − (x²/6)(u₁ + u₂ + u₃) + (x⁴/24) u₁

    (a scaled rotation plus the stage inputs; not the exact rotation e^{hA}, which would
    differ from RK4 by ~x⁵/120 a step). Rows: α, β, βω², h x²/12, x²/6, x⁴/24.
    """
    for k in range(om2.shape[0]):
        x2 = om2[k] * h * h
        co[0, k] = 1.0 - 0.5 * x2 + x2 * x2 / 24.0
        co[1, k] = h * (1.0 - x2 / 6.0)
        co[2, k] = co[1, k] * om2[k]
        co[3, k] = h * x2 / 12.0
        co[4, k] = x2 / 6.0
        co[5, k] = x2 * x2 / 24.0


@njit(inline="always", **_OPTS)
def _osc_sums(om2, mu, eta, sums):
    """sums (4, N) ← Σₖ μₖ, Σₖ ηₖ, Σₖ ωₖ²μₖ, Σₖ ωₖ²ηₖ per component (mu, eta: (p·N) views)."""
    N = sums.shape[1]
    for j in range(N):
        a = 0.0
        b = 0.0
        c = 0.0
        d = 0.0
        for k in range(om2.shape[0]):
            a += mu[k * N + j]
            b += eta[k * N + j]
            c += om2[k] * mu[k * N + j]
            d += om2[k] * eta[k * N + j]
        sums[0, j] = a
        sums[1, j] = b
        sums[2, j] = c
        sums[3, j] = d


@njit(inline="always", **_OPTS)
def _osc_step(om2, co, uu, mu, eta, sums):
    """The oscillators' RK4 step (:func:`_osc_coefs`) from the stage inputs combined in ``uu``
    (rows u₁, u₁ + u₂, u₁ + u₂ + u₃, h/6 (u₁ + 2u₂ + 2u₃ + u₄)); their new sums into ``sums``."""
    N = sums.shape[1]
    sums[:] = 0.0
    for q in range(om2.shape[0]):
        a, b, c, m2, m4, m5, w2 = co[0, q], co[1, q], co[2, q], co[3, q], co[4, q], co[5, q], om2[q]
        for j in range(N):
            i = q * N + j
            mq, eq = mu[i], eta[i]
            mq_n = a * mq + b * eq + uu[3, j] - m2 * uu[1, j]
            eq_n = a * eq - c * mq - m4 * uu[2, j] + m5 * uu[0, j]
            mu[i] = mq_n
            eta[i] = eq_n
            sums[0, j] += mq_n
            sums[1, j] += eq_n
            sums[2, j] += w2 * mq_n
            sums[3, j] += w2 * eq_n


class Scratch(NamedTuple):
    """The fused loop's arrays that its four RK4 stages (:func:`_stage`) read and write, made
    once per kernel call (N = len(w); the compensator's have length 0 without it).

    Attributes:
        w_next: (N,) the next stage's w [rad/s; -].
        k_w: (3, N) k₁, k₂, k₃ of w (its derivative at the first three stages).
        mu0: (N,) μ₀, a view into the state x (updated at the step's end).
        mu0_next: (N,) the next stage's μ₀.
        k_mu0: (3, N) k₁, k₂, k₃ of μ₀ (ξ at the first three stages).
        osc_inputs: (4, N) the oscillators' stage inputs uₛ = c₁(εw + μ₀), combined at the
            step's end into :func:`_osc_step`'s rows.
        osc_sums: (4, N) Σₖμₖ, Σₖηₖ, Σₖωₖ²μₖ, Σₖωₖ²ηₖ at the step's start.
        omega2_sum: Σₖωₖ² [rad²/s²] (0 without the compensator).
    """

    w_next: np.ndarray
    k_w: np.ndarray
    mu0: np.ndarray
    mu0_next: np.ndarray
    k_mu0: np.ndarray
    osc_inputs: np.ndarray
    osc_sums: np.ndarray
    omega2_sum: float


@njit(inline="always", **_OPTS)
def _osc_stage_sum(stage, sums, inputs, j, h, p, omega2_sum):
    """Σₖμₖ of component j at RK4 stage ``stage`` (a constant) from the step-start sums
    (:class:`Scratch` ``osc_sums``) and the earlier stages' inputs (``osc_inputs``):
    RK4's own stage states of the oscillators (:func:`_osc_coefs`), summed over the p of them."""
    half = 0.5 * h
    if stage == 1:
        return sums[0, j]
    if stage == 2:
        return sums[0, j] + half * sums[1, j] + p * half * inputs[0, j]
    if stage == 3:
        return (sums[0, j] + half * sums[1, j] - (half * half) * sums[2, j]
                + p * half * inputs[1, j])
    h3 = 0.25 * h * h * h
    return (sums[0, j] + h * sums[1, j] - (half * h) * sums[2, j]
            - h3 * (sums[3, j] + omega2_sum * inputs[0, j]) + p * h * inputs[2, j])


@njit(inline="always", **_OPTS)
def _stage(kind, comp, rate, stage, net, inv_eps, noise_weights, phi, h, x, lam, y, scratch,
           integral):
    """RK4 stage ``stage`` (1–4, a constant) of the fused m = 3 loop: one pass over the
    components.

    Stage state: w = ``x[:N]`` for stage 1, else ``scratch.w_next``; λ = ``lam`` (3 floats);
    ``y`` = Υw + λ (rnn). ``inv_eps`` = 1/ε [1/s]; the state noise is ``noise_weights``·``phi``
    (φ at this stage's time); ``h`` the step [s]. Writes kₛ of w into ``scratch.k_w[stage−1]``
    and, for stages 1–3, the next stage state into ``scratch.w_next``; stage 4 ends the step
    in place (w in x, ∫w dt into ``integral``, μ₀, the oscillators' inputs for
    :func:`_osc_step`). Returns the 3-vector (as floats) M·(next stage w) for rnn/minnorm
    (the next Υw or Jθ̇), M·Jᵀλ for feedback (this stage's JJᵀλ). With ``comp``, eq. (11):
    μ₀ like w, and the oscillators' stage sums by :func:`_osc_stage_sum`.
    With ``rate``, kₛ within ±``net.rate`` (:func:`_bound`), the next w = x + d·kₛ, and μ₀'s
    ξ plus the cut ε(kₛ − kₛ bounded) (:func:`_f`).
    Written as kₛ = q + P_Ω(·)/ε with q = f − w/ε, f = wt·φ (+ φ̂/ε), and the next
    w = (x + d·q) + (d/ε) P_Ω(·), so only the projection and one FMA lie between this
    stage's y/λ and the next stage's 3-sums (d = h/2, h/2, h, h/6).
    """
    M, N = net.M, net.M.shape[1]
    lam0, lam1, lam2 = lam
    y0, y1, y2 = y
    rho, eps, c0, c1 = net.rho, net.eps, net.c0, net.c1
    w_next, k_w, mu0, mu0_next = scratch.w_next, scratch.k_w, scratch.mu0, scratch.mu0_next
    k_mu0, inputs = scratch.k_mu0, scratch.osc_inputs
    sixth = h / 6.0
    offset = 0.5 * h if stage < 3 else h  # the next stage's time offset in the step
    weight = offset if stage < 4 else sixth  # the weight of this stage's k in the next w
    weight_ie = weight * inv_eps
    p = net.om2.shape[0]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for j in range(N):
        w = x[j] if stage == 1 else w_next[j]
        # the chain from y (or λ) to the next w is kept short: everything that does not
        # depend on y/λ (the w terms, the noise, φ̂) goes into f and into the next w's base
        if kind == RNN:
            # w − (Υᵀy + ρw − χ) = (1 − ρ)w + χ − Υᵀy
            z = (1.0 - rho) * w + net.g0[j] - M[0, j] * y0 - M[1, j] * y1 - M[2, j] * y2
            c = _clip(z, net.lb[j], net.ub[j])
        else:
            jl = M[0, j] * lam0 + M[1, j] * lam1 + M[2, j] * lam2
            # min(max()) is _clip's own selects (numba: max(a, b) = b if b > a else a, so
            # NaN passes through) without its branches: the same bits, pdnn ≈ 10 % faster;
            # in the rnn branch above it changes LLVM's reassociation (bits) and gains nothing
            c = min(max(jl + net.g0[j], net.lb[j]), net.ub[j])
            if kind == FEEDBACK:
                t0 += M[0, j] * jl
                t1 += M[1, j] * jl
                t2 += M[2, j] * jl
        xi = w - c  # k = f − ξ/ε = (f − w/ε) + c/ε
        u = 0.0
        if comp:
            mz = mu0[j] if stage == 1 else mu0_next[j]
            smu = _osc_stage_sum(stage, scratch.osc_sums, inputs, j, h, p, scratch.omega2_sum)
            phihat = -c0 * eps * w - c0 * mz - eps * smu
            f = phihat * inv_eps + noise_weights[j] * phi
            u = c1 * (eps * w + mz)
        else:
            f = noise_weights[j] * phi
        q = f - w * inv_eps
        k = q + c * inv_eps
        if rate:
            kept = _bound(k, net.rate[j])
            if comp:  # μ₀ takes the cut (:func:`_f`)
                xi += eps * (k - kept)
            k = kept
        if stage < 4:
            wn = x[j] + weight * k if rate else (x[j] + weight * q) + weight_ie * c
            k_w[stage - 1, j] = k
            w_next[j] = wn
            if comp:
                k_mu0[stage - 1, j] = xi
                mu0_next[j] = mu0[j] + offset * xi
                inputs[stage - 1, j] = u
        else:
            k1, k2, k3 = k_w[0, j], k_w[1, j], k_w[2, j]
            integral[j] += h * x[j] + h * sixth * (k1 + k2 + k3)
            if rate:
                wn = x[j] + sixth * (k1 + 2.0 * (k2 + k3) + k)
            else:
                wn = (x[j] + sixth * (k1 + 2.0 * (k2 + k3)) + weight * q) + weight_ie * c
            x[j] = wn
            if comp:
                mu0[j] += sixth * (k_mu0[0, j] + 2.0 * (k_mu0[1, j] + k_mu0[2, j]) + xi)
                u1, u2, u3 = inputs[0, j], inputs[1, j], inputs[2, j]
                inputs[1, j] = u1 + u2
                inputs[2, j] = u1 + u2 + u3
                inputs[3, j] = sixth * (u1 + 2.0 * (u2 + u3) + u)
        if kind != FEEDBACK:
            t0 += M[0, j] * wn
            t1 += M[1, j] * wn
            t2 += M[2, j] * wn
    return t0, t1, t2


@njit(inline="always", **_OPTS)
def _dlam(kind, net, ie, t):
    """λ̇ (3 floats) from t = Υw (rnn), Jθ̇ (minnorm) or JJᵀλ (feedback): (t − b)/ε or (v − t)/ε."""
    v = net.v
    if kind == RNN:
        return (t[0] - v[0]) * ie, (t[1] - v[1]) * ie, (t[2] - v[2]) * ie
    return (v[0] - t[0]) * ie, (v[1] - t[1]) * ie, (v[2] - t[2]) * ie
