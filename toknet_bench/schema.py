"""The columns of the results tables: one table, from which every column list is derived.

``COLUMNS`` lists every column of ``runs.csv`` and ``snapshots.csv`` once, with its unit, its
type, the table(s) it belongs to and its meaning (docs/design.md §6 defines each metric,
§7 the results folder). Each CSV holds the rows of its table in the order of ``COLUMNS``;
``columns.csv`` (the column dictionary) lists runs.csv's columns, then snapshots.csv's others.
To add a column, add one row here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Table = Literal["runs", "snapshots", "both"]
Dtype = Literal["str", "int", "float", "bool"]


@dataclass(frozen=True)
class Column:
    """One column of runs.csv and/or snapshots.csv."""

    name: str
    unit: str  # "" for names, counts and flags; "-" for dimensionless ratios
    dtype: Dtype  # "str": a text column (missing written as empty)
    table: Table
    meaning: str
    key: bool = False  # identifies the row: the run's configuration, the snapshot instance
    metric: bool = False  # computed by metrics.run_metrics from a rollout trace
    timing: bool = False  # a measured time: differs between otherwise identical runs

    def in_table(self, table: Literal["runs", "snapshots"]) -> bool:
        return self.table in (table, "both")


#: Every column, in file order (each file takes its own rows, in this order).
COLUMNS: tuple[Column, ...] = (
    # -- keys: what identifies a run, a snapshot instance and its solve ----------------------------
    Column("run_id", "", "str", "both",
           "hash of the run's whole configuration (12 hex digits)", key=True),
    Column("suite", "", "str", "both",
           "suite name", key=True),
    Column("robot", "", "str", "both",
           "robot name", key=True),
    Column("path", "", "str", "both",
           "path name in the suite", key=True),
    Column("noise", "", "str", "both",
           "noise case name in the suite", key=True),
    Column("channel", "", "str", "both",
           "noise channel: state | actuation | measurement", key=True),
    Column("seed", "", "int", "runs",
           "seed of the controller's random initial state", key=True),
    Column("instance_id", "", "str", "snapshots",
           "snapshot instance id (= 'name' in the qpbenchmark export)", key=True),
    Column("source", "", "str", "snapshots",
           "instance source: rollout (exact rollout states) | random", key=True),
    Column("solver", "", "str", "both",
           "solver name", key=True),
    Column("profile", "", "str", "both",
           "solver settings profile", key=True),
    Column("mode", "", "str", "snapshots",
           "cold (solver reset per instance) | warm (warm-started from the previous)", key=True),
    # -- one snapshot solve (docs/design.md §5, §6) ------------------------------------------------
    Column("k", "-", "float", "snapshots",
           "speed factor of the answer"),
    Column("k_star", "-", "float", "snapshots",
           "exact optimum k* (LP, DAQP with vertex purification)"),
    Column("k_gap", "-", "float", "snapshots",
           "(k* - k) / k*"),
    Column("primal_residual", "-", "float", "snapshots",
           "max of bound violation and ||Upsilon w - b||_inf"),
    Column("dual_residual", "-", "float", "snapshots",
           "qpsolvers' dual residual (networks: ||xi||_inf); NaN without multipliers"),
    Column("duality_gap", "-", "float", "snapshots",
           "qpsolvers' duality gap; NaN without multipliers"),
    Column("solve_time_s", "s", "float", "snapshots",
           "solver-only time (networks: wall time of the snapshot integration)", timing=True),
    Column("build_time_s", "s", "float", "snapshots",
           "problem build/update time", timing=True),
    Column("iterations", "", "int", "snapshots",
           "solver iterations (networks: fine integration steps)"),
    # -- run metrics (docs/design.md §6): what metrics.run_metrics returns -------------------------
    Column("status", "", "str", "both",
           "completed | timeout | failed (runs); solver status (snapshots)", metric=True),
    Column("task_time_s", "s", "float", "runs",
           "time at which the path parameter s reached S (NaN if not)", metric=True),
    Column("k_opt_mean", "-", "float", "runs",
           "mean over steps of k_applied / k*(theta), k* exact at the true state", metric=True),
    Column("k_opt_min", "-", "float", "runs",
           "minimum over steps of k_applied / k*(theta)", metric=True),
    Column("pos_err_max_m", "m", "float", "runs",
           "max of ||r_d(s) - r(theta)||", metric=True),
    Column("pos_err_rms_m", "m", "float", "runs",
           "root mean square of ||r_d(s) - r(theta)||", metric=True),
    Column("vel_violation_max", "rad/s", "float", "runs",
           "largest excursion of an applied joint velocity beyond its limits", metric=True),
    Column("eq_residual_max", "m/s", "float", "runs",
           "max ||J thetadot - k rdot_d - b||_inf of the command", metric=True),
    Column("solve_time_median_s", "s", "float", "runs",
           "median solver-only time per control step", metric=True, timing=True),
    Column("solve_time_p95_s", "s", "float", "runs",
           "95th percentile solver-only time per control step", metric=True, timing=True),
    Column("build_time_median_s", "s", "float", "runs",
           "median QP build/update time per control step", metric=True, timing=True),
    Column("failures", "", "int", "runs",
           "control steps whose solve failed", metric=True),
    Column("steps", "", "int", "runs",
           "control steps run", metric=True),
    Column("wall_s", "s", "float", "runs",
           "wall time of the run (simulation loop)", metric=True, timing=True),
    # -- the rest of a run and of a snapshot solve -------------------------------------------------
    Column("success", "", "bool", "snapshots",
           "residuals and |k_gap| under the profile's tolerance (and the solver claims success)"),
    Column("reason", "", "str", "both",
           "why the run or the solve failed ('' otherwise)"),
    Column("kstar_checks", "", "int", "runs",
           "steps where k* was cross-checked by the second exact method"),
    Column("kstar_disagreements", "", "int", "runs",
           "cross-checks where DAQP and HiGHS disagreed (> 1e-9 relative)"),
    Column("kstar_check_max_rel_diff", "-", "float", "runs",
           "largest relative difference seen in the cross-checks"),
    Column("harness_overhead_us_median", "us", "float", "runs",
           "median time per step outside solver and k* reference", timing=True),
    Column("s_final", "s", "float", "runs",
           "path parameter at the end of the run"),
    Column("velocity_limit", "rad/s", "float", "runs",
           "largest joint velocity limit of the run (symmetric ±)"),
    Column("hard_stops", "", "int", "runs",
           "steps whose acceleration/position/k-rate box was empty or left (5) infeasible"),
    Column("toppra_time_s", "s", "float", "runs",
           "TOPP-RA minimum time of the run's own joint path under its limits (completed)"),
    Column("time_ratio_toppra", "-", "float", "runs",
           "task_time_s / toppra_time_s (1 = time-optimal along this joint path)"),
    Column("settle_time_eps", "epsilon", "float", "snapshots",
           "networks: simulated time to settle, in units of epsilon"),
    Column("settle_time_s", "s", "float", "snapshots",
           "networks: simulated time to settle"),
)

#: name → Column.
BY_NAME: dict[str, Column] = {c.name: c for c in COLUMNS}


def _names(table: Literal["runs", "snapshots"], **flags: bool) -> tuple[str, ...]:
    return tuple(
        c.name
        for c in COLUMNS
        if c.in_table(table) and all(getattr(c, f) == v for f, v in flags.items())
    )


#: Columns of runs.csv, in order: the run keys, the run metrics, then the rest.
RUN_COLUMNS = _names("runs")
#: Run keys of runs.csv, in order (the columns that identify a run).
RUN_KEYS = _names("runs", key=True)
#: Run metrics of runs.csv (after the keys), in order: what metrics.run_metrics returns.
RUN_METRICS = _names("runs", metric=True)
#: Columns of snapshots.csv, in order.
SNAPSHOT_COLUMNS = _names("snapshots")
#: Text columns (everything else is numeric or boolean).
RUN_STRING_COLUMNS = tuple(n for n in RUN_COLUMNS if BY_NAME[n].dtype == "str")
SNAPSHOT_STRING_COLUMNS = tuple(n for n in SNAPSHOT_COLUMNS if BY_NAME[n].dtype == "str")
#: Timing columns (of either table): they differ between otherwise identical runs.
TIMING_COLUMNS = tuple(c.name for c in COLUMNS if c.timing)
#: Column order of columns.csv: runs.csv's columns, then snapshots.csv's others.
DOC_COLUMNS = (*RUN_COLUMNS, *(n for n in SNAPSHOT_COLUMNS if n not in RUN_COLUMNS))
#: Row order of runs.csv and snapshots.csv (diff-friendly).
RUN_SORT = ("suite", "robot", "path", "noise", "channel", "seed", "solver", "run_id")
SNAPSHOT_SORT = ("suite", "solver", "mode", "instance_id")


def unit(name: str) -> str:
    """Unit of column ``name`` ("" when it has none or is not a column)."""
    c = BY_NAME.get(name)
    return c.unit if c is not None else ""


def meaning(name: str) -> str:
    """Meaning of column ``name`` ("" when it is not a column)."""
    c = BY_NAME.get(name)
    return c.meaning if c is not None else ""


def _check() -> None:
    assert len(BY_NAME) == len(COLUMNS), "duplicate column name"
    assert RUN_COLUMNS[: len(RUN_KEYS) + len(RUN_METRICS)] == (*RUN_KEYS, *RUN_METRICS)
    for name in (*RUN_SORT, *SNAPSHOT_SORT):
        assert name in BY_NAME, name


_check()
