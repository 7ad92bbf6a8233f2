"""The report's torque views (docs/design.md §5, "Dynamics"): a run page's joint torques
against their effort limits, and the time-accuracy front's torque feasibility marks."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .data import Results
from .figures import PALETTE, axis, figure, layout
from .run_figures import _line, _sub

#: The front's outline of a run whose applied motion exceeded the effort limits.
OVER_LIMIT_LINE = {"color": "#d62728", "width": 2.5}


def effort_limits(res: Results, run: pd.Series) -> np.ndarray | None:
    """The run's joint effort limits τ_max [N·m] from its record (``effort_limits``; NaN for
    a joint without one), None when the record states none."""
    rec = res.record(str(run.get("run_id", ""))) or {}
    v = rec.get("effort_limits")
    if not v:
        return None
    return np.array([math.nan if x is None else float(x) for x in v])


def torque_figure(tr: pd.DataFrame, buckets: int, limits: np.ndarray | None) -> dict | None:
    """Each joint's torque against its limit, τ_j / τ_max,j [-] over t, with the ±1 lines
    (the trace's ``tau_<j>``: the applied motion's RNEA under the kinematic plant, the servo's
    saturated torque under the dynamic one); None for a trace without torque or a run
    without effort limits."""
    cols = sorted((c for c in tr.columns if c.startswith("tau_")),
                  key=lambda c: int(c.split("_")[1]))
    if not cols or limits is None or len(limits) != len(cols) or not np.isfinite(limits).any():
        return None
    t = tr["t"].to_numpy(float)
    data = []
    for j, c in enumerate(cols):
        if not math.isfinite(limits[j]):
            continue
        data.append(_line(t, tr[c].to_numpy(float) / limits[j], buckets,
                          f"τ{_sub(str(j))}/τmax{_sub(str(j))}",
                          line={"color": PALETTE[j % len(PALETTE)], "width": 1}))
    t0, t1 = float(t[0]), float(t[-1])
    for sign in (1, -1):
        data.append({"type": "scatter", "mode": "lines", "name": "effort limit ±1" if sign > 0
                     else "", "showlegend": sign > 0, "legendgroup": "limits",
                     "x": [t0, t1], "y": [sign, sign], "hoverinfo": "y",
                     "line": {"color": "#000", "width": 1.5, "dash": "dash"}})
    return figure(data, layout("Joint torques against their effort limits", height=420,
                               xaxis=axis("t [s]"), yaxis=axis("τ / τ_max [-]"),
                               margin={"l": 70, "r": 20, "t": 50, "b": 50}))


def over_limit(done: pd.DataFrame, tolerance: float = 0.0) -> pd.Series:
    """Per run: its applied motion exceeded the effort limits (``torque_excess_max`` >
    ``tolerance`` [N·m]); False where not measured (no dynamics: NaN)."""
    if "torque_excess_max" not in done.columns:
        return pd.Series(False, index=done.index)
    excess = pd.to_numeric(done["torque_excess_max"], errors="coerce")
    return (excess > tolerance).fillna(False).astype(bool)
