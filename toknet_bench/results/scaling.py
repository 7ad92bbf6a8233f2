"""How the cost grows with the robot (docs/design.md §6): per solver and task dimension m, the
runs' times against the joint count N, and the power law fitted to them.

The fit is least squares on log t = log c + p log N over the points (N, t) (one per N: the
median over that N's runs), with the 95 % interval of the exponent p from Student's t
distribution with k − 2 degrees of freedom (k points):

    p̂ = Σ(x − x̄)(y − ȳ) / Σ(x − x̄)²,   s² = Σ(y − ŷ)² / (k − 2),   se(p̂) = s / √Σ(x − x̄)²,
    p̂ ± t_{0.975, k−2} · se(p̂),

x = log N, y = log t. Two points give the exponent without an interval; fewer, nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from .breakdown import sweep_axes

#: Confidence level of the exponent's interval.
LEVEL = 0.95


@dataclass(frozen=True)
class PowerFit:
    """t ≈ coefficient · N^exponent [the times' unit], fitted on ``points`` (N, t) pairs:
    ``low``/``high`` bound the exponent's LEVEL interval (NaN below three points)."""

    exponent: float
    low: float
    high: float
    coefficient: float
    points: int

    def at(self, n: np.ndarray | float) -> np.ndarray:
        """The fitted time at joint counts ``n``."""
        return self.coefficient * np.asarray(n, dtype=float) ** self.exponent


def power_fit(n: np.ndarray, t: np.ndarray, level: float = LEVEL) -> PowerFit:
    """The power law t = c N^p by least squares on log-log (see the module's docstring) over
    the pairs with N > 0 and a positive finite t; NaN where too few pairs (or one N) remain."""
    n, t = np.asarray(n, dtype=float), np.asarray(t, dtype=float)
    use = np.isfinite(n) & np.isfinite(t) & (n > 0) & (t > 0)
    x, y = np.log(n[use]), np.log(t[use])
    k = int(x.size)
    nan = math.nan
    if k < 2 or np.ptp(x) == 0:
        return PowerFit(nan, nan, nan, nan, k)
    dx = x - x.mean()
    sxx = float(dx @ dx)
    p = float(dx @ (y - y.mean())) / sxx
    a = float(y.mean() - p * x.mean())
    if k < 3:
        return PowerFit(p, nan, nan, math.exp(a), k)
    s2 = float(np.sum((y - (a + p * x)) ** 2)) / (k - 2)
    half = float(stats.t.ppf(0.5 + level / 2, k - 2)) * math.sqrt(s2 / sxx)
    return PowerFit(p, p - half, p + half, math.exp(a), k)


def sizes(runs: pd.DataFrame) -> dict[str, list[int]]:
    """Per suite: the distinct joint counts N (``n_joints``) of its runs, sorted."""
    if not len(runs) or "n_joints" not in runs.columns:
        return {}
    n = pd.to_numeric(runs["n_joints"], errors="coerce")
    out: dict[str, list[int]] = {}
    for suite, g in n.groupby(runs["suite"].astype(str), sort=True):
        out[str(suite)] = sorted({int(v) for v in g.dropna()})
    return out


#: The controller that solves nothing (``null``, docs/design.md §5): the floor of a step. Its
#: runs stand still and end at ``t_max`` by design; they count as completed ones do.
FLOOR = "null"
#: The columns of :func:`size_table` besides its keys (suite, solver, task_dim, n_joints).
SIZE_VALUES = ("runs", "solve_time_s", "harness_s", "step_s", "solver_share")


def size_table(runs: pd.DataFrame) -> pd.DataFrame:
    """Per (suite, solver, task_dim, n_joints), over the completed nominal runs (no swept
    value; :data:`FLOOR`'s runs that reached t_max): ``runs``, and the medians over them of
    ``solve_time_s`` (the run's median solver time per step, ``solve_time_median_s``),
    ``harness_s`` (its median time per step outside the controller's call,
    ``harness_overhead_us_median``), ``step_s`` (its wall time per step, ``wall_s / steps``:
    loop, scheduled k* checks and trace included) and ``solver_share`` (the solver's share
    of a control step: solve_time_median_s / step_time_median_s, the loop step's median, as
    ``toknet-bench perf`` measures it; wall_s / steps in a results folder without that
    column [-]; NaN for :data:`FLOOR`, which has no solver) [s]."""
    keys = ["suite", "solver", "task_dim", "n_joints"]
    if not len(runs) or not {"n_joints", "task_dim"} <= set(runs.columns):
        return pd.DataFrame(columns=[*keys, *SIZE_VALUES])
    num = {c: pd.to_numeric(runs[c], errors="coerce") for c in
           ("n_joints", "task_dim", "solve_time_median_s", "harness_overhead_us_median",
            "wall_s", "steps")}
    with np.errstate(divide="ignore", invalid="ignore"):
        step = num["wall_s"] / num["steps"].where(num["steps"] > 0)
    loop_step = (pd.to_numeric(runs["step_time_median_s"], errors="coerce")
                 if "step_time_median_s" in runs.columns else step * np.nan).fillna(step)
    table = pd.DataFrame({
        "suite": runs["suite"].astype(str), "solver": runs["solver"].astype(str),
        "task_dim": num["task_dim"], "n_joints": num["n_joints"],
        "solve_time_s": num["solve_time_median_s"],
        "harness_s": num["harness_overhead_us_median"] * 1e-6,
        "step_s": step, "solver_share": num["solve_time_median_s"] / loop_step,
    })
    status, floor = runs["status"].astype(str), runs["solver"].astype(str) == FLOOR
    table.loc[floor.to_numpy(), "solver_share"] = np.nan
    use = (((status == "completed") | (floor & (status == "t_max_reached")))
           & (sweep_axes(runs) == "")
           & table["n_joints"].notna() & table["task_dim"].notna())
    g = table[use.to_numpy()].groupby(keys, sort=True)
    out = g[list(SIZE_VALUES[1:])].median()
    out.insert(0, "runs", g.size())
    out = out.reset_index()
    return out.astype({"task_dim": int, "n_joints": int})


def fits(table: pd.DataFrame, value: str = "solve_time_s") -> dict[tuple, PowerFit]:
    """Per (suite, solver, task_dim) of a :func:`size_table`: the power law of ``value``
    against n_joints."""
    return {key: power_fit(g["n_joints"].to_numpy(float), g[value].to_numpy(float))
            for key, g in table.groupby(["suite", "solver", "task_dim"], sort=True)}


def fine_step_table(snaps: pd.DataFrame) -> pd.DataFrame:
    """Per (suite, solver, task_dim, n_joints) of the cold snapshot solves with iterations:
    ``instances`` and the median of solve_time_s / iterations [s] (the networks: the cost of
    one fine integration step; a QP solver: of one iteration)."""
    keys = ["suite", "solver", "task_dim", "n_joints"]
    cols = ["instances", "per_iteration_s"]
    if not len(snaps) or not {"n_joints", "task_dim", "iterations"} <= set(snaps.columns):
        return pd.DataFrame(columns=[*keys, *cols])
    it = pd.to_numeric(snaps["iterations"], errors="coerce")
    t = pd.to_numeric(snaps["solve_time_s"], errors="coerce")
    table = pd.DataFrame({
        "suite": snaps["suite"].astype(str), "solver": snaps["solver"].astype(str),
        "task_dim": pd.to_numeric(snaps["task_dim"], errors="coerce"),
        "n_joints": pd.to_numeric(snaps["n_joints"], errors="coerce"),
        "per_iteration_s": t / it.where(it > 0),
    })
    use = (snaps["mode"].astype(str) == "cold").to_numpy() & table.notna().all(axis=1)
    g = table[use].groupby(keys, sort=True)["per_iteration_s"]
    out = pd.DataFrame({"instances": g.size(), "per_iteration_s": g.median()}).reset_index()
    return out.astype({"task_dim": int, "n_joints": int})
