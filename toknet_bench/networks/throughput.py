"""Speed figures of the compiled integrator (wired into ``toknet-bench perf --json``).

All figures on one core, on a frozen random QP shaped like the paper arm (n = 7, m = 3,
limits ±0.3 rad/s, ε = 1e-4). Compilation is excluded (one warm-up call first; the kernels
are cached on disk with ``cache=True``, so later processes only load them).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from ..problem.formulation import KinematicQP
from ..problem.noise import noise_preset
from ..problem.noise_families import (
    ChirpNoise,
    ColoredNoise,
    NoiseSum,
    RampNoise,
    UniformNoise,
)
from .models import NETWORKS, LagFilter


def _arm_like_qp(seed: int = 1) -> KinematicQP:
    rng = np.random.default_rng(seed)
    J = 0.2 * rng.standard_normal((3, 7))
    return KinematicQP(J, np.array([0.05, -0.03, 0.02]), -0.3 * np.ones(7), 0.3 * np.ones(7))


def _kernel_rate(net, qp, noise, seconds: float) -> float:
    """Fine steps per CPU-second of one long kernel call (no per-period overhead), best of 5.

    CPU time of this thread (``time.thread_time``), not wall time, so that other load on a
    shared machine does not count against the integrator; best-of-5 for the same reason.
    """
    h = net.step_size(qp, noise)
    net._run(qp, 0.0, h, 10, noise)  # warm-up / compile or cache load
    nsteps = max(1000, int(seconds / h / 5))
    best = math.inf
    for _ in range(5):
        t = time.thread_time()
        net._run(qp, 0.0, h, nsteps, noise)
        best = min(best, time.thread_time() - t)
    return nsteps / best


def _rollout(net, qp, noise, duration: float, dt: float = 1e-3, **kw) -> tuple[float, int]:
    """Wall time [s] and fine steps of ``duration`` s of 1-ms ``advance`` calls."""
    net.advance(qp, 0.0, dt, noise, **kw)  # warm-up
    steps = 0
    t0 = time.perf_counter()
    for i in range(round(duration / dt)):
        steps += net.advance(qp, i * dt, dt, noise, **kw).fine_steps
    return time.perf_counter() - t0, steps


def network_perf(quick: bool = False) -> dict:
    """Integrator speed figures.

    Keys (``*_steps_per_s`` per CPU-second of one core, ``*_wall_s`` wall clock):
    ``rnn_steps_per_s`` (plain rnn, kernel only, noise-free, n = 7),
    ``rnn_nt_steps_per_s`` (rnn-nt, base-preset noise and its 3 design frequencies, kernel
    only), ``pdnn_minnorm_steps_per_s``, ``rnn_advance_steps_per_s`` (rnn through
    ``advance`` with 1-ms periods, i.e. with the per-period Python overhead),
    ``advance_overhead_us`` (CPU time of one ``advance`` call
    with a single fine step, i.e. the Python overhead per control period),
    ``rnn_nt_level3_12s_wall_s`` (wall time of a 12 s rnn-nt
    segment at ``level3`` noise with 1-ms control periods on a frozen QP),
    ``rnn_nt_level3_fine_step_s`` (its fine step), ``lag_level3_12s_wall_s`` (the exact lag
    of discrete solvers under the same noise), the table path's figures beside the
    harmonic ones (:func:`_family_perf`), ``load_average_1min`` (context: other load on
    the machine slows every figure).
    ``quick=True`` shortens the long measurements (for tests).
    """
    qp = _arm_like_qp()
    rng = np.random.default_rng(0)
    out: dict = {}

    rnn = NETWORKS["rnn"]()
    rnn.reset(qp.n, qp.m, rng)
    out["rnn_steps_per_s"] = _kernel_rate(rnn, qp, None, 0.05 if quick else 0.5)

    base = noise_preset("base")
    nt = NETWORKS["rnn-nt"](design_frequencies=base.frequencies)
    nt.reset(qp.n, qp.m, rng)
    nt.advance(qp, 0.0, 1e-3, base)
    out["rnn_nt_steps_per_s"] = _kernel_rate(nt, qp, base, 0.05 if quick else 0.5)

    pd = NETWORKS["pdnn-minnorm"]()
    pd.reset(qp.n, qp.m, rng)
    out["pdnn_minnorm_steps_per_s"] = _kernel_rate(pd, qp, None, 0.05 if quick else 0.5)

    dur = 0.2 if quick else 2.0
    wall, steps = _rollout(rnn, qp, None, dur)
    out["rnn_advance_steps_per_s"] = steps / wall
    # per-call overhead of advance (CPU time; one fine step per call, h = dt)
    one = NETWORKS["rnn"](h=1e-3)
    one.reset(qp.n, qp.m, rng)
    one.advance(qp, 0.0, 1e-3, None)
    calls = 500 if quick else 5000
    t = time.thread_time()
    for i in range(calls):
        one.advance(qp, i * 1e-3, 1e-3, None)
    out["advance_overhead_us"] = (time.thread_time() - t) / calls * 1e6

    lv3 = noise_preset("level3")
    nt3 = NETWORKS["rnn-nt"](design_frequencies=lv3.frequencies)
    nt3.reset(qp.n, qp.m, rng)
    seg = 1.2 if quick else 12.0
    wall, steps = _rollout(nt3, qp, lv3, seg)
    out["rnn_nt_level3_12s_wall_s"] = wall * 12.0 / seg
    out["rnn_nt_level3_fine_step_s"] = seg / steps

    lag = LagFilter()
    lag.reset(qp.n, qp.m)
    target = np.append(np.zeros(qp.n), 0.5)
    wall, _ = _rollout(lag, qp, lv3, seg, target=target)
    out["lag_level3_12s_wall_s"] = wall * 12.0 / seg
    out.update(_family_perf(qp, rng, quick))
    out["quick"] = quick
    out["load_average_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return out


def families_noise() -> NoiseSum:
    """The base preset plus a ramp, a chirp, a held uniform and a coloured noise (issue 33):
    the kernels take the harmonics in closed form and the rest from the stage-time table."""
    return NoiseSum((noise_preset("base"), RampNoise(0.0, 10.0),
                     ChirpNoise(20.0, 10.0, 20.0, 0.0, 0.5, seed=3), UniformNoise(20.0, 1e-3, 1),
                     ColoredNoise(20.0, 1.0, (1.0, 200.0), seed=2)))


def _family_perf(qp: KinematicQP, rng: np.random.Generator, quick: bool) -> dict:
    """The table path's figures beside the harmonic path's (rnn-nt designed for the base
    preset's frequencies; the exact lag): ``rnn_nt_families_steps_per_s`` (kernel only, as
    ``rnn_nt_steps_per_s``), ``{rnn_nt,lag}_{base,families}_2s_wall_s`` (2 s of 1-ms
    ``advance`` calls under the base preset and under :func:`families_noise`)."""
    base, fam = noise_preset("base"), families_noise()
    out: dict = {}
    nt = NETWORKS["rnn-nt"](design_frequencies=base.frequencies)
    nt.reset(qp.n, qp.m, rng)
    nt.advance(qp, 0.0, 1e-3, fam)
    out["rnn_nt_families_steps_per_s"] = _kernel_rate(nt, qp, fam, 0.05 if quick else 0.5)
    dur = 0.2 if quick else 2.0
    target = np.append(np.zeros(qp.n), 0.5)
    for name, noise in (("base", base), ("families", fam)):
        net = NETWORKS["rnn-nt"](design_frequencies=base.frequencies)
        net.reset(qp.n, qp.m, rng)
        out[f"rnn_nt_{name}_2s_wall_s"] = _rollout(net, qp, noise, dur)[0] * 2.0 / dur
        lag = LagFilter()
        lag.reset(qp.n, qp.m)
        out[f"lag_{name}_2s_wall_s"] = _rollout(lag, qp, noise, dur, target=target)[0] * 2.0 / dur
    return out


if __name__ == "__main__":  # pragma: no cover
    import json

    print(json.dumps(network_perf()))
