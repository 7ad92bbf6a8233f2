"""Compiled (numba) fixed-step integrator shared by every continuous-time solver.

One kernel family integrates, with the QP data held, the generic noisy network

    ẇ  = (−ξ(w, λ) + φ̂) / ε + wt·φ(t)                          (paper eq. 10)
    λ̇  = g_λ(w, λ) / ε
    φ̂  = −c₀ ε w − c₀ μ₀ − ε Σᵢ μᵢ          (compensator on; φ̂ = 0 when off)
    μ̇₀ = ξ,   μ̇ᵢ = ηᵢ + c₁ (ε w + μ₀),   η̇ᵢ = −ωᵢ² μᵢ          (paper eq. 11)

where ``kind`` selects ξ and g_λ:

* ``RNN`` (eq. 9), ``M = Υ = [J, −ṙ_d]`` (m, n+1), ``v = b``, ``g0 = χ``::

      ξ = w − P_Ω(w − (Υᵀ(Υw + λ) − χ + ρw)),     g_λ = Υw − b

* ``MINNORM`` (31), ``M = J`` (m, n), ``v = ṙ_d + b``, ``g0 = 0``::

      ξ = θ̇ − P_Ω(Jᵀλ),                          g_λ = v − Jθ̇

* ``FEEDBACK`` (32), ``M = J``, ``v = ṙ_d``, ``g0 = K_p Jᵀ(r_d − r)``::

      ξ = θ̇ − P_Ω(g0 + Jᵀλ),                     g_λ = v − JJᵀλ

* ``LAG`` (DESIGN §3, discrete QP solvers under state noise), ``g0 = w_QP``::

      ξ = w − w_QP,                              g_λ = 0

The state is one flat vector ``x = [w (N); λ (m); μ₀ (N); μ₁..μ_p (p·N); η₁..η_p (p·N)]``
(compensator blocks only when ``comp``). The scheme is classical RK4 with the time-varying
noise evaluated exactly at the stage times; it is stable for the undamped oscillator pairs
(μᵢ, ηᵢ) as long as ``ωᵢ h < 2.8`` (RK4's imaginary-axis stability bound; explicit Euler has
none) and the step rule of :mod:`.models` keeps ``|λ| h ≤ 0.25`` for every mode. Integrals of
w over the period use the RK4-consistent quadrature ``h/6 (w₁ + 2w₂ + 2w₃ + w₄)`` of the
stage states, i.e. exactly what RK4 would give for the augmented state ∫w. The harmonics of
φ(t) are advanced by exact angle-addition rotations from phases computed once per call (no
sin() in the loop).

Layout: :func:`run_kernel` (Python) and :func:`integrate` (compiled) are the entry points
(same arguments; the Python one compiles only the kernels a process uses). For m = 3
(position rows, the common case) they dispatch to the hand-fused fast loops
:func:`rk4_rnn3` / :func:`rk4_pd3` (≈ 5–7e6 RK4 steps/s for n = 7 on one core here); any
other m goes to :func:`integrate_generic`. Each fast
loop serves one ξ only, and the compensator is switched by passing ``om2c=None`` (pruned at
compile time): a runtime branch between ξ bodies inside one loop measured 4x slower.
:func:`lag_exact` solves the lag model in closed form. Everything is ``cache=True``: the
first process compiles (≈ 1 min on a loaded 2-core machine), later ones load from disk.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

RNN = 0
MINNORM = 1
FEEDBACK = 2
LAG = 3

# fastmath subset that keeps inf/NaN semantics (k_max = inf is a bound; NaN detects divergence):
# FMA contraction, reciprocal instead of division, no signed-zero distinctions.
_OPTS = {
    "cache": True,
    "error_model": "numpy",
    "nogil": True,
    "fastmath": {"contract", "arcp", "nsz"},
}
# the m = 3 fast loops may also reassociate sums (≈ +10 % here; results differ from the
# generic kernel only in the last bits, see tests/test_networks.py)
_OPTS_FAST = {**_OPTS, "fastmath": {"contract", "arcp", "nsz", "reassoc"}}


@njit(inline="always", **_OPTS)
def phi_scalar(t: float, bias: float, amp: np.ndarray, om: np.ndarray, ph: np.ndarray) -> float:
    """φ(t) = bias + Σ amp·sin(om·t + ph), om in [rad/s]."""
    s = bias
    for i in range(amp.shape[0]):
        s += amp[i] * math.sin(om[i] * t + ph[i])
    return s


@njit(inline="always", **_OPTS)
def _phi_init(t, om, ph, h, sn, cs, ch, sh):
    """sin/cos of every harmonic's phase at t, and of its half-step rotation ωh/2."""
    for i in range(om.shape[0]):
        th = om[i] * t + ph[i]
        sn[i] = math.sin(th)
        cs[i] = math.cos(th)
        ch[i] = math.cos(0.5 * om[i] * h)
        sh[i] = math.sin(0.5 * om[i] * h)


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
def _base_rnn(M, v, g0, lb, ub, rho, ie, x, dx, N, m, y):
    """ξ of eq. (9) into dx[:N], λ̇ into dx[N:N+m]."""
    if m == 3:
        # fused three-row products (the common case): one pass for Υw, one for Υᵀ(Υw + λ)
        t0 = 0.0
        t1 = 0.0
        t2 = 0.0
        for j in range(N):
            xj = x[j]
            t0 += M[0, j] * xj
            t1 += M[1, j] * xj
            t2 += M[2, j] * xj
        dx[N] = (t0 - v[0]) * ie
        dx[N + 1] = (t1 - v[1]) * ie
        dx[N + 2] = (t2 - v[2]) * ie
        y0 = t0 + x[N]
        y1 = t1 + x[N + 1]
        y2 = t2 + x[N + 2]
        for j in range(N):
            g = M[0, j] * y0 + M[1, j] * y1 + M[2, j] * y2 + rho * x[j] - g0[j]
            z = x[j] - g
            if z < lb[j]:
                z = lb[j]
            elif z > ub[j]:
                z = ub[j]
            dx[j] = x[j] - z
    else:
        for i in range(m):
            t = 0.0
            for j in range(N):
                t += M[i, j] * x[j]
            dx[N + i] = (t - v[i]) * ie
            y[i] = t + x[N + i]
        for j in range(N):
            g = rho * x[j] - g0[j]
            for i in range(m):
                g += M[i, j] * y[i]
            z = x[j] - g
            if z < lb[j]:
                z = lb[j]
            elif z > ub[j]:
                z = ub[j]
            dx[j] = x[j] - z


@njit(inline="always", **_OPTS)
def _base_pd(feedback, M, v, g0, lb, ub, ie, x, dx, N, m, tmp):
    """ξ of (31) (``feedback`` False) or (32) into dx[:N], λ̇ into dx[N:N+m]."""
    for j in range(N):
        g = 0.0
        for i in range(m):
            g += M[i, j] * x[N + i]
        tmp[j] = g
        g += g0[j]
        if g < lb[j]:
            g = lb[j]
        elif g > ub[j]:
            g = ub[j]
        dx[j] = x[j] - g
    for i in range(m):
        t = 0.0
        if feedback:
            for j in range(N):
                t += M[i, j] * tmp[j]
        else:
            for j in range(N):
                t += M[i, j] * x[j]
        dx[N + i] = (v[i] - t) * ie


@njit(**_OPTS)
def rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi, wt, x, dx, tmp):
    """Write dx = f(x) for the network ``kind`` (``tmp``: scratch of length ≥ max(N, m)).

    ξ(w, λ) is formed in dx[:N] first, then turned into ẇ (with noise and compensator).
    """
    ie = 1.0 / eps
    if kind == RNN:
        _base_rnn(M, v, g0, lb, ub, rho, ie, x, dx, N, m, tmp)
    elif kind == LAG:
        for j in range(N):
            dx[j] = x[j] - g0[j]
        for i in range(m):
            dx[N + i] = 0.0
    else:
        _base_pd(kind == FEEDBACK, M, v, g0, lb, ub, ie, x, dx, N, m, tmp)
    if comp:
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
            dx[i0 + j] = xi
            base = c1 * (eps * x[j] + x[i0 + j])
            for k in range(p):
                dx[imu + k * N + j] = x[ieta + k * N + j] + base
                dx[ieta + k * N + j] = -om2[k] * x[imu + k * N + j]
    else:
        for j in range(N):
            dx[j] = wt[j] * phi - dx[j] * ie


@njit(**_OPTS)
def residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, out):
    """Fixed-point residuals of the noise-free network at state x.

    out[0] = bound violation of w, out[1] = ‖ε λ̇‖∞ (primal/equality residual),
    out[2] = ‖ξ‖∞ (stationarity residual). All three are 0 exactly at an equilibrium.
    """
    dx = np.empty(N + m)
    tmp = np.empty(max(N, m))
    rhs(kind, False, N, m, 0, M, v, g0, lb, ub, rho, eps, 0.0, 0.0, np.empty(0), 0.0,
        np.zeros(N), x, dx, tmp)
    bnd = 0.0
    for j in range(N):
        d = max(lb[j] - x[j], x[j] - ub[j])
        if d > bnd:
            bnd = d
    eq = 0.0
    for i in range(m):
        d = abs(dx[N + i]) * eps
        if d > eq:
            eq = d
    st = 0.0
    for j in range(N):
        d = abs(dx[j]) * eps
        if d > st:
            st = d
    out[0] = bnd
    out[1] = eq
    out[2] = st


@njit(**_OPTS)
def integrate_generic(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1, om2,
              nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps, check_every, tol, k_ref,
              acc_int, acc_min, acc_max, res):
    """:func:`integrate` for any m (and the RK4 lag): the general loop, ``rhs`` not inlined."""
    S = x.shape[0]
    k1 = np.empty(S)
    k2 = np.empty(S)
    k3 = np.empty(S)
    k4 = np.empty(S)
    xt = np.empty(S)
    tmp = np.empty(max(N, m))
    half = 0.5 * h
    sixth = h / 6.0
    noisy = nz_amp.shape[0] > 0 or nz_bias != 0.0
    q = nz_amp.shape[0]
    sn = np.empty(q)
    cs = np.empty(q)
    ch = np.empty(q)
    sh = np.empty(q)
    _phi_init(t0, nz_om, nz_ph, h, sn, cs, ch, sh)
    phi_a = phi_scalar(t0, nz_bias, nz_amp, nz_om, nz_ph) if noisy else 0.0
    for step in range(nsteps):
        if noisy:
            phi_b = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
            phi_c = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
        else:
            phi_b = 0.0
            phi_c = 0.0
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_a, wt, x, k1,
            tmp)
        for s in range(S):
            xt[s] = x[s] + half * k1[s]
        for j in range(N):
            acc_int[j] += sixth * (x[j] + 2.0 * xt[j])
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_b, wt, xt, k2,
            tmp)
        for s in range(S):
            xt[s] = x[s] + half * k2[s]
        for j in range(N):
            acc_int[j] += sixth * 2.0 * xt[j]
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_b, wt, xt, k3,
            tmp)
        for s in range(S):
            xt[s] = x[s] + h * k3[s]
        for j in range(N):
            acc_int[j] += sixth * xt[j]
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_c, wt, xt, k4,
            tmp)
        for s in range(S):
            x[s] += sixth * (k1[s] + 2.0 * (k2[s] + k3[s]) + k4[s])
        for j in range(n_theta):
            if x[j] < acc_min[j]:
                acc_min[j] = x[j]
            if x[j] > acc_max[j]:
                acc_max[j] = x[j]
        phi_a = phi_c
        if check_every > 0 and (step + 1) % check_every == 0:
            if not np.isfinite(x[0]):
                return -1
            residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
            if max(res[0], max(res[1], res[2])) <= tol:
                if k_ref != k_ref or abs(x[n_theta] - k_ref) <= tol * k_ref:
                    return step + 1
    if not np.all(np.isfinite(x)):
        return -1
    if check_every > 0:
        residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
    return nsteps


@njit(**_OPTS)
def integrate(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1, om2,
              nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps, check_every, tol, k_ref,
              acc_int, acc_min, acc_max, res):
    """Advance ``x`` in place by up to ``nsteps`` RK4 steps of size ``h`` from time ``t0``.

    Accumulates into ``acc_int`` (N) the integral of w, and into ``acc_min``/``acc_max``
    (n_theta) the extremes of the first ``n_theta`` components of w over the step ends
    (callers initialize them). When ``check_every > 0`` the noise-free residuals are checked
    every ``check_every`` steps and integration stops once max(res) ≤ tol and, when ``k_ref``
    is not NaN, also ``|w[n_theta] − k_ref| ≤ tol·k_ref`` (the k-gap); ``res`` (3) holds the
    last residuals. Returns the number of steps taken (−1 if the state became non-finite).
    """
    if m == 3 and kind != LAG:
        # om2 or a literal None (no compensator): numba prunes the compensator branch
        fb = kind == FEEDBACK
        if kind == RNN and comp:
            steps = rk4_rnn3(M, v, g0, lb, ub, rho, eps, om2, p, c0, c1, nz_bias, nz_amp,
                             nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta, acc_int, acc_min,
                             acc_max, check_every, tol, k_ref, res)
        elif kind == RNN:
            steps = rk4_rnn3(M, v, g0, lb, ub, rho, eps, None, p, c0, c1, nz_bias, nz_amp,
                             nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta, acc_int, acc_min,
                             acc_max, check_every, tol, k_ref, res)
        elif comp:
            steps = rk4_pd3(fb, M, v, g0, lb, ub, rho, eps, om2, p, c0, c1, nz_bias, nz_amp,
                            nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta, acc_int, acc_min,
                            acc_max, check_every, tol, k_ref, res)
        else:
            steps = rk4_pd3(fb, M, v, g0, lb, ub, rho, eps, None, p, c0, c1, nz_bias, nz_amp,
                            nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta, acc_int, acc_min,
                            acc_max, check_every, tol, k_ref, res)
        if check_every > 0 and steps == nsteps:
            residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
        return steps
    return integrate_generic(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1,
                             om2, nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps,
                             check_every, tol, k_ref, acc_int, acc_min, acc_max, res)


@njit(inline="always", **_OPTS_FAST)
def _xi_rnn3(M, v, g0, lb, ub, rho, ie, x, dx, N):
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for j in range(N):
        xj = x[j]
        t0 += M[0, j] * xj
        t1 += M[1, j] * xj
        t2 += M[2, j] * xj
    dx[N] = (t0 - v[0]) * ie
    dx[N + 1] = (t1 - v[1]) * ie
    dx[N + 2] = (t2 - v[2]) * ie
    y0 = t0 + x[N]
    y1 = t1 + x[N + 1]
    y2 = t2 + x[N + 2]
    for j in range(N):
        g = M[0, j] * y0 + M[1, j] * y1 + M[2, j] * y2 + rho * x[j] - g0[j]
        z = x[j] - g
        if z < lb[j]:
            z = lb[j]
        elif z > ub[j]:
            z = ub[j]
        dx[j] = x[j] - z

@njit(inline="always", **_OPTS_FAST)
def _xi_pd3(feedback, M, v, g0, lb, ub, ie, x, dx, N):
    """ξ of (31)/(32) into dx[:N], λ̇ into dx[N:N+3] (m = 3, fused rows)."""
    l0 = x[N]
    l1 = x[N + 1]
    l2 = x[N + 2]
    t0 = 0.0
    t1 = 0.0
    t2 = 0.0
    for j in range(N):
        jl = M[0, j] * l0 + M[1, j] * l1 + M[2, j] * l2
        g = jl + g0[j]
        if g < lb[j]:
            g = lb[j]
        elif g > ub[j]:
            g = ub[j]
        dx[j] = x[j] - g
        u = jl if feedback else x[j]
        t0 += M[0, j] * u
        t1 += M[1, j] * u
        t2 += M[2, j] * u
    dx[N] = (v[0] - t0) * ie
    dx[N + 1] = (v[1] - t1) * ie
    dx[N + 2] = (v[2] - t2) * ie


@njit(inline="always", **_OPTS_FAST)
def _fin(dx, N, ie, wt, phi):
    for j in range(N):
        dx[j] = wt[j] * phi - dx[j] * ie

@njit(inline="always", **_OPTS_FAST)
def _comp(N, m, p, eps, ie, c0, c1, om2, wt, phi, x, dx):
    """Turn ξ (in dx[:N]) into ẇ with the compensator of eq. (11); write μ₀', μᵢ', ηᵢ'."""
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
        dx[i0 + j] = xi
        base = c1 * (eps * x[j] + x[i0 + j])
        for k in range(p):
            dx[imu + k * N + j] = x[ieta + k * N + j] + base
            dx[ieta + k * N + j] = -om2[k] * x[imu + k * N + j]


@njit(**_OPTS)
def _check(kind, N, m, M, v, g0, lb, ub, rho, eps, x, tol, k_ref, n_theta, res):
    """Snapshot stop test: 1 settled, −1 non-finite, 0 go on (not inlined: off the hot path)."""
    if not np.isfinite(x[0]):
        return -1
    residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
    if max(res[0], max(res[1], res[2])) <= tol:
        if k_ref != k_ref or abs(x[n_theta] - k_ref) <= tol * k_ref:
            return 1
    return 0


@njit(**_OPTS_FAST)
def rk4_rnn3(M, v, g0, lb, ub, rho, eps, om2c, p, c0, c1, nz_bias, nz_amp, nz_om, nz_ph,
             wt, x, t0, h, nsteps, n_theta, acc, mn, mx, check_every, tol, k_ref, res):
    """Fast path of :func:`integrate` for ``RNN``, m = 3 (same semantics).

    ``om2c`` is the compensator's ωᵢ² array, or ``None`` without compensator: numba prunes
    the branch at compile time, so the plain network pays nothing for it.
    """
    N = M.shape[1]
    S = x.shape[0]
    ie = 1.0 / eps
    k1 = np.empty(S)
    k2 = np.empty(S)
    k3 = np.empty(S)
    k4 = np.empty(S)
    xt = np.empty(S)
    half = 0.5 * h
    sixth = h / 6.0
    noisy = nz_amp.shape[0] > 0 or nz_bias != 0.0
    # harmonics by exact rotation (angle addition) from phases computed once per call:
    # 2 rotations per step instead of 2p sin() calls; drift ~1e-16 per step, reset per call
    q = nz_amp.shape[0]
    sn = np.empty(q)
    cs = np.empty(q)
    ch = np.empty(q)
    sh = np.empty(q)
    _phi_init(t0, nz_om, nz_ph, h, sn, cs, ch, sh)
    pa = phi_scalar(t0, nz_bias, nz_amp, nz_om, nz_ph) if noisy else 0.0
    pb = 0.0
    pc = 0.0
    for _step in range(nsteps):
        if noisy:
            pb = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
            pc = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
        _xi_rnn3(M, v, g0, lb, ub, rho, ie, x, k1, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pa, x, k1)
        else:
            _fin(k1, N, ie, wt, pa)
        for i in range(S):
            xt[i] = x[i] + half * k1[i]
        _xi_rnn3(M, v, g0, lb, ub, rho, ie, xt, k2, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pb, xt, k2)
        else:
            _fin(k2, N, ie, wt, pb)
        for i in range(S):
            xt[i] = x[i] + half * k2[i]
        _xi_rnn3(M, v, g0, lb, ub, rho, ie, xt, k3, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pb, xt, k3)
        else:
            _fin(k3, N, ie, wt, pb)
        for i in range(S):
            xt[i] = x[i] + h * k3[i]
        _xi_rnn3(M, v, g0, lb, ub, rho, ie, xt, k4, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pc, xt, k4)
        else:
            _fin(k4, N, ie, wt, pc)
        # ∫w over the step, RK4-consistent: h/6 (w₁ + 2w₂ + 2w₃ + w₄) = h x + h²/6 (k₁+k₂+k₃)
        for j in range(N):
            acc[j] += h * x[j] + h * sixth * (k1[j] + k2[j] + k3[j])
        for i in range(S):
            x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        for j in range(n_theta):
            if x[j] < mn[j]:
                mn[j] = x[j]
            if x[j] > mx[j]:
                mx[j] = x[j]
        pa = pc
        if check_every > 0 and (_step + 1) % check_every == 0:
            code = _check(RNN, N, 3, M, v, g0, lb, ub, rho, eps, x, tol, k_ref, n_theta, res)
            if code != 0:
                return _step + 1 if code > 0 else -1
    if not np.all(np.isfinite(x)):
        return -1
    return nsteps


@njit(**_OPTS_FAST)
def rk4_pd3(feedback, M, v, g0, lb, ub, rho, eps, om2c, p, c0, c1, nz_bias, nz_amp, nz_om,
            nz_ph, wt, x, t0, h, nsteps, n_theta, acc, mn, mx, check_every, tol, k_ref, res):
    """Fast path of :func:`integrate` for ``MINNORM``/``FEEDBACK``, m = 3.

    The same loop as :func:`rk4_rnn3` with the ξ of (31)/(32): numba/LLVM optimize one ξ
    per loop far better than a runtime branch between them (measured 4x), hence the copy.

    ``om2c`` is the compensator's ωᵢ² array, or ``None`` without compensator: numba prunes
    the branch at compile time, so the plain network pays nothing for it.
    """
    N = M.shape[1]
    S = x.shape[0]
    ie = 1.0 / eps
    k1 = np.empty(S)
    k2 = np.empty(S)
    k3 = np.empty(S)
    k4 = np.empty(S)
    xt = np.empty(S)
    half = 0.5 * h
    sixth = h / 6.0
    noisy = nz_amp.shape[0] > 0 or nz_bias != 0.0
    # harmonics by exact rotation (angle addition) from phases computed once per call:
    # 2 rotations per step instead of 2p sin() calls; drift ~1e-16 per step, reset per call
    q = nz_amp.shape[0]
    sn = np.empty(q)
    cs = np.empty(q)
    ch = np.empty(q)
    sh = np.empty(q)
    _phi_init(t0, nz_om, nz_ph, h, sn, cs, ch, sh)
    pa = phi_scalar(t0, nz_bias, nz_amp, nz_om, nz_ph) if noisy else 0.0
    pb = 0.0
    pc = 0.0
    for _step in range(nsteps):
        if noisy:
            pb = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
            pc = _phi_rotate(nz_bias, nz_amp, sn, cs, ch, sh)
        _xi_pd3(feedback, M, v, g0, lb, ub, ie, x, k1, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pa, x, k1)
        else:
            _fin(k1, N, ie, wt, pa)
        for i in range(S):
            xt[i] = x[i] + half * k1[i]
        _xi_pd3(feedback, M, v, g0, lb, ub, ie, xt, k2, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pb, xt, k2)
        else:
            _fin(k2, N, ie, wt, pb)
        for i in range(S):
            xt[i] = x[i] + half * k2[i]
        _xi_pd3(feedback, M, v, g0, lb, ub, ie, xt, k3, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pb, xt, k3)
        else:
            _fin(k3, N, ie, wt, pb)
        for i in range(S):
            xt[i] = x[i] + h * k3[i]
        _xi_pd3(feedback, M, v, g0, lb, ub, ie, xt, k4, N)
        if om2c is not None:
            _comp(N, 3, p, eps, ie, c0, c1, om2c, wt, pc, xt, k4)
        else:
            _fin(k4, N, ie, wt, pc)
        # ∫w over the step, RK4-consistent: h/6 (w₁ + 2w₂ + 2w₃ + w₄) = h x + h²/6 (k₁+k₂+k₃)
        for j in range(N):
            acc[j] += h * x[j] + h * sixth * (k1[j] + k2[j] + k3[j])
        for i in range(S):
            x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        for j in range(n_theta):
            if x[j] < mn[j]:
                mn[j] = x[j]
            if x[j] > mx[j]:
                mx[j] = x[j]
        pa = pc
        if check_every > 0 and (_step + 1) % check_every == 0:
            kind = FEEDBACK if feedback else MINNORM
            code = _check(kind, N, 3, M, v, g0, lb, ub, rho, eps, x, tol, k_ref, n_theta, res)
            if code != 0:
                return _step + 1 if code > 0 else -1
    if not np.all(np.isfinite(x)):
        return -1
    return nsteps


@njit(**_OPTS)
def lag_exact(eps, target, nz_bias, nz_amp, nz_om, nz_ph, wt, w, t0, dt, nsamples, n_theta,
              acc_int, acc_min, acc_max):
    """Exact solution of the lag ``ẇ = (w_QP − w)/ε + wt·φ(t)`` over [t0, t0+dt] (in place).

    With φ = φ₀ + Σ Aᵢ sin(ωᵢt + ψᵢ) the solution is
    ``w(t) = w_QP + wt·P(t) + (w(t0) − w_QP − wt·P(t0)) e^{−(t−t0)/ε}``,
    ``P(t) = εφ₀ + Σ Aᵢ ε/(1 + ωᵢ²ε²) (sin θᵢ − ωᵢε cos θᵢ)``, θᵢ = ωᵢt + ψᵢ; its integral over
    the period is analytic too. The extremes of θ̇ are taken over ``nsamples`` equally spaced
    sample times (plus the start). Writes ∫w into ``acc_int``; returns ``nsamples``.
    """
    N = w.shape[0]
    p = nz_amp.shape[0]
    a = np.empty(p)
    for i in range(p):
        a[i] = nz_amp[i] * eps / (1.0 + (nz_om[i] * eps) ** 2)
    # P(t0), P(t1) and ∫P
    t1 = t0 + dt
    P0 = eps * nz_bias
    P1 = P0
    IP = eps * nz_bias * dt
    for i in range(p):
        om = nz_om[i]
        th0 = om * t0 + nz_ph[i]
        th1 = om * t1 + nz_ph[i]
        P0 += a[i] * (math.sin(th0) - om * eps * math.cos(th0))
        P1 += a[i] * (math.sin(th1) - om * eps * math.cos(th1))
        if om == 0.0:
            IP += a[i] * math.sin(nz_ph[i]) * dt
        else:
            i_sin = (math.cos(th0) - math.cos(th1)) / om
            i_cos = (math.sin(th1) - math.sin(th0)) / om
            IP += a[i] * (i_sin - om * eps * i_cos)
    decay = math.exp(-dt / eps)
    c = np.empty(N)
    for j in range(N):
        c[j] = w[j] - target[j] - wt[j] * P0
        acc_int[j] += target[j] * dt + wt[j] * IP + c[j] * eps * (1.0 - decay)
    hs = dt / nsamples
    for s in range(1, nsamples):
        t = t0 + s * hs
        P = eps * nz_bias
        for i in range(p):
            th = nz_om[i] * t + nz_ph[i]
            P += a[i] * (math.sin(th) - nz_om[i] * eps * math.cos(th))
        e = math.exp(-(s * hs) / eps)
        for j in range(n_theta):
            v = target[j] + wt[j] * P + c[j] * e
            if v < acc_min[j]:
                acc_min[j] = v
            if v > acc_max[j]:
                acc_max[j] = v
    for j in range(N):
        w[j] = target[j] + wt[j] * P1 + c[j] * decay
    for j in range(n_theta):
        if w[j] < acc_min[j]:
            acc_min[j] = w[j]
        if w[j] > acc_max[j]:
            acc_max[j] = w[j]
    return nsamples


def run_kernel(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1, om2,
               nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps, check_every, tol, k_ref,
               acc_int, acc_min, acc_max, res):
    """Python-level twin of :func:`integrate` (same arguments and result).

    Choosing the kernel here rather than inside a compiled dispatcher means a process
    compiles (or loads from the cache) only the kernels it uses — :func:`integrate` would
    type and compile all of them on its first call.
    """
    if m == 3 and kind != LAG:
        om2c = om2 if comp else None
        if kind == RNN:
            steps = rk4_rnn3(M, v, g0, lb, ub, rho, eps, om2c, p, c0, c1, nz_bias, nz_amp,
                             nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta, acc_int, acc_min,
                             acc_max, check_every, tol, k_ref, res)
        else:
            steps = rk4_pd3(kind == FEEDBACK, M, v, g0, lb, ub, rho, eps, om2c, p, c0, c1,
                            nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps, n_theta,
                            acc_int, acc_min, acc_max, check_every, tol, k_ref, res)
        if check_every > 0 and steps == nsteps:
            residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
        return steps
    return integrate_generic(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1,
                             om2, nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps,
                             check_every, tol, k_ref, acc_int, acc_min, acc_max, res)
