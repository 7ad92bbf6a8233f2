"""Continuous-time solvers: convergence, noise tolerance, integrator accuracy, API."""

import math

import numpy as np
import pytest
import qpsolvers
from scipy.integrate import solve_ivp
from scipy.optimize import linprog

from toknet_bench.errors import ToknetError
from toknet_bench.networks import NETWORKS, Advance, LagFilter
from toknet_bench.networks.models import _forcing
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.noise import HarmonicNoise, noise_preset

EPS = 1e-4
DT = 1e-3


def make_qp(seed: int = 1) -> KinematicQP:
    rng = np.random.default_rng(seed)
    J = 0.2 * rng.standard_normal((3, 7))
    return KinematicQP(J, np.array([0.05, -0.03, 0.02]), -0.3 * np.ones(7), 0.3 * np.ones(7))


def lp_solution(qp: KinematicQP) -> np.ndarray:
    c = np.zeros(qp.n + 1)
    c[-1] = -1.0
    res = linprog(c, A_eq=qp.upsilon, b_eq=qp.b, bounds=list(zip(qp.lb, qp.ub, strict=True)),
                  method="highs")
    assert res.status == 0
    return res.x


def run(net, qp, T, noise=None, t0=0.0):
    """Advance ``net`` for T seconds in 1-ms periods; return list of Advance."""
    out = []
    for i in range(round(T / DT)):
        out.append(net.advance(qp, t0 + i * DT, DT, noise))
    return out


@pytest.fixture(scope="module")
def qp():
    return make_qp()


@pytest.fixture(scope="module")
def converged(qp):
    """Noise-free rnn state after 3 s (≈ 3·10⁴ ε) from a random start."""
    net = NETWORKS["rnn"]()
    net.reset(qp.n, qp.m, np.random.default_rng(0))
    run(net, qp, 3.0)
    return net.state()


# (a) ------------------------------------------------------------------------------------------
def test_rnn_converges_to_k_star(qp, converged):
    try:
        from toknet_bench.reference.kstar import optimal_k

        k_star = optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper)
    except ImportError:  # pragma: no cover
        k_star = lp_solution(qp)[-1]
    assert abs(converged["w"][-1] - k_star) / k_star < 1e-6
    bound, eq = qp.residuals(converged["w"])
    assert bound < 1e-9 and eq < 1e-9


# (b) ------------------------------------------------------------------------------------------
def test_pdnn_minnorm_converges_to_its_qp(qp):
    # (31) with a feasible nominal speed: ṙ_d scaled to 0.5 k* keeps it strictly feasible
    k_star = lp_solution(qp)[-1]
    qp31 = KinematicQP(qp.J, 0.5 * k_star * qp.rdot_d, qp.lower, qp.upper)
    ref = qpsolvers.solve_qp(np.eye(7), np.zeros(7), A=qp31.J, b=qp31.rdot_d, lb=qp31.lower,
                             ub=qp31.upper, solver="daqp")
    net = NETWORKS["pdnn-minnorm"]()
    net.reset(7, 3, np.random.default_rng(3))
    adv = run(net, qp31, 0.5)[-1]
    assert np.abs(adv.w[:7] - ref).max() < 1e-7
    assert adv.ds == DT and adv.w[-1] == 1.0


# (c), (d) -------------------------------------------------------------------------------------
def steady_error(name, qp, start, noise, T=2.0, tail=0.2, **kw):
    net = NETWORKS[name](**kw)
    net.reset(qp.n, qp.m, np.random.default_rng(0))
    net.load_state(start)
    w_star = lp_solution(qp)
    advs = run(net, qp, T, noise)
    tail_advs = advs[-round(tail / DT):]
    err = max(np.abs(a.w - w_star).max() for a in tail_advs)
    ext = max(max(np.abs(a.thetadot_min).max(), np.abs(a.thetadot_max).max()) for a in advs)
    return err, ext


def test_rnn_nt_beats_rnn_under_base_noise_with_bias(qp, converged):
    noise = noise_preset("base").with_bias(5.0)
    e_rnn, _ = steady_error("rnn", qp, converged, noise)
    e_nt, _ = steady_error("rnn-nt", qp, converged, noise)
    print(f"steady-state max|w - w*|: rnn {e_rnn:.3e}, rnn-nt {e_nt:.3e}")
    assert e_nt * 10 <= e_rnn


def test_rnn_nt_bounded_with_detuned_design_frequencies(qp, converged):
    noise = noise_preset("base").with_bias(5.0)
    e_nt, _ = steady_error("rnn-nt", qp, converged, noise)
    detuned = tuple(1.1 * f for f in noise.frequencies)
    e_off, ext = steady_error("rnn-nt", qp, converged, noise, design_frequencies=detuned)
    e_rnn, _ = steady_error("rnn", qp, converged, noise)
    factor = e_off / e_nt
    print(f"design +10 %: error {e_off:.3e} (tuned {e_nt:.3e}, rnn {e_rnn:.3e}); "
          f"degradation factor {factor:.3g}")
    assert math.isfinite(e_off) and ext < 1.0
    # measured: detuned 2.7e-3, tuned 2.2e-9, uncompensated 4.0e-2. Detuned by 10 % the
    # compensator still removes most of the error (< 1/5 of having none), but not all of it
    assert e_off < 0.2 * e_rnn
    assert e_off > 100 * e_nt


# (e) ------------------------------------------------------------------------------------------
def reference_rhs(qp, noise, eps, gains=None, freqs=()):
    """Independent numpy implementation of eqs. (9)-(11) for solve_ivp."""
    U, b, chi, lb, ub = qp.upsilon, qp.b, qp.chi, qp.lb, qp.ub
    N, m, p = qp.n + 1, qp.m, len(freqs)
    om2 = (2 * np.pi * np.asarray(freqs)) ** 2

    def f(t, x):
        w, lam = x[:N], x[N:N + m]
        xi = w - np.clip(w - (U.T @ (U @ w) - chi + U.T @ lam), lb, ub)
        phi = 0.0 if noise is None else noise.value(t)
        dlam = (U @ w - b) / eps
        if gains is None:
            return np.concatenate([-xi / eps + phi, dlam])
        c0, c1 = gains
        mu0 = x[N + m:2 * N + m]
        mu = x[2 * N + m:2 * N + m + p * N].reshape(p, N)
        eta = x[2 * N + m + p * N:].reshape(p, N)
        phihat = -c0 * eps * w - c0 * mu0 - eps * mu.sum(axis=0)
        dw = (-xi + phihat) / eps + phi
        dmu = eta + c1 * (eps * w + mu0)
        deta = -om2[:, None] * mu
        return np.concatenate([dw, dlam, xi, dmu.ravel(), deta.ravel()])

    return f


@pytest.mark.parametrize(("name", "h", "rtol"), [
    ("rnn", 2e-6, 1e-6), ("rnn-nt", 2e-6, 1e-6),  # converged step: 1e-6 relative
    ("rnn", None, 5e-6), ("rnn-nt", None, 5e-6),  # default step (ε/20): ~1e-6 relative
])
def test_integrator_matches_solve_ivp(qp, name, h, rtol):
    noise = noise_preset("base").with_bias(5.0)
    net = NETWORKS[name](design_frequencies=noise.frequencies, h=h)
    net.reset(qp.n, qp.m, np.random.default_rng(5))
    run(net, qp, 0.01, noise)  # leave the initial transient, get non-trivial states
    x0 = net._x.copy()
    gains = (net.gains.c0, net.gains.c1) if net.compensated else None
    f = reference_rhs(qp, noise, EPS, gains, noise.frequencies if gains else ())
    t0, T = 0.01, 0.002
    adv = [net.advance(qp, t0 + i * DT, DT, noise) for i in range(round(T / DT))]
    sol = solve_ivp(f, (t0, t0 + T), x0, method="Radau", rtol=1e-10, atol=1e-12)
    ref = sol.y[:, -1]
    N = qp.n + 1
    got = net._x
    rel_w = np.abs(got[:N] - ref[:N]).max() / np.abs(ref[:N]).max()
    rel_all = np.abs(got - ref).max() / np.abs(ref).max()
    print(f"{name}: rel err w {rel_w:.2e}, whole state {rel_all:.2e}, "
          f"fine steps/period {adv[0].fine_steps}")
    assert rel_w < rtol and rel_all < rtol


def test_dtheta_is_integral_of_w(qp):
    """∫θ̇ over a period equals the trapezoid of a much finer sampling of the same path."""
    net = NETWORKS["rnn"](h=1e-6)
    net.reset(qp.n, qp.m, np.random.default_rng(2))
    x0 = net._x.copy()
    adv = net.advance(qp, 0.0, DT, None)
    f = reference_rhs(qp, None, EPS)
    sol = solve_ivp(f, (0.0, DT), x0, method="Radau", rtol=1e-10, atol=1e-12, dense_output=True)
    ts = np.linspace(0.0, DT, 20001)
    integral = np.trapezoid(sol.sol(ts)[: qp.n], ts, axis=1)
    assert np.abs(adv.dtheta - integral).max() < 1e-9
    assert adv.ds == pytest.approx(np.trapezoid(sol.sol(ts)[qp.n], ts), abs=1e-9)
    assert np.all(adv.thetadot_min <= adv.w[:7] + 1e-15)
    assert np.all(adv.thetadot_max >= adv.w[:7] - 1e-15)


# API, lag, snapshot, errors ---------------------------------------------------------------------
#: A network whose RK4 loop no other default test of this module compiles (numba: ≈ 10-15 s of
#: CPU per loop on a fresh clone) runs under ``-m slow`` only; tests/test_networks_ivp.py's
#: default cases advance every network against solve_ivp.
SLOW = pytest.mark.slow


def test_the_six_networks_are_registered():
    assert set(NETWORKS) == {"rnn", "rnn-nt", "pdnn-minnorm", "pdnn-feedback",
                             "pdnn-minnorm-nt", "pdnn-feedback-nt"}
    assert all(cls.name == name for name, cls in NETWORKS.items())


@pytest.mark.parametrize("name", [
    "rnn", "rnn-nt", "pdnn-minnorm", "pdnn-feedback-nt",
    pytest.param("pdnn-feedback", marks=SLOW), pytest.param("pdnn-minnorm-nt", marks=SLOW),
])
def test_all_networks_advance(qp, name):
    noise = noise_preset("base")
    net = NETWORKS[name]()
    assert net.name == name
    net.reset(qp.n, qp.m, np.random.default_rng(0))
    adv = net.advance(qp, 0.0, DT, noise)
    assert isinstance(adv, Advance)
    assert adv.dtheta.shape == (7,) and adv.w.shape == (8,) and adv.lam.shape == (3,)
    assert np.isfinite(adv.w).all() and adv.fine_steps >= 1
    st = net.state()
    assert set(st) >= {"w", "lam", "mu0", "mu", "eta"}
    if net.compensated:
        assert st["mu"].shape == (3, net.N)


def test_lag_filter_tracks_target(qp):
    lag = LagFilter()
    lag.reset(qp.n, qp.m)
    target = lp_solution(qp)
    for i in range(20):
        adv = lag.advance(qp, i * DT, DT, None, target=target)
    assert np.abs(adv.w - target).max() < 1e-12
    noisy = LagFilter()
    noisy.reset(qp.n, qp.m)
    nz = HarmonicNoise(5.0)
    for i in range(20):
        adv = noisy.advance(qp, i * DT, DT, nz, target=target)
    assert np.abs(adv.w - target - EPS * 5.0).max() < 1e-9  # bias offset εφ₀, as eq. (9)
    with pytest.raises(ToknetError, match="target"):
        noisy.advance(qp, 0.0, DT, nz)


def test_snapshot_settles(qp, converged):
    net = NETWORKS["rnn"]()
    net.reset(qp.n, qp.m, np.random.default_rng(0))
    cold = net.snapshot(qp, tol=1e-6, budget_eps=5e4)
    assert cold["settled"] and cold["status"] == "settled"
    assert cold["settle_time_eps"] == pytest.approx(cold["settle_time_s"] / EPS)
    assert max(cold["primal_residual"], cold["dual_residual"]) <= 1e-6
    net.load_state(converged)  # warm start: snapshot continues from the current state
    warm = net.snapshot(qp, tol=1e-6)
    assert warm["settle_time_eps"] < cold["settle_time_eps"]
    k_star = lp_solution(qp)[-1]
    net.reset(qp.n, qp.m, np.random.default_rng(0))
    strict = net.snapshot(qp, tol=1e-6, budget_eps=5e4, k_star=k_star)
    assert strict["settled"] and abs(strict["k"] - k_star) <= 1e-6 * k_star
    assert strict["settle_time_eps"] >= cold["settle_time_eps"]
    short = NETWORKS["rnn"]()
    short.reset(qp.n, qp.m, np.random.default_rng(0))
    assert short.snapshot(qp, tol=1e-12, budget_eps=10)["status"] == "budget"


def test_bad_input(qp):
    with pytest.raises(ToknetError, match="epsilon"):
        NETWORKS["rnn"](epsilon=-1.0)
    with pytest.raises(ToknetError, match="unknown option"):
        NETWORKS["rnn"](gain=3)
    with pytest.raises(ToknetError, match="design_frequencies"):
        NETWORKS["rnn-nt"](design_frequencies=(0.0,))
    net = NETWORKS["rnn"]()
    with pytest.raises(ToknetError, match="reset"):
        net.advance(qp, 0.0, DT, None)
    net.reset(4, 3, np.random.default_rng(0))
    with pytest.raises(ToknetError, match="n=7"):
        net.advance(qp, 0.0, DT, None)


def test_exact_lag_matches_solve_ivp(qp):
    """The closed-form lag against solve_ivp of ẇ = (w_QP − w)/ε + φ(t), with ∫w as extra states,
    over 5 periods whose target changes every period."""
    noise = noise_preset("level3").with_bias(3.0)
    target = lp_solution(qp)
    N = qp.n + 1
    lag = LagFilter(start_at_target=True)
    lag.reset(qp.n, qp.m, np.random.default_rng(0))
    y = np.concatenate([target, np.zeros(N)])  # start_at_target: w(0) = the first target
    for i in range(5):
        tgt = target * (1.0 + 0.1 * i)
        a = lag.advance(qp, i * DT, DT, noise, target=tgt)

        def f(t, z, tgt=tgt):
            dw = (tgt - z[:N]) / EPS + noise.value(t)
            return np.concatenate([dw, z[:N]])

        sol = solve_ivp(f, (i * DT, (i + 1) * DT), y, method="DOP853", rtol=1e-12, atol=1e-14,
                        dense_output=True)
        y = sol.y[:, -1].copy()
        assert np.abs(a.w - y[:N]).max() < 1e-9
        assert np.abs(a.dtheta - y[N:N + qp.n]).max() < 1e-12
        assert a.ds == pytest.approx(y[-1], abs=1e-12)
        y[N:] = 0.0
        fine = sol.sol(np.linspace(i * DT, (i + 1) * DT, 4001))[: qp.n]
        assert np.abs(a.thetadot_max - fine.max(axis=1)).max() < 1e-4
        assert np.abs(a.thetadot_min - fine.min(axis=1)).max() < 1e-4
        assert np.all(a.thetadot_min <= a.w[:qp.n]) and np.all(a.thetadot_max >= a.w[:qp.n])
        assert a.lam.shape == (qp.m,) and not a.lam.any()


def test_lag_filter_bad_input(qp):
    lag = LagFilter()
    with pytest.raises(ToknetError, match="reset"):
        lag.advance(qp, 0.0, DT, None, target=np.zeros(qp.n + 1))
    lag.reset(qp.n, qp.m)
    with pytest.raises(ToknetError, match="length 8"):
        lag.advance(qp, 0.0, DT, None, target=np.zeros(qp.n))
    with pytest.raises(ToknetError, match="dt"):
        lag.advance(qp, 0.0, -DT, None, target=np.zeros(qp.n + 1))
    lag.reset(4, qp.m)
    with pytest.raises(ToknetError, match="n=7"):
        lag.advance(qp, 0.0, DT, None, target=np.zeros(qp.n + 1))


def test_network_perf_quick():
    from toknet_bench.networks.throughput import network_perf

    perf = network_perf(quick=True)
    for key in ("rnn_steps_per_s", "rnn_nt_steps_per_s", "rnn_nt_level3_12s_wall_s"):
        assert perf[key] > 0 and math.isfinite(perf[key])


def test_oscillator_map_is_rk4():
    """The fused loop's closed-form oscillator step equals classical RK4 written out stage by
    stage on μ̇ = η + u, η̇ = −ω²μ with the stage inputs u₁…u₄ (level-3 frequencies)."""
    from toknet_bench.networks.rk4 import _osc_coefs

    h = 5e-6
    om2 = (2 * np.pi * np.array([2000.0, 2500.0, 4000.0])) ** 2
    co = np.empty((6, 3))
    _osc_coefs(om2, h, co)
    rng = np.random.default_rng(3)
    mu, eta, u = rng.standard_normal(3), 1e4 * rng.standard_normal(3), rng.standard_normal(4)

    def f(m, e, uk):
        return e + uk, -om2 * m

    k1 = f(mu, eta, u[0])
    k2 = f(mu + h / 2 * k1[0], eta + h / 2 * k1[1], u[1])
    k3 = f(mu + h / 2 * k2[0], eta + h / 2 * k2[1], u[2])
    k4 = f(mu + h * k3[0], eta + h * k3[1], u[3])
    mu_rk = mu + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
    eta_rk = eta + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    ua = h / 6 * (u[0] + 2 * u[1] + 2 * u[2] + u[3])
    mu_cf = co[0] * mu + co[1] * eta + ua - co[3] * (u[0] + u[1])
    eta_cf = co[0] * eta - co[2] * mu - co[4] * (u[0] + u[1] + u[2]) + co[5] * u[0]
    assert np.abs(mu_cf - mu_rk).max() <= 1e-14 * np.abs(mu_rk).max()
    assert np.abs(eta_cf - eta_rk).max() <= 1e-14 * np.abs(eta_rk).max()
    x = np.sqrt(om2) * h  # α, β: RK4's amplification of the free oscillator
    assert np.allclose(co[0], 1 - x**2 / 2 + x**4 / 24, rtol=1e-15)
    assert np.allclose(co[1], h * (1 - x**2 / 6), rtol=1e-15)


@pytest.mark.parametrize("name", [
    "rnn-nt", "pdnn-feedback-nt", pytest.param("rnn", marks=SLOW),
    pytest.param("pdnn-minnorm", marks=SLOW),
])
def test_fast_path_matches_generic(qp, monkeypatch, name):
    """The m = 3 loop :func:`kernels.integrate` picks (the fused loop; for rnn and rnn-nt at
    N = 8 the SIMD lanes loop) and the general-m loop (used for m = 6) agree over 200 steps:
    w, λ and μ₀ to 1e-12, the oscillator bank (μᵢ, ηᵢ) to 1e-11 relative. The bank's states
    are sums of much larger cancelling terms (|ηᵢ| ≈ 2e3 here), so their rounding is larger:
    the fused loop already differs from the general one by 8.8e-13 relative there, the lanes
    loop by 1.3e-12, while w, λ, μ₀ agree to 2e-15. By default the two compensated networks
    (lanes and fused loop with the oscillators); rnn and pdnn-minnorm under ``-m slow``."""
    from toknet_bench.networks import kernels

    def general(kind, comp, net, nz, x, span, out):
        loop = kernels.rk4_kernel(kind, False, comp)
        return loop(tuple(net), tuple(nz), x, tuple(span), tuple(out))

    noise = noise_preset("base")
    assert kernels.uses_lanes(kernels.RNN, qp.upsilon)  # rnn, rnn-nt below run in the lanes
    net = NETWORKS[name](design_frequencies=noise.frequencies)
    net.reset(qp.n, qp.m, np.random.default_rng(4))
    net.advance(qp, 0.0, DT, noise)
    x0 = net._x.copy()
    fast = net._run(qp, DT, 5e-6, 200, noise)[1]
    x_fast = net._x.copy()
    net._x[:] = x0
    with monkeypatch.context() as mp:
        mp.setattr(kernels, "integrate", general)
        slow = net._run(qp, DT, 5e-6, 200, noise)[1]
    bank = net.N + qp.m + net.N  # w, λ, μ₀ before the oscillators
    assert np.allclose(net._x[:bank], x_fast[:bank], rtol=1e-12, atol=1e-12)
    assert np.allclose(net._x[bank:], x_fast[bank:], rtol=1e-11, atol=1e-12)
    assert np.allclose(fast[0], slow[0], rtol=1e-12, atol=1e-15)
    assert np.allclose(fast[1], slow[1], rtol=1e-12, atol=1e-14)
    assert np.allclose(fast[2], slow[2], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize(("name", "other"), [
    ("rnn", "general"), pytest.param("rnn", "fused", marks=SLOW),
    pytest.param("rnn-nt", "general", marks=SLOW), pytest.param("rnn-nt", "fused", marks=SLOW),
])
def test_lanes_loop_stops_where_the_fused_and_general_loops_stop(qp, name, other):
    """With the stop test on (snapshot mode), the SIMD lanes loop returns the same number of
    steps as the fused and the general loop (the step after which the test first passes), the
    same residuals to 1e-11 absolute (they are differences of nearly equal numbers near the
    equilibrium, so their relative rounding is large; the stop tolerance is 1e-7), and the same
    state to 1e-11. By default rnn against the general loop (which tests/test_networks_ivp.py
    and test_m6_runs compile anyway); the fused rnn loops, used for N ≠ 8 only, and rnn-nt
    under ``-m slow``."""
    from toknet_bench.networks import kernels

    comp = name == "rnn-nt"
    net = NETWORKS[name](design_frequencies=(100.0, 500.0))
    net.reset(qp.n, qp.m, np.random.default_rng(2))
    x0 = net._x.copy()
    h = net.step_size(qp, None)
    span = (0.0, h, 400_000, 100, 1e-7, math.nan)
    got = {}
    for key, loop in (("lanes", (True, comp, True)), (other, (other == "fused", comp))):
        x = x0.copy()
        out = (np.zeros(net.N), x[:qp.n].copy(), x[:qp.n].copy(), np.full(3, np.inf))
        steps = kernels.rk4_kernel(kernels.RNN, *loop)(
            tuple(net._network(qp, comp)), _forcing(None, net.N, qp.n + 1)[0], x,
            span, out)
        got[key] = steps, x, out[3]
    steps, x, res = got["lanes"]
    assert 0 < steps < span[2] and steps % span[3] == 0, steps
    assert got[other][0] == steps, (got[other][0], steps)
    assert np.allclose(got[other][2], res, rtol=0.0, atol=1e-11)
    assert np.allclose(got[other][1][: 2 * net.N + qp.m], x[: 2 * net.N + qp.m],
                       rtol=1e-11, atol=1e-12)


def test_nan_state_fails_every_fused_loop(qp):
    """A NaN in λ (which reaches w only through the projection P_Ω) or in w makes the m = 3
    loops return −1 (divergence detection: the projection must not turn NaN into a bound)."""
    noise = noise_preset("base")
    for name in ("rnn", "rnn-nt", "pdnn-minnorm", "pdnn-feedback-nt"):
        for index in (0, 1):  # w[0], then λ[0]
            net = NETWORKS[name](design_frequencies=noise.frequencies)
            net.reset(qp.n, qp.m, np.random.default_rng(4))
            net._x[0 if index == 0 else net.N] = np.nan
            steps, out = net._run(qp, 0.0, 5e-6, 20, noise)
            assert steps == -1, (name, index)
            assert not np.isfinite(net._x).all(), (name, index)


def test_kernels_load_from_disk_cache(tmp_path):
    """A second process loads the RK4 loops (numba closures) from the on-disk cache."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from toknet_bench.networks import NETWORKS, kernels\n"
        "from toknet_bench.networks.throughput import _arm_like_qp\n"
        "qp = _arm_like_qp()\n"
        "net = NETWORKS['rnn']()\n"
        "net.reset(qp.n, qp.m, np.random.default_rng(0))\n"
        "net.advance(qp, 0.0, 1e-3, None)\n"
        "loop = kernels.rk4_kernel(kernels.RNN, True, False,\n"
        "                          kernels.uses_lanes(kernels.RNN, qp.upsilon))\n"
        "print(sum(loop.stats.cache_hits.values()))\n"
    )
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True) for _ in range(2)]
    assert int(runs[1].stdout.strip()) >= 1, runs[1].stderr


def test_loops_cache_keys_carry_the_inlined_sources():
    """numba keys a loop's disk cache by kernels.py's text and the closure's constants: each
    loop's closure holds the SHA-256 digest of rk4.py and simd.py (the code it inlines), so an
    edit there cannot load a stale compiled loop (building the dispatchers compiles nothing)."""
    import hashlib
    from pathlib import Path

    from toknet_bench.networks import kernels

    folder = Path(kernels.__file__).parent
    sha = hashlib.sha256((folder / "rk4.py").read_bytes() + (folder / "simd.py").read_bytes())
    digest = int.from_bytes(sha.digest()[:8], "little") >> 2
    for key in [(kernels.RNN, True, True, True, rate) for rate in (False, True)] + [
            (kind, fused, comp, False, rate) for kind in (kernels.RNN, kernels.FEEDBACK)
            for fused in (False, True) for comp in (False, True) for rate in (False, True)]:
        loop = kernels.rk4_kernel(*key)
        assert digest in [c.cell_contents for c in loop.py_func.__closure__], key


def test_m6_runs(qp):
    """Orientation rows (m = 6) go through the generic kernel."""
    rng = np.random.default_rng(7)
    J6 = np.vstack([qp.J, 0.5 * rng.standard_normal((3, 7))])
    qp6 = KinematicQP(J6, np.append(qp.rdot_d, np.zeros(3)), qp.lower, qp.upper)
    net = NETWORKS["rnn"]()
    net.reset(7, 6, np.random.default_rng(0))
    snap = net.snapshot(qp6, tol=1e-6, budget_eps=2e3)
    assert snap["status"] in ("settled", "budget") and np.isfinite(net.state()["w"]).all()
    adv = net.advance(qp6, 0.0, DT, noise_preset("base"))
    assert adv.lam.shape == (6,) and np.isfinite(adv.w).all()
