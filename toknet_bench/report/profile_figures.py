"""The index's performance profiles (Dolan–Moré; :mod:`toknet_bench.results.perf_profiles`):
per suite, one figure per snapshot mode (a panel per instance set) and one of the closed-loop
cases, ρ against τ on a log axis, and the table of ρ at :data:`READ_TAUS`."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..results.perf_profiles import (
    ALL_SET,
    LOOP_EVERY_SET,
    LOOP_SET,
    READ_TAUS,
    Profile,
    run_profiles,
    snapshot_profiles,
)
from .figures import axis, figure, layout

#: The panels' order: every instance first, then each source.
SET_ORDER = (ALL_SET, "rollout", "random")
#: How far right of the largest finite ratio a curve is drawn (× that ratio), so its last
#: step shows.
TAU_END = 1.25


def steps(p: Profile, solver: str) -> tuple[list[float], list[float]]:
    """The points of ρ_solver's step curve (drawn with ``line.shape = "hv"``): τ = 1, each
    distinct finite ratio above 1, and TAU_END × the largest finite ratio of the profile,
    with ρ at each."""
    r = p.ratios[solver].to_numpy(float)
    taus = np.unique(np.concatenate([[1.0], r[np.isfinite(r) & (r > 1)],
                                     [TAU_END * max(p.max_ratio, 1.0)]]))
    return [float(t) for t in taus], [float(x) for x in p.rho(solver, taus)]


def _panel(p: Profile, colors: dict[str, str], sfx: str, shown: set[str]) -> list[dict]:
    """The step curves of ``p``'s solvers on axes ``x{sfx}``/``y{sfx}``; a solver's legend
    entry on its first panel (``shown``: the solvers with one, updated)."""
    data = []
    for s in p.solvers:
        x, y = steps(p, s)
        data.append({
            "type": "scatter", "mode": "lines", "name": s, "legendgroup": s,
            "showlegend": s not in shown, "x": x, "y": y, "xaxis": f"x{sfx}", "yaxis": f"y{sfx}",
            "line": {"color": colors.get(s, "#444"), "shape": "hv", "width": 1.6},
            "hovertemplate": f"{s}<br>ρ(%{{x:.3g}}) = %{{y:.3f}}<extra></extra>",
        })
    return data


def profile_figure(profiles: list[Profile], colors: dict[str, str], title: str,
                   what: str) -> dict:
    """ρ_s(τ) of each solver, one panel per profile of ``profiles`` (log τ axis; y: the share
    of the ``what`` solved within τ × the fastest solver's time)."""
    data, axes, shown = [], {}, set()
    width = 1.0 / len(profiles)
    for i, p in enumerate(profiles):
        sfx = "" if i == 0 else str(i + 1)
        label = (f"{p.problems} {what}" if p.set == LOOP_SET else
                 f"every solver: {p.problems} {what}" if p.set == LOOP_EVERY_SET else
                 f"{p.set}: {p.problems} {what}")
        axes[f"xaxis{sfx}"] = axis(f"τ (log), {label}", log=True, anchor=f"y{sfx}",
                                   domain=[i * width, (i + 1) * width - 0.06])
        axes[f"yaxis{sfx}"] = axis("ρ(τ): share solved within τ × fastest" if i == 0 else "",
                                   anchor=f"x{sfx}", range=[0, 1.03])
        data += _panel(p, colors, sfx, shown)
        shown |= set(p.solvers)
    lay = layout(title, height=420, margin={"l": 70, "r": 20, "t": 50, "b": 60}, **axes)
    return figure(data, lay)


def _rows(p: Profile) -> list[dict]:
    """ρ at READ_TAUS and at ∞ (the share solved) per solver of ``p``."""
    return [{"solver": s, "rho": [float(p.rho(s, t)) for t in READ_TAUS],
             "solved": float(p.rho(s, math.inf))} for s in p.solvers]


def profile_sections(suite: str, snaps: pd.DataFrame, runs: pd.DataFrame, order: list[str],
                     colors: dict[str, str], slug: str) -> tuple[dict, dict]:
    """The figures (id → figure) and the context of the profiles of ``suite`` (``snaps``,
    ``runs``: its rows; ``order``: its solvers' display order): ``snapshots`` (per mode:
    figure id, tables per set, the solvers left out), ``loop`` (the closed-loop one, or None
    when fewer than two solvers compare) and ``taus`` (:data:`READ_TAUS`)."""
    figs: dict[str, dict] = {}
    modes = []
    by_mode: dict[str, list[Profile]] = {}
    for p in snapshot_profiles(snaps, {suite: order}) if len(snaps) else []:
        if p.problems:
            by_mode.setdefault(p.mode, []).append(p)
    for mode, ps in by_mode.items():
        ps = sorted(ps, key=lambda p: SET_ORDER.index(p.set) if p.set in SET_ORDER else 9)
        if len(ps) == 2 and ps[0].set == ALL_SET:  # one source: "all" is the same instances
            ps = ps[1:]
        fid = f"profile-{slug}-{mode}"
        figs[fid] = profile_figure(ps, colors, f"Performance profiles, snapshots, {mode} start",
                                   "instances")
        modes.append({"mode": mode, "fig": fid, "left_out": sorted({s for p in ps
                                                                    for s in p.left_out}),
                      "tables": [{"set": p.set, "n": p.problems, "rows": _rows(p)} for p in ps]})
    loop = None
    loop_ps = [p for p in (run_profiles(runs, {suite: order}) if len(runs) else [])
               if p.problems and len(p.solvers) > 1]
    if loop_ps:
        fid = f"profile-{slug}-loop"
        figs[fid] = profile_figure(loop_ps, colors, "Performance profiles, closed loop: median "
                                   "solver time per step", "cases")
        loop = {"fig": fid, "left_out": loop_ps[0].left_out,
                "tables": [{"set": p.set, "n": p.problems, "solvers": len(p.solvers),
                            "rows": _rows(p)} for p in loop_ps]}
    return figs, {"snapshots": modes, "loop": loop, "taus": list(READ_TAUS)}
