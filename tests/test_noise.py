"""Harmonic noise: presets, analytic integral, validation."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from toknet_bench.errors import ToknetError
from toknet_bench.problem.noise import PRESETS, HarmonicNoise, noise_preset


def test_presets_match_design_table():
    base = noise_preset("base")
    assert base.amplitudes == (20.0, 30.0, 10.0)
    assert base.frequencies == (1000.0, 500.0, 100.0)
    assert base.phases == (1.5, 2.0, 5.0)
    assert noise_preset("level1").frequencies == (50.0, 100.0, 200.0)
    assert noise_preset("level2").amplitudes == (200.0, 300.0, 500.0)
    lv3 = noise_preset("level3")
    assert lv3.amplitudes == (500.0, 600.0, 1000.0) and lv3.max_frequency == 4000.0
    assert all(p.bias == 0.0 for p in PRESETS.values())
    assert noise_preset("none").is_zero and not base.is_zero


def test_unknown_preset_lists_known():
    with pytest.raises(ToknetError, match="level3"):
        noise_preset("loud")


def test_value_and_integral():
    nz = noise_preset("base").with_bias(5.0)
    t = 0.0123
    expect = 5.0 + sum(
        a * math.sin(2 * math.pi * f * t + p)
        for a, f, p in zip(nz.amplitudes, nz.frequencies, nz.phases, strict=True)
    )
    assert nz.value(t) == pytest.approx(expect)
    assert nz.value(np.array([t, t])).shape == (2,)
    for t0, t1 in ((0.0, 1e-3), (0.37, 0.3712), (1.0, 0.9)):
        num, _ = quad(nz.value, t0, t1, limit=200, epsabs=1e-13, epsrel=1e-12)
        assert nz.integral(t0, t1) == pytest.approx(num, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"amplitudes": (1.0, 2.0), "frequencies": (1.0,), "phases": (0.0, 0.0)}, "frequencies"),
        ({"amplitudes": (1.0,), "frequencies": (1.0,), "phases": ()}, "phases"),
        ({"amplitudes": (1.0,), "frequencies": (-1.0,), "phases": (0.0,)}, "frequencies"),
        ({"amplitudes": (math.nan,), "frequencies": (1.0,), "phases": (0.0,)}, "amplitudes"),
        ({"bias": math.nan}, "bias"),
        ({"weights": (1.0, math.inf)}, "weights"),
    ],
)
def test_bad_input(kwargs, field):
    with pytest.raises(ToknetError, match=field):
        HarmonicNoise(**kwargs)


def test_weights():
    nz = HarmonicNoise(1.0, weights=(1.0, 0.5))
    assert np.allclose(nz.weight_vector(2), [1.0, 0.5])
    with pytest.raises(ToknetError, match="weights"):
        nz.weight_vector(3)
    assert HarmonicNoise(1.0).weight_vector(3).tolist() == [1.0, 1.0, 1.0]
