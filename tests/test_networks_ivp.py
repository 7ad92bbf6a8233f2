"""Every network against ``solve_ivp`` (issue 16): rnn (9), rnn-nt (11), pdnn-minnorm (31),
pdnn-feedback (32), their -nt comparison variants and the m = 6 (generic) kernel; and, with
position feedback in (5) (b = K_p (r_d − r) ≠ 0), the networks tracking ṙ_d + b
(docs/design.md §2).

The right-hand sides are written here from the paper's equations (docs/design.md §2), in
numpy, independently of :mod:`toknet_bench.networks`; the networks are driven through their
public API only (``NETWORKS[name](epsilon=..., design_frequencies=...)``, ``reset``,
``advance``, ``state``)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from toknet_bench.networks import NETWORKS, LagFilter
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.noise import noise_preset
from toknet_bench.problem.noise_families import ChirpNoise, NoiseSum, RampNoise

EPS = 1e-4
DT = 1e-3
NOISE = noise_preset("base").with_bias(5.0)
LIM = 0.3


def make_qp(m: int, feedback: bool, gain: float = 0.0) -> KinematicQP:
    """A random m-row QP; ``gain`` > 0 [1/s]: position feedback in (5), b = gain·(r_d − r)."""
    rng = np.random.default_rng(11 + m)
    J = 0.2 * rng.standard_normal((m, 7))
    rdot = np.r_[0.05, -0.03, 0.02, np.zeros(m - 3)]
    err = np.r_[2e-3, -1e-3, 5e-4, np.zeros(m - 3)]
    pos_error = err if feedback or gain > 0 else None
    return KinematicQP(J, rdot, -LIM * np.ones(7), LIM * np.ones(7), b=gain * err,
                       pos_error=pos_error)


def harmonic_phi(t: float) -> float:
    """NOISE's φ(t), written here."""
    return NOISE.bias + sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in
                            zip(NOISE.amplitudes, NOISE.frequencies, NOISE.phases, strict=True))


def rhs(name: str, qp: KinematicQP, gains: tuple[float, float] | None, freqs, kp: float = 1.0,
        accel: float | np.ndarray | None = None, phi=harmonic_phi):
    """ẋ of network ``name`` with state x = [w; λ; μ₀; μ₁..μ_p; η₁..η_p] (compensator blocks
    only with ``gains``). w = [θ̇; k] for rnn (N = n+1), w = θ̇ for the pdnn (N = n).
    ``accel`` a [rad/s²] (scalar or per joint): θ̇' clipped to ±a (k' free), and
    μ₀' = ξ + ε(w' − w' clipped) (docs/design.md §2 "Acceleration limit"); ``phi``: the state
    noise φ(t)."""
    J, rdot, b, n, m = qp.J, qp.rdot_d, qp.b, qp.J.shape[1], qp.J.shape[0]
    pdnn = name.startswith("pdnn")
    N = n if pdnn else n + 1
    U = np.hstack([J, -rdot[:, None]])  # Υ = [J, −ṙ_d]
    chi = np.r_[np.zeros(n), 1.0]  # χ: the gradient of k
    lo = np.r_[-LIM * np.ones(n), 0.0][:N]
    hi = np.r_[LIM * np.ones(n), np.inf][:N]
    om2 = (2 * np.pi * np.asarray(freqs, float)) ** 2
    p = len(om2)
    feedback = name.startswith("pdnn-feedback")
    g0 = kp * J.T @ qp.pos_error if feedback else np.zeros(n)
    r = np.r_[np.broadcast_to(np.inf if accel is None else accel, (n,)), np.inf][:N]

    def f(t, x):
        w, lam = x[:N], x[N:N + m]
        if not pdnn:  # (9): ξ = w − P_Ω(w − (ΥᵀΥw − χ + Υᵀλ)), ελ̇ = Υw − b
            xi = w - np.clip(w - (U.T @ (U @ w) - chi + U.T @ lam), lo, hi)
            dlam = (U @ w - b) / EPS
        elif feedback:  # (32): ξ = θ̇ − P_Ω(K_p Jᵀe + Jᵀλ), ελ̇ = ṙ_d + b − JJᵀλ
            xi = w - np.clip(g0 + J.T @ lam, lo, hi)
            dlam = (rdot + b - J @ (J.T @ lam)) / EPS
        else:  # (31): ξ = θ̇ − P_Ω(Jᵀλ), ελ̇ = ṙ_d + b − Jθ̇
            xi = w - np.clip(J.T @ lam, lo, hi)
            dlam = (rdot + b - J @ w) / EPS
        if gains is None:
            return np.concatenate([np.clip(-xi / EPS + phi(t), -r, r), dlam])
        c0, c1 = gains  # (11): the harmonic compensator
        mu0 = x[N + m:2 * N + m]
        mu = x[2 * N + m:2 * N + m + p * N].reshape(p, N)
        eta = x[2 * N + m + p * N:].reshape(p, N)
        phihat = -c0 * EPS * w - c0 * mu0 - EPS * mu.sum(axis=0)
        free = (-xi + phihat) / EPS + phi(t)
        dw = np.clip(free, -r, r)
        xi = xi + EPS * (free - dw)  # μ₀ takes what the clip cut
        dmu = eta + c1 * (EPS * w + mu0)
        deta = -om2[:, None] * mu
        return np.concatenate([dw, dlam, xi, dmu.ravel(), deta.ravel()])

    return f, N


def flat(state: dict, N: int, pdnn: bool) -> np.ndarray:
    w = state["w"][:N] if pdnn else state["w"]
    return np.concatenate([w, state["lam"], state["mu0"], np.ravel(state["mu"]),
                           np.ravel(state["eta"])])


CASES = [(name, 3, 0.0) for name in NETWORKS] + [
    ("rnn", 6, 0.0), ("rnn-nt", 6, 0.0), ("pdnn-minnorm", 6, 0.0), ("pdnn-feedback-nt", 6, 0.0),
    # position feedback in (5), b = 2 s⁻¹ (r_d − r): (9) tracks Υw = b, (31)/(32) ṙ_d + b
    ("rnn", 3, 2.0), ("pdnn-minnorm", 3, 2.0), ("pdnn-feedback", 3, 2.0),
    ("pdnn-feedback-nt", 3, 2.0),
]


@pytest.mark.parametrize(("name", "m", "gain"), CASES)
def test_network_matches_solve_ivp(name, m, gain):
    """From a non-trivial state (after 10 ms from a random start), two control periods of the
    network (default step) equal Radau on the equations written here, to 1e-5 relative."""
    pdnn = name.startswith("pdnn")
    qp = make_qp(m, feedback=name.startswith("pdnn-feedback"), gain=gain)
    assert (np.abs(qp.b).max() > 1e-3) == (gain > 0)
    net = NETWORKS[name](epsilon=EPS, design_frequencies=NOISE.frequencies)
    net.reset(qp.n, qp.m, np.random.default_rng(5))
    for i in range(10):
        net.advance(qp, i * DT, DT, NOISE)
    gains = (net.gains.c0, net.gains.c1) if net.compensated else None
    f, N = rhs(name, qp, gains, NOISE.frequencies if gains else ())
    x0 = flat(net.state(), N, pdnn)
    t0, T = 10 * DT, 2 * DT
    advs = [net.advance(qp, t0 + i * DT, DT, NOISE) for i in range(2)]
    sol = solve_ivp(f, (t0, t0 + T), x0, method="Radau", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    ref, got = sol.y[:, -1], flat(net.state(), N, pdnn)
    assert got.shape == ref.shape
    rel_w = np.abs(got[:N] - ref[:N]).max() / np.abs(ref[:N]).max()
    rel_all = np.abs(got - ref).max() / np.abs(ref).max()
    assert rel_w < 1e-5 and rel_all < 1e-5, (rel_w, rel_all)
    # the period's ∫θ̇ dt is the integral of the same trajectory (trapezoid of a fine sampling)
    ts = np.linspace(t0 + DT, t0 + T, 4001)
    integral = np.trapezoid(sol.sol(ts)[:qp.n], ts, axis=1)
    assert np.abs(advs[1].dtheta - integral).max() < 1e-5 * np.abs(integral).max()
    if pdnn:  # k ≡ 1: the path advances at the nominal speed
        assert advs[1].ds == DT and net.state()["w"][-1] == 1.0
    else:
        k_int = np.trapezoid(sol.sol(ts)[qp.n], ts)
        assert advs[1].ds == pytest.approx(k_int, rel=1e-5)


#: The loops under an acceleration limit: the SIMD lanes loop (rnn, rnn-nt at n = 7), the fused
#: m = 3 loop (the pdnn networks), the general loop (m = 6).
RATE_CASES = [("rnn", 3), ("rnn-nt", 3), ("pdnn-minnorm", 3), ("pdnn-feedback-nt", 3),
              ("rnn-nt", 6), ("pdnn-minnorm", 6)]


@pytest.mark.parametrize(("name", "m"), RATE_CASES)
def test_acceleration_limited_network_matches_solve_ivp(name, m):
    """With an acceleration limit a_j = 8 + 2j rad/s² per joint, two control periods from the
    state after one period (10 ε from the random start: the transient and the base noise's
    ẇ ≈ εφ̇, up to 23 rad/s², make the clip bind) equal Radau on the clipped equations written
    here, to 1e-5 relative, and differ from the unclipped ones by more than 1e-3."""
    pdnn, a = name.startswith("pdnn"), 8.0 + 2.0 * np.arange(7)
    qp = make_qp(m, feedback=name.startswith("pdnn-feedback"))
    net = NETWORKS[name](epsilon=EPS, design_frequencies=NOISE.frequencies)
    net.limit_acceleration(a)
    net.reset(qp.n, qp.m, np.random.default_rng(5))
    net.advance(qp, 0.0, DT, NOISE)  # 10 ε: mid-transient, the clip binds
    gains = (net.gains.c0, net.gains.c1) if net.compensated else None
    freqs = NOISE.frequencies if gains else ()
    f, N = rhs(name, qp, gains, freqs, accel=a)
    x0 = flat(net.state(), N, pdnn)
    t0, T = DT, 2 * DT
    advs = [net.advance(qp, t0 + i * DT, DT, NOISE) for i in range(2)]
    sol = solve_ivp(f, (t0, t0 + T), x0, method="Radau", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    ref, got = sol.y[:, -1], flat(net.state(), N, pdnn)
    rel_w = np.abs(got[:N] - ref[:N]).max() / np.abs(ref[:N]).max()
    rel_all = np.abs(got - ref).max() / np.abs(ref).max()
    free = solve_ivp(rhs(name, qp, gains, freqs)[0], (t0, t0 + T), x0, method="Radau",
                     rtol=1e-10, atol=1e-12).y[:, -1]
    print(f"{name} m={m}: rel err w {rel_w:.2e}, state {rel_all:.2e}; "
          f"unclipped differs by {np.abs(free[:N] - ref[:N]).max() / np.abs(ref[:N]).max():.2e}")
    assert rel_w < 1e-5 and rel_all < 1e-5, (rel_w, rel_all)
    assert np.abs(free[:N] - ref[:N]).max() > 1e-3 * np.abs(ref[:N]).max()
    ts = np.linspace(t0 + DT, t0 + T, 4001)
    integral = np.trapezoid(sol.sol(ts)[:qp.n], ts, axis=1)
    assert np.abs(advs[1].dtheta - integral).max() < 1e-5 * np.abs(integral).max()


#: Every loop with a table of the noise: the lanes loop (rnn, rnn-nt at n = 7), the fused m = 3
#: loop (the pdnn networks), the general loop (m = 6).
TABLE_CASES = [("rnn", 3), ("rnn-nt", 3), ("pdnn-minnorm", 3), ("pdnn-feedback-nt", 3),
               ("rnn", 6), ("rnn-nt", 6)]
#: A ramp plus a chirp (issue 33): no closed form in the kernels, so a table of φ at the stage
#: times; and its φ written here.
RAMP_CHIRP = NoiseSum((RampNoise(5.0, 2000.0), ChirpNoise(30.0, 300.0, 2e4, 0.3)))


def ramp_chirp_phi(t: float) -> float:
    return 5.0 + 2000.0 * t + 30.0 * np.sin(2 * np.pi * (300.0 * t + 1e4 * t * t) + 0.3)


@pytest.mark.parametrize(("name", "m"), TABLE_CASES)
def test_tabled_noise_matches_solve_ivp(name, m):
    """Under a ramp plus a chirp (the kernels read φ from a table at every RK4 stage time),
    two control periods from the state after ten equal Radau on the equations written here
    with φ written here, to 1e-5 relative, as under harmonic noise."""
    pdnn = name.startswith("pdnn")
    qp = make_qp(m, feedback=name.startswith("pdnn-feedback"))
    net = NETWORKS[name](epsilon=EPS, design_frequencies=(300.0,))
    net.reset(qp.n, qp.m, np.random.default_rng(5))
    for i in range(10):
        net.advance(qp, i * DT, DT, RAMP_CHIRP)
    gains = (net.gains.c0, net.gains.c1) if net.compensated else None
    f, N = rhs(name, qp, gains, (300.0,) if gains else (), phi=ramp_chirp_phi)
    x0 = flat(net.state(), N, pdnn)
    t0, T = 10 * DT, 2 * DT
    advs = [net.advance(qp, t0 + i * DT, DT, RAMP_CHIRP) for i in range(2)]
    sol = solve_ivp(f, (t0, t0 + T), x0, method="Radau", rtol=1e-10, atol=1e-12,
                    dense_output=True)
    ref, got = sol.y[:, -1], flat(net.state(), N, pdnn)
    rel_w = np.abs(got[:N] - ref[:N]).max() / np.abs(ref[:N]).max()
    rel_all = np.abs(got - ref).max() / np.abs(ref).max()
    assert rel_w < 1e-5 and rel_all < 1e-5, (rel_w, rel_all)
    ts = np.linspace(t0 + DT, t0 + T, 4001)
    integral = np.trapezoid(sol.sol(ts)[:qp.n], ts, axis=1)
    assert np.abs(advs[1].dtheta - integral).max() < 1e-5 * np.abs(integral).max()


def test_tabled_lag_matches_solve_ivp():
    """The discrete solvers' lag ẇ = (w_QP − w)/ε + φ(t) under the ramp plus chirp (its
    response to the table exact for the table's linear interpolant, the table at the lag's
    sample times): w at the period's end and ∫w equal Radau to 4e-5 of the noise's effect
    ε·max|φ| (the interpolation's error at δ = dt/nsamples = 5 µs, (2π f δ)²/8 ≈ 3.9e-5 of
    the chirp's 560 Hz amplitude; measured 1.05e-5), and the extremes of θ̇ bracket Radau's
    trajectory."""
    lag = LagFilter(epsilon=EPS)
    lag.reset(7, 3)
    target = np.r_[np.linspace(-0.2, 0.2, 7), 0.5]
    t0 = 0.013
    for i in range(3):
        lag.advance(make_qp(3, False), i * DT, DT, RAMP_CHIRP, target=target)
    w0 = lag._w.copy()
    adv = lag.advance(make_qp(3, False), t0, DT, RAMP_CHIRP, target=target)
    sol = solve_ivp(lambda t, w: (target - w) / EPS + ramp_chirp_phi(t), (t0, t0 + DT), w0,
                    method="Radau", rtol=1e-11, atol=1e-13, dense_output=True)
    scale, TOL = EPS * 60.0, 4e-5
    assert np.abs(adv.w - sol.y[:, -1]).max() < TOL * scale
    ts = np.linspace(t0, t0 + DT, 20001)
    traj = sol.sol(ts)
    assert np.abs(adv.dtheta - np.trapezoid(traj[:7], ts, axis=1)).max() < TOL * scale * DT
    assert (adv.thetadot_max >= traj[:7].max(axis=1) - TOL * scale).all()
    assert (adv.thetadot_min <= traj[:7].min(axis=1) + TOL * scale).all()
