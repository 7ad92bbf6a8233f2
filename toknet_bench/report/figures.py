"""Plotly figure specifications as plain dicts (rendered in the page by plotly.js): the
helpers every figure uses (palette, axes, layout, typed arrays, zeros on log axes) and the
index's figures (noise robustness, time-accuracy front, snapshot accuracy, sweeps). The run
page's figures are :mod:`.run_figures`, the performance profiles :mod:`.profile_figures`, the
scaling page's :mod:`.scaling_page`.

Arrays are shipped as plotly.js typed-array specs (``{"dtype": "f4", "bdata": base64}``):
float32 is ample for plotting and keeps pages small. Only SVG trace types are used (no
WebGL), so pages render in headless browsers without a GPU.
"""

from __future__ import annotations

import base64
import math

import numpy as np
import pandas as pd

from ..results.breakdown import reported

PALETTE = (
    "#1f77b4",
    "#d62728",
    "#2ca02c",
    "#ff7f0e",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
    "#393b79",
    "#637939",
    "#8c6d31",
    "#843c39",
    "#7b4173",
    "#3182bd",
    "#e6550d",
    "#31a354",
    "#756bb1",
    "#636363",
)
#: Where zeros are drawn on a log axis whose panel has no positive value to place them under.
LOG_FLOOR = 1e-16
#: Label of the line at which a log panel draws its zeros (:func:`zero_marks`).
ZERO_TEXT = "0 (below floor)"


def arr(values) -> dict:
    """A float32 typed-array spec for plotly.js."""
    a = np.ascontiguousarray(np.asarray(values, dtype=np.float32))
    return {"dtype": "f4", "bdata": base64.b64encode(a.tobytes()).decode("ascii")}


def colors_for(solvers) -> dict[str, str]:
    return {s: PALETTE[i % len(PALETTE)] for i, s in enumerate(sorted(set(solvers)))}


#: Gap [px] between an axis title and its tick labels. With ``automargin`` plotly.js places
#: the title beyond the labels' own width and grows the margin to fit both; without, the title
#: sits at a fixed distance from the axis line and covers long labels (9.198×10⁻⁵ on a narrow
#: log range).
TITLE_STANDOFF = 6


def axis(title: str, log: bool = False, **kw) -> dict:
    ax = {
        "title": {"text": title, "standoff": TITLE_STANDOFF},
        "automargin": True,
        "zeroline": False,
        "gridcolor": "#e5e5e5",
        "linecolor": "#888",
        "showline": True,
        "ticks": "outside",
        "exponentformat": "power",
    }
    if log:
        ax["type"] = "log"
    ax.update(kw)
    return ax


def layout(title: str, height: int = 340, **kw) -> dict:
    lay = {
        "title": {"text": title, "x": 0.01, "xanchor": "left", "font": {"size": 15}},
        "height": height,
        "margin": {"l": 70, "r": 20, "t": 70, "b": 50},
        "paper_bgcolor": "#fff",
        "plot_bgcolor": "#fff",
        "font": {"family": "system-ui, sans-serif", "size": 12},
        # below the axes: a legend of many solvers wraps to several rows and would cover the
        # title if it sat on top
        "legend": {"orientation": "h", "x": 0, "y": 0, "yref": "container", "yanchor": "bottom"},
        "hovermode": "closest",
        "autosize": True,
    }
    lay.update(kw)
    return lay


def figure(data: list, lay: dict) -> dict:
    return {"data": data, "layout": lay}


def zero_floor(*arrays) -> float:
    """Where the zeros of a log panel are drawn [the values' unit]: the power of ten a decade
    below the smallest positive finite |value| in ``arrays`` (LOG_FLOOR when there is none),
    so a zero sits below every real value instead of passing for one."""
    v = np.abs(np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays] or [[]]))
    v = v[np.isfinite(v) & (v > 0)]
    return 10.0 ** (math.floor(math.log10(v.min())) - 1) if v.size else LOG_FLOOR


def at_floor(values, floor: float) -> np.ndarray:
    """|values| for a log axis, zeros at ``floor`` (:func:`zero_floor`), NaN kept."""
    v = np.abs(np.asarray(values, dtype=float))
    return np.where(v > 0, v, np.where(np.isfinite(v), floor, np.nan))


def zero_marks(floor: float, sfx: str = "") -> tuple[dict, dict]:
    """The dotted line across the log panel of axes ``x{sfx}``/``y{sfx}`` at ``floor``, where
    its zeros are drawn, and its label ZERO_TEXT: (layout shape, layout annotation)."""
    line = {"type": "line", "xref": f"x{sfx} domain", "x0": 0, "x1": 1, "yref": f"y{sfx}",
            "y0": floor, "y1": floor, "line": {"color": "#999", "width": 1, "dash": "dot"},
            "layer": "below"}
    label = {"xref": f"x{sfx} domain", "x": 1, "xanchor": "right", "yref": f"y{sfx}",
             "y": math.log10(floor), "yanchor": "bottom", "text": ZERO_TEXT,
             "showarrow": False, "font": {"size": 10, "color": "#666"}}
    return line, label


def log_values(values, floor: float) -> tuple[list, list[str]]:
    """Values for a log axis (zeros at ``floor``, NaN as None) and their hover texts ("0" for
    a zero, so hovering tells the truth the position cannot)."""
    v = np.asarray(values, dtype=float)
    y = at_floor(v, floor)
    text = ["" if not math.isfinite(x) else "0" if x == 0 else f"{x:.3g}" for x in v]
    return [finite(x) for x in y], text


def positive(values) -> np.ndarray:
    """Values with non-positive entries as gaps (NaN): time series on log axes."""
    v = np.asarray(values, dtype=float)
    return np.where(v > 0, v, np.nan)


# -- index figures -----------------------------------------------------------------------------


#: Panels of the noise-robustness figure: (runs.csv column, axis title, log axis). Velocity
#: excess is what the -nt compensators improve (docs/design.md §3).
NOISE_PANELS = (
    ("pos_err_max_m", "max position error [m] (log)", True),
    ("vel_violation_max", "velocity excess [rad/s] (log)", True),
    ("task_time_s", "task time [s]", False),
)


def _medians(runs: pd.DataFrame, solver: str, noises: list[str], col: str) -> list[float]:
    """Per noise case, the median of ``col`` over the completed runs of ``solver`` (NaN
    without one: a run that never moved shows nothing)."""
    g = runs[(runs["solver"] == solver) & (runs["status"] == "completed")]
    out = []
    for n in noises:
        v = pd.to_numeric(g.loc[g["noise"] == n, col], errors="coerce").dropna()
        out.append(float(np.median(v)) if len(v) else math.nan)
    return out


def _padded_range(*arrays) -> dict:
    """``{"range": [lo, hi]}`` of a linear axis: the finite values' span and 6 % of it on each
    side (5 % of the value when they are all equal); ``{}`` without a finite value. Grouped
    markers (``scattermode="group"``) would otherwise make plotly.js stretch the axis to 0."""
    v = np.concatenate([np.asarray(a, dtype=float) for a in arrays] or [[]])
    v = v[np.isfinite(v)]
    if not v.size:
        return {}
    lo, hi = float(v.min()), float(v.max())
    pad = 0.06 * (hi - lo) if hi > lo else 0.05 * abs(hi) or 1.0
    return {"range": [lo - pad, hi + pad]}


def noise_figure(
    runs: pd.DataFrame, noises: list[str], solvers: list[str], colors: dict[str, str], title: str
) -> dict:
    """Position error, velocity excess and task time against the noise case, one marker per
    solver and case (:data:`NOISE_PANELS`).

    Each point is the median over the completed runs of that (solver, noise case) (seeds,
    channels); no completed run, no point. The cases are named settings (noise presets,
    channels, limits), not a numeric scale: markers side by side per case, no lines between
    cases (numeric sweeps have their own figure). Zeros on a log panel are drawn on its floor
    line (:func:`zero_marks`), their hover says 0."""
    labels = []
    for n in noises:  # the channel on a second line, unless the name says it
        ch = "/".join(sorted(set(runs.loc[runs["noise"] == n, "channel"]) - {""}))
        labels.append(f"{n}<br>({ch})" if ch and n != "none" and ch not in n else n)
    data, axes, shapes, notes = [], {}, [], []
    width = 1.0 / len(NOISE_PANELS)
    for p, (col, ytitle, log) in enumerate(NOISE_PANELS):
        sfx = "" if p == 0 else str(p + 1)
        axes[f"xaxis{sfx}"] = axis("noise case", domain=[p * width, (p + 1) * width - 0.07],
                                    type="category", anchor=f"y{sfx}")
        meds = {s: _medians(runs, s, noises, col) for s in solvers}
        axes[f"yaxis{sfx}"] = axis(ytitle, log=log, anchor=f"x{sfx}",
                                    **({} if log else _padded_range(*meds.values())))
        floor = zero_floor(*meds.values())
        if log and any(m == 0 for v in meds.values() for m in v):
            shape, note = zero_marks(floor, sfx)
            shapes.append(shape)
            notes.append(note)
        for s in solvers:
            ys, text = (log_values(meds[s], floor) if log else
                        ([finite(m) for m in meds[s]], [f"{m:.4g}" for m in meds[s]]))
            style = {"color": colors[s], "size": 9}
            data.append({
                "type": "scatter", "mode": "markers", "name": s, "x": labels, "y": ys,
                "text": text, "hovertemplate": f"{s}<br>%{{x}}: %{{text}}<extra></extra>",
                "marker": style, "legendgroup": s, "showlegend": p == 0, "offsetgroup": s,
                "xaxis": f"x{sfx}", "yaxis": f"y{sfx}",
            })
    lay = layout(title, height=480, margin={"l": 70, "r": 20, "t": 50, "b": 60},
                 scattermode="group", scattergap=0.3, shapes=shapes, annotations=notes, **axes)
    return figure(data, lay)


#: Panels of the time-accuracy front: (runs.csv column on y, axis title).
FRONT_PANELS = (
    ("pos_err_max_m", "max position error [m] (log)"),
    ("vel_violation_max", "velocity excess [rad/s] (log)"),
)


def front_figure(case: pd.DataFrame, colors: dict[str, str], title: str,
                 outlined: pd.Series | None = None, outline: dict | None = None) -> dict:
    """The time-accuracy front of one case (docs/design.md §6): task time against max
    position error (left) and velocity excess (right), log y, one marker per completed run
    (◆ the exact optimum's point, ● a run on the front, ○ off it); the line joins the front's
    runs (``pareto``) by task time. Zeros are drawn on the panel's floor line
    (:func:`zero_marks`), their hover says 0. The runs ``outlined`` marks (a bool per row of
    ``case``: the torque over the effort limits) get the marker line ``outline``."""
    done = case[case["status"].astype(str) == "completed"]
    front = done["pareto"].map(lambda v: str(v).strip().lower() in ("true", "1", "1.0")) \
        if "pareto" in done.columns else pd.Series(False, index=done.index)
    data, axes, shapes, notes = [], {}, [], []
    for p, (col, ytitle) in enumerate(FRONT_PANELS):
        sfx = "" if p == 0 else "2"
        axes[f"xaxis{sfx}"] = axis("task time [s]", domain=[p * 0.54, p * 0.54 + 0.46],
                                    anchor=f"y{sfx}")
        axes[f"yaxis{sfx}"] = axis(ytitle, log=True, anchor=f"x{sfx}")
        t = pd.to_numeric(done["task_time_s"], errors="coerce")
        raw = pd.to_numeric(done[col], errors="coerce")
        floor = zero_floor(raw)
        ys, text = log_values(raw, floor)
        y, text = pd.Series(ys, index=done.index), pd.Series(text, index=done.index)
        if (raw == 0).any():
            shape, note = zero_marks(floor, sfx)
            shapes.append(shape)
            notes.append(note)
        if p == 0 and front.any():
            f = done.index[front.to_numpy()]
            order = t[f].sort_values(kind="stable").index
            data.append({
                "type": "scatter", "mode": "lines", "name": "front", "x": list(t[order]),
                "y": list(y[order]), "line": {"color": "#888", "dash": "dot", "shape": "hv"},
                "hoverinfo": "skip", "xaxis": "x", "yaxis": "y",
            })
        for i in done.index:
            s = str(done.at[i, "solver"])
            sym = "diamond" if s == "exact" else "circle" if front[i] else "circle-open"
            marker = {"color": colors.get(s, "#444"), "symbol": sym, "size": 10}
            if outlined is not None and bool(outlined.get(i, False)):
                marker["line"] = outline
            data.append({
                "type": "scatter", "mode": "markers", "name": s, "x": [finite(t[i])],
                "y": [y[i]], "text": [text[i]], "legendgroup": s, "showlegend": p == 0,
                "hovertemplate": f"{s}<br>%{{x:.6g}} s: %{{text}}<extra></extra>",
                "marker": marker, "xaxis": f"x{sfx}", "yaxis": f"y{sfx}",
            })
    lay = layout(title, height=420, margin={"l": 70, "r": 20, "t": 50, "b": 60},
                 shapes=shapes, annotations=notes, **axes)
    return figure(data, lay)


def accuracy_figure(
    snaps: pd.DataFrame, solvers: list[str], colors: dict[str, str], title: str
) -> dict:
    """Snapshot solve time against |k_gap| and primal residual, per solver (log axes)."""
    symbols = {"cold": "circle", "warm": "triangle-up"}
    data = []
    cols = ("solve_time_s", "k_gap", "primal_residual")
    values = {c: pd.to_numeric(snaps[c], errors="coerce") for c in cols}
    floors = {c: zero_floor(v) for c, v in values.items()}
    shapes, notes = [], []
    for c, sfx in (("k_gap", ""), ("primal_residual", "2")):
        if (values[c] == 0).any():
            shape, note = zero_marks(floors[c], sfx)
            shapes.append(shape)
            notes.append(note)
    for s in solvers:
        for mode in sorted(set(snaps["mode"])):
            g = snaps[(snaps["solver"] == s) & (snaps["mode"] == mode)]
            if not len(g):
                continue
            t, gap, res = (at_floor(values[c][g.index], floors[c]) for c in cols)
            ok = g["success"].to_numpy(bool)
            marker = {
                "color": colors[s],
                "size": 7,
                "symbol": symbols.get(mode, "square"),
                "opacity": 0.75,
                "line": {"width": 0},
            }
            base = [f"{i} · {'ok' if o else 'fail'}"
                    for i, o in zip(g["instance_id"], ok, strict=True)]
            text = {c: [b + (" · value 0, drawn at the floor" if v == 0 else "")
                        for b, v in zip(base, values[c][g.index], strict=True)]
                    for c in ("k_gap", "primal_residual")}
            common = {
                "type": "scatter",
                "mode": "markers",
                "marker": marker,
                "legendgroup": f"{s}-{mode}",
                "hovertemplate": "%{text}<br>t=%{x:.3g} s<br>%{y:.3g}<extra>"
                f"{s} ({mode})</extra>",
            }
            if mode != "cold":  # warm starts: one click on the legend away (lighter page)
                common["visible"] = "legendonly"
            data.append(
                {
                    **common,
                    "name": f"{s} ({mode})",
                    "x": arr(t),
                    "y": arr(gap),
                    "text": text["k_gap"],
                    "xaxis": "x",
                    "yaxis": "y",
                }
            )
            data.append(
                {
                    **common,
                    "name": f"{s} ({mode})",
                    "x": arr(t),
                    "y": arr(res),
                    "text": text["primal_residual"],
                    "showlegend": False,
                    "xaxis": "x2",
                    "yaxis": "y2",
                }
            )
    lay = layout(
        title,
        height=520,
        xaxis=axis("solve time [s] (log)", log=True, domain=[0, 0.46]),
        yaxis=axis("|k_gap| = |k* − k| / k* (log)", log=True),
        xaxis2=axis("solve time [s] (log)", log=True, domain=[0.56, 1]),
        yaxis2=axis("primal residual (log)", log=True, anchor="x2"),
        margin={"l": 70, "r": 20, "t": 50, "b": 60},
        shapes=shapes,
        annotations=notes,
    )
    return figure(data, lay)


def finite(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


#: Axis titles of the sweep figures (the runs.csv column of each swept axis).
SWEEP_TITLES = {
    "noise_scale": "noise scale (× amplitudes and bias)",
    "frequency_scale": "frequency scale (× noise frequencies; compensators at nominal)",
    "epsilon": "ε [s]",
    "control_dt": "control period [s]",
    "feedback_gain": "feedback gain [1/s]",
    "velocity_limit": "joint velocity limit [rad/s]",
}


#: The panels of the sweep figure: (runs.csv column, x axis, y axis).
SWEEP_PANELS = (("pos_err_max_m", "x", "y"), ("vel_violation_max", "x2", "y2"))


def _sweep_curve(solver: str, c: pd.DataFrame, point: float, axis: str, color: str,
                 ys: dict[str, tuple[list, list[str]]]) -> list[dict]:
    """The traces of one solver's curve in both panels of :func:`sweep_figure`: its medians
    ``ys`` (per column: values on the log axis and hover texts) against the swept values of
    ``c``, ● held / × not, and ☆ on the breakdown ``point`` (NaN: none)."""
    g = c.groupby("value", sort=True)
    xs = [float(v) for v in g.groups]
    style = {"color": color}
    symbols = ["circle" if bool(h["held"].all()) else "x" for _, h in g]
    marks = [x for x in xs if math.isfinite(point)
             and abs(reported(axis, x) - point) <= 1e-9 * point]
    data = []
    for col, xa, ya in SWEEP_PANELS:
        y, text = ys[col]
        unit_ = "m" if col.endswith("_m") else "rad/s"
        data.append({
            "type": "scatter", "mode": "lines+markers", "name": solver, "legendgroup": solver,
            "showlegend": xa == "x", "x": xs, "y": y, "text": text, "xaxis": xa, "yaxis": ya,
            "line": style, "marker": {**style, "size": 8, "symbol": symbols},
            "hovertemplate": f"{solver}<br>%{{x:.3g}}: %{{text}} {unit_}<extra></extra>",
        })
        if marks:  # the breakdown point (frequency_scale: f and 1/f both stand for it)
            data.append({
                "type": "scatter", "mode": "markers", "name": f"{solver} breakdown",
                "legendgroup": solver, "showlegend": False, "x": marks,
                "y": [y[xs.index(x)] for x in marks], "xaxis": xa, "yaxis": ya,
                "marker": {**style, "size": 16, "symbol": "star-open", "line": {"width": 2}},
                "hovertemplate": f"{solver} breakdown point %{{x:.3g}}<extra></extra>",
            })
    return data


def sweep_figure(
    curves: list[tuple[str, pd.DataFrame, float]],
    swept: str,
    colors: dict[str, str],
    title: str,
    thresholds: dict[str, float],
) -> dict:
    """Max position error (left) and max velocity violation (right) against the swept value,
    log-log, one line per solver.

    ``curves``: (solver, rows with ``value``, the two metrics and a boolean ``held``,
    breakdown value or NaN) per solver. Each point is the median over the runs at that value
    (seeds); ● held, × did not hold; ☆ marks the breakdown point; the dashed lines are the
    thresholds ``pos_err_max_m`` [m] and ``vel_violation_max`` [rad/s] when finite. Zeros
    are drawn on the panel's floor line (:func:`zero_marks`), their hover says 0."""
    panels = SWEEP_PANELS
    data, shapes, notes = [], [], []
    x_all: list[float] = []
    med = {}  # (solver, column): medians per swept value
    for solver, c, _ in curves:
        for col, _, _ in panels:
            med[solver, col] = [float(np.median(pd.to_numeric(h[col], errors="coerce")))
                                for _, h in c.groupby("value", sort=True)]
    floors = {col: zero_floor(*(med[s, col] for s, _, _ in curves)) for col, _, _ in panels}
    for col, xa, _ in panels:
        if any(v == 0 for s, _, _ in curves for v in med[s, col]):
            shape, note = zero_marks(floors[col], xa[1:])
            shapes.append(shape)
            notes.append(note)
    for solver, c, point in curves:
        xs = [float(v) for v in c.groupby("value", sort=True).groups]
        x_all += xs
        data += _sweep_curve(solver, c, point, swept, colors[solver],
                             {col: log_values(med[solver, col], floors[col]) for col in floors})
    for col, xa, ya in panels:
        limit = thresholds.get(col, math.inf)
        if math.isfinite(limit) and x_all:
            data.append(
                {
                    "type": "scatter",
                    "mode": "lines",
                    "name": "thresholds",
                    "legendgroup": "thresholds",
                    "showlegend": xa == "x",
                    "x": [min(x_all), max(x_all)],
                    "y": [float(at_floor(limit, floors[col]))] * 2,
                    "xaxis": xa,
                    "yaxis": ya,
                    "line": {"color": "#444", "dash": "dash", "width": 1},
                }
            )
    log_x = bool(x_all) and min(x_all) > 0
    x_title = SWEEP_TITLES.get(swept, swept) + (" (log)" if log_x else "")
    lay = layout(
        title,
        height=480,
        xaxis=axis(x_title, log=log_x, domain=[0, 0.46]),
        yaxis=axis("max position error [m] (log)", log=True),
        xaxis2=axis(x_title, log=log_x, domain=[0.56, 1]),
        yaxis2=axis("max velocity violation [rad/s] (log)", log=True, anchor="x2"),
        margin={"l": 70, "r": 20, "t": 50, "b": 60},
        shapes=shapes,
        annotations=notes,
    )
    return figure(data, lay)
