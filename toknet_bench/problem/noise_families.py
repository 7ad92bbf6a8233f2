"""The noise families beside the harmonic one (docs/design.md §3 "Noise families").

Each is a frozen dataclass behind :class:`~.noise.NoiseSignal`'s interface, its parameters in
channel units (u: the channel's unit), its suite-file ``kind`` in brackets:

* :class:`ConstantNoise` [``constant``]: φ = φ₀ (``bias`` [u]);
* :class:`RampNoise` [``ramp``]: φ = φ₀ + c·t (``bias`` [u], ``slope`` c [u/s]);
* :class:`UniformNoise` [``uniform``]: bounded uniform random noise held over a sample
  period: φ = B·u_k on [kP, (k+1)P), u_k i.i.d. U(−1, 1) (``bound`` B [u], ``period`` P [s],
  ``seed``); mean 0, variance B²/3;
* :class:`ColoredNoise` [``colored``]: Gaussian noise with PSD ∝ 1/f^β on ``band`` =
  [f_lo, f_hi] [Hz] and RMS ``rms`` [u] (β = ``beta`` ∈ [0, 2]: 0 white, 1 pink, 2 brown),
  ``seed``: Gaussian Fourier coefficients of standard deviation ∝ f^(−β/2) on the bins k/T in
  the band (Timmer & König 1995), summed by one inverse FFT on a grid of
  :data:`COLORED_SAMPLES_PER_PERIOD` points per period of f_hi, scaled to the RMS exactly over
  its period T (≥ :data:`COLORED_LOW_PERIODS` periods of f_lo) and linearly interpolated
  between grid points; periodic with period T;
* :class:`ChirpNoise` [``chirp``]: φ = A sin θ(t), θ = 2π(f₀t + ḟt²/2) + ψ + σ_ψ W(t), the
  exact phase of the linear chirp f(t) = f₀ + ḟt and an optional random-walk phase
  (``amplitude`` A [u], ``frequency`` f₀ [Hz], ``rate`` ḟ [Hz/s], ``phase`` ψ [rad],
  ``phase_walk`` σ_ψ [rad/√s], 0 = none, ``seed``);
* :class:`RandomWalkNoise` [``random-walk``]: a random-walk bias φ = σ W(t), W(0) = 0
  (``sigma`` σ [u/√s], ``seed``);
* :class:`NoiseSum` (a suite's ``terms = [...]``): any sum of them, harmonic terms included.

W is a standard Brownian motion sampled every :data:`WALK_STEP` and linearly interpolated.
A random family's realization is a function of its parameters and ``seed`` alone, drawn in
blocks from ``numpy.random.default_rng([stream, seed, block])`` (one stream per family): the
same bit for bit in every process and on every executor, whatever the run's length, and
the same for every solver; ``scaled`` keeps the realization (× a) and ``frequency_scaled``
compresses it in time. Random families are defined for t ≥ 0 (t < 0 reads t = 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np

from ..errors import ToknetError
from .noise import HarmonicNoise, NoiseSignal, _number, _tuple

__all__ = [
    "COLORED_LOW_PERIODS", "COLORED_MAX_POINTS", "COLORED_SAMPLES_PER_PERIOD", "KINDS",
    "WALK_STEP", "ChirpNoise", "ColoredNoise", "ConstantNoise", "NoiseSum", "RampNoise",
    "RandomWalkNoise", "UniformNoise", "make_noise",
]

#: Sample interval [s] of the Brownian motions W (random-walk bias, chirp phase walk).
WALK_STEP = 1e-4
#: Grid points of a coloured noise per period of its band's upper frequency.
COLORED_SAMPLES_PER_PERIOD = 16
#: A coloured noise's period holds at least this many periods of its band's lower frequency.
COLORED_LOW_PERIODS = 16
#: Most grid points of a coloured noise (its band's f_hi/f_lo is bounded by it).
COLORED_MAX_POINTS = 2**22
#: Samples per generator block of the held uniform and the random walks.
_BLOCK = 4096
#: One generator stream per family, so that equal seeds of two families do not correlate.
_STREAM = {"uniform": 1, "colored": 2, "random-walk": 3, "chirp": 4}
#: Gauss–Legendre nodes and weights on [−1, 1] of the chirp's integral.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(10)


def _seed(value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise ToknetError(f"seed must be an integer >= 0, got {value!r}")
    return int(value)


def _out(t: Any, values: np.ndarray) -> float | np.ndarray:
    """Scalar in → float out (the interface's convention)."""
    return float(values) if np.ndim(t) == 0 else values


def _pairs(t0: Any, t1: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(t0, dtype=float), np.asarray(t1, dtype=float)


# -- the generators: blocks of a seeded stream, cached per process ------------------------------


class _Sequence:
    """i.i.d. samples x_k (k ≥ 0) of one stream and seed, grown a block at a time, with the
    prefix sums ``cum[k] = Σ_{i<k} x_i``; ``normal``: N(0, 1), else U(−1, 1)."""

    def __init__(self, stream: int, seed: int, normal: bool) -> None:
        self.stream, self.seed, self.normal = stream, seed, normal
        self.x = np.empty(0)
        self.cum = np.zeros(1)

    def upto(self, k: int) -> None:
        """Make sure x_0 … x_k exist."""
        have = self.x.shape[0] // _BLOCK
        need = k // _BLOCK + 1
        if need <= have:
            return
        blocks = [self.x]
        for b in range(have, need):
            rng = np.random.default_rng([self.stream, self.seed, b])
            blocks.append(rng.standard_normal(_BLOCK) if self.normal
                          else rng.uniform(-1.0, 1.0, _BLOCK))
        self.x = np.concatenate(blocks)
        self.cum = np.concatenate([[0.0], np.cumsum(self.x)])


@lru_cache(maxsize=32)
def _sequence(stream: int, seed: int, normal: bool) -> _Sequence:
    return _Sequence(stream, seed, normal)


class _Walk:
    """The standard Brownian motion W of one stream and seed on the grid k·:data:`WALK_STEP`
    (W₀ = 0, increments √δ·N(0, 1)), linearly interpolated, and its exact integral."""

    def __init__(self, stream: int, seed: int) -> None:
        self.seq = _sequence(stream, seed, True)
        self._w = np.zeros(1)  # W_k
        self._iw = np.zeros(1)  # ∫_0^{kδ} W dt

    def _grid(self, k: int) -> None:
        """Make sure W_0 … W_{k+1} exist."""
        if self._w.shape[0] > k + 1:
            return
        self.seq.upto(k + 1)
        self._w = self.seq.cum * math.sqrt(WALK_STEP)
        cells = 0.5 * WALK_STEP * (self._w[1:] + self._w[:-1])
        self._iw = np.concatenate([[0.0], np.cumsum(cells)])

    def _cell(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        u = np.maximum(np.asarray(t, dtype=float), 0.0) / WALK_STEP
        k = np.floor(u).astype(np.int64)
        self._grid(int(k.max(initial=0)))
        return k, u - k

    def value(self, t: Any) -> np.ndarray:
        """W(t)."""
        k, f = self._cell(t)
        w = self._w
        return w[k] + f * (w[k + 1] - w[k])

    def primitive(self, t: Any) -> np.ndarray:
        """∫_0^t W dt (exact for the linear interpolant)."""
        k, f = self._cell(t)
        w = self._w
        return self._iw[k] + WALK_STEP * (f * w[k] + 0.5 * f * f * (w[k + 1] - w[k]))


@lru_cache(maxsize=32)
def _walk(stream: int, seed: int) -> _Walk:
    return _Walk(stream, seed)


# -- deterministic families ----------------------------------------------------------------------


@dataclass(frozen=True)
class ConstantNoise(NoiseSignal):
    """Constant noise φ = ``bias`` [u] (kind ``constant``); ``weights`` as every family's."""

    kind: ClassVar[str] = "constant"
    bias: float = 0.0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bias", _number("bias", self.bias))
        self._check_weights()

    def value(self, t: Any) -> float | np.ndarray:
        return _out(t, np.full(np.shape(t), self.bias))

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        return _out(a + b, self.bias * (b - a))

    @property
    def silent(self) -> bool:
        return self.bias == 0.0

    def scaled(self, a: float) -> ConstantNoise:
        return replace(self, bias=self.bias * a)

    def parameters(self) -> dict[str, Any]:
        return {"bias": self.bias}

    def kernel_parts(self) -> tuple[HarmonicNoise | None, NoiseSignal | None]:
        """In closed form (the kernels' bias)."""
        return HarmonicNoise(self.bias), None


@dataclass(frozen=True)
class RampNoise(NoiseSignal):
    """Ramp φ = ``bias`` + ``slope``·t ([u], [u/s]; kind ``ramp``)."""

    kind: ClassVar[str] = "ramp"
    bias: float = 0.0
    slope: float = 0.0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bias", _number("bias", self.bias))
        object.__setattr__(self, "slope", _number("slope", self.slope))
        self._check_weights()

    def value(self, t: Any) -> float | np.ndarray:
        return _out(t, self.bias + self.slope * np.asarray(t, dtype=float))

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        d = b - a
        return _out(a + b, self.bias * d + self.slope * d * (0.5 * (a + b)))

    @property
    def silent(self) -> bool:
        return self.bias == 0.0 and self.slope == 0.0

    def scaled(self, a: float) -> RampNoise:
        return replace(self, bias=self.bias * a, slope=self.slope * a)

    def parameters(self) -> dict[str, Any]:
        return {"bias": self.bias, "slope": self.slope}


# -- random families ------------------------------------------------------------------------------


@dataclass(frozen=True)
class UniformNoise(NoiseSignal):
    """Bounded uniform random noise held over ``period`` P [s]: φ = ``bound``·u_k on
    [kP, (k+1)P), u_k i.i.d. U(−1, 1) of ``seed`` (kind ``uniform``); |φ| ≤ bound [u], mean 0,
    variance bound²/3. The integrators resolve its sample rate 1/P."""

    kind: ClassVar[str] = "uniform"
    bound: float = 0.0
    period: float = 1e-3
    seed: int = 0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "bound", _number("bound", self.bound, low=0.0))
        object.__setattr__(self, "period", _number("period", self.period, low=0.0, closed=False))
        object.__setattr__(self, "seed", _seed(self.seed))
        self._check_weights()

    def _cell(self, t: Any) -> tuple[np.ndarray, np.ndarray, _Sequence]:
        u = np.maximum(np.asarray(t, dtype=float), 0.0) / self.period
        k = np.floor(u).astype(np.int64)
        seq = _sequence(_STREAM["uniform"], self.seed, False)
        seq.upto(int(k.max(initial=0)))
        return k, u - k, seq

    def value(self, t: Any) -> float | np.ndarray:
        k, _, seq = self._cell(t)
        return _out(t, self.bound * seq.x[k])

    def _primitive(self, t: Any) -> np.ndarray:
        """∫_0^t φ dt / (bound·P)."""
        k, f, seq = self._cell(t)
        return seq.cum[k] + f * seq.x[k]

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        ka, kb = (np.floor(np.maximum(x, 0.0) / self.period) for x in (a, b))
        same = ka == kb  # one held value: no difference of two sums
        d = np.where(same, np.maximum(b, 0.0) - np.maximum(a, 0.0), 0.0) * self.value(a)
        total = self.bound * self.period * (self._primitive(b) - self._primitive(a))
        return _out(a + b, np.where(same, d, total))

    def frequency_bound(self, t: float = 0.0) -> float:
        return 1.0 / self.period

    @property
    def has_frequencies(self) -> bool:
        return True

    @property
    def silent(self) -> bool:
        return self.bound == 0.0

    def scaled(self, a: float) -> UniformNoise:
        return replace(self, bound=self.bound * abs(a))

    def frequency_scaled(self, f: float) -> UniformNoise:
        return replace(self, period=self.period / f)

    def parameters(self) -> dict[str, Any]:
        return {"bound": self.bound, "period": self.period, "seed": self.seed}


def colored_points(band: tuple[float, float]) -> int:
    """Grid points N of a coloured noise on ``band`` [Hz] (a power of two): its period
    N/(16 f_hi) holds at least :data:`COLORED_LOW_PERIODS` periods of f_lo (and N ≥ 4096);
    ToknetError past :data:`COLORED_MAX_POINTS`."""
    lo, hi = band
    need = COLORED_SAMPLES_PER_PERIOD * COLORED_LOW_PERIODS * hi / lo
    n = max(4096, 1 << math.ceil(math.log2(need)))
    if n > COLORED_MAX_POINTS:
        raise ToknetError(
            f"band [{lo:g}, {hi:g}] Hz is too wide: f_hi/f_lo = {hi / lo:g} needs {n} grid "
            f"points; at most {COLORED_MAX_POINTS} (f_hi/f_lo <= "
            f"{COLORED_MAX_POINTS / (COLORED_SAMPLES_PER_PERIOD * COLORED_LOW_PERIODS):g})")
    return n


@lru_cache(maxsize=8)
def _colored_unit(beta: float, ratio: float, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit-RMS realization x (n,) on the grid of spacing 1/16 in units of 1/f_hi (band
    [ratio, 1]) and its cumulative trapezoid integral (n + 1,) over one period."""
    period = n / COLORED_SAMPLES_PER_PERIOD  # in units of 1/f_hi
    f = np.arange(n // 2 + 1) / period
    inband = (f >= ratio * (1 - 1e-12)) & (f <= 1.0 + 1e-12)
    rng = np.random.default_rng([_STREAM["colored"], seed])
    coef = rng.standard_normal((2, int(inband.sum())))
    spec = np.zeros(n // 2 + 1, dtype=complex)
    spec[inband] = (coef[0] + 1j * coef[1]) * f[inband] ** (-0.5 * beta)
    x = np.fft.irfft(spec, n)
    x /= math.sqrt(float(np.mean(x * x)))
    ring = np.append(x, x[0])
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (ring[1:] + ring[:-1]))])
    return x, cum


@dataclass(frozen=True)
class ColoredNoise(NoiseSignal):
    """Gaussian noise of PSD ∝ 1/f^``beta`` on ``band`` = (f_lo, f_hi) [Hz] with RMS ``rms``
    [u] over its period, realized from ``seed`` (kind ``colored``; the module docstring)."""

    kind: ClassVar[str] = "colored"
    rms: float = 0.0
    beta: float = 0.0
    band: tuple[float, float] = (1.0, 100.0)
    seed: int = 0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rms", _number("rms", self.rms, low=0.0))
        beta = _number("beta", self.beta, low=0.0)
        if beta > 2.0:
            raise ToknetError(f"beta must be in [0, 2] (0 white, 1 pink, 2 brown), got {beta:g}")
        object.__setattr__(self, "beta", beta)
        band = _tuple("band", self.band)
        if len(band) != 2 or not 0.0 < band[0] < band[1]:
            raise ToknetError(f"band must be [f_lo, f_hi] with 0 < f_lo < f_hi [Hz], got {band}")
        object.__setattr__(self, "band", band)
        object.__setattr__(self, "seed", _seed(self.seed))
        colored_points(band)
        self._check_weights()

    @property
    def points(self) -> int:
        """Grid points N of one period (:func:`colored_points`)."""
        return colored_points(self.band)

    @property
    def realized_period(self) -> float:
        """The realization's period T [s]."""
        return self.points / (COLORED_SAMPLES_PER_PERIOD * self.band[1])

    def _unit(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.band
        return _colored_unit(self.beta, lo / hi, self.points, self.seed)

    def _grid(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(whole periods, grid index, fraction) of t, and the grid's x."""
        x, _ = self._unit()
        n = x.shape[0]
        u = np.asarray(t, dtype=float) * (COLORED_SAMPLES_PER_PERIOD * self.band[1])
        whole = np.floor(u / n)
        r = u - whole * n
        i = np.minimum(np.floor(r).astype(np.int64), n - 1)
        return whole, i, r - i, x

    def value(self, t: Any) -> float | np.ndarray:
        _, i, f, x = self._grid(t)
        nxt = x[(i + 1) % x.shape[0]]
        return _out(t, self.rms * (x[i] + f * (nxt - x[i])))

    def _primitive(self, t: Any) -> np.ndarray:
        """∫_0^t φ dt in grid units (÷ rms, × grid spacing)."""
        whole, i, f, x = self._grid(t)
        _, cum = self._unit()
        nxt = x[(i + 1) % x.shape[0]]
        return whole * cum[-1] + cum[i] + f * x[i] + 0.5 * f * f * (nxt - x[i])

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        step = 1.0 / (COLORED_SAMPLES_PER_PERIOD * self.band[1])
        return _out(a + b, self.rms * step * (self._primitive(b) - self._primitive(a)))

    def frequency_bound(self, t: float = 0.0) -> float:
        return self.band[1]

    @property
    def has_frequencies(self) -> bool:
        return True

    @property
    def silent(self) -> bool:
        return self.rms == 0.0

    def scaled(self, a: float) -> ColoredNoise:
        return replace(self, rms=self.rms * abs(a))

    def frequency_scaled(self, f: float) -> ColoredNoise:
        return replace(self, band=(self.band[0] * f, self.band[1] * f))

    def parameters(self) -> dict[str, Any]:
        return {"rms": self.rms, "beta": self.beta, "band": self.band, "seed": self.seed}


@dataclass(frozen=True)
class ChirpNoise(NoiseSignal):
    """Harmonic noise of drifting frequency (kind ``chirp``): φ = ``amplitude``·sin θ(t),
    θ = 2π(f₀t + ḟt²/2) + ψ + σ_ψ W(t) with f₀ = ``frequency`` [Hz], ḟ = ``rate`` [Hz/s],
    ψ = ``phase`` [rad], σ_ψ = ``phase_walk`` [rad/√s] (0: none) and W the Brownian motion
    of ``seed``. Its integral: 10-point Gauss–Legendre on pieces of at most π/2 of phase,
    split at W's grid points (exact to rounding: θ is quadratic on each piece)."""

    kind: ClassVar[str] = "chirp"
    amplitude: float = 0.0
    frequency: float = 0.0
    rate: float = 0.0
    phase: float = 0.0
    phase_walk: float = 0.0
    seed: int = 0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _number("amplitude", self.amplitude))
        object.__setattr__(self, "frequency", _number("frequency", self.frequency, low=0.0))
        object.__setattr__(self, "rate", _number("rate", self.rate))
        object.__setattr__(self, "phase", _number("phase", self.phase))
        object.__setattr__(self, "phase_walk", _number("phase_walk", self.phase_walk, low=0.0))
        object.__setattr__(self, "seed", _seed(self.seed))
        self._check_weights()

    def _walk(self) -> _Walk | None:
        return _walk(_STREAM["chirp"], self.seed) if self.phase_walk > 0 else None

    def theta(self, t: Any) -> np.ndarray:
        """The phase θ(t) [rad]."""
        tt = np.asarray(t, dtype=float)
        th = 2.0 * math.pi * (self.frequency * tt + 0.5 * self.rate * tt * tt) + self.phase
        walk = self._walk()
        return th if walk is None else th + self.phase_walk * walk.value(tt)

    def instantaneous_frequency(self, t: Any) -> np.ndarray:
        """f(t) = f₀ + ḟt [Hz] (without the phase walk)."""
        return self.frequency + self.rate * np.asarray(t, dtype=float)

    def value(self, t: Any) -> float | np.ndarray:
        return _out(t, self.amplitude * np.sin(self.theta(t)))

    def _integral1(self, t0: float, t1: float) -> float:
        if t1 < t0:
            return -self._integral1(t1, t0)
        if t1 == t0 or self.amplitude == 0.0:
            return 0.0
        walk = self._walk()
        pts = np.array([t0, t1])
        if walk is not None:  # θ is quadratic between W's grid points
            k0, k1 = math.floor(max(t0, 0.0) / WALK_STEP) + 1, math.ceil(t1 / WALK_STEP)
            inner = np.arange(k0, max(k0, k1)) * WALK_STEP
            pts = np.concatenate([[t0], inner[(inner > t0) & (inner < t1)], [t1]])
        a, b = pts[:-1], pts[1:]
        fmax = np.maximum(np.abs(self.instantaneous_frequency(a)),
                          np.abs(self.instantaneous_frequency(b)))
        adv = 2.0 * math.pi * fmax * (b - a)
        if walk is not None:
            adv = adv + self.phase_walk * np.abs(walk.value(b) - walk.value(a))
        m = np.maximum(1, np.ceil(adv / (0.5 * math.pi))).astype(np.int64)
        idx = np.repeat(np.arange(a.shape[0]), m)
        j = np.arange(idx.shape[0]) - np.repeat(np.cumsum(m) - m, m)
        width = (b - a)[idx] / m[idx]
        start = a[idx] + width * j
        x = start[:, None] + (0.5 * width)[:, None] * (_GL_X + 1.0)
        weights = (0.5 * width)[:, None] * _GL_W
        return float(self.amplitude * np.sum(weights * np.sin(self.theta(x))))

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        if np.ndim(t0) == 0 and np.ndim(t1) == 0:
            return self._integral1(float(t0), float(t1))
        a, b = np.broadcast_arrays(*_pairs(t0, t1))
        return np.array([self._integral1(float(x), float(y)) for x, y in zip(a.ravel(), b.ravel(),
                                                                              strict=True)]
                        ).reshape(a.shape)

    def frequency_bound(self, t: float = 0.0) -> float:
        """max(|f(0)|, |f(t)|), plus 4 σ of the phase walk's frequency on its grid."""
        f = max(abs(self.frequency), abs(self.frequency + self.rate * max(t, 0.0)))
        if self.phase_walk > 0:
            f += 4.0 * self.phase_walk / math.sqrt(WALK_STEP) / (2.0 * math.pi)
        return f

    @property
    def design_frequencies(self) -> tuple[float, ...]:
        """The start frequency f₀ (the chirp's frequency at t = 0)."""
        return (self.frequency,) if self.amplitude != 0.0 and self.frequency > 0 else ()

    @property
    def has_frequencies(self) -> bool:
        return True

    @property
    def silent(self) -> bool:
        return self.amplitude == 0.0

    def scaled(self, a: float) -> ChirpNoise:
        return replace(self, amplitude=self.amplitude * a)

    def frequency_scaled(self, f: float) -> ChirpNoise:
        """f(t) × ``f`` at every t: f₀ and ḟ × f."""
        return replace(self, frequency=self.frequency * f, rate=self.rate * f)

    def parameters(self) -> dict[str, Any]:
        return {"amplitude": self.amplitude, "frequency": self.frequency, "rate": self.rate,
                "phase": self.phase, "phase_walk": self.phase_walk, "seed": self.seed}


@dataclass(frozen=True)
class RandomWalkNoise(NoiseSignal):
    """A random-walk bias φ = ``sigma``·W(t) [u], W the Brownian motion of ``seed``
    (kind ``random-walk``; ``sigma`` [u/√s]); φ(0) = 0, Var φ(t) = σ²t at the grid points."""

    kind: ClassVar[str] = "random-walk"
    sigma: float = 0.0
    seed: int = 0
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _number("sigma", self.sigma, low=0.0))
        object.__setattr__(self, "seed", _seed(self.seed))
        self._check_weights()

    def value(self, t: Any) -> float | np.ndarray:
        return _out(t, self.sigma * _walk(_STREAM["random-walk"], self.seed).value(t))

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        walk = _walk(_STREAM["random-walk"], self.seed)
        return _out(a + b, self.sigma * (walk.primitive(b) - walk.primitive(a)))

    @property
    def silent(self) -> bool:
        return self.sigma == 0.0

    def scaled(self, a: float) -> RandomWalkNoise:
        return replace(self, sigma=self.sigma * abs(a))

    def parameters(self) -> dict[str, Any]:
        return {"sigma": self.sigma, "seed": self.seed}


# -- sums -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class NoiseSum(NoiseSignal):
    """φ = Σ of ``terms`` (any families, harmonic ones included; a suite's ``terms = [...]``);
    ``weights`` scale the sum (the terms have none)."""

    kind: ClassVar[str] = "sum"
    terms: tuple[NoiseSignal, ...] = ()
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        flat: list[NoiseSignal] = []
        for i, term in enumerate(tuple(self.terms)):
            if not isinstance(term, NoiseSignal):
                raise ToknetError(f"terms[{i}] must be a noise, got {type(term).__name__}")
            if term.weights is not None:
                raise ToknetError(f"terms[{i}] has weights; give them to the sum")
            flat.extend(term.terms if isinstance(term, NoiseSum) else (term,))
        if not flat:
            raise ToknetError("terms must not be empty")
        object.__setattr__(self, "terms", tuple(flat))
        self._check_weights()

    def value(self, t: Any) -> float | np.ndarray:
        return _out(t, sum((np.asarray(x.value(t), dtype=float) for x in self.terms),
                           np.zeros(np.shape(t))))

    def integral(self, t0: Any, t1: Any) -> float | np.ndarray:
        a, b = _pairs(t0, t1)
        return _out(a + b, sum((np.asarray(x.integral(a, b), dtype=float) for x in self.terms),
                               np.zeros(np.broadcast(a, b).shape)))

    def frequency_bound(self, t: float = 0.0) -> float:
        return max(x.frequency_bound(t) for x in self.terms)

    @property
    def design_frequencies(self) -> tuple[float, ...]:
        return tuple(dict.fromkeys(f for x in self.terms for f in x.design_frequencies))

    @property
    def has_frequencies(self) -> bool:
        return any(x.has_frequencies for x in self.terms)

    @property
    def silent(self) -> bool:
        return all(x.silent for x in self.terms)

    def scaled(self, a: float) -> NoiseSum:
        return replace(self, terms=tuple(x.scaled(a) for x in self.terms))

    def frequency_scaled(self, f: float) -> NoiseSum:
        return replace(self, terms=tuple(x.frequency_scaled(f) for x in self.terms))

    def parameters(self) -> dict[str, Any]:
        return {"terms": [{"kind": x.kind, **x.parameters()} for x in self.terms]}

    def kernel_parts(self) -> tuple[HarmonicNoise | None, NoiseSignal | None]:
        """The terms' closed forms merged into one harmonic noise, the rest summed."""
        closed, rest = [], []
        for x in self.terms:
            c, r = x.kernel_parts()
            closed += [c] if c is not None else []
            rest += [r] if r is not None else []
        merged = None if not closed else HarmonicNoise(
            sum(c.bias for c in closed), sum((c.amplitudes for c in closed), ()),
            sum((c.frequencies for c in closed), ()), sum((c.phases for c in closed), ()))
        tail = None if not rest else rest[0] if len(rest) == 1 else NoiseSum(tuple(rest))
        return merged, tail


#: The families by their suite-file ``kind`` (a sum is a case's ``terms``).
KINDS: dict[str, type[NoiseSignal]] = {
    cls.kind: cls for cls in (HarmonicNoise, ConstantNoise, RampNoise, UniformNoise,
                              ColoredNoise, ChirpNoise, RandomWalkNoise)
}


def make_noise(kind: str = "harmonic", **parameters: Any) -> NoiseSignal:
    """The noise of ``kind`` (:data:`KINDS`) with its suite-file ``parameters`` (and
    ``weights``); unknown kind → ToknetError listing the known ones."""
    try:
        cls = KINDS[kind]
    except (KeyError, TypeError):
        raise ToknetError(f"unknown noise kind {kind!r} (known: {', '.join(KINDS)})") from None
    try:
        return cls(**parameters)
    except TypeError as exc:
        raise ToknetError(f"{kind}: {exc}") from None
