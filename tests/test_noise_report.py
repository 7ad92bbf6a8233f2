"""The noise families end to end (issue 33): a suite run records the applied noise in the
trace's ``noise_<j>`` (checked against φ written by hand), and the report draws each family's
signal and Welch spectrum, the coloured noise's fitted slope −β (report/noise_figures.py;
its slope fit checked on a power law synthesized here)."""

from __future__ import annotations

import base64
import json
import re

import numpy as np
import pandas as pd
import pytest

from toknet_bench.report.noise_figures import fitted_slope, has_spectrum, welch_psd
from toknet_bench.run.runner import run_suite
from toknet_bench.suite.load import parse_suite

DT = 1e-3


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    """A 0.3 s circle under a ramp on the state channel (weights 1, 2 on θ̇₀, θ̇₁, 0 on the
    rest), a coloured noise on the actuation channel and a chirp on the measurement channel,
    the exact optimum only."""
    root = tmp_path_factory.mktemp("nr")
    suite = parse_suite({
        "name": "nr", "solvers": ["exact"], "t_max": 0.5, "epsilon": 1e-4, "control_dt": DT,
        "paths": [{"name": "c", "kind": "circle", "size": 0.01, "duration": 0.3}],
        "noise": [
            {"name": "ramp", "kind": "ramp", "bias": 1.0, "slope": 40.0,
             "weights": [1.0, 2.0, 0, 0, 0, 0, 0, 0], "velocity_limit": 0.3},
            {"name": "pink", "kind": "colored", "rms": 0.01, "beta": 1.0,
             "band": [5.0, 200.0], "seed": 5, "channel": "actuation", "velocity_limit": 0.3},
            {"name": "chirp", "kind": "chirp", "amplitude": 1e-4, "frequency": 5.0,
             "rate": 20.0, "phase": 0.5, "channel": "measurement", "velocity_limit": 0.3},
        ]}, "nr.toml")
    run_suite(suite, root, progress=False, jobs=1)
    return root


def _trace(root, noise: str) -> pd.DataFrame:
    runs = pd.read_csv(root / "runs.csv")
    rid = runs.loc[runs["noise"] == noise, "run_id"].iloc[0]
    return pd.read_parquet(root / "traces" / f"{rid}.parquet")


def test_trace_records_the_applied_noise_per_component(out):
    """State channel: weights·φ(t) at each period's start, φ = 1 + 40 t by hand, one column
    per component of [θ̇; k] (8 for the 7-joint arm); actuation: one per joint; measurement:
    the chirp A sin(2π(f₀t + ḟt²/2) + ψ) by hand on every joint."""
    tr = _trace(out, "ramp")
    t = tr["t"].to_numpy()
    cols = [c for c in tr.columns if c.startswith("noise_")]
    assert cols == [f"noise_{j}" for j in range(8)]
    assert np.allclose(tr["noise_0"], 1.0 + 40.0 * t, rtol=0, atol=1e-12)
    assert np.allclose(tr["noise_1"], 2.0 * (1.0 + 40.0 * t), rtol=0, atol=1e-12)
    assert (tr[cols[2:]].to_numpy() == 0).all()
    pink = _trace(out, "pink")
    assert [c for c in pink.columns if c.startswith("noise_")] == [f"noise_{j}" for j in range(7)]
    assert np.ptp(pink["noise_0"]) > 0 and np.allclose(pink["noise_0"], pink["noise_6"])
    ch = _trace(out, "chirp")
    tc = ch["t"].to_numpy()
    phi = 1e-4 * np.sin(2 * np.pi * (5.0 * tc + 10.0 * tc**2) + 0.5)
    for j in range(7):
        assert np.allclose(ch[f"noise_{j}"], phi, rtol=0, atol=1e-15)
    assert "noise_7" not in ch.columns


def test_report_draws_each_family_signal_and_spectrum(out):
    """The index has a signal figure per family and a PSD figure where the detrended signal
    has power; the signal is the trace's noise_0
    and the coloured noise's caption gives its fitted slope beside −β."""
    html = (out / "index.html").read_text()
    assert 'id="families-nr"' in html
    ids = re.findall(r'id="(family-nr-\d-(?:signal|psd))"', html)
    # the ramp (family 0) has no spectrum left after Welch's linear detrending: none is drawn
    assert sorted(ids) == ["family-nr-0-signal", *(f"family-nr-{i}-{f}" for i in (1, 2)
                                                  for f in ("psd", "signal"))]
    assert "no spectrum: the linear detrending" in html
    assert re.search(r"pink: colored \(.*Welch slope over the band -?\d\.\d\d \(−β = -1\.00\)",
                     html)
    figs = json.loads(re.search(r'id="figures">(.*?)</script>', html, re.S).group(1))
    y = figs["family-nr-0-signal"]["data"][0]["y"]
    signal = np.frombuffer(base64.b64decode(y["bdata"]), dtype=np.float32)
    expect = _trace(out, "ramp")["noise_0"].to_numpy(np.float32)  # the suite's first family
    assert np.array_equal(signal, expect)
    assert figs["family-nr-1-psd"]["layout"]["xaxis"]["type"] == "log"
    assert len(figs["family-nr-1-psd"]["data"]) == 2  # the PSD and the fitted line


@pytest.mark.parametrize("beta", [0.0, 1.0, 2.0])
def test_fitted_slope_of_a_synthesized_power_law(beta):
    """A signal synthesized here with |X(f)|² ∝ f^−β on [4, 400] Hz (random phases, 20 s at
    1 kHz): welch_psd + fitted_slope give −β ± 0.15; outside the band it is 0."""
    fs, n = 1000.0, 20000
    f = np.fft.rfftfreq(n, 1.0 / fs)
    amp = np.where((f >= 4.0) & (f <= 400.0), np.maximum(f, 1e-9) ** (-beta / 2.0), 0.0)
    phases = np.random.default_rng(0).uniform(0.0, 2.0 * np.pi, f.shape)
    x = np.fft.irfft(amp * np.exp(1j * phases), n)
    t = np.arange(n) / fs
    fw, p = welch_psd(t, x)
    assert fitted_slope(fw, p, (8.0, 300.0)) == pytest.approx(-beta, abs=0.15)
    assert np.isnan(fitted_slope(fw, p, (0.1, 1.0)))


def test_a_constant_or_a_ramp_has_no_spectrum_to_draw():
    """Welch's linear detrending removes a constant and a ramp whole: what is left is rounding
    (~1e-30 of the signal's power), not a spectrum; a sine of the same size keeps its power
    (A²/2 spread over the bins)."""
    t = np.arange(2000) * 1e-3
    for x in (np.full_like(t, 20.0), 3.0 + 10.0 * t):
        f, p = welch_psd(t, x)
        assert not has_spectrum(f, p, x)
    x = 20.0 * np.sin(2 * np.pi * 50.0 * t)
    f, p = welch_psd(t, x)
    assert has_spectrum(f, p, x)
    assert np.sum(p) * (f[1] - f[0]) == pytest.approx(200.0, rel=0.1)  # A²/2 = 200
