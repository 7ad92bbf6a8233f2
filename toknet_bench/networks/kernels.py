"""Compiled (numba) fixed-step RK4 integrator shared by every continuous-time solver.

One loop integrates, with the QP data held, the generic noisy network

    ẇ  = (−ξ(w, λ) + φ̂) / ε + wt·φ(t)                          (paper eq. 10)
    λ̇  = g_λ(w, λ) / ε
    φ̂  = −c₀ ε w − c₀ μ₀ − ε Σᵢ μᵢ          (compensator on; φ̂ = 0 when off)
    μ̇₀ = ξ,   μ̇ᵢ = ηᵢ + c₁ (ε w + μ₀),   η̇ᵢ = −ωᵢ² μᵢ          (paper eq. 11)

where ``kind`` selects ξ and g_λ:

* ``RNN`` (eq. 9), ``M = Υ = [J, −ṙ_d]`` (m, n+1), ``v = b``, ``g0 = χ``::

      ξ = w − P_Ω(w − (Υᵀ(Υw + λ) − χ + ρw)),     g_λ = Υw − b

* ``MINNORM`` (31), ``M = J`` (m, n), ``v = ṙ_d + b``, ``g0 = 0``::

      ξ = θ̇ − P_Ω(Jᵀλ),                          g_λ = v − Jθ̇

* ``FEEDBACK`` (32), ``M = J``, ``v = ṙ_d + b``, ``g0 = K_p Jᵀ(r_d − r)``::

      ξ = θ̇ − P_Ω(g0 + Jᵀλ),                     g_λ = v − JJᵀλ

(``b`` = 0 in the paper; with position feedback in (5) the comparison networks track
``ṙ_d + b`` like (5) does, docs/design.md §2: the caller, :mod:`.models`, builds ``v``.)

The state is one flat vector ``x = [w (N); λ (m); μ₀ (N); μ₁..μ_p (p·N); η₁..η_p (p·N)]``
(compensator blocks only when ``comp``). The scheme is classical RK4 with the time-varying
noise evaluated exactly at the stage times; it is stable for the undamped oscillator pairs
(μᵢ, ηᵢ) as long as ``ωᵢ h < 2.8`` (RK4's imaginary-axis stability bound; explicit Euler has
none) and the step rule of :mod:`.models` keeps ``|λ| h ≤ 0.25`` for every mode. Integrals of
w over the period use the RK4-consistent quadrature ``h/6 (w₁ + 2w₂ + 2w₃ + w₄)`` of the
stage states, i.e. exactly what RK4 would give for the augmented state ∫w. The harmonics of
φ(t) are advanced by exact angle-addition rotations from phases computed once per call (no
sin() in the loop).

Layout: the arguments come packed in four named tuples — :class:`Network` (the frozen ODE),
:class:`Forcing` (the noise), :class:`Span` (steps and stop test), :class:`Tally` (outputs).
:func:`integrate` is the entry point; it takes the loop from :func:`rk4_kernel`, a factory
that builds one compiled loop per (kind, fused, comp). ``fused`` (m = 3) selects
:func:`_fused_loop`: one pass over the components per RK4 stage (:func:`_stage` evaluates the
stage's ξ, writes kₛ and the next stage's state, and accumulates the next stage's Υw / Jθ̇ in
the same pass), λ and those 3-sums in registers, scratch allocated once per call; with the
compensator, the oscillator pairs are advanced by RK4's own closed-form one-step map
(:func:`_osc_coefs`: the same RK4, algebraically, not the exact rotation) and their stage
sums Σᵢμᵢ follow from the step-start sums. It computes what the general loop computes up to
rounding (≤ 1e-12 relative over 12 s closed loops). Otherwise :func:`_general_loop`, any m,
full-length k₁…k₄ from :func:`_f`. For rnn with m = 3 and N = 8 (n = 7), ``lanes`` selects
:func:`_lanes_loop` instead: the fused loop's RK4 with w in one 8-lane SIMD register
(:mod:`.simd`) and the projection's argument by the Gram matrix, z = H w + χ − Υᵀλ.
The three loops share their argument naming (:func:`_named`), the forcing's start
(:func:`_phi_start`, :func:`_phi_rotate`), the stop test (:func:`_due`, :func:`_stop_code`,
:func:`_settled`, :func:`_ended`), ξ for the stop test (:func:`_xi`) and the compensator's
set-up (:func:`_osc_setup`); each keeps its own stage arithmetic, whose order is its result
(to the last bit) and its speed: the fused and lanes loops exist to be faster than the
general one. (A helper returning the step's two forcing values measured 2x slower in the
fused loop with the same bits, so the two rotations are written in each loop.)
The key is a closure constant, so the compiled loop holds
one ξ and one ẇ (a runtime branch between ξ bodies inside one loop measured 4x slower). The
closures' constants are plain ints, so numba caches them on disk like module-level
functions: the first process on a machine compiles (≈ 10–15 s CPU per loop here), later ones
load them (≈ 0.1 s). numba keys that cache by this file's text and the closure's constants,
not by the modules it inlines: :data:`SOURCES_DIGEST` (of rk4.py and simd.py) is one of the
constants, so an edit there recompiles the loops instead of loading stale ones.
:func:`lag_exact` solves the lag model of discrete solvers under state noise
(docs/design.md §3) in closed form.
"""

from __future__ import annotations

import hashlib
import math
from functools import cache
from pathlib import Path

import numpy as np
from numba import njit

from .rk4 import (
    _OPTS,
    FEEDBACK,
    RNN,
    Forcing,
    Network,
    Scratch,
    Span,
    Tally,
    _add3,
    _axpy,
    _axpy3,
    _dlam,
    _due,
    _ended,
    _extremes,
    _f,
    _mul3,
    _named,
    _osc_setup,
    _osc_step,
    _osc_sums,
    _phi_rotate,
    _phi_start,
    _rk4_3,
    _stage,
    _stop_code,
    _tabled,
)
from .simd import (
    LANES,
    vadd,
    vclip,
    vclipfma,
    vfma,
    vlane,
    vload,
    vmax_keep,
    vmin_keep,
    vmul,
    vsplat,
    vstore,
    vsub,
    vsum,
)


def _sources_digest() -> int:
    """A 62-bit digest of rk4.py and simd.py, whose functions every loop inlines. numba keys a
    loop's on-disk cache by this file's text and the closure's constants only: the digest,
    one of those constants, makes the cache miss when those files change."""
    sha = hashlib.sha256()
    for name in ("rk4.py", "simd.py"):
        sha.update(Path(__file__).with_name(name).read_bytes())
    return int.from_bytes(sha.digest()[:8], "little") >> 2


#: :func:`_sources_digest`, read by every loop (a constant branch that compiles away).
SOURCES_DIGEST = _sources_digest()


def rk4_kernel(kind: int, fused: bool, comp: bool, lanes: bool = False, rate: bool = False):
    """The compiled RK4 loop ``kernel(net, nz, x, span, out) -> steps`` for one ξ (``kind``),
    the fused m = 3 loop or the general one (``fused``), with or without compensator (``comp``);
    ``lanes``: the rnn loop for N = 8, m = 3 in SIMD lanes (:func:`_lanes_loop`); ``rate``:
    every stage's ẇ within ±``net.rate`` (the rate-limited ODE, docs/design.md §2).

    See :func:`integrate` for the semantics. Built once per key and process (the same loop
    however the key is spelled); numba caches the compiled code on disk (the closure's
    constants are plain ints).
    """
    return _built(int(kind), bool(fused), bool(comp), bool(lanes), bool(rate))


@cache
def _built(kind: int, fused: bool, comp: bool, lanes: bool, rate: bool):
    """:func:`rk4_kernel` for a normalized key (:func:`integrate` calls it directly)."""
    if lanes:
        if kind != RNN:
            raise ValueError("the lanes loop is the rnn network's (kind RNN) only")
        return _lanes_loop(comp, rate)
    return _fused_loop(kind, comp, rate) if fused else _general_loop(kind, comp, rate)


def uses_lanes(kind: int, M: np.ndarray) -> bool:
    """Whether :func:`integrate` runs ``kind`` on ``M`` in the SIMD lanes loop: the rnn
    network with Υ of shape (3, 8), i.e. m = 3 and n = 7 (docs/design.md §2 "Lanes")."""
    return kind == RNN and M.shape == (3, LANES)


def _fused_loop(kind: int, comp: bool, rate: bool):
    """The m = 3 loop: one pass over the components per RK4 stage (:func:`_stage`), λ and
    Υw in registers, the compensator's oscillators by RK4's closed-form map."""
    digest = SOURCES_DIGEST

    @njit(**_OPTS)
    def kernel(net_t, nz_t, x, span_t, out_t):  # pragma: no cover - compiled
        if digest < 0:  # never; it makes the digest a closure constant (the cache key)
            return -1
        net, nz, span, out = _named(net_t, nz_t, span_t, out_t)
        N, M = net.M.shape[1], net.M
        h, acc, mn, mx = span.h, out.acc, out.mn, out.mx
        ie = 1.0 / net.eps
        half, sixth = 0.5 * h, h / 6.0
        p = net.om2.shape[0]
        nc = N if comp else 0
        i0 = N + 3
        mu = x[i0 + nc:i0 + nc + p * nc]
        eta = x[i0 + nc + p * nc:i0 + nc + 2 * p * nc]
        co, om2sum = _osc_setup(comp, net.om2, h)
        scratch = Scratch(np.empty(N), np.empty((3, N)), x[i0:i0 + nc], np.empty(nc),
                          np.empty((3, nc)), np.empty((4, nc)), np.empty((4, nc)), om2sum)
        if comp:
            _osc_sums(net.om2, mu, eta, scratch.osc_sums)
        dxc = np.empty(N + 3)
        noisy, sn, cs, ch, sh, pa = _phi_start(nz, span.t0, h)  # harmonics by exact rotation
        pb = pc = 0.0
        tab = nz.table  # the rest of φ at the stage times (docs/design.md §2)
        tabled = tab.shape[0] > 0
        l0 = (x[N], x[N + 1], x[N + 2])  # λ at the step's start
        t = (0.0, 0.0, 0.0) if kind == FEEDBACK else _mul3(M, x)  # Υw or Jθ̇, first stage
        for step in range(span.nsteps):
            if noisy:
                pb = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
                pc = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
            fa, fb, fc = _tabled(tab, step, pa, pb, pc) if tabled else (pa, pb, pc)
            tn = _stage(kind, comp, rate, 1, net, ie, nz.wt, fa, h, x, l0, _add3(t, l0),
                        scratch, acc)
            a1 = _dlam(kind, net, ie, tn if kind == FEEDBACK else t)
            t = tn
            lam = _axpy3(l0, half, a1)
            tn = _stage(kind, comp, rate, 2, net, ie, nz.wt, fb, h, x, lam, _add3(t, lam),
                        scratch, acc)
            a2 = _dlam(kind, net, ie, tn if kind == FEEDBACK else t)
            t = tn
            lam = _axpy3(l0, half, a2)
            tn = _stage(kind, comp, rate, 3, net, ie, nz.wt, fb, h, x, lam, _add3(t, lam),
                        scratch, acc)
            a3 = _dlam(kind, net, ie, tn if kind == FEEDBACK else t)
            t = tn
            lam = _axpy3(l0, h, a3)
            tn = _stage(kind, comp, rate, 4, net, ie, nz.wt, fc, h, x, lam, _add3(t, lam),
                        scratch, acc)
            if comp:
                _osc_step(net.om2, co, scratch.osc_inputs, mu, eta, scratch.osc_sums)
            a4 = _dlam(kind, net, ie, tn if kind == FEEDBACK else t)
            t = tn
            l0 = _rk4_3(l0, sixth, a1, a2, a3, a4)
            _extremes(x, mn, mx)
            pa = pc
            if _due(span, step):
                x[N], x[N + 1], x[N + 2] = l0
                code = _stop_code(kind, True, net, ie, x, dxc, dxc, span, out.res, mn.shape[0],
                                  step)
                if code != 0:
                    return code
        x[N], x[N + 1], x[N + 2] = l0
        return _ended(kind, True, net, ie, x, dxc, dxc, span, out)

    return kernel


# -- the N = 8 rnn loop in SIMD lanes (docs/design.md §2 "Lanes") ---------------------------
# No fast-math here: every lane operation is the one written (vfma: one rounding).
_LOPTS = {"cache": True, "error_model": "numpy", "nogil": True}


@njit(inline="always", **_LOPTS)
def _hz(H, s, e):
    """H·s + e, H (64,) holding column j at 8j; pairwise, the early lanes first."""
    a = vfma(vload(H, 8), vlane(s, 1), vfma(vload(H, 0), vlane(s, 0), e))
    b = vfma(vload(H, 16), vlane(s, 2), vmul(vload(H, 24), vlane(s, 3)))
    c = vfma(vload(H, 32), vlane(s, 4), vmul(vload(H, 40), vlane(s, 5)))
    d = vfma(vload(H, 48), vlane(s, 6), vmul(vload(H, 56), vlane(s, 7)))
    return vadd(vadd(a, b), vadd(c, d))


@njit(inline="always", **_LOPTS)
def _lanes_matrices(net):
    """H = (1 − ρ)I − ΥᵀΥ (64,) column-major, and Υ's three rows (24,)."""
    M = net.M
    H = np.empty(LANES * LANES)
    for i in range(LANES):
        for j in range(LANES):
            H[j * LANES + i] = -(M[0, i] * M[0, j] + M[1, i] * M[1, j] + M[2, i] * M[2, j])
        H[i * LANES + i] += 1.0 - net.rho
    rows = np.empty(3 * LANES)
    for r in range(3):
        for i in range(LANES):
            rows[r * LANES + i] = M[r, i]
    return H, rows


@njit(inline="always", **_LOPTS)
def _upsilon_t(rows, y):
    """Υᵀy for the 3-vector y (a tuple), Υ's rows in ``rows`` (24,)."""
    return vfma(vload(rows, 0), vsplat(y[0]), vfma(vload(rows, 8), vsplat(y[1]),
                                                   vmul(vload(rows, 16), vsplat(y[2]))))


@njit(inline="always", **_LOPTS)
def _lanes_stage(rate, H, s, e, ecy, cnie, q, base, d, die, ie, rho1, bounds):
    """One RK4 stage at state ``s`` (docs/design.md §2 "Lanes"): z = H s + e (the projection's
    argument), c = clip(z), k = q + c/ε (q = f − s/ε), the next stage state
    (base + d q) + (d/ε) c, z and F = ρ₁s + e (G s = ΥᵀΥ s = F − z), and the next stage's
    e' = ecy − (cn/ε) G s (ecy = e + (cn/ε) Υᵀb: Υᵀλ at the next stage, by the Gram matrix).
    Returns ξ = s − c first (the compensator's μ̇₀). ``bounds``: (lb, ub) of w, (−r, r) of
    ẇ and ε; with ``rate``, k within ±r, the next stage state base + d k, and ξ plus the cut
    ε(k − k bounded) (:func:`.rk4._f`)."""
    lb, ub, r_lo, r_hi, eps = bounds
    z = _hz(H, s, e)
    c = vclip(z, lb, ub)
    if rate:
        k_free = vfma(c, ie, q)
        k = vclip(k_free, r_lo, r_hi)
        nxt = vfma(d, k, base)
        xi = vfma(eps, vsub(k_free, k), vsub(s, c))
    else:
        nxt = vclipfma(z, lb, ub, die, vfma(d, q, base))
        k = vfma(c, ie, q)
        xi = vsub(s, c)
    F = vfma(rho1, s, e)
    e_next = vfma(cnie, z, vsub(ecy, vmul(cnie, F)))
    return xi, k, nxt, z, F, e_next


@njit(inline="always", **_LOPTS)
def _lanes_comp_f(s, mz, smu, wphi, nc0e, c0, eps, ie, c1):
    """The compensator's stage terms (eq. 11) at state s, μ₀ = mz, Σμᵢ = smu: q = f − s/ε with
    f = φ̂/ε + wt·φ, φ̂ = −c₀εs − c₀μ₀ − εΣμᵢ, and u = c₁(εs + μ₀)."""
    phihat = vsub(vsub(vmul(nc0e, s), vmul(c0, mz)), vmul(eps, smu))
    f = vfma(phihat, ie, wphi)
    return vsub(f, vmul(s, ie)), vmul(c1, vfma(eps, s, mz))


@njit(inline="always", **_LOPTS)
def _lanes_osc(x, imu, ieta, co, om2, u1, u12, u123, uq):
    """The oscillators' RK4 step (:func:`_osc_coefs`), in place in x; their new sums
    Σμₖ, Σηₖ, Σωₖ²μₖ, Σωₖ²ηₖ."""
    z = vsplat(0.0)
    s0 = s1 = s2 = s3 = z
    for k in range(om2.shape[0]):
        a, b, c = vsplat(co[0, k]), vsplat(co[1, k]), vsplat(co[2, k])
        mu, eta = vload(x, imu + k * LANES), vload(x, ieta + k * LANES)
        mu_n = vsub(vadd(vfma(a, mu, vmul(b, eta)), uq), vmul(vsplat(co[3, k]), u12))
        eta_n = vfma(vsplat(co[5, k]), u1,
                     vsub(vsub(vmul(a, eta), vmul(c, mu)), vmul(vsplat(co[4, k]), u123)))
        vstore(x, imu + k * LANES, mu_n)
        vstore(x, ieta + k * LANES, eta_n)
        w2 = vsplat(om2[k])
        s0, s1, s2, s3 = vadd(s0, mu_n), vadd(s1, eta_n), vfma(w2, mu_n, s2), vfma(w2, eta_n, s3)
    return s0, s1, s2, s3


@njit(inline="always", **_LOPTS)
def _lanes_flush(lam, rows, wsum, count, v, sixth, ie):
    """λ += (h/6)(Υ Σws − 6·count·b)/ε: ``wsum`` the sum of ``count`` steps' w₁+2w₂+2w₃+w₄."""
    l0, l1, l2 = lam
    c6 = 6.0 * count
    return (l0 + sixth * (vsum(vmul(vload(rows, 0), wsum)) - c6 * v[0]) * ie,
            l1 + sixth * (vsum(vmul(vload(rows, 8), wsum)) - c6 * v[1]) * ie,
            l2 + sixth * (vsum(vmul(vload(rows, 16), wsum)) - c6 * v[2]) * ie)


@njit(inline="always", **_LOPTS)
def _lanes_step(comp, rate, H, C, w, e, m0, S, phis, x, imu, ieta, co, om2):
    """One RK4 step of the N = 8 rnn network (the compensator too when ``comp``, ẇ within
    ±r when ``rate``) from w and e = χ − Υᵀλ: returns the new w, the new e (Υᵀλ carried by
    the Gram matrix), w₁+2w₂+2w₃+w₄, μ₀ and the oscillators' sums (the oscillators themselves
    are updated in x). ``C``: the constants of :func:`_lanes_loop`."""
    (box, wt, yb, yb6, ie, rho1, half, h, six, hie, fie, sie, two, nc0e, c0, eps, c1,
     p_half, p_h, hh, half_h, h3, om2sum) = C
    S0, S1, S2, S3 = S
    ehy, efy = vfma(hie, yb, e), vfma(fie, yb, e)
    wa, wb, wc = vmul(wt, vsplat(phis[0])), vmul(wt, vsplat(phis[1])), vmul(wt, vsplat(phis[2]))
    u1 = u2 = u3 = u4 = w
    if comp:
        q1, u1 = _lanes_comp_f(w, m0, S0, wa, nc0e, c0, eps, ie, c1)
    else:
        q1 = vsub(wa, vmul(w, ie))
    xi1, k1, s2, z1, F1, e2 = _lanes_stage(rate, H, w, e, ehy, hie, q1, w, half, hie, ie, rho1, box)
    if comp:
        smu = vfma(p_half, u1, vfma(half, S1, S0))
        q2, u2 = _lanes_comp_f(s2, vfma(half, xi1, m0), smu, wb, nc0e, c0, eps, ie, c1)
    else:
        q2 = vsub(wb, vmul(s2, ie))
    xi2, k2, s3, z2, F2, e3 = _lanes_stage(rate, H, s2, e2, ehy, hie, q2, w, half, hie, ie, rho1,
                                           box)
    if comp:
        smu = vfma(p_half, u2, vsub(vfma(half, S1, S0), vmul(hh, S2)))
        q3, u3 = _lanes_comp_f(s3, vfma(half, xi2, m0), smu, wb, nc0e, c0, eps, ie, c1)
    else:
        q3 = vsub(wb, vmul(s3, ie))
    xi3, k3, s4, z3, F3, e4 = _lanes_stage(rate, H, s3, e3, efy, fie, q3, w, h, fie, ie, rho1, box)
    if comp:
        smu = vfma(p_h, u3, vsub(vsub(vfma(h, S1, S0), vmul(half_h, S2)),
                                 vmul(h3, vfma(om2sum, u1, S3))))
        q4, u4 = _lanes_comp_f(s4, vfma(h, xi3, m0), smu, wc, nc0e, c0, eps, ie, c1)
    else:
        q4 = vsub(wc, vmul(s4, ie))
    base = vfma(six, vfma(two, vadd(k2, k3), k1), w)
    xi4, _, w_new, z4, F4, _ = _lanes_stage(rate, H, s4, e4, efy, fie, q4, base, six, sie, ie,
                                            rho1, box)
    ws = vadd(vadd(w, s4), vmul(two, vadd(s2, s3)))
    # e ← e − (h/6)(G(w₁+2w₂+2w₃+w₄) − 6Υᵀb)/ε, with G w₄ = F₄ − z₄ last (z₄ ends the chain)
    g13 = vfma(two, vadd(vsub(F2, z2), vsub(F3, z3)), vsub(F1, z1))
    e = vfma(sie, z4, vsub(e, vmul(sie, vsub(vadd(g13, F4), yb6))))
    if comp:
        xi = vfma(two, vadd(xi2, xi3), xi1)
        m0 = vfma(six, vadd(xi, xi4), m0)
        u12 = vadd(u1, u2)
        uq = vmul(six, vadd(vfma(two, vadd(u2, u3), u1), u4))
        S = _lanes_osc(x, imu, ieta, co, om2, u1, u12, vadd(u12, u3), uq)
    return w_new, e, ws, m0, S


def _lanes_loop(comp: bool, rate: bool):
    """The rnn loop for N = 8, m = 3 (paper arm, Panda, xArm7) in 8-wide SIMD registers, in
    the Gram form (docs/design.md §2 "Lanes"); the same ODE and RK4 as :func:`_fused_loop`."""
    digest = SOURCES_DIGEST

    @njit(**_LOPTS)
    def kernel(net_t, nz_t, x, span_t, out_t):  # pragma: no cover - compiled
        if digest < 0:  # never; it makes the digest a closure constant (the cache key)
            return -1
        net, nz, span, out = _named(net_t, nz_t, span_t, out_t)
        h, ie, v = span.h, 1.0 / net.eps, net.v
        half, sixth = 0.5 * h, h / 6.0
        n = LANES - 1  # θ̇'s lanes (lane n holds k)
        H, rows = _lanes_matrices(net)
        yb = _upsilon_t(rows, (v[0], v[1], v[2]))  # Υᵀb
        g0, six = vload(net.g0, 0), vsplat(sixth)
        p = net.om2.shape[0] if comp else 0
        co, om2sum = _osc_setup(comp, net.om2, h)
        r_hi = vload(net.rate, 0) if rate else vsplat(0.0)  # |ẇ| ≤ r (rate loops only)
        box = (vload(net.lb, 0), vload(net.ub, 0), vsub(vsplat(0.0), r_hi), r_hi,
               vsplat(net.eps))
        C = (box, vload(nz.wt, 0), yb,
             vmul(vsplat(6.0), yb), vsplat(ie), vsplat(1.0 - net.rho), vsplat(half), vsplat(h),
             six, vsplat(half * ie), vsplat(h * ie), vsplat(sixth * ie), vsplat(2.0),
             vsplat(-net.c0 * net.eps), vsplat(net.c0), vsplat(net.eps), vsplat(net.c1),
             vsplat(p * half), vsplat(p * h), vsplat(half * half), vsplat(half * h),
             vsplat(0.25 * h * h * h), vsplat(om2sum))
        i0 = LANES + 3
        imu, ieta = i0 + LANES, i0 + LANES + p * LANES
        w, lam = vload(x, 0), (x[LANES], x[LANES + 1], x[LANES + 2])
        e = vsub(g0, _upsilon_t(rows, lam))  # χ − Υᵀλ
        zero = vsplat(0.0)
        m0, S = (vload(x, i0) if comp else zero), (zero, zero, zero, zero)
        for k in range(p):
            mu, eta, w2 = vload(x, imu + k * LANES), vload(x, ieta + k * LANES), vsplat(net.om2[k])
            S = (vadd(S[0], mu), vadd(S[1], eta), vfma(w2, mu, S[2]), vfma(w2, eta, S[3]))
        ext = np.zeros(2 * LANES)  # θ̇'s running extremes, padded to 8 lanes
        ext[:n], ext[LANES:LANES + n] = out.mn, out.mx
        mn, mx, acc = vload(ext, 0), vload(ext, LANES), vload(out.acc, 0)
        noisy, sn, cs, ch, sh, pa = _phi_start(nz, span.t0, h)
        pb = pc = 0.0
        tab = nz.table
        tabled = tab.shape[0] > 0
        dxc = np.empty(LANES + 3)
        wsum, count, taken = zero, 0, span.nsteps
        for step in range(span.nsteps):
            if noisy:
                pb = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
                pc = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
            phis = _tabled(tab, step, pa, pb, pc) if tabled else (pa, pb, pc)
            w, e, ws, m0, S = _lanes_step(comp, rate, H, C, w, e, m0, S, phis, x, imu, ieta,
                                          co, net.om2)
            pa = pc
            acc = vfma(six, ws, acc)  # ∫w += h/6 (w₁ + 2w₂ + 2w₃ + w₄)
            mn, mx = vmin_keep(w, mn), vmax_keep(w, mx)
            wsum, count = vadd(wsum, ws), count + 1
            if count == 16:  # λ in blocks of 16 steps (its sums stay short)
                lam, wsum, count = _lanes_flush(lam, rows, wsum, count, v, sixth, ie), zero, 0
            if _due(span, step):
                lam, wsum, count = _lanes_flush(lam, rows, wsum, count, v, sixth, ie), zero, 0
                vstore(x, 0, w)
                x[LANES], x[LANES + 1], x[LANES + 2] = lam
                code = _stop_code(RNN, True, net, ie, x, dxc, dxc, span, out.res, n, step)
                if code != 0:
                    taken = code
                    break
        lam = _lanes_flush(lam, rows, wsum, count, v, sixth, ie)
        vstore(x, 0, w)
        x[LANES], x[LANES + 1], x[LANES + 2] = lam
        if comp:
            vstore(x, i0, m0)
        vstore(out.acc, 0, acc)
        vstore(ext, 0, mn)
        vstore(ext, LANES, mx)
        out.mn[:], out.mx[:] = ext[:n], ext[LANES:LANES + n]
        if taken != span.nsteps:
            return taken
        return _ended(RNN, True, net, ie, x, dxc, dxc, span, out)

    return kernel


def _general_loop(kind: int, comp: bool, rate: bool):
    """The any-m loop: stage derivatives by :func:`_f` into full-length k₁…k₄."""
    digest = SOURCES_DIGEST
    fused = False

    @njit(**_OPTS)
    def kernel(net_t, nz_t, x, span_t, out_t):  # pragma: no cover - compiled
        if digest < 0:  # never; it makes the digest a closure constant (the cache key)
            return -1
        net, nz, span, out = _named(net_t, nz_t, span_t, out_t)
        N, m, S = net.M.shape[1], net.M.shape[0], x.shape[0]
        h, acc, mn, mx = span.h, out.acc, out.mn, out.mx
        ie = 1.0 / net.eps
        k1 = np.empty(S)
        k2 = np.empty(S)
        k3 = np.empty(S)
        k4 = np.empty(S)
        xt = np.empty(S)
        tmp = np.empty(max(N, m))
        half = 0.5 * h
        sixth = h / 6.0
        noisy, sn, cs, ch, sh, pa = _phi_start(nz, span.t0, h)  # harmonics by exact rotation
        pb = pc = 0.0
        tab = nz.table
        tabled = tab.shape[0] > 0
        for step in range(span.nsteps):
            if noisy:
                pb = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
                pc = _phi_rotate(nz.bias, nz.amp, sn, cs, ch, sh)
            fa, fb, fc = _tabled(tab, step, pa, pb, pc) if tabled else (pa, pb, pc)
            _f(kind, fused, comp, rate, net, ie, nz.wt, fa, x, k1, tmp)
            _axpy(x, half, k1, xt)
            _f(kind, fused, comp, rate, net, ie, nz.wt, fb, xt, k2, tmp)
            _axpy(x, half, k2, xt)
            _f(kind, fused, comp, rate, net, ie, nz.wt, fb, xt, k3, tmp)
            _axpy(x, h, k3, xt)
            _f(kind, fused, comp, rate, net, ie, nz.wt, fc, xt, k4, tmp)
            # ∫w over the step, RK4-consistent: h/6 (w₁ + 2w₂ + 2w₃ + w₄) = h x + h²/6 (k₁+k₂+k₃)
            for j in range(N):
                acc[j] += h * x[j] + h * sixth * (k1[j] + k2[j] + k3[j])
            for i in range(S):
                x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
            _extremes(x, mn, mx)
            pa = pc
            if _due(span, step):  # k1 is free: the scratch of ξ, λ̇
                code = _stop_code(kind, fused, net, ie, x, k1, tmp, span, out.res, mn.shape[0],
                                  step)
                if code != 0:
                    return code
        return _ended(kind, fused, net, ie, x, k1, tmp, span, out)

    return kernel


def integrate(
    kind: int, comp: bool, net: Network, nz: Forcing, x: np.ndarray, span: Span, out: Tally
) -> int:
    """Advance ``x`` in place by up to ``span.nsteps`` RK4 steps of the network ``kind``.

    ``net``, ``nz``, ``span``, ``out``: the named tuples, or plain tuples in their field order
    (what the solvers pass: cheaper to build). Accumulates ∫w and the θ̇ extremes into ``out``
    (:class:`Tally`); with ``span.check_every > 0`` stops early once :class:`Span`'s test
    passes, and leaves the last residuals in ``out.res``. Returns the number of steps taken
    (−1 if the state became non-finite). Arrays must be C-contiguous float64 and scalars
    Python floats/ints as typed in the named tuples (one compiled signature).
    """
    M = net[0]
    kernel = _built(kind, M.shape[0] == 3, comp, uses_lanes(kind, M), net[-1].shape[0] > 0)
    return kernel(tuple(net), tuple(nz), x, tuple(span), tuple(out))


def lag_exact(
    eps: float, target: np.ndarray, nz: Forcing, w: np.ndarray, t0: float, dt: float,
    nsamples: int, out: Tally,
) -> int:  # nz, out: named or plain tuples, as in integrate
    """Exact solution of the lag ``ẇ = (w_QP − w)/ε + wt·φ(t)`` over [t0, t0+dt] (in place).

    With φ = φ₀ + Σ Aᵢ sin(ωᵢt + ψᵢ) (``nz``, a :class:`Forcing`) the solution is
    ``w(t) = w_QP + wt·P(t) + (w(t0) − w_QP − wt·P(t0)) e^{−(t−t0)/ε}``,
    ``P(t) = εφ₀ + Σ Aᵢ ε/(1 + ωᵢ²ε²) (sin θᵢ − ωᵢε cos θᵢ)``, θᵢ = ωᵢt + ψᵢ; its integral over
    the period is analytic too. Into ``out`` (:class:`Tally`, ``res`` unused): ∫w, and the
    extremes of θ̇ over ``nsamples`` equally spaced sample times (plus the start). Returns
    ``nsamples``. ``eps`` [s], ``target`` (N) [rad/s; -], ``w`` (N) updated in place.
    With a ``table`` in ``nz`` (its nsamples + 1 values at t0 + i·dt/nsamples), the
    lag's response to it is added, exact for its linear interpolant (:func:`_lag_table`).
    """
    if nz[-1].shape[0] > 0:
        return _lag_table(eps, target, tuple(nz), w, t0, dt, nsamples, tuple(out))
    return _lag_exact(eps, target, tuple(nz), w, t0, dt, nsamples, tuple(out))


@njit(**_OPTS)
def _lag_exact(eps, target, nz_t, w, t0, dt, nsamples, out_t):  # pragma: no cover - compiled
    """:func:`lag_exact` compiled (plain tuples cross the dispatcher)."""
    nz, out = Forcing(*nz_t), Tally(*out_t)
    N = w.shape[0]
    n_theta = out.mn.shape[0]
    acc_int, acc_min, acc_max = out.acc, out.mn, out.mx
    p = nz.amp.shape[0]
    a = np.empty(p)
    for i in range(p):
        a[i] = nz.amp[i] * eps / (1.0 + (nz.om[i] * eps) ** 2)
    # P(t0), P(t1) and ∫P
    t1 = t0 + dt
    P0 = eps * nz.bias
    P1 = P0
    IP = eps * nz.bias * dt
    for i in range(p):
        om = nz.om[i]
        th0 = om * t0 + nz.ph[i]
        th1 = om * t1 + nz.ph[i]
        P0 += a[i] * (math.sin(th0) - om * eps * math.cos(th0))
        P1 += a[i] * (math.sin(th1) - om * eps * math.cos(th1))
        if om == 0.0:
            IP += a[i] * math.sin(nz.ph[i]) * dt
        else:
            i_sin = (math.cos(th0) - math.cos(th1)) / om
            i_cos = (math.sin(th1) - math.sin(th0)) / om
            IP += a[i] * (i_sin - om * eps * i_cos)
    decay = math.exp(-dt / eps)
    c = np.empty(N)
    for j in range(N):
        c[j] = w[j] - target[j] - nz.wt[j] * P0
        acc_int[j] += target[j] * dt + nz.wt[j] * IP + c[j] * eps * (1.0 - decay)
    hs = dt / nsamples
    for s in range(1, nsamples):
        t = t0 + s * hs
        P = eps * nz.bias
        for i in range(p):
            th = nz.om[i] * t + nz.ph[i]
            P += a[i] * (math.sin(th) - nz.om[i] * eps * math.cos(th))
        e = math.exp(-(s * hs) / eps)
        for j in range(n_theta):
            v = target[j] + nz.wt[j] * P + c[j] * e
            if v < acc_min[j]:
                acc_min[j] = v
            if v > acc_max[j]:
                acc_max[j] = v
    for j in range(N):
        w[j] = target[j] + nz.wt[j] * P1 + c[j] * decay
    _extremes(w, acc_min, acc_max)
    return nsamples


@njit(inline="always", **_OPTS)
def _lag_particular(eps, bias, a, om, ph, t):  # pragma: no cover - compiled
    """The lag's particular solution P(t) of the closed-form noise (:func:`_lag_exact`), a
    the amplitudes Aᵢε/(1 + ωᵢ²ε²)."""
    v = eps * bias
    for i in range(a.shape[0]):
        th = om[i] * t + ph[i]
        v += a[i] * (math.sin(th) - om[i] * eps * math.cos(th))
    return v


@njit(**_OPTS)
def _lag_table(eps, target, nz_t, w, t0, dt, nsamples, out_t):  # pragma: no cover - compiled
    """:func:`lag_exact` with a table: w = target + wt·(P(t) + y(t)) + c·e^{−(t−t0)/ε}, P
    the closed form's particular solution (:func:`_lag_exact`), y' = −y/ε + g(t), y(t0) = 0,
    g the table linearly interpolated on its grid of δ = dt/nsamples: on a cell from
    g₀ to g₁ (slope β = (g₁ − g₀)/δ, decay a = e^{−δ/ε}) exactly
    y₁ = a(y₀ − εg₀ + ε²β) + εg₁ − ε²β and ∫y = (y₀ − εg₀ + ε²β)ε(1 − a) + εδ(g₀ + g₁)/2
    − ε²(g₁ − g₀). The θ̇ extremes are taken at the grid points, :func:`_lag_exact`'s
    sample times."""
    nz, out = Forcing(*nz_t), Tally(*out_t)
    N, n_theta, p, tab = w.shape[0], out.mn.shape[0], nz.amp.shape[0], nz.table
    a = np.empty(p)
    for i in range(p):
        a[i] = nz.amp[i] * eps / (1.0 + (nz.om[i] * eps) ** 2)
    cells = nsamples
    step = dt / cells
    decay = math.exp(-step / eps)
    eps2 = eps * eps
    IP = eps * nz.bias * dt  # ∫P over the period
    for i in range(p):
        om = nz.om[i]
        th0, th1 = om * t0 + nz.ph[i], om * (t0 + dt) + nz.ph[i]
        if om == 0.0:
            IP += a[i] * math.sin(nz.ph[i]) * dt
        else:
            IP += a[i] * ((math.cos(th0) - math.cos(th1)) / om
                          - om * eps * (math.sin(th1) - math.sin(th0)) / om)
    c = np.empty(N)
    P0 = _lag_particular(eps, nz.bias, a, nz.om, nz.ph, t0)
    for j in range(N):
        c[j] = w[j] - target[j] - nz.wt[j] * P0
    y, iy = 0.0, 0.0
    for s in range(cells):
        g0, g1 = tab[s], tab[s + 1]
        beta = (g1 - g0) / step
        r = y - eps * g0 + eps2 * beta
        iy += r * eps * (1.0 - decay) + eps * step * 0.5 * (g0 + g1) - eps2 * (g1 - g0)
        y = decay * r + eps * g1 - eps2 * beta
        if s + 1 < cells:
            P = _lag_particular(eps, nz.bias, a, nz.om, nz.ph, t0 + (s + 1) * step)
            e = math.exp(-((s + 1) * step) / eps)
            for j in range(n_theta):
                v = target[j] + nz.wt[j] * (P + y) + c[j] * e
                if v < out.mn[j]:
                    out.mn[j] = v
                if v > out.mx[j]:
                    out.mx[j] = v
    P1 = _lag_particular(eps, nz.bias, a, nz.om, nz.ph, t0 + cells * step)
    fall = math.exp(-dt / eps)
    for j in range(N):
        out.acc[j] += target[j] * dt + nz.wt[j] * (IP + iy) + c[j] * eps * (1.0 - fall)
        w[j] = target[j] + nz.wt[j] * (P1 + y) + c[j] * fall
    _extremes(w, out.mn, out.mx)
    return nsamples
