"""The run page's figures (plotly specs as plain dicts, :mod:`.figures`' helpers): the
end-effector path, position error, the networks' error identity, joint velocities and
accelerations against their limits, k against k*, the network and compensator states and the
solver time per control step, each drawn from the run's trace, downsampled to ``buckets``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .downsample import minmax_indices
from .figures import PALETTE, arr, at_floor, axis, figure, layout, positive, zero_floor


def _line(t, y, buckets: int, name: str, **style) -> dict:
    idx = minmax_indices(y, buckets)
    tr = {
        "type": "scatter",
        "mode": "lines",
        "name": name,
        "x": arr(np.asarray(t)[idx]),
        "y": arr(np.asarray(y)[idx]),
    }
    tr.update(style)
    return tr


def path_figure(tr: pd.DataFrame, buckets: int) -> dict:
    """Desired vs actual end-effector path in the two axes the desired path spans most."""
    rd = tr[["rd_x", "rd_y", "rd_z"]].to_numpy(float)
    r = tr[["r_x", "r_y", "r_z"]].to_numpy(float)
    span = np.nanmax(rd, axis=0) - np.nanmin(rd, axis=0)
    span = np.where(np.isfinite(span), span, -1)
    a, b = sorted(np.argsort(-span, kind="stable")[:2])
    names = "xyz"
    idx = np.unique(
        np.concatenate(
            [
                minmax_indices(r[:, a], buckets),
                minmax_indices(r[:, b], buckets),
                minmax_indices(tr["pos_err"].to_numpy(float), buckets),
                np.linspace(0, len(tr) - 1, min(len(tr), buckets)).astype(int),
            ]
        )
    )
    data = [
        {
            "type": "scatter",
            "mode": "lines",
            "name": "desired r_d(s)",
            "x": arr(rd[idx, a]),
            "y": arr(rd[idx, b]),
            "line": {"color": "#888", "dash": "dash", "width": 2},
        },
        {
            "type": "scatter",
            "mode": "lines",
            "name": "actual r(θ)",
            "x": arr(r[idx, a]),
            "y": arr(r[idx, b]),
            "line": {"color": "#1f77b4", "width": 1.5},
        },
        {
            "type": "scatter",
            "mode": "markers",
            "name": "start",
            "x": [float(r[0, a])],
            "y": [float(r[0, b])],
            "marker": {"color": "#2ca02c", "size": 9},
        },
        {
            "type": "scatter",
            "mode": "markers",
            "name": "end",
            "x": [float(r[-1, a])],
            "y": [float(r[-1, b])],
            "marker": {"color": "#d62728", "size": 9, "symbol": "x"},
        },
    ]
    lay = layout(
        "End-effector path: desired vs actual",
        height=420,
        xaxis=axis(f"{names[a]} [m]"),
        yaxis=axis(f"{names[b]} [m]", scaleanchor="x", scaleratio=1),
    )
    return figure(data, lay)


def pos_err_figure(tr: pd.DataFrame, buckets: int) -> dict:
    t = tr["t"].to_numpy(float)
    data = [
        _line(
            t,
            positive(tr["pos_err"]),
            buckets,
            "‖r_d(s) − r(θ)‖",
            line={"color": "#d62728", "width": 1.2},
        )
    ]
    return figure(
        data,
        layout(
            "Position error",
            xaxis=axis("t [s]"),
            yaxis=axis("position error [m] (log)", log=True),
            showlegend=False,
        ),
    )


def error_identity_figure(tr: pd.DataFrame, buckets: int, epsilon: float) -> dict:
    """Per axis, the position error e = r_d − r [m] (solid) and its prediction from the
    network state, e(t₁) − ε(λ(t) − λ(t₁)) (dashed): equal for b = 0 (docs/design.md §6)."""
    from ..results.stats import error_identity

    de, dl = error_identity(tr, epsilon)
    t = tr["t"].to_numpy(float)[1:]
    e1 = tr[["rd_x", "rd_y", "rd_z"]].to_numpy(float)[1] - tr[["r_x", "r_y", "r_z"]].to_numpy(
        float
    )[1]
    data = []
    for a, ax in enumerate("xyz"):
        color = PALETTE[a]
        data.append(_line(t, e1[a] + de[:, a], buckets, f"e_{ax}",
                          line={"color": color, "width": 1.4}))
        data.append(_line(t, e1[a] + dl[:, a], buckets, f"e_{ax}(t₁) − ε(λ_{a} − λ_{a}(t₁))",
                          line={"color": color, "width": 1.4, "dash": "dash"}))
    return figure(
        data,
        layout(
            f"Position error and the identity e(t) − e(0) = −ε(λ(t) − λ(0)) (b = 0, "
            f"ε = {epsilon:g} s)",
            xaxis=axis("t [s]"),
            yaxis=axis("r_d − r [m]"),
        ),
    )


def velocity_figure(tr: pd.DataFrame, buckets: int, limits: np.ndarray | None) -> dict:
    t = tr["t"].to_numpy(float)
    cols = sorted(
        (c for c in tr.columns if c.startswith("thetadot_")), key=lambda c: int(c.split("_")[1])
    )
    data = []
    for i, c in enumerate(cols):
        data.append(
            _line(
                t,
                tr[c].to_numpy(float),
                buckets,
                f"θ̇{_sub(c.split('_')[1])}",
                line={"color": PALETTE[i % len(PALETTE)], "width": 1},
            )
        )
    if cols:
        env = np.nanmax(np.abs(tr[cols].to_numpy(float)), axis=1)
        data.append(
            _line(t, env, buckets, "max |θ̇ᵢ|", line={"color": "#444", "width": 1, "dash": "dot"})
        )
    title = "Joint velocities"
    if limits is not None and len(limits):
        data += _limit_lines(t, limits, "limit ±θ̇⁺")
        title += " with their limits"
    else:
        title += " (limits not recorded for this run: max |θ̇ᵢ| envelope shown)"
    return figure(
        data,
        layout(
            title,
            height=460,
            xaxis=axis("t [s]"),
            yaxis=axis("θ̇ [rad/s]"),
            margin={"l": 70, "r": 20, "t": 50, "b": 50},
        ),
    )


def joint_accelerations(tr: pd.DataFrame, dt: float) -> np.ndarray:
    """(steps, n) applied joint accelerations [rad/s²], as ``accel_*`` measures them
    (:func:`toknet_bench.loop.metrics.smoothness`): per period, the change of the joints' own mean
    velocity Δθ/dt [rad/s] over ``dt`` [s], from rest. The last period's mean velocity needs
    the state after it, which the trace does not hold: its command θ̇ stands for it."""
    n = len([c for c in tr.columns if c.startswith("thetadot_")])
    theta = tr[[f"theta_{j}" for j in range(n)]].to_numpy(float)
    w = np.vstack([np.diff(theta, axis=0) / dt,
                   tr[[f"thetadot_{j}" for j in range(n)]].to_numpy(float)[-1:]])
    return np.diff(w, axis=0, prepend=0.0) / dt


def _limit_lines(t, limits, name: str) -> list[dict]:
    """Dashed ±limit lines over ``t``'s span, one legend entry ``name`` for all."""
    t0, t1 = float(t[0]), float(t[-1])
    uniq = np.unique(np.round(np.asarray(limits, float), 12))
    return [
        {
            "type": "scatter", "mode": "lines", "name": name if j == 0 and sign == 1 else "",
            "showlegend": bool(j == 0 and sign == 1), "legendgroup": "limits",
            "x": [t0, t1], "y": [sign * float(v), sign * float(v)],
            "line": {"color": "#000", "width": 1.5, "dash": "dash"}, "hoverinfo": "y",
        }
        for j, v in enumerate(uniq) for sign in (1, -1)
    ]


def acceleration_figure(tr: pd.DataFrame, buckets: int, dt: float,
                        limits: np.ndarray | None) -> dict:
    """The applied joint accelerations (:func:`joint_accelerations`) against time: the max
    |θ̈ᵢ| envelope, each joint (hidden until clicked in the legend), and ±a when the run had an
    acceleration limit ``limits`` [rad/s²]."""
    t = tr["t"].to_numpy(float)
    acc = joint_accelerations(tr, dt)
    # the joints one click on the legend away: the envelope against a is the judgement's, and
    # the page draws one panel less at load
    data = [_line(t, acc[:, j], buckets, f"θ̈{_sub(str(j))}",
                  line={"color": PALETTE[j % len(PALETTE)], "width": 1}, visible="legendonly")
            for j in range(acc.shape[1])]
    if acc.shape[1]:
        data.append(_line(t, np.nanmax(np.abs(acc), axis=1), buckets, "max |θ̈ᵢ|",
                          line={"color": "#d62728", "width": 1.2}))
    title = "Applied joint accelerations (change of the mean velocity Δθ/dt per period)"
    if limits is not None and len(limits):
        data += _limit_lines(t, limits, "limit ±a")
        title += " with their limits"
    else:
        title += ": no acceleration limit recorded for this run"
    return figure(data, layout(title, height=460, xaxis=axis("t [s]"),
                               yaxis=axis("θ̈ [rad/s²]"),
                               margin={"l": 70, "r": 20, "t": 50, "b": 50}))


def k_figure(tr: pd.DataFrame, buckets: int) -> dict:
    t = tr["t"].to_numpy(float)
    data = [
        _line(
            t,
            tr["k_star"].to_numpy(float),
            buckets,
            "k* (exact LP optimum)",
            line={"color": "#000", "width": 2, "dash": "dash"},
        ),
        _line(
            t,
            tr["k"].to_numpy(float),
            buckets,
            "k applied",
            line={"color": "#1f77b4", "width": 1.2},
        ),
    ]
    if "k_cmd" in tr.columns:
        data.append(
            _line(
                t,
                tr["k_cmd"].to_numpy(float),
                buckets,
                "k commanded",
                line={"color": "#ff7f0e", "width": 1},
                visible="legendonly",
            )
        )
    return figure(
        data, layout("Speed factor k with k* overlaid", xaxis=axis("t [s]"), yaxis=axis("k [-]"))
    )


def state_figure(tr: pd.DataFrame, buckets: int, prefix: str, title: str, label: str) -> dict:
    t = tr["t"].to_numpy(float)
    cols = sorted((c for c in tr.columns if c.startswith(prefix)), key=lambda c: (len(c), c))
    data = [
        _line(
            t,
            tr[c].to_numpy(float),
            buckets,
            c,
            line={"color": PALETTE[i % len(PALETTE)], "width": 1},
        )
        for i, c in enumerate(cols)
    ]
    return figure(data, layout(title, xaxis=axis("t [s]"), yaxis=axis(label)))


def solve_time_figure(tr: pd.DataFrame, buckets: int) -> dict:
    t = tr["t"].to_numpy(float)
    data = [
        _line(
            t,
            positive(tr["solve_time_s"]),
            buckets,
            "solve time",
            line={"color": "#9467bd", "width": 1},
        )
    ]
    if (
        "build_time_s" in tr.columns
        and np.nanmax(np.abs(tr["build_time_s"].to_numpy(float)), initial=0) > 0
    ):
        data.append(
            _line(
                t,
                positive(tr["build_time_s"]),
                buckets,
                "build time",
                line={"color": "#8c564b", "width": 1},
            )
        )
    if "ok" in tr.columns:
        bad = ~tr["ok"].to_numpy(bool)
        if bad.any():
            times = tr["solve_time_s"].to_numpy(float)
            y = at_floor(times, zero_floor(times))[bad]
            data.append(
                {
                    "type": "scatter",
                    "mode": "markers",
                    "name": "failed solve",
                    "x": arr(t[bad][:2000]),
                    "y": arr(y[:2000]),
                    "marker": {"color": "#d62728", "size": 6, "symbol": "x"},
                }
            )
    return figure(
        data,
        layout(
            "Solver time per control step",
            xaxis=axis("t [s]"),
            yaxis=axis("time [s] (log)", log=True),
        ),
    )


def _sub(digits: str) -> str:
    return digits.translate(str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉"))
