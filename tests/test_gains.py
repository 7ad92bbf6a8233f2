"""Compensator gains: eigenvalues of the error system and the tuner."""

import numpy as np
import pytest

from toknet_bench.errors import ToknetError
from toknet_bench.networks import decay_rates, error_eigenvalues, tune_gains
from toknet_bench.networks.gains import KAPPA, base_step
from toknet_bench.problem.noise import noise_preset

EPS = 1e-4
BASE_F = (100.0, 500.0, 1000.0)


def test_eigenvalues_solve_characteristic_equation():
    c0, c1 = 1e4, 1e11
    lam = error_eigenvalues(EPS, BASE_F, c0, c1)
    assert lam.shape == (7,)
    for s in lam:
        char = s + c0 + EPS * c1 * sum(s / (s * s + (2 * np.pi * f) ** 2) for f in BASE_F)
        assert abs(char) <= 1e-6 * max(abs(s), c0)


def test_design_point():
    slow, fast = decay_rates(EPS, BASE_F, 1e4, 1e11)
    assert 450 < slow < 560  # docs/design.md §2: ≈ 500/s
    assert fast > 2 * np.pi * 1000


def test_tuner_respects_step_and_beats_design_point():
    g = tune_gains(EPS, BASE_F)
    h = base_step(EPS, max(BASE_F))
    assert g.fastest_mode <= KAPPA / h
    slow, fast = decay_rates(EPS, BASE_F, g.c0, g.c1)
    assert slow >= 500 and fast == pytest.approx(g.fastest_mode)
    # a smaller step lets the tuner use faster modes, never slower ones
    g3 = tune_gains(EPS, (2000.0, 2500.0, 4000.0))
    assert g3.fastest_mode <= KAPPA / base_step(EPS, 4000.0)
    assert decay_rates(EPS, (2000.0, 2500.0, 4000.0), g3.c0, g3.c1)[0] > 500


# the table of networks/gains.py's docstring: preset → (c₀, c₁, slowest [1/s], fastest [1/s])
DOC_TABLE = {
    "base": (1.26e4, 1.26e11, 541, 9.0e3),
    "level1": (2.00e3, 5.01e9, 143, 1.3e3),
    "level2": (3.98e4, 1.00e12, 977, 3.1e4),
    "level3": (3.98e4, 1.26e12, 764, 3.06e4),
}


@pytest.mark.parametrize("preset", sorted(DOC_TABLE))
def test_documented_gains_table(preset):
    c0, c1, slowest, fastest = DOC_TABLE[preset]
    fs = tuple(noise_preset(preset).frequencies)
    g = tune_gains(EPS, fs)
    assert g.c0 == pytest.approx(c0, rel=5e-3) and g.c1 == pytest.approx(c1, rel=5e-3)
    slow, fast = decay_rates(EPS, fs, g.c0, g.c1)
    assert slow == pytest.approx(slowest, abs=1.0)
    assert fast == pytest.approx(fastest, rel=0.02) and g.fastest_mode == pytest.approx(fast)


def test_tuner_bad_input():
    with pytest.raises(ToknetError, match="design_frequencies"):
        tune_gains(EPS, (-1.0,))
    with pytest.raises(ToknetError, match="epsilon"):
        tune_gains(0.0, BASE_F)
    with pytest.raises(ToknetError, match="gains"):
        tune_gains(EPS, (4000.0,), h=1e-3)  # step cannot carry a 4 kHz internal model
