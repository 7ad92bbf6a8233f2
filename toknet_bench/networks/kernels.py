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
stage states, i.e. exactly what RK4 would give for the augmented state ∫w.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

RNN = 0
MINNORM = 1
FEEDBACK = 2
LAG = 3

_OPTS = {"cache": True, "error_model": "numpy", "nogil": True}


@njit(**_OPTS)
def phi_scalar(t: float, bias: float, amp: np.ndarray, om: np.ndarray, ph: np.ndarray) -> float:
    """φ(t) = bias + Σ amp·sin(om·t + ph), om in [rad/s]."""
    s = bias
    for i in range(amp.shape[0]):
        s += amp[i] * math.sin(om[i] * t + ph[i])
    return s


@njit(**_OPTS)
def rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi, wt, x, dx, y, xi):
    """Write dx = f(x) for the network ``kind``; ``y`` (m) and ``xi`` (N) are scratch/outputs.

    On return ``xi`` holds ξ(w, λ) and ``dx[N:N+m]`` holds λ̇.
    """
    if kind == RNN:
        for i in range(m):
            s = 0.0
            for j in range(N):
                s += M[i, j] * x[j]
            dx[N + i] = (s - v[i]) / eps
            y[i] = s + x[N + i]
        for j in range(N):
            g = rho * x[j] - g0[j]
            for i in range(m):
                g += M[i, j] * y[i]
            z = x[j] - g
            if z < lb[j]:
                z = lb[j]
            elif z > ub[j]:
                z = ub[j]
            xi[j] = x[j] - z
    elif kind == MINNORM or kind == FEEDBACK:
        for j in range(N):
            g = g0[j]
            for i in range(m):
                g += M[i, j] * x[N + i]
            if kind == FEEDBACK:
                dx[j] = g - g0[j]  # stash Jᵀλ (overwritten below)
            if g < lb[j]:
                g = lb[j]
            elif g > ub[j]:
                g = ub[j]
            xi[j] = x[j] - g
        for i in range(m):
            s = 0.0
            if kind == MINNORM:
                for j in range(N):
                    s += M[i, j] * x[j]
            else:
                for j in range(N):
                    s += M[i, j] * dx[j]
            dx[N + i] = (v[i] - s) / eps
    else:  # LAG
        for j in range(N):
            xi[j] = x[j] - g0[j]
        for i in range(m):
            dx[N + i] = 0.0
    if comp:
        i0 = N + m
        imu = i0 + N
        ieta = imu + p * N
        for j in range(N):
            smu = 0.0
            for k in range(p):
                smu += x[imu + k * N + j]
            phihat = -c0 * eps * x[j] - c0 * x[i0 + j] - eps * smu
            dx[j] = (phihat - xi[j]) / eps + wt[j] * phi
            dx[i0 + j] = xi[j]
            base = c1 * (eps * x[j] + x[i0 + j])
            for k in range(p):
                dx[imu + k * N + j] = x[ieta + k * N + j] + base
                dx[ieta + k * N + j] = -om2[k] * x[imu + k * N + j]
    else:
        for j in range(N):
            dx[j] = -xi[j] / eps + wt[j] * phi


@njit(**_OPTS)
def residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, out):
    """Fixed-point residuals of the noise-free network at state x.

    out[0] = bound violation of w, out[1] = ‖ε λ̇‖∞ (primal/equality residual),
    out[2] = ‖ξ‖∞ (stationarity residual). All three are 0 exactly at an equilibrium.
    """
    dx = np.empty(N + m)
    y = np.empty(m)
    xi = np.empty(N)
    rhs(kind, False, N, m, 0, M, v, g0, lb, ub, rho, eps, 0.0, 0.0, np.empty(0), 0.0,
        np.zeros(N), x, dx, y, xi)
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
        d = abs(xi[j])
        if d > st:
            st = d
    out[0] = bnd
    out[1] = eq
    out[2] = st


@njit(**_OPTS)
def integrate(kind, comp, N, m, p, n_theta, M, v, g0, lb, ub, rho, eps, c0, c1, om2,
              nz_bias, nz_amp, nz_om, nz_ph, wt, x, t0, h, nsteps, check_every, tol,
              acc_int, acc_min, acc_max, res):
    """Advance ``x`` in place by up to ``nsteps`` RK4 steps of size ``h`` from time ``t0``.

    Accumulates into ``acc_int`` (N) the integral of w, and into ``acc_min``/``acc_max``
    (n_theta) the extremes of the first ``n_theta`` components of w over the step ends
    (callers initialize them). When ``check_every > 0`` the noise-free residuals are checked
    every ``check_every`` steps and integration stops once max(res) ≤ tol; ``res`` (3) holds
    the last residuals. Returns the number of steps taken (−1 if the state became non-finite).
    """
    S = x.shape[0]
    k1 = np.empty(S)
    k2 = np.empty(S)
    k3 = np.empty(S)
    k4 = np.empty(S)
    xt = np.empty(S)
    y = np.empty(m)
    xi = np.empty(N)
    half = 0.5 * h
    sixth = h / 6.0
    noisy = nz_amp.shape[0] > 0 or nz_bias != 0.0
    phi_a = phi_scalar(t0, nz_bias, nz_amp, nz_om, nz_ph) if noisy else 0.0
    for step in range(nsteps):
        t = t0 + step * h
        if noisy:
            phi_b = phi_scalar(t + half, nz_bias, nz_amp, nz_om, nz_ph)
            phi_c = phi_scalar(t + h, nz_bias, nz_amp, nz_om, nz_ph)
        else:
            phi_b = 0.0
            phi_c = 0.0
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_a, wt, x, k1,
            y, xi)
        for s in range(S):
            xt[s] = x[s] + half * k1[s]
        for j in range(N):
            acc_int[j] += sixth * (x[j] + 2.0 * xt[j])
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_b, wt, xt, k2,
            y, xi)
        for s in range(S):
            xt[s] = x[s] + half * k2[s]
        for j in range(N):
            acc_int[j] += sixth * 2.0 * xt[j]
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_b, wt, xt, k3,
            y, xi)
        for s in range(S):
            xt[s] = x[s] + h * k3[s]
        for j in range(N):
            acc_int[j] += sixth * xt[j]
        rhs(kind, comp, N, m, p, M, v, g0, lb, ub, rho, eps, c0, c1, om2, phi_c, wt, xt, k4,
            y, xi)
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
                return step + 1
    if not np.all(np.isfinite(x)):
        return -1
    if check_every > 0:
        residual(kind, N, m, M, v, g0, lb, ub, rho, eps, x, res)
    return nsteps
