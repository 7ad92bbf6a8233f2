"""The noise interface (docs/design.md §3), the harmonic family and the three channels.

Every noise family is a :class:`NoiseSignal`: a scalar signal φ(t) in the units of its
channel (``state``: [rad/s²]-like derivative of the command; ``actuation``: [rad/s];
``measurement``: [rad]), applied to every component of a vector channel, optionally scaled per
component by ``weights`` (``None`` = all ones). The interface (what the loop and the kernels
ask of a family): φ(t) (:meth:`~NoiseSignal.value`), its exact integral over [t₀, t₁]
(:meth:`~NoiseSignal.integral`, the actuation channel's), the highest frequency the
integrators must resolve up to a time (:meth:`~NoiseSignal.frequency_bound`) and, for the
random families, a ``seed``: the realization is a function of the parameters and the seed
alone, the same bit for bit in every process. The harmonic family of the paper (eq. 10),

    φ(t) = φ₀ + Σᵢ Aᵢ sin(2π fᵢ t + ψᵢ)

is :class:`HarmonicNoise`, here; the others (constant, ramp, uniform, coloured, chirp,
random walk, and sums) are in :mod:`.noise_families`. The paper's presets (``state``
channel, no bias) are in :data:`PRESETS`; get one with :func:`noise_preset`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Protocol

import numpy as np

from ..errors import ToknetError

__all__ = [
    "CHANNELS", "ActuationNoise", "HarmonicNoise", "MeasurementNoise", "NoiseChannel",
    "NoiseSignal", "NoiseSpec", "PRESETS", "StateNoise", "make_channel", "noise_preset",
    "grid_values",
    "stage_values",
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


def _number(name: str, value: object, *, low: float = -math.inf,
            closed: bool = True) -> float:
    """``value`` as a finite float ≥ ``low`` (> ``low`` unless ``closed``); else ToknetError
    naming ``name``."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ToknetError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ToknetError(f"{name} must be finite, got {value}")
    if v < low or (not closed and v == low):
        raise ToknetError(f"{name} must be {'>=' if closed else '>'} {low:g}, got {v:g}")
    return v


class NoiseSignal:
    """The interface of every noise family (docs/design.md §3); subclasses are frozen
    dataclasses whose last field is ``weights``.

    A family gives φ(t) [channel units] (:meth:`value`), ``∫φ dt`` over [t₀, t₁] exactly
    (:meth:`integral`), the highest frequency [Hz] the integrators must resolve up to a time
    (:meth:`frequency_bound`), the compensator's design frequencies it implies
    (:attr:`design_frequencies`), its copy with the amplitudes × a (:meth:`scaled`) or the
    frequencies × f (:meth:`frequency_scaled`), its parameters (:meth:`parameters`) and how the
    compiled kernels take it (:meth:`kernel_parts`). ``seed`` seeds a random family's
    realization (None for the deterministic ones). Times are [s] and ≥ 0 in the loop.
    """

    #: The family's ``kind`` in suite files.
    kind: ClassVar[str] = ""
    weights: tuple[float, ...] | None = None
    seed: int | None = None

    def value(self, t: float | np.ndarray) -> float | np.ndarray:
        """φ(t) (before per-component weights) at time(s) ``t`` [s]; scalar in → float out."""
        raise NotImplementedError

    def integral(self, t0: float | np.ndarray, t1: float | np.ndarray) -> float | np.ndarray:
        """Exact ``∫_{t0}^{t1} φ(t) dt`` [channel units·s] (before weights); arrays of
        interval ends in → an array out."""
        raise NotImplementedError

    def frequency_bound(self, t: float = 0.0) -> float:
        """The highest frequency [Hz] the integrators must resolve over [0, ``t``] (0: none;
        the step rule's ``f_max``, docs/design.md §2)."""
        return 0.0

    @property
    def max_frequency(self) -> float:
        """:meth:`frequency_bound` at t = 0 [Hz] (the largest for every family but a chirp
        whose frequency grows)."""
        return self.frequency_bound(0.0)

    @property
    def has_frequencies(self) -> bool:
        """Whether the family has frequencies that ``frequency_scale`` multiplies."""
        return False

    @property
    def design_frequencies(self) -> tuple[float, ...]:
        """The frequencies [Hz] an internal-model compensator is designed for by default:
        the harmonics with non-zero amplitude and f > 0, a chirp's start frequency; none for
        the other families (the compensator's integral term μ₀ alone)."""
        return ()

    @property
    def silent(self) -> bool:
        """True when φ ≡ 0 whatever the weights."""
        return False

    @property
    def is_zero(self) -> bool:
        """True when φ ≡ 0 (:attr:`silent`) or every weight is zero."""
        if self.weights is not None and all(w == 0.0 for w in self.weights):
            return True
        return self.silent

    def scaled(self, a: float) -> NoiseSignal:
        """A copy with every amplitude-like parameter (bias, amplitudes, slope, bound, RMS,
        σ) × ``a``: the same realization, scaled."""
        raise NotImplementedError

    def frequency_scaled(self, f: float) -> NoiseSignal:
        """A copy with its frequencies × ``f`` (itself when it has none)."""
        return self

    def parameters(self) -> dict[str, Any]:
        """The family's parameters by their suite-file keys (without ``kind`` and
        ``weights``)."""
        raise NotImplementedError

    def canonical(self) -> dict[str, Any]:
        """What a run's ``run_id`` hashes of this noise: kind, parameters and weights."""
        return {"kind": self.kind, **self.parameters(), "weights": self.weights}

    def kernel_parts(self) -> tuple[HarmonicNoise | None, NoiseSignal | None]:
        """How the compiled kernels take φ (docs/design.md §3 "Noise families"): the
        part they evaluate in closed form (harmonics and a constant bias, a
        :class:`HarmonicNoise`) and the rest, which they read from a table of its values at
        every RK4 stage time (:func:`stage_values`); either may be None, neither has weights."""
        return None, replace(self, weights=None)

    def weight_vector(self, size: int) -> np.ndarray:
        """The per-component weights as an array of length ``size`` (ones when ``None``)."""
        if self.weights is None:
            return np.ones(size)
        if len(self.weights) != size:
            raise ToknetError(
                f"weights has {len(self.weights)} entries but the channel has {size} components"
            )
        return np.asarray(self.weights, dtype=float)

    def _check_weights(self) -> None:
        """Normalize ``weights`` (a tuple of finite floats or None) in ``__post_init__``."""
        weights = None if self.weights is None else _tuple("weights", self.weights)
        object.__setattr__(self, "weights", weights)


#: Grid points of one cached block of :func:`stage_values` [-].
_BLOCK_POINTS = 16384
#: The cached blocks of :func:`stage_values` by signal (id → (the signal, its blocks by
#: (grid step, block index))): keyed by identity, not the dataclass's hash (which walks every
#: field on each call); the signal is held so that its id stays its own.
_BLOCKS: dict[int, tuple[NoiseSignal, dict[tuple[float, int], np.ndarray]]] = {}


def _stage_block(signal: NoiseSignal, step: float, block: int) -> np.ndarray:
    """φ at the grid times (block·B + j)·``step`` [s], j < B = :data:`_BLOCK_POINTS`: a
    block depends on nothing but its arguments, so every call sequence reads the same
    values."""
    entry = _BLOCKS.get(id(signal))
    if entry is None or entry[0] is not signal:
        if len(_BLOCKS) >= 8:
            _BLOCKS.clear()
        entry = _BLOCKS[id(signal)] = (signal, {})
    blocks = entry[1]
    key = (step, block)
    out = blocks.get(key)
    if out is None:
        if len(blocks) >= 16:
            blocks.clear()
        t = (block * _BLOCK_POINTS + np.arange(_BLOCK_POINTS)) * step
        out = blocks[key] = np.ascontiguousarray(signal.value(t), dtype=float)
    return out


def grid_values(signal: NoiseSignal, t0: float, step: float, cells: int) -> np.ndarray:
    """φ at the ``cells`` + 1 times t0 + i·``step`` [s] (the table the kernels read: docs/
    design.md §3 "Noise families"). When t0 ≥ 0 lies on the grid of ``step`` (to 1e-9
    of a step: the loop's periods of a whole number of fine steps), the values are those at
    the grid times K·step, read from cached blocks of the grid (the same times to rounding,
    ~1e-19 s; one vectorized evaluation per 16384 points instead of one per call)."""
    k = round(t0 / step) if step > 0 and t0 >= 0 else -1
    if k < 0 or abs(t0 - k * step) > 1e-9 * step:
        t = t0 + np.arange(cells + 1) * step
        return np.ascontiguousarray(signal.value(t), dtype=float)
    b0, b1 = k // _BLOCK_POINTS, (k + cells) // _BLOCK_POINTS
    lo = k - b0 * _BLOCK_POINTS
    if b0 == b1:
        return _stage_block(signal, step, b0)[lo:lo + cells + 1].copy()
    parts = np.concatenate([_stage_block(signal, step, b) for b in range(b0, b1 + 1)])
    return parts[lo:lo + cells + 1]


def stage_values(signal: NoiseSignal, t0: float, h: float, nsteps: int) -> np.ndarray:
    """φ at every RK4 stage time of ``nsteps`` steps of ``h`` [s] from ``t0`` [s]: the
    (2·nsteps + 1,) values at t0 + i·h/2 (step s reads entries 2s, 2s + 1, 2s + 2;
    :func:`grid_values`)."""
    return grid_values(signal, t0, 0.5 * h, 2 * nsteps)


@dataclass(frozen=True)
class HarmonicNoise(NoiseSignal):
    """Harmonic noise ``φ(t) = φ₀ + Σᵢ Aᵢ sin(2π fᵢ t + ψᵢ)`` (suite kind ``harmonic``).

    Attributes:
        bias: constant bias φ₀ [channel units].
        amplitudes: Aᵢ [channel units].
        frequencies: fᵢ [Hz], each ≥ 0.
        phases: ψᵢ [rad].
        weights: optional per-component scale of the whole signal on a vector channel
            (component j receives ``weights[j]·φ(t)``); ``None`` means all ones.
    """

    kind: ClassVar[str] = "harmonic"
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
        object.__setattr__(self, "bias", bias)
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "phases", phases)
        self._check_weights()

    # -- evaluation ---------------------------------------------------------------------------
    def value(self, t: float | np.ndarray) -> float | np.ndarray:
        """φ(t) (before per-component weights) at time(s) ``t`` [s]; scalar in → float out."""
        tt = np.asarray(t, dtype=float)
        out = np.full(tt.shape, self.bias)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
            out = out + a * np.sin(2.0 * math.pi * f * tt + p)
        return float(out) if out.ndim == 0 else out

    def integral(self, t0: float | np.ndarray, t1: float | np.ndarray) -> float | np.ndarray:
        """Analytic ``∫_{t0}^{t1} φ(t) dt`` [channel units·s] (before weights)."""
        if np.ndim(t0) or np.ndim(t1):
            a, b = np.asarray(t0, dtype=float), np.asarray(t1, dtype=float)
            out = self.bias * (b - a)
            for amp, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
                if f == 0.0:
                    out = out + amp * math.sin(p) * (b - a)
                else:
                    w = 2.0 * math.pi * f
                    out = out + amp / w * (np.cos(w * a + p) - np.cos(w * b + p))
            return out
        t0, t1 = float(t0), float(t1)
        total = self.bias * (t1 - t0)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
            if f == 0.0:
                total += a * math.sin(p) * (t1 - t0)
            else:
                w = 2.0 * math.pi * f
                total += a / w * (math.cos(w * t0 + p) - math.cos(w * t1 + p))
        return total

    def frequency_bound(self, t: float = 0.0) -> float:
        """Largest frequency with a non-zero amplitude [Hz] (0 when none), whatever ``t``."""
        fs = [f for a, f in zip(self.amplitudes, self.frequencies, strict=True) if a != 0.0]
        return max(fs, default=0.0)

    @property
    def has_frequencies(self) -> bool:
        return True

    @property
    def design_frequencies(self) -> tuple[float, ...]:
        """The frequencies [Hz] with a non-zero amplitude, f > 0, in order."""
        return tuple(f for a, f in zip(self.amplitudes, self.frequencies, strict=True)
                     if a != 0.0 and f > 0.0)

    @property
    def silent(self) -> bool:
        """True when the bias and every amplitude are zero."""
        return self.bias == 0.0 and all(a == 0.0 for a in self.amplitudes)

    def with_bias(self, bias: float) -> HarmonicNoise:
        """A copy with bias φ₀ replaced."""
        return replace(self, bias=bias)

    def scaled(self, a: float) -> HarmonicNoise:
        """Bias and amplitudes × ``a``."""
        return replace(self, bias=self.bias * a, amplitudes=tuple(x * a for x in self.amplitudes))

    def frequency_scaled(self, f: float) -> HarmonicNoise:
        """Frequencies × ``f``."""
        return replace(self, frequencies=tuple(x * f for x in self.frequencies))

    def parameters(self) -> dict[str, Any]:
        return {"bias": self.bias, "amplitudes": self.amplitudes,
                "frequencies": self.frequencies, "phases": self.phases}

    def canonical(self) -> dict[str, Any]:
        """The harmonic layout of every earlier version (no ``kind``: the run ids of
        harmonic suites stay as they were)."""
        return {**self.parameters(), "weights": self.weights}

    def kernel_parts(self) -> tuple[HarmonicNoise | None, NoiseSignal | None]:
        """All in closed form."""
        return replace(self, weights=None), None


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
        noise: the noise, any family (units of its channel).
        channel: ``state`` | ``actuation`` [rad/s] | ``measurement`` [rad].
        name: label for reports.
    """

    noise: NoiseSignal = field(default_factory=HarmonicNoise)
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
    solvers, the networks' own ODE), and the applied motion (:meth:`actuate`); after the run,
    the noise as applied per component (:meth:`applied`, the trace's ``noise_<j>``).
    """

    #: The noise given to :meth:`Controller.step` (None = none).
    state_noise: NoiseSignal | None = None

    def measure(self, q: np.ndarray, t: float) -> np.ndarray:
        """The θ [rad] the controller sees at time ``t`` [s]: ``q`` itself (the same object)
        when its view is exact."""
        return q

    def actuate(
        self, out: Command, t: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The applied ∫θ̇ dt [rad] over [t, t + dt] and the applied θ̇'s extremes [rad/s]."""
        return out.dtheta, out.thetadot_min, out.thetadot_max

    def applied(self, t: np.ndarray, dt: float) -> np.ndarray | None:
        """The noise as applied in the periods starting at ``t`` (steps,) [s] of length
        ``dt`` [s], (steps, components): ``state`` and ``measurement`` weights·φ at the
        period's start, ``actuation`` weights·(1/dt)∫φ over the period (what moved the
        joints); None without noise."""
        return None


class _Noisy(NoiseChannel):
    """A channel with a noise ``noise`` and its weights over ``size`` components."""

    def __init__(self, noise: NoiseSignal, size: int) -> None:
        self.noise = noise
        self.weights = noise.weight_vector(size)

    def applied(self, t: np.ndarray, dt: float) -> np.ndarray | None:
        return np.outer(np.atleast_1d(self.noise.value(np.asarray(t, dtype=float))),
                        self.weights)


class StateNoise(_Noisy):
    """φ(t) added to the derivative of the command (paper eq. (10)); ``size`` = n + 1
    ([θ̇; k]) for the recorded components."""

    def __init__(self, noise: NoiseSignal, size: int) -> None:
        super().__init__(noise, size if noise.weights is None else len(noise.weights))
        self.state_noise = noise


class ActuationNoise(_Noisy):
    """φ(t) [rad/s] added to the applied joint velocity, weighted per joint."""

    def __init__(self, noise: NoiseSignal, n: int, dt: float) -> None:
        super().__init__(noise, n)
        self.dt = dt
        #: Offsets [s] in a period where φ is sampled for the applied θ̇'s extremes.
        self.samples = self._offsets(noise.frequency_bound(dt))

    def _offsets(self, f: float) -> np.ndarray:
        return np.linspace(0.0, self.dt, max(9, math.ceil(self.dt * f * 16) + 1))

    def actuate(
        self, out: Command, t: float, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w, phi = self.weights, self.noise
        dtheta = out.dtheta + w * phi.integral(t, t + dt)
        samples = self.samples
        need = max(9, math.ceil(dt * phi.frequency_bound(t + dt) * 16) + 1)
        if need > samples.shape[0] or dt != self.dt:  # a chirp's frequency grows
            self.dt = dt
            samples = self.samples = self._offsets(phi.frequency_bound(t + dt))
        vals = phi.value(t + samples)
        low, high = w * vals.min(), w * vals.max()
        return (
            dtheta,
            out.thetadot_min + np.minimum(low, high),
            out.thetadot_max + np.maximum(low, high),
        )

    def applied(self, t: np.ndarray, dt: float) -> np.ndarray | None:
        t = np.asarray(t, dtype=float)
        mean = np.atleast_1d(self.noise.integral(t, t + dt)) / dt
        return np.outer(mean, self.weights)


class MeasurementNoise(_Noisy):
    """φ(t) [rad] added to the θ the controller sees, weighted per joint."""

    def measure(self, q: np.ndarray, t: float) -> np.ndarray:
        return q + self.weights * self.noise.value(t)


def make_channel(spec: NoiseSpec, n: int, dt: float) -> NoiseChannel:
    """The channel of ``spec`` for ``n`` joints and control period ``dt`` [s]."""
    phi = spec.noise
    if phi.is_zero:
        return NoiseChannel()
    if spec.channel == "state":
        return StateNoise(phi, n + 1)
    if spec.channel == "actuation":
        return ActuationNoise(phi, n, dt)
    return MeasurementNoise(phi, n)
