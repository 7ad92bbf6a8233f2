"""The library's one harmonic-noise definition (paper eq. 10, docs/design.md §3).

    φ(t) = φ₀ + Σᵢ Aᵢ sin(2π fᵢ t + ψᵢ)

``φ(t)`` is a scalar signal; on a vector channel it is applied to every component, optionally
scaled per component by ``weights`` (``None`` = all ones). Units are those of the channel it is
injected into (``state``: [rad/s²]-like derivative of the command; ``actuation``: [rad/s];
``measurement``: [rad]).

The paper's presets (``state`` channel, no bias) are in :data:`PRESETS`; get one with
:func:`noise_preset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import ToknetError

__all__ = ["HarmonicNoise", "PRESETS", "noise_preset"]


def _tuple(name: str, value: object) -> tuple[float, ...]:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ToknetError(f"{name} must be a sequence of numbers ({exc})") from None
    if arr.ndim != 1:
        raise ToknetError(f"{name} must be a 1-D sequence, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ToknetError(f"{name} contains NaN or inf")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class HarmonicNoise:
    """Harmonic noise ``φ(t) = φ₀ + Σᵢ Aᵢ sin(2π fᵢ t + ψᵢ)``.

    Attributes:
        bias: constant bias φ₀ [channel units].
        amplitudes: Aᵢ [channel units].
        frequencies: fᵢ [Hz], each ≥ 0.
        phases: ψᵢ [rad].
        weights: optional per-component scale of the whole signal on a vector channel
            (component j receives ``weights[j]·φ(t)``); ``None`` means all ones.
    """

    bias: float = 0.0
    amplitudes: tuple[float, ...] = ()
    frequencies: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        try:
            bias = float(self.bias)
        except (TypeError, ValueError):
            raise ToknetError(f"bias must be a number, got {self.bias!r}") from None
        if not math.isfinite(bias):
            raise ToknetError(f"bias must be finite, got {self.bias}")
        amps = _tuple("amplitudes", self.amplitudes)
        freqs = _tuple("frequencies", self.frequencies)
        phases = _tuple("phases", self.phases)
        if len(freqs) != len(amps):
            raise ToknetError(
                f"frequencies has {len(freqs)} entries but amplitudes has {len(amps)}"
            )
        if len(phases) != len(amps):
            raise ToknetError(f"phases has {len(phases)} entries but amplitudes has {len(amps)}")
        if any(f < 0 for f in freqs):
            raise ToknetError(f"frequencies must be >= 0 Hz, got {freqs}")
        weights = None if self.weights is None else _tuple("weights", self.weights)
        object.__setattr__(self, "bias", bias)
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "weights", weights)

    # -- evaluation ---------------------------------------------------------------------------
    def value(self, t: float | np.ndarray) -> float | np.ndarray:
        """φ(t) (before per-component weights) at time(s) ``t`` [s]; scalar in → float out."""
        tt = np.asarray(t, dtype=float)
        out = np.full(tt.shape, self.bias)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
            out = out + a * np.sin(2.0 * math.pi * f * tt + p)
        return float(out) if out.ndim == 0 else out

    def integral(self, t0: float, t1: float) -> float:
        """Analytic ``∫_{t0}^{t1} φ(t) dt`` [channel units·s] (before weights)."""
        t0, t1 = float(t0), float(t1)
        total = self.bias * (t1 - t0)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
            if f == 0.0:
                total += a * math.sin(p) * (t1 - t0)
            else:
                w = 2.0 * math.pi * f
                total += a / w * (math.cos(w * t0 + p) - math.cos(w * t1 + p))
        return total

    def weight_vector(self, size: int) -> np.ndarray:
        """The per-component weights as an array of length ``size`` (ones when ``None``)."""
        if self.weights is None:
            return np.ones(size)
        if len(self.weights) != size:
            raise ToknetError(
                f"weights has {len(self.weights)} entries but the channel has {size} components"
            )
        return np.asarray(self.weights, dtype=float)

    @property
    def max_frequency(self) -> float:
        """Largest frequency with a non-zero amplitude [Hz] (0 when none)."""
        fs = [f for a, f in zip(self.amplitudes, self.frequencies, strict=True) if a != 0.0]
        return max(fs, default=0.0)

    @property
    def is_zero(self) -> bool:
        """True when φ ≡ 0 (no bias, all amplitudes zero, or all weights zero)."""
        if self.weights is not None and all(w == 0.0 for w in self.weights):
            return True
        return self.bias == 0.0 and all(a == 0.0 for a in self.amplitudes)

    def with_bias(self, bias: float) -> HarmonicNoise:
        """A copy with bias φ₀ replaced."""
        return replace(self, bias=bias)


PRESETS: dict[str, HarmonicNoise] = {
    "none": HarmonicNoise(),
    # Sec. 3.1 (joint limits ±0.3 rad/s)
    "base": HarmonicNoise(0.0, (20.0, 30.0, 10.0), (1000.0, 500.0, 100.0), (1.5, 2.0, 5.0)),
    # Sec. 3.1.3 (joint limits ±0.6 rad/s)
    "level1": HarmonicNoise(0.0, (20.0, 30.0, 50.0), (50.0, 100.0, 200.0), (3.0, 4.0, 5.0)),
    "level2": HarmonicNoise(0.0, (200.0, 300.0, 500.0), (1000.0, 1500.0, 2000.0), (3.0, 4.0, 5.0)),
    "level3": HarmonicNoise(0.0, (500.0, 600.0, 1000.0), (2000.0, 2500.0, 4000.0), (3.0, 4.0, 5.0)),
}
"""The paper's noise presets (docs/design.md §3 table), ``state`` channel, ε = 1e-4."""


def noise_preset(name: str) -> HarmonicNoise:
    """Return the preset ``name``: ``none``, ``base``, ``level1``, ``level2`` or ``level3``."""
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise ToknetError(
            f"unknown noise preset {name!r}; known: {', '.join(PRESETS)}"
        ) from None
