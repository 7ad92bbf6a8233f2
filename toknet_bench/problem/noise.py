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
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from ..errors import ToknetError

__all__ = [
    "CHANNELS", "ActuationNoise", "HarmonicNoise", "MeasurementNoise", "NoiseChannel",
    "NoiseSpec", "PRESETS", "StateNoise", "make_channel", "noise_preset",
]

#: The places a noise enters the loop (docs/design.md §3).
CHANNELS = ("state", "actuation", "measurement")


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


# -- where a noise enters the closed loop (docs/design.md §3) ---------------------------------


@dataclass(frozen=True)
class NoiseSpec:
    """Where the noise goes and what it is (docs/design.md §3).

    Attributes:
        noise: the harmonic noise (units of its channel).
        channel: ``state`` | ``actuation`` [rad/s] | ``measurement`` [rad].
        name: label for reports.
    """

    noise: HarmonicNoise = field(default_factory=HarmonicNoise)
    channel: str = "state"
    name: str = "none"

    def __post_init__(self) -> None:
        if self.channel not in CHANNELS:
            raise ToknetError(
                f"unknown noise channel {self.channel!r}; known: {', '.join(CHANNELS)}"
            )


class Command(Protocol):
    """What a channel reads of a controller's step output
    (:class:`~toknet_bench.loop.controllers.StepOutput`)."""

    dtheta: np.ndarray  # ∫θ̇ dt over the period [rad]
    thetadot_min: np.ndarray  # the command's θ̇ extremes over the period [rad/s]
    thetadot_max: np.ndarray


class NoiseChannel:
    """Where a noise enters the loop; this base class is the noise-free loop.

    The loop asks a channel three things: the θ the controller sees (:meth:`measure`), the
    noise its command meets on the way to the joints (:attr:`state_noise`: the ε-lag of QP
    solvers, the networks' own ODE), and the applied motion (:meth:`actuate`).
    """

    #: The noise given to :meth:`Controller.step` (None = none).
    state_noise: HarmonicNoise | None = None

    def measure(self, q: np.ndarray, t: float) -> np.ndarray:
        """The θ [rad] the controller sees at time ``t`` [s]: ``q`` itself (the same object)
        when its view is exact."""
        return q

    def actuate(
        self, out: Command, t: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The applied ∫θ̇ dt [rad] over [t, t + dt] and the applied θ̇'s extremes [rad/s]."""
        return out.dtheta, out.thetadot_min, out.thetadot_max


class StateNoise(NoiseChannel):
    """φ(t) added to the derivative of the command (paper eq. (10))."""

    def __init__(self, noise: HarmonicNoise) -> None:
        self.state_noise = noise


class ActuationNoise(NoiseChannel):
    """φ(t) [rad/s] added to the applied joint velocity, weighted per joint."""

    def __init__(self, noise: HarmonicNoise, n: int, dt: float) -> None:
        self.noise = noise
        self.weights = noise.weight_vector(n)
        #: Offsets [s] in a period where φ is sampled for the applied θ̇'s extremes.
        self.samples = np.linspace(0.0, dt, max(9, math.ceil(dt * noise.max_frequency * 16) + 1))

    def actuate(
        self, out: Command, t: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w, phi = self.weights, self.noise
        dtheta = out.dtheta + w * phi.integral(t, t + dt)
        vals = phi.value(t + self.samples)
        low, high = w * vals.min(), w * vals.max()
        return (
            dtheta,
            out.thetadot_min + np.minimum(low, high),
            out.thetadot_max + np.maximum(low, high),
        )


class MeasurementNoise(NoiseChannel):
    """φ(t) [rad] added to the θ the controller sees, weighted per joint."""

    def __init__(self, noise: HarmonicNoise, n: int) -> None:
        self.noise = noise
        self.weights = noise.weight_vector(n)

    def measure(self, q: np.ndarray, t: float) -> np.ndarray:
        return q + self.weights * self.noise.value(t)


def make_channel(spec: NoiseSpec, n: int, dt: float) -> NoiseChannel:
    """The channel of ``spec`` for ``n`` joints and control period ``dt`` [s]."""
    phi = spec.noise
    if phi.is_zero:
        return NoiseChannel()
    if spec.channel == "state":
        return StateNoise(phi)
    if spec.channel == "actuation":
        return ActuationNoise(phi, n, dt)
    return MeasurementNoise(phi, n)
