"""The report's scaling page, ``scaling.html`` (docs/design.md §6): for each suite whose runs
have more than one joint count N, per task dimension m, the median solver time against N
with the fitted power law (:mod:`toknet_bench.results.scaling`), the harness time per step and
the solver's share of a step against N, and the network integrators' cost against N. Built
from runs.csv and snapshots.csv alone."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import jinja2
import pandas as pd

from ..results.scaling import (
    FLOOR,
    LEVEL,
    PowerFit,
    fine_step_table,
    fits,
    size_table,
    sizes,
)
from .data import Results, is_network, slug, solver_order
from .figures import axis, figure, layout

#: The page's file name, next to index.html.
PAGE = "scaling.html"


def scaling_suites(res: Results) -> list[str]:
    """The suites whose runs have more than one joint count (the page's sections)."""
    return [s for s, ns in sizes(res.runs).items() if len(ns) > 1]


def _series(name: str, color: str, x, y, sfx: str = "", **kw) -> dict:
    tr = {"type": "scatter", "mode": "lines+markers", "name": name, "legendgroup": name,
          "x": [float(v) for v in x], "y": [float(v) if math.isfinite(v) else None for v in y],
          "xaxis": f"x{sfx}", "yaxis": f"y{sfx}", "line": {"color": color, "width": 1.5},
          "marker": {"color": color, "size": 8},
          "hovertemplate": f"{name}<br>N = %{{x}}: %{{y:.3g}}<extra></extra>"}
    tr.update(kw)
    return tr


def fit_text(f: PowerFit) -> str:
    """``N^1.23 [1.10, 1.36]`` (the interval only from three points on)."""
    if not math.isfinite(f.exponent):
        return "no fit"
    ci = f" [{f.low:.2f}, {f.high:.2f}]" if math.isfinite(f.low) else " (2 points: no interval)"
    return f"N^{f.exponent:.2f}{ci}"


def time_figure(table: pd.DataFrame, fitted: dict, solvers: list[str], colors: dict[str, str],
                title: str) -> dict:
    """Median solver time per step against N, log-log, per solver (markers: the medians over
    the runs at each N; dotted: the fitted power law, named with its exponent)."""
    data = []
    for s in solvers:
        g = table[table["solver"] == s].sort_values("n_joints")
        if not len(g):
            continue
        f = fitted[s]
        data.append(_series(f"{s}: {fit_text(f)}", colors.get(s, "#444"), g["n_joints"],
                            g["solve_time_s"], mode="markers"))
        if math.isfinite(f.exponent):
            n = g["n_joints"].to_numpy(float)
            data.append(_series(f"{s}: {fit_text(f)}", colors.get(s, "#444"), n, f.at(n),
                                mode="lines", showlegend=False, hoverinfo="skip",
                                line={"color": colors.get(s, "#444"), "dash": "dot"}))
    lay = layout(title, height=440, margin={"l": 70, "r": 20, "t": 50, "b": 60},
                 xaxis=axis("joints N (log)", log=True),
                 yaxis=axis("median solver time per step [s] (log)", log=True))
    return figure(data, lay)


def panels_figure(panels: list[tuple[str, str, bool]], table: pd.DataFrame, solvers: list[str],
                  colors: dict[str, str], title: str) -> dict:
    """One panel per ``(column of table, y title, log y)``, against N on a log axis, a line
    per solver (the medians over its runs at each N)."""
    data, axes = [], {}
    width = 1.0 / len(panels)
    for p, (col, ytitle, log) in enumerate(panels):
        sfx = "" if p == 0 else str(p + 1)
        axes[f"xaxis{sfx}"] = axis("joints N (log)", log=True, anchor=f"y{sfx}",
                                   domain=[p * width, (p + 1) * width - 0.08])
        axes[f"yaxis{sfx}"] = axis(ytitle, log=log, anchor=f"x{sfx}",
                                   **({} if log else {"rangemode": "tozero"}))
        for s in solvers:
            g = table[table["solver"] == s].sort_values("n_joints")
            if len(g) and g[col].notna().any():
                data.append(_series(s, colors.get(s, "#444"), g["n_joints"], g[col], sfx,
                                    showlegend=p == 0))
    lay = layout(title, height=420, margin={"l": 70, "r": 20, "t": 50, "b": 60}, **axes)
    return figure(data, lay)


def _fit_rows(fitted: dict, table: pd.DataFrame, solvers: list[str]) -> list[dict]:
    rows = []
    for s in solvers:
        if s not in fitted:
            continue
        f, g = fitted[s], table[table["solver"] == s]
        rows.append({"solver": s, "exponent": f.exponent, "low": f.low, "high": f.high,
                     "points": f.points, "sizes": ", ".join(str(n) for n in g["n_joints"]),
                     "runs": int(g["runs"].sum())})
    return rows


def _task_section(suite: str, m: int, table: pd.DataFrame, steps: pd.DataFrame,
                  order: list[str], colors: dict[str, str], figs: dict) -> dict:
    """The figures (added to ``figs``) and fit table of one suite and task dimension."""
    solvers = [s for s in order if s in set(table["solver"])]
    timed = [s for s in solvers if s != FLOOR]  # the floor solves nothing: no solver time
    fitted = {key[1]: f for key, f in fits(table).items()}
    fid = f"scaling-{slug(suite)}-m{m}"
    figs[f"{fid}-time"] = time_figure(table, fitted, timed, colors,
                                      f"Median solver time per step against N (m = {m})")
    figs[f"{fid}-harness"] = panels_figure(
        [("harness_s", "harness time per step [s] (log)", True),
         ("solver_share", "solver's share of the step [-]", False)],
        table, solvers, colors, f"The harness and the solver's share of a step (m = {m})"
        + (f"; {FLOOR}: the floor, a step without a solver" if FLOOR in solvers else ""))
    nets = [s for s in solvers if is_network(s)]
    out = {"m": m, "fid": fid, "fits": _fit_rows(fitted, table, timed), "networks": None}
    if nets:
        cost = table[table["solver"].isin(nets)].merge(
            steps, on=["suite", "solver", "task_dim", "n_joints"], how="left")
        figs[f"{fid}-networks"] = panels_figure(
            [("solve_time_s", "integration time per control step [s] (log)", True),
             ("per_iteration_s", "time per fine integration step [s] (log)", True)],
            cost, nets, colors, f"The network integrators' cost against N (m = {m})")
        out["networks"] = f"{fid}-networks"
    return out


def scaling_context(res: Results, colors: dict[str, str]) -> tuple[list[dict], dict]:
    """The page's sections (per suite of :func:`scaling_suites`: name, N values, per task
    dimension its figure ids and fit rows) and figures; ``([], {})`` when no suite has more
    than one N."""
    suites = scaling_suites(res)
    if not suites:
        return [], {}
    table, steps = size_table(res.runs), fine_step_table(res.snaps)
    figs: dict[str, dict] = {}
    sections = []
    for suite in suites:
        t = table[table["suite"] == suite]
        order = solver_order(res, suite, t["solver"])
        tasks = [_task_section(suite, int(m), t[t["task_dim"] == m], steps, order, colors, figs)
                 for m in sorted(set(t["task_dim"]))]
        sections.append({"name": suite, "slug": slug(suite), "sizes": sizes(res.runs)[suite],
                         "tasks": tasks})
    return sections, figs



def write_scaling_page(root: Path, res: Results, env: jinja2.Environment,
                       colors: dict[str, str], write: Callable[[Path, bytes], None],
                       figs_json: Callable[[dict], str]) -> bool:
    """Write ``scaling.html`` (``write(path, bytes)``; ``figs_json``: the figures as the page's
    JSON) when a suite has more than one N, else remove a stale one; True when written."""
    sections, figs = scaling_context(res, colors)
    path = root / PAGE
    if not sections:
        path.unlink(missing_ok=True)
        return False
    html = env.get_template(PAGE).render(
        title="toknet-bench report: scaling", prefix="", meta=res.meta, sections=sections,
        level=LEVEL, figs_json=figs_json(figs))
    write(path, html.encode())
    return True
