"""The noise families' own figures (issue 33, docs/design.md §3 "Noise families"): each
family's signal as the loop applied it (the trace's ``noise_<j>``) and its Welch power
spectral density, with the log-log slope fitted over a coloured noise's band.

The report reads what the run recorded (it imports no noise model): the suite's
``noise_signals`` (meta.json) name each family's kind and parameters, one run per family
(its smallest scale, the exact optimum's when there is one) gives the samples, one per control
period. Error against scale per solver is the suite's sweep figures (data.sweep_groups).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import signal

from .data import Results, noise_order
from .figures import PALETTE, arr, axis, figure, layout

#: Welch segment length [samples] (at most; a shorter trace uses its whole length).
WELCH_SEGMENT = 512
#: The solver whose trace shows a family's signal when it ran (any other otherwise).
SHOWN_SOLVER = "exact"


def welch_psd(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD of the samples ``x`` at the uniform times ``t`` [s]: frequencies
    [Hz] (0 dropped) and density [unit²/Hz] (Hann window, half-overlapping segments of at
    most :data:`WELCH_SEGMENT` samples, linear detrending)."""
    fs = 1.0 / float(np.median(np.diff(t)))
    f, p = signal.welch(x, fs=fs, nperseg=min(WELCH_SEGMENT, len(x)), detrend="linear")
    return f[1:], p[1:]


def fitted_slope(f: np.ndarray, p: np.ndarray, band: tuple[float, float]) -> float:
    """The least-squares slope of log₁₀ p against log₁₀ f over the bins inside ``band``
    [Hz] above the lowest resolved bin (NaN with fewer than 3 such bins): −β for 1/f^β."""
    lo, hi = max(band[0], 2.0 * f[0]), band[1]
    inside = (f >= lo) & (f <= hi) & (p > 0)
    if inside.sum() < 3:
        return math.nan
    return float(np.polyfit(np.log10(f[inside]), np.log10(p[inside]), 1)[0])


def _shown_run(runs: pd.DataFrame, noise: str) -> pd.Series | None:
    """The run of ``noise`` at its smallest scale whose signal is shown: a completed one
    first, the exact optimum's first (the noise is the same for every solver)."""
    g = runs[runs["noise"] == noise]
    if not len(g):
        return None
    if "noise_scale" in g.columns:
        g = g[g["noise_scale"] == g["noise_scale"].min()]
    rank = ((g["status"].astype(str) != "completed").astype(int) * 2
            + (g["solver"] != SHOWN_SOLVER).astype(int))
    return g.loc[rank.sort_values(kind="stable").index[0]]


def _noise_samples(root: Path, run_id: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The run's times [s] and first recorded noise component (``noise_0``), or None."""
    path = root / "traces" / f"{run_id}.parquet"
    if not path.is_file():
        return None
    tr = pd.read_parquet(path)
    if "noise_0" not in tr.columns or len(tr) < 8:
        return None
    return tr["t"].to_numpy(float), tr["noise_0"].to_numpy(float)


def _caption(name: str, params: dict, slope: float) -> str:
    kind = params.get("kind", "")
    text = ", ".join(f"{k} = {v}" for k, v in params.items() if k not in ("kind", "weights"))
    out = f"{name}: {kind} ({text})"
    if kind == "colored":
        beta = float(params.get("beta", math.nan))
        out += f"; Welch slope over the band {slope:.2f} (−β = {-beta:.2f})"
    return out


#: Relative power [-] below which a detrended signal has no spectrum to draw: Welch's total
#: power under this share of the signal's mean square is rounding (a constant or a ramp is
#: removed whole by the linear detrending; its "spectrum" is ~1e-30 of numerical dust).
NO_SPECTRUM = 1e-20


def has_spectrum(f: np.ndarray, p: np.ndarray, x: np.ndarray) -> bool:
    """Whether the Welch PSD ``p`` [unit²/Hz] at ``f`` [Hz] of the samples ``x`` holds more
    than rounding: its total power above :data:`NO_SPECTRUM` × the mean square of ``x``."""
    power = float(np.sum(p) * (f[1] - f[0])) if len(f) > 1 else 0.0
    return power > NO_SPECTRUM * max(float(np.mean(np.square(x))), np.finfo(float).tiny)


def _figures(name: str, t: np.ndarray, x: np.ndarray, params: dict, color: str):
    f, p = welch_psd(t, x)
    band = params.get("band")
    slope = fitted_slope(f, p, tuple(band)) if band is not None else math.nan
    sig = figure(
        [{"type": "scattergl", "mode": "lines", "name": name, "x": arr(t), "y": arr(x),
          "line": {"color": color, "width": 1}}],
        layout(f"{name}: the applied noise φ(t) (component 0)", height=300,
               xaxis=axis("t [s]"), yaxis=axis("φ [channel unit]")),
    )
    data = [{"type": "scatter", "mode": "lines", "name": "Welch PSD", "x": arr(f), "y": arr(p),
             "line": {"color": color, "width": 1.5}}]
    if math.isfinite(slope):
        inside = (f >= max(band[0], 2.0 * f[0])) & (f <= band[1])
        fb = f[inside]
        c = np.polyfit(np.log10(fb), np.log10(p[inside]), 1)
        data.append({"type": "scatter", "mode": "lines", "name": f"fit, slope {slope:.2f}",
                     "x": arr(fb), "y": arr(10.0 ** np.polyval(c, np.log10(fb))),
                     "line": {"color": "#333", "width": 1, "dash": "dash"}})
    psd = figure(data, layout(f"{name}: Welch PSD", height=300, xaxis=axis("f [Hz]", log=True),
                              yaxis=axis("PSD [unit²/Hz]", log=True)))
    return sig, psd if has_spectrum(f, p, x) else None, slope


def family_figures(res: Results, suite: str, slug: str) -> tuple[list[dict], dict]:
    """Per noise family of ``suite`` (its ``noise_signals``, suite order): the figure ids of
    its signal and its spectrum and a caption (kind, parameters, the fitted slope of a
    coloured noise); and the figures by id. Families without a recorded trace are left out."""
    signals = res.meta.get("suites", {}).get(suite, {}).get("noise_signals") or {}
    runs = res.runs[res.runs["suite"] == suite] if len(res.runs) else res.runs
    if not signals or not len(runs):
        return [], {}
    rows, figs = [], {}
    for i, name in enumerate(noise_order(res, suite, list(signals))):
        run = _shown_run(runs, name)
        samples = None if run is None else _noise_samples(res.root, str(run["run_id"]))
        if samples is None:
            continue
        sig, psd, slope = _figures(name, *samples, signals[name], PALETTE[i % len(PALETTE)])
        fid = f"family-{slug}-{i}"
        figs[f"{fid}-signal"] = sig
        if psd is not None:
            figs[f"{fid}-psd"] = psd
        rows.append({"signal": f"{fid}-signal", "psd": f"{fid}-psd" if psd is not None else "",
                     "caption": _caption(name, signals[name], slope) +
                     f"; shown: run {run['run_id']} ({run['solver']}, path {run['path']})" +
                     ("" if psd is not None else "; no spectrum: the linear detrending of "
                      "Welch's method removes it whole (a constant or a ramp)")})
    return rows, figs
