"""What theory says of the noise families, on the closed loop (issue 33; derived in
docs/validation.md "The noise families' theory"): hand-derived expectations, not
figures of the code under test.

The set-up: the quick suite's paper-arm circle (radius 25 mm, S = 2 s, ±0.3 rad/s, ε = 1e-4,
1 ms), the state channel, every weight 1. At the time-optimal command some joints sit at their
limits; ``bound_violation`` (the applied θ̇ past its limit) is what a noise offset shows there.
"""

from __future__ import annotations

import numpy as np
import pytest

import toknet_bench as tb
from toknet_bench.networks.gains import tune_gains
from toknet_bench.problem.noise import NoiseSpec
from toknet_bench.problem.noise_families import ConstantNoise, RampNoise, UniformNoise

EPS = 1e-4
ROBOT = tb.load_robot("paper-arm")
PATH = tb.make_path("circle", ROBOT.position(ROBOT.q0), 0.025, 2.0)
SETTINGS = tb.RolloutSettings(t_max=2.0, epsilon=EPS)
#: The -nt networks' bias-only compensator (none of these families has design frequencies).
C0 = tune_gains(EPS, ()).c0


def _run(solver: str, noise=None):
    ctrl = tb.make_controller(solver, "default", EPS, None)
    spec = None if noise is None else NoiseSpec(noise, "state", noise.kind)
    res = tb.simulate(ROBOT, PATH, ctrl, SETTINGS, spec, ROBOT.q0, 0, 0.3)
    assert res.metrics["status"] == "completed"
    return res.trace


@pytest.fixture(scope="module")
def nominal():
    return {s: _run(s) for s in ("exact", "rnn", "rnn-nt")}


def test_constant_noise_offsets_the_lag_and_rnn_at_the_bounds_and_rnn_nt_not(nominal):
    """φ = φ₀: the lag reaches w_QP + εφ₀·1 (every component, time constant ε), so the joints
    at a limit pass it by εφ₀ and the equality keeps the residual εφ₀‖J·1 − ṙ_d‖∞; rnn's fixed
    point has ξ = εφ₀·1 and Υw = b (λ integrates the residual): the joints at a limit pass it by
    εφ₀, the equality residual and the position error stay rnn's own; rnn-nt's integral term μ₀
    (μ̇₀ = ξ) drives ξ to 0: no excess, the residual and the error those without noise."""
    phi0 = 50.0
    off = EPS * phi0
    lag, rnn, nt = (_run(s, ConstantNoise(phi0)) for s in ("exact", "rnn", "rnn-nt"))
    for tr in (lag, rnn):
        assert tr["bound_violation"].max() == pytest.approx(off, rel=1e-3)
    late = lag[lag.t >= 0.01]  # after ~100 ε
    rows = late.iloc[:: max(1, len(late) // 25)]
    for _, row in rows.iterrows():
        q = np.array([row[f"theta_{j}"] for j in range(ROBOT.nq)])
        expect = off * np.abs(ROBOT.jacobian(q) @ np.ones(ROBOT.nq)
                              - PATH.velocity(row["s"])).max()
        assert row["eq_residual"] == pytest.approx(expect, rel=1e-3)
    assert lag["pos_err"].max() > 10 * nominal["exact"]["pos_err"].max()  # drifts
    free = nominal["rnn"]
    assert rnn["eq_residual"][rnn.t >= 0.1].max() == pytest.approx(
        free["eq_residual"][free.t >= 0.1].max(), rel=0.05)
    assert rnn["pos_err"].max() == pytest.approx(nominal["rnn"]["pos_err"].max(), rel=0.05)
    assert nt["bound_violation"][nt.t >= 0.02].max() < 1e-3 * off
    diff = np.abs(nt["pos_err"] - nominal["rnn-nt"]["pos_err"]).to_numpy()
    print(f"rnn-nt's position error against its noise-free run: {diff.max():.2e} m, "
          f"{diff[nt.t >= 0.1].max():.2e} m after 0.1 s")
    assert diff.max() < 1e-6 and diff[nt.t >= 0.1].max() < 1e-7


def test_ramp_grows_the_offset_of_rnn_and_not_of_rnn_nt():
    """φ = c·t: the lag and rnn carry the offset ε(φ(t) − εc), growing at the rate εc at the
    joints at a limit; rnn-nt with the bias-only compensator: s = εw + μ₀ obeys
    ṡ = −c₀ s + εφ exactly, so ṡ → εc/c₀ and ξ = ṡ − εẇ → εc/c₀: a bounded offset."""
    c = 50.0
    for solver in ("exact", "rnn"):
        tr = _run(solver, RampNoise(0.0, c))
        t, bv = tr["t"].to_numpy(), tr["bound_violation"].to_numpy()
        at = (t > 0.05) & (bv > 0)
        assert at.sum() > 100
        # ε(φ − εc) at the period's end t + dt, where the applied θ̇ is largest
        ratio = bv[at] / (EPS * c * (t[at] + SETTINGS.control_dt - EPS))
        assert ratio.max() <= 1.0 + 1e-3 and np.median(ratio) > 0.99, solver
    nt = _run("rnn-nt", RampNoise(0.0, c))
    t, bv = nt["t"].to_numpy(), nt["bound_violation"].to_numpy()
    bound = EPS * c / C0
    assert bv[t > 0.05].max() == pytest.approx(bound, rel=0.02)
    assert bv[t > 0.8].max() == pytest.approx(bv[(t > 0.05) & (t < 0.4)].max(), rel=0.02)


def test_bounded_random_noise_bounds_the_excess_by_eps_times_the_bound(nominal):
    """|φ| ≤ B: the lag y' = −y/ε + φ keeps |y| ≤ εB (comparison); for rnn and the pdnn at a
    joint past its limit, e = w − θ̇⁺ obeys εė ≤ −e + εφ (the projection ≤ θ̇⁺), so e ≤ εB;
    for the -nt networks the bias-only compensator adds φ̂ = −c₀s with ṡ = −c₀s + εφ, |φ̂| ≤ εB,
    so e ≤ 2εB. The held uniform noise (period 10 ε) nearly attains the lag's bound."""
    B = 50.0
    noise = UniformNoise(B, 1e-3, seed=1)
    lag = _run("exact", noise)
    assert 0.99 * EPS * B < lag["bound_violation"].max() <= EPS * B * (1 + 1e-9)
    for solver, multiple in (("rnn", 1.0), ("pdnn-minnorm", 1.0), ("rnn-nt", 2.0),
                             ("pdnn-feedback-nt", 2.0)):
        tr = _run(solver, noise)
        own = nominal["rnn"]["bound_violation"].max() if solver == "rnn" else 0.0
        assert tr["bound_violation"].max() <= multiple * EPS * B * (1 + 1e-9) + own, solver
