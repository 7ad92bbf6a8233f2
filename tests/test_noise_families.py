"""The noise families (issue 33, docs/design.md §3 "Noise families"): each generator checked
independently of the code under test (Welch's PSD slope of the coloured noise, the chirp's
integral against quadrature, the uniform's bounds and moments, the random walk's increments,
seeds), the exact integrals, the suite keys and their errors, the channels and the trace's
``noise_<j>`` columns, and the realization the same bit for bit in another process."""

from __future__ import annotations

import math
import multiprocessing
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from toknet_bench.cli import main
from toknet_bench.errors import ToknetError
from toknet_bench.problem.noise import (
    ActuationNoise,
    HarmonicNoise,
    MeasurementNoise,
    NoiseSpec,
    StateNoise,
    make_channel,
    noise_preset,
    stage_values,
)
from toknet_bench.problem.noise_families import (
    WALK_STEP,
    ChirpNoise,
    ColoredNoise,
    ConstantNoise,
    NoiseSum,
    RampNoise,
    RandomWalkNoise,
    UniformNoise,
    make_noise,
)
from toknet_bench.suite.load import parse_suite

#: One of each random family, and a sum with today's harmonic noise.
RANDOM = {
    "uniform": UniformNoise(2.0, 1e-3, seed=3),
    "colored": ColoredNoise(1.5, 1.0, (2.0, 200.0), seed=3),
    "chirp": ChirpNoise(2.0, 40.0, 30.0, 0.3, phase_walk=0.8, seed=3),
    "random-walk": RandomWalkNoise(0.7, seed=3),
}
SUM = NoiseSum((noise_preset("base"), RampNoise(1.0, 3.0), RANDOM["uniform"]))


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_colored_welch_slope_is_minus_beta(beta):
    """Welch's PSD (scipy) of 20 s of the coloured noise on [1, 100] Hz sampled at 400 Hz:
    the least-squares slope of log PSD against log f over the band is −β ± 0.15, its RMS
    the stated one, its mean 0."""
    c = ColoredNoise(2.0, beta, (1.0, 100.0), seed=7)
    fs = 400.0
    t = np.arange(int(round(c.realized_period * fs))) / fs
    x = c.value(t)
    f, p = welch(x, fs=fs, nperseg=2048)
    band = (f >= 1.0) & (f <= 100.0)
    slope = np.polyfit(np.log10(f[band]), np.log10(p[band]), 1)[0]
    assert slope == pytest.approx(-beta, abs=0.15)
    assert math.sqrt(np.mean(x**2)) == pytest.approx(2.0, rel=0.02)
    assert abs(np.mean(x)) < 0.05 * 2.0


def test_chirp_value_and_integral_against_quadrature():
    """φ = A sin(2π(f₀t + ḟt²/2) + ψ) written here; ∫φ over control periods, over a long
    span and backwards equals scipy's adaptive quadrature to 1e-12 (× A); with a random-walk
    phase the integral equals quadrature of φ itself, split at the walk's grid points."""
    A, f0, rate, psi = 3.0, 120.0, 45.0, 0.4
    c = ChirpNoise(A, f0, rate, psi)

    def phi(t):
        return A * math.sin(2 * math.pi * (f0 * t + 0.5 * rate * t * t) + psi)

    for t in (0.0, 0.0123, 1.7, 9.99):
        assert c.value(t) == pytest.approx(phi(t), abs=1e-12 * A)
    for t0, t1 in ((0.0, 1e-3), (2.5, 2.501), (7.3, 7.301), (0.2, 0.45), (0.301, 0.3)):
        ref = quad(phi, t0, t1, limit=2000, epsabs=1e-15, epsrel=1e-14)[0]
        assert c.integral(t0, t1) == pytest.approx(ref, abs=1e-12 * A)
    walk = ChirpNoise(A, f0, rate, psi, phase_walk=1.5, seed=2)
    for t0, t1 in ((0.05, 0.051), (1.2003, 1.2047)):
        cuts = np.arange(math.ceil(t0 / WALK_STEP), math.floor(t1 / WALK_STEP) + 1) * WALK_STEP
        ref = sum(quad(lambda t: float(walk.value(t)), a, b, epsabs=1e-15, epsrel=1e-14)[0]
                  for a, b in zip(np.r_[t0, cuts], np.r_[cuts, t1], strict=True) if b > a)
        assert walk.integral(t0, t1) == pytest.approx(ref, abs=1e-12 * A)
    assert walk.value(0.05) != pytest.approx(c.value(0.05), abs=1e-3)  # the walk moves θ
    ts = np.array([0.0, 1.0, 2.0])
    assert np.allclose(c.integral(ts, ts + 1e-3), [c.integral(t, t + 1e-3) for t in ts],
                       rtol=0, atol=1e-15)


def test_uniform_within_bounds_with_its_moments():
    """10⁵ held values of U(−B, B): within ±B, constant over each period, mean 0 within 4
    standard errors, variance B²/3 within 1.5 % (its standard error is 0.3 %)."""
    B, P = 2.5, 2e-3
    u = UniformNoise(B, P, seed=11)
    t = (np.arange(100_000) + 0.5) * P
    x = u.value(t)
    assert np.abs(x).max() <= B and np.abs(x).max() > 0.999 * B
    assert np.array_equal(u.value(t - 0.49 * P), x) and np.array_equal(u.value(t + 0.49 * P), x)
    assert abs(x.mean()) < 4 * B / math.sqrt(3 * x.size)
    assert x.var() == pytest.approx(B * B / 3, rel=0.015)
    assert u.frequency_bound() == pytest.approx(1 / P)


def test_random_walk_increments_and_start():
    """σW(t): W(0) = 0, its increments over the grid i.i.d. normal of variance σ²δ (within
    2 % over 10⁵ of them, mean 0 within 4 standard errors), linear in between."""
    s = 0.7
    rw = RandomWalkNoise(s, seed=5)
    grid = np.arange(100_001) * WALK_STEP
    d = np.diff(rw.value(grid))
    assert rw.value(0.0) == 0.0
    assert d.var() == pytest.approx(s * s * WALK_STEP, rel=0.02)
    assert abs(d.mean()) < 4 * s * math.sqrt(WALK_STEP / d.size)
    mid = rw.value(grid[3] + 0.25 * WALK_STEP)
    assert mid == pytest.approx(0.75 * rw.value(grid[3]) + 0.25 * rw.value(grid[4]), abs=1e-15)


@pytest.mark.parametrize("name", [*RANDOM, "sum"])
def test_exact_integrals_against_quadrature(name):
    """∫φ over [t₀, t₁] equals quadrature of φ (split at its sample points) to 1e-12 of its
    scale, for intervals within one sample, across many and far from 0."""
    noise = SUM if name == "sum" else RANDOM[name]
    scale = 40.0 if name == "sum" else 2.0
    for t0, t1 in ((0.0, 1e-3), (0.01234, 0.01787), (3.2, 3.2013), (0.5, 0.5 + 2e-5)):
        held = np.arange(math.ceil(t0 / 1e-3), math.floor(t1 / 1e-3) + 1) * 1e-3  # jumps
        cuts = np.unique(np.r_[np.linspace(t0, t1, 200), held[(held > t0) & (held < t1)]])
        ref = sum(quad(lambda t: float(noise.value(t)), a, b, epsabs=1e-16, epsrel=1e-14,
                       limit=200)[0] for a, b in zip(cuts[:-1], cuts[1:], strict=True))
        assert noise.integral(t0, t1) == pytest.approx(ref, abs=1e-12 * scale), (t0, t1)


def test_deterministic_families_by_hand():
    """Constant and ramp: φ and ∫φ as written here; a sum is the sum of its terms, its
    closed-form part the harmonic terms and the constants."""
    r = RampNoise(1.5, -0.4)
    assert r.value(2.0) == pytest.approx(0.7) and r.integral(1.0, 3.0) == pytest.approx(1.4)
    assert ConstantNoise(2.0).integral(0.5, 2.0) == 3.0
    s = NoiseSum((ConstantNoise(2.0), r, noise_preset("base")))
    t = np.linspace(0, 0.1, 7)
    assert np.allclose(s.value(t), 2.0 + r.value(t) + noise_preset("base").value(t))
    closed, rest = s.kernel_parts()
    assert closed.bias == 2.0 and closed.frequencies == (1000.0, 500.0, 100.0)
    assert rest == RampNoise(1.5, -0.4)
    assert s.design_frequencies == (1000.0, 500.0, 100.0)
    assert ChirpNoise(1.0, 50.0, 10.0).design_frequencies == (50.0,)
    assert ChirpNoise(1.0, 50.0, 10.0).frequency_bound(2.0) == 70.0
    assert RANDOM["colored"].frequency_bound(5.0) == 200.0


def test_seeds_reproduce_and_differ():
    """A fresh object of the same seed gives the same values bit for bit, another seed other
    values; scaling keeps the realization; frequency scaling compresses it in time."""
    t = np.linspace(0.0, 2.0, 5001)
    for name, noise in RANDOM.items():
        again = make_noise(noise.kind, **noise.parameters())
        assert np.array_equal(noise.value(t), again.value(t)), name
        other = make_noise(noise.kind, **{**noise.parameters(), "seed": noise.seed + 1})
        assert not np.allclose(noise.value(t), other.value(t)), name
        assert np.allclose(noise.scaled(3.0).value(t), 3.0 * noise.value(t), rtol=1e-12,
                           atol=1e-12)
    col, uni = RANDOM["colored"], RANDOM["uniform"]
    assert np.allclose(col.frequency_scaled(2.0).value(t / 2), col.value(t), atol=1e-12)
    assert np.array_equal(uni.frequency_scaled(2.0).value(t / 2 + 1e-9), uni.value(t + 2e-9))


def _values(_: int = 0) -> bytes:
    t = np.linspace(0.0, 3.0, 30_001)
    return b"".join(n.value(t).tobytes() + np.atleast_1d(n.integral(t[:50], t[1:51])).tobytes()
                    for n in (*RANDOM.values(), SUM))


def test_same_realization_in_a_forked_and_a_fresh_process():
    """The realizations (values and integrals) bytes-equal in this process, a forked worker
    (the local runner's) and a fresh interpreter (a Dask worker's): nothing depends on the
    process."""
    here = _values()
    with multiprocessing.get_context("fork").Pool(1) as pool:
        assert pool.map(_values, [0])[0] == here
    root = Path(__file__).resolve().parents[1]
    code = ("import sys; sys.path[:0] = [sys.argv[1], sys.argv[2]];"
            " import test_noise_families as m; sys.stdout.buffer.write(m._values())")
    fresh = subprocess.run([sys.executable, "-c", code, str(root), str(root / "tests")],
                           capture_output=True, check=True, timeout=120).stdout
    assert fresh == here


def test_stage_values_at_every_rk4_stage_time():
    """The kernels' table: φ at t₀ + i·h/2, i = 0 … 2n, on the grid of h/2 (cached blocks,
    here across a block's end: 16384 grid points) and off it; the same values in any order
    of calls."""
    r = RampNoise(1.0, 2.0)
    tab = stage_values(r, 0.5, 1e-4, 3)
    assert tab.shape == (7,) and np.allclose(tab, 1.0 + 2.0 * (0.5 + 0.5e-4 * np.arange(7)))
    off = stage_values(r, 0.50001, 1e-4, 3)
    assert np.allclose(off, 1.0 + 2.0 * (0.50001 + 0.5e-4 * np.arange(7)), rtol=0, atol=1e-13)
    c = RANDOM["chirp"]
    h, n, t0 = 1e-5, 200, 16300 * 0.5e-5  # the grid points 16300 … 16700
    first = stage_values(c, t0, h, n)
    assert np.allclose(first, c.value(t0 + 0.5 * h * np.arange(2 * n + 1)), rtol=0, atol=1e-12)
    stage_values(c, 0.0, h, n)
    assert np.array_equal(stage_values(c, t0, h, n), first)


def test_channels_record_the_applied_noise():
    """state and measurement: weights·φ at each period's start; actuation: weights·the
    period's mean of φ; the actuation channel moves the joints by weights·∫φ."""
    t, dt = np.arange(5) * 1e-3, 1e-3
    r = RampNoise(1.0, 100.0, weights=(1.0, 0.5, 2.0))
    state = make_channel(NoiseSpec(r, "state"), 2, dt)
    assert isinstance(state, StateNoise)
    assert np.allclose(state.applied(t, dt), np.outer(1.0 + 100.0 * t, [1.0, 0.5, 2.0]))
    r2 = RampNoise(1.0, 100.0, weights=(1.0, 0.5))
    act = make_channel(NoiseSpec(r2, "actuation"), 2, dt)
    assert isinstance(act, ActuationNoise)
    assert np.allclose(act.applied(t, dt), np.outer(1.0 + 100.0 * (t + dt / 2), [1.0, 0.5]))
    meas = make_channel(NoiseSpec(r2, "measurement"), 2, dt)
    assert isinstance(meas, MeasurementNoise)
    assert np.allclose(meas.measure(np.zeros(2), 0.01), [2.0, 1.0])

    class Out:
        dtheta, thetadot_min, thetadot_max = np.zeros(2), np.zeros(2), np.zeros(2)

    dtheta, lo, hi = act.actuate(Out, 0.01, dt)
    assert np.allclose(dtheta, np.array([1.0, 0.5]) * (1.0 + 100.0 * 0.0105) * dt)
    assert np.allclose(hi, [2.1, 1.05]) and np.allclose(lo, [2.0, 1.0])
    assert make_channel(NoiseSpec(UniformNoise(0.0, 1e-3), "state"), 2, dt).applied(t, dt) is None


# -- suite files ---------------------------------------------------------------------------------

PATHS = [{"name": "c", "kind": "circle", "size": 0.02, "duration": 0.3}]


def _suite(*cases, **extra):
    return parse_suite({"paths": PATHS, "noise": list(cases), "t_max": 0.3, **extra}, "s.toml")


def test_suite_keys_of_every_kind():
    """Every kind with the issue's keys; a sum of terms; scale multiplies each family's
    amplitude; a chirp's nominal start frequency designs the compensators; a harmonic case's
    run ids hash its flat keys (as before), another family's its ``signal``."""
    suite = _suite(
        {"name": "h", "preset": "base"},
        {"name": "c", "kind": "constant", "bias": 2.0, "scale": [1.0, 3.0]},
        {"name": "r", "kind": "ramp", "bias": 1.0, "slope": 4.0},
        {"name": "u", "kind": "uniform", "bound": 0.5, "period": 2e-3, "seed": 4},
        {"name": "k", "kind": "colored", "rms": 3.0, "beta": 1.0, "band": [2.0, 50.0],
         "seed": 1, "channel": "actuation"},
        {"name": "p", "kind": "chirp", "amplitude": 5.0, "frequency": 40.0, "rate": 10.0,
         "phase": 0.5, "phase_walk": 0.2, "seed": 9, "frequency_scale": [1.0, 1.1]},
        {"name": "w", "kind": "random-walk", "sigma": 0.1, "seed": 2, "channel": "measurement"},
        {"name": "s", "terms": [{"kind": "ramp", "slope": 2.0}, {"preset": "base"}]},
    )
    by = {n.name: n for n in suite.noise}
    assert by["h"].noise == noise_preset("base")
    assert by["u"].noise == UniformNoise(0.5, 2e-3, 4)
    assert by["k"].noise == ColoredNoise(3.0, 1.0, (2.0, 50.0), 1)
    assert by["p"].noise == ChirpNoise(5.0, 40.0, 10.0, 0.5, 0.2, 9)
    assert by["s"].noise == NoiseSum((RampNoise(0.0, 2.0), noise_preset("base")))
    scaled = next(r for r in suite.runs if r.noise.name == "c" and r.noise.scale == 3.0)
    assert scaled.noise.spec.noise == ConstantNoise(6.0)
    fast = next(r for r in suite.runs if r.noise.name == "p" and r.noise.frequency_scale == 1.1)
    assert fast.noise.spec.noise.frequency == pytest.approx(44.0)
    assert fast.noise.design_frequencies == (40.0,)
    assert "bias" in by["h"].canonical() and "signal" not in by["h"].canonical()
    assert by["u"].canonical()["signal"] == {"kind": "uniform", "bound": 0.5, "period": 2e-3,
                                             "seed": 4, "weights": None}
    ids = {r.run_id for r in suite.runs}
    assert len(ids) == len(suite.runs)
    assert suite.describe()["noise_signals"]["k"] == {
        "kind": "colored", "channel": "actuation", "rms": 3.0, "beta": 1.0,
        "band": (2.0, 50.0), "seed": 1}


BAD = {
    "unknown kind": ({"name": "x", "kind": "pink"},
                     "s.toml: noise[0].kind: unknown noise kind 'pink' (known: harmonic, "
                     "constant, ramp, uniform, colored, chirp, random-walk)"),
    "negative rms": ({"name": "x", "kind": "colored", "rms": -1.0, "beta": 1.0,
                      "band": [1.0, 10.0]}, "s.toml: noise[0].rms: must be >= 0, got -1.0"),
    "beta above 2": ({"name": "x", "kind": "colored", "rms": 1.0, "beta": 2.5,
                      "band": [1.0, 10.0]},
                     "s.toml: noise[0].beta: must be in [0, 2] (0 white, 1 pink, 2 brown), "
                     "got 2.5"),
    "beta below 0": ({"name": "x", "kind": "colored", "rms": 1.0, "beta": -0.1,
                      "band": [1.0, 10.0]}, "s.toml: noise[0].beta: must be in [0, 2]"),
    "band above Nyquist": ({"name": "x", "kind": "colored", "rms": 1.0, "beta": 0.0,
                            "band": [1e4, 2e5]},
                           "s.toml: noise[0].band: f_hi = 200000 Hz is above the Nyquist "
                           "frequency 100000 Hz of the fine step h = 5e-06 s (epsilon/20)"),
    "band of a term above Nyquist": (
        {"name": "x", "terms": [{"preset": "base"}, {"kind": "colored", "rms": 1.0,
                                                     "beta": 0.0, "band": [1e4, 2e5]}]},
        "s.toml: noise[0].terms[1].band: f_hi = 200000 Hz is above the Nyquist"),
    "band reversed": ({"name": "x", "kind": "colored", "rms": 1.0, "beta": 0.0,
                       "band": [10.0, 1.0]}, "s.toml: noise[0].band: lower 10 must be below"),
    "key of another kind": ({"name": "x", "kind": "uniform", "bound": 1.0, "period": 1e-3,
                             "rms": 2.0}, "s.toml: noise[0]: unknown key 'rms'"),
    "missing key": ({"name": "x", "kind": "chirp", "amplitude": 1.0},
                    "s.toml: noise[0]: missing key 'frequency' (start frequency f₀ [Hz])"),
    "negative seed": ({"name": "x", "kind": "random-walk", "sigma": 1.0, "seed": -1},
                      "s.toml: noise[0].seed: must be an integer >= 0, got -1"),
    "frequency scale of a ramp": ({"name": "x", "kind": "ramp", "slope": 1.0,
                                   "frequency_scale": [1.0, 2.0]},
                                  "s.toml: noise[0].frequency_scale: a 'ramp' noise has no "
                                  "frequencies to scale"),
    "unknown kind of a term": ({"name": "x", "terms": [{"kind": "ramp", "slope": 1.0},
                                                       {"kind": "saw"}]},
                               "s.toml: noise[0].terms[1].kind: unknown noise kind 'saw'"),
}


@pytest.mark.parametrize("case", BAD)
def test_malformed_noise_entries_name_file_key_and_problem(case):
    table, message = BAD[case]
    with pytest.raises(ToknetError) as info:
        _suite(table)
    assert str(info.value).startswith(message), str(info.value)
    assert len(str(info.value).splitlines()) == 1


def test_malformed_noise_entry_exits_2_with_one_line(tmp_path, capsys):
    """Through the command line: exit code 2, one line on stderr naming file, key and
    problem, nothing written."""
    f = tmp_path / "bad.toml"
    f.write_text("[[paths]]\nname = 'c'\nkind = 'circle'\nsize = 0.05\nduration = 1.0\n"
                 "[[noise]]\nname = 'x'\nkind = 'colored'\nrms = -1.0\nbeta = 1.0\n"
                 "band = [1.0, 10.0]\n")
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"toknet-bench: error: {f}: noise[0].rms: must be >= 0, got -1.0"]
    assert not (tmp_path / "out").exists()


def test_families_reject_bad_parameters():
    for kwargs, what in (
        ({"kind": "colored", "rms": 1.0, "beta": 1.0, "band": (1e-3, 1e3)}, "too wide"),
        ({"kind": "uniform", "bound": 1.0, "period": 0.0}, "period must be > 0"),
        ({"kind": "chirp", "amplitude": 1.0, "frequency": -1.0}, "frequency must be >= 0"),
        ({"kind": "random-walk", "sigma": 1.0, "seed": 1.5}, "seed must be an integer"),
    ):
        with pytest.raises(ToknetError, match=what):
            make_noise(**kwargs)
    with pytest.raises(ToknetError, match="weights"):
        NoiseSum((HarmonicNoise(1.0, weights=(1.0,)),))
