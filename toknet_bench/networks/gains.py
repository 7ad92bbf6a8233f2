"""Gains (c₀, c₁) of the harmonic-noise compensator of paper eq. (11) (docs/design.md §2).

With ``e = εw + μ₀ − εφ₀/c₀`` every component of the compensated network obeys the linear
error system (the network's own ξ cancels out)::

    ė   = −c₀ e − ε Σᵢ (μᵢ − φᵢ)
    μ̇ᵢ  = ηᵢ' + c₁ e            (ηᵢ' = ηᵢ − φ̇ᵢ + εc₁φ₀/c₀)
    η̇ᵢ' = −ωᵢ² (μᵢ − φᵢ)         ωᵢ = 2π fᵢ

i.e. ``x' = A x`` with ``x = [e, μ₁−φ₁ … μ_p−φ_p, η₁' … η_p']`` and

    A = [[−c₀, −ε … −ε, 0 … 0],
         [ c₁,  0,       I   ],
         [ 0,  −diag(ωᵢ²), 0 ]]

Its characteristic equation is ``s + c₀ + εc₁ Σᵢ s/(s² + ωᵢ²) = 0``. The slowest decay rate
``min(−Re λ)`` is how fast the internal models lock onto the noise; the fastest modulus
``max |λ|`` is what the fixed integration step must carry.

Paper gives no values for c₀, c₁. :func:`tune_gains` picks them by a log-grid scan: among the
pairs whose fastest mode fits the integration step (``max|λ| ≤ κ/h``, κ = 0.25 for RK4), take
the best slowest decay rate, then — for margin — the pair with the smallest fastest mode among
those within 5 % of that best rate. The step it assumes by default is the one the networks
need anyway without the compensator, ``h₀ = min(ε/20, 1/(40 f_max))`` (see
:func:`base_step`), so the compensator never forces a smaller step. For ε = 1e-4 this gives
(0.1-decade grid, ε = 1e-4; tests/test_gains.py checks this table):

=========  =====================  =========  =========  ================  =============
preset     fᵢ [Hz]                c₀         c₁         slowest [1/s]     fastest [1/s]
=========  =====================  =========  =========  ================  =============
base       100, 500, 1000         1.26e4     1.26e11    541               9.0e3
level1     50, 100, 200           2.00e3     5.01e9     143               1.3e3
level2     1000, 1500, 2000       3.98e4     1.00e12    977               3.1e4
level3     2000, 2500, 4000       3.98e4     1.26e12    764               3.06e4
=========  =====================  =========  =========  ================  =============

in line with the first eigenvalue scan (docs/validation.md, "The networks": c₀ ≈ 1e4,
c₁ ≈ 1e11 → ≈ 500/s for the base frequencies). The slowest rate saturates (≈ 540/s for
the base frequencies however large the gains), so bigger gains would only cost step size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ToknetError

#: Largest |λ|·h the RK4 step is allowed to carry (stability is 2.78 real, 2.83 imaginary;
#: 0.25 keeps the local error of the fastest mode ≲ 1e-5).
KAPPA = 0.25
#: Fine steps per period of the fastest noise / design harmonic.
POINTS_PER_PERIOD = 40
#: Fine steps per ε for the network's own dynamics (more when ‖Υ‖² > 1); 20 keeps RK4 within
#: 1e-6 relative of solve_ivp (tests/test_networks.py).
STEPS_PER_EPS = 20


def base_step(epsilon: float, max_frequency: float = 0.0) -> float:
    """Step [s] the networks need without a compensator: ``min(ε/20, 1/(40 f_max))``."""
    h = epsilon / STEPS_PER_EPS
    if max_frequency > 0:
        h = min(h, 1.0 / (POINTS_PER_PERIOD * max_frequency))
    return h


def _check(epsilon: float, frequencies: tuple[float, ...]) -> tuple[float, ...]:
    if not (math.isfinite(epsilon) and epsilon > 0):
        raise ToknetError(f"epsilon must be a finite number > 0, got {epsilon}")
    fs = tuple(float(f) for f in frequencies)
    if any(not math.isfinite(f) or f <= 0 for f in fs):
        raise ToknetError(f"design_frequencies must be finite and > 0 Hz, got {fs}")
    return fs


def error_system_matrix(
    epsilon: float, frequencies: tuple[float, ...], c0: float, c1: float
) -> np.ndarray:
    """The matrix ``A`` (1+2p square) of the compensator's linear error system (module doc)."""
    fs = _check(epsilon, tuple(frequencies))
    p = len(fs)
    A = np.zeros((1 + 2 * p, 1 + 2 * p))
    A[0, 0] = -c0
    for i, f in enumerate(fs):
        mu, eta = 1 + i, 1 + p + i
        A[0, mu] = -epsilon
        A[mu, 0] = c1
        A[mu, eta] = 1.0
        A[eta, mu] = -((2.0 * math.pi * f) ** 2)
    return A


def error_eigenvalues(
    epsilon: float, frequencies: tuple[float, ...], c0: float, c1: float
) -> np.ndarray:
    """Eigenvalues [1/s] of the compensator's error system for (ε, fᵢ [Hz], c₀, c₁)."""
    return np.linalg.eigvals(error_system_matrix(epsilon, frequencies, c0, c1))


def decay_rates(
    epsilon: float, frequencies: tuple[float, ...], c0: float, c1: float
) -> tuple[float, float]:
    """(slowest decay rate ``min −Re λ``, fastest modulus ``max |λ|``), both [1/s]."""
    lam = error_eigenvalues(epsilon, frequencies, c0, c1)
    return float(-lam.real.max()), float(np.abs(lam).max())


@dataclass(frozen=True)
class Gains:
    """Compensator gains and the fastest mode of the resulting error system.

    Attributes:
        c0: gain c₀ [1/s]. c1: gain c₁ [1/s²·(1/ε)]. fastest_mode: max |λ| [1/s] (what the
        integration step must carry; :func:`decay_rates` gives the slowest rate too).
    """

    c0: float
    c1: float
    fastest_mode: float


@lru_cache(maxsize=256)
def _tune(epsilon: float, fs: tuple[float, ...], max_mode: float) -> Gains:
    if not fs:
        c0 = 0.95 * max_mode
        return Gains(c0, 0.0, c0)
    c0s = 10.0 ** np.arange(0.0, 8.01, 0.1)
    c1s = 10.0 ** np.arange(4.0, 16.01, 0.1)
    rows = []
    for c0 in c0s:
        if c0 > max_mode:
            break
        for c1 in c1s:
            slow, fast = decay_rates(epsilon, fs, c0, c1)
            if fast <= max_mode and slow > 0:
                rows.append((slow, fast, c0, c1))
            elif fast > max_mode:
                break  # fastest mode grows with c₁
    if not rows:
        raise ToknetError(
            f"no compensator gains fit the step: design frequencies {fs} Hz need modes above "
            f"{max_mode:.3g}/s; lower h or the frequencies"
        )
    best = max(r[0] for r in rows)
    _, fast, c0, c1 = min((r for r in rows if r[0] >= 0.95 * best), key=lambda r: r[1])
    return Gains(float(c0), float(c1), fast)


def tune_gains(
    epsilon: float, frequencies: tuple[float, ...], h: float | None = None
) -> Gains:
    """Pick (c₀, c₁) maximizing the slowest decay rate with ``max|λ| ≤ KAPPA/h``.

    Args:
        epsilon: convergence scale ε [s].
        frequencies: design frequencies fᵢ [Hz] (may be empty: bias-only compensator,
            then c₀ = 0.95·KAPPA/h and c₁ = 0).
        h: integration step the gains must fit [s]; default :func:`base_step` for ε and the
            highest design frequency.
    """
    fs = _check(epsilon, tuple(frequencies))
    if h is None:
        h = base_step(epsilon, max(fs, default=0.0))
    if not (math.isfinite(h) and h > 0):
        raise ToknetError(f"h must be a finite number > 0, got {h}")
    return _tune(float(epsilon), tuple(sorted(fs)), float(KAPPA / h))
