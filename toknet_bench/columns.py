"""The columns of the results tables: one table, from which every column list is derived.

``COLUMNS`` lists every column of ``runs.csv`` and ``snapshots.csv`` once, with its unit, its
type, the table(s) it belongs to and its meaning (docs/design.md §6 defines each metric,
§7 the results folder). Each CSV holds the rows of its table in the order of ``COLUMNS``;
``columns.csv`` (the column dictionary) lists runs.csv's columns, then snapshots.csv's others.
To add a column, add one row here. :class:`TraceColumns` reads a trace's columns (the
per-step table a run records) as float arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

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
    config: bool = False  # a swept value of the run's configuration (not a key, not a result)
    provenance: bool = False  # what produced the row (a package version, the commit)

    def in_table(self, table: Literal["runs", "snapshots"]) -> bool:
        return self.table in (table, "both")


#: Every column, in file order (each file takes its own rows, in this order).
#: Every failure cause of a QP step or snapshot (docs/design.md §6), in the order of runs.csv's
#: ``fail_<cause>`` count columns.
CAUSES = (
    "false_infeasible",  # the solver reports infeasible/unbounded, but k* exists
    "max_iter",  # the iteration cap was reached
    "time_limit",  # the time limit was reached
    "inaccurate",  # claimed success (or the solver's own "inaccurate"), but not within tol
    "refused",  # the solver rejects the problem as posed (P not positive definite, ...)
    "error",  # an exception, or the solver's numerical-error / unexplained status
    "nan",  # a NaN or inf answer
    "infeasible",  # the solver reports infeasible/unbounded and k* indeed does not exist
)
#: runs.csv count column of each cause.
COUNT_COLUMNS = tuple(f"fail_{c}" for c in CAUSES)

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
           "completed | t_max_reached (the periods ran out before s reached S) | failed (runs); "
           "solver status (snapshots). A run killed at --timeout is failed", metric=True),
    Column("task_time_s", "s", "float", "runs",
           "time at which the path parameter s reached S (NaN if not)", metric=True),
    Column("k_opt_mean", "-", "float", "runs",
           "mean over steps of k_applied / k*(theta), k* exact at the true state", metric=True),
    Column("k_opt_min", "-", "float", "runs",
           "minimum over steps of k_applied / k*(theta)", metric=True),
    Column("pos_err_max_m", "m", "float", "runs",
           "max of ||r_d(s) - r(theta)|| over the step starts and the end: a completed run's "
           "end at task_time_s (theta interpolated within the last step, r_d(S)), not after "
           "the step that overshoots S", metric=True),
    Column("pos_err_rms_m", "m", "float", "runs",
           "root mean square of ||r_d(s) - r(theta)|| over the step starts and the end "
           "(as pos_err_max_m)", metric=True),
    Column("vel_violation_max", "rad/s", "float", "runs",
           "largest excursion of an applied joint velocity beyond its limits", metric=True),
    Column("accel_max", "rad/s^2", "float", "runs",
           "max over steps and joints of |thetadot_i - thetadot_(i-1)| / dt of the applied "
           "joint velocity (thetadot_(-1) = 0: the run starts at rest)", metric=True),
    Column("accel_rms", "rad/s^2", "float", "runs",
           "root mean square over steps of the per-step max over joints of |d thetadot| / dt",
           metric=True),
    Column("accel_excess_max", "rad/s^2", "float", "runs",
           "max over steps and joints of (|d thetadot_j| / dt - a_j)+ (0: no acceleration "
           "limit)", metric=True),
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
    # failure causes (docs/design.md §6): they sum to failures + the applied inaccurate steps
    Column("fail_false_infeasible", "", "int", "runs",
           "steps the solver called infeasible/unbounded although k* of its QP exists",
           metric=True),
    Column("fail_max_iter", "", "int", "runs",
           "steps that hit the solver's iteration cap", metric=True),
    Column("fail_time_limit", "", "int", "runs",
           "steps that hit the solver's time limit", metric=True),
    Column("fail_inaccurate", "", "int", "runs",
           "steps claimed solved with residual or |k_gap| above the tolerance (applied, not "
           "in failures), plus failed steps the solver itself reported inaccurate",
           metric=True),
    Column("fail_refused", "", "int", "runs",
           "steps the solver rejected as posed (e.g. P not positive definite)", metric=True),
    Column("fail_error", "", "int", "runs",
           "steps ending in an exception or a numerical-error status", metric=True),
    Column("fail_nan", "", "int", "runs",
           "steps with a NaN or inf answer (networks: a non-finite state)", metric=True),
    Column("fail_infeasible", "", "int", "runs",
           "steps the solver called infeasible/unbounded and k* indeed does not exist",
           metric=True),
    Column("steps", "", "int", "runs",
           "control steps run", metric=True),
    Column("solve_time_p99_s", "s", "float", "runs",
           "99th percentile solver-only time per control step", metric=True, timing=True),
    Column("solve_time_max_s", "s", "float", "runs",
           "largest solver-only time of a control step", metric=True, timing=True),
    Column("deadline_misses", "", "float", "runs",
           "control steps whose solve + build time exceeded control_dt (a count of measured "
           "times: it differs between otherwise identical runs)", metric=True, timing=True),
    Column("cmd_eq_residual_max", "m/s", "float", "runs",
           "max ||J thetadot - k rdot_d - b||_inf of the command before noise (QP: the "
           "solver's answer as applied or held; networks: their output w)", metric=True),
    Column("cmd_bound_violation_max", "-", "float", "runs",
           "max violation of the command's bounds before noise: velocity box [rad/s], "
           "k >= 0, k <= k_max", metric=True),
    Column("k_excess_max", "-", "float", "runs",
           "max over steps of k_cmd / k* - 1 (command before noise, k* exact at the true "
           "state; > 0: faster than the optimum)", metric=True),
    Column("solver_valid", "", "bool", "runs",
           "completed, and the command before noise met (5) within the solver tolerance of "
           "the profile (eq residual, bounds, k <= k*(1 + tol)); not the task's judgement. "
           "Empty (NA, a null bool in Parquet) for a controller that does not solve (5): "
           "toppra-track", metric=True),
    Column("solver_invalid_reason", "", "str", "runs",
           "the first failing criterion of solver_valid with its value and the tolerance "
           "('' when solver_valid; 'n/a: <solver> does not solve (5)' when it is NA)",
           metric=True),
    Column("wall_s", "s", "float", "runs",
           "wall time of the run (simulation loop)", metric=True, timing=True),
    # -- the rest of a run and of a snapshot solve -------------------------------------------------
    Column("success", "", "bool", "snapshots",
           "residuals and |k_gap| under the profile's tolerance (and the solver claims success)"),
    Column("reason", "", "str", "both",
           "why the run or the solve failed ('' otherwise)"),
    Column("failure_cause", "", "str", "snapshots",
           "'' on success, else false_infeasible | max_iter | time_limit | inaccurate | "
           "refused | error | nan | infeasible (docs/design.md §6)"),
    Column("kstar_checks", "", "int", "runs",
           "steps where k* was cross-checked by the second exact method"),
    Column("kstar_disagreements", "", "int", "runs",
           "cross-checks where DAQP and HiGHS, or the closed-form k* and DAQP, disagreed "
           "(> 1e-9 relative)"),
    Column("kstar_check_max_rel_diff", "-", "float", "runs",
           "largest relative difference seen in the cross-checks"),
    Column("kstar_fallbacks", "", "int", "runs",
           "steps whose k* came from DAQP because the closed form fell back (m = 6, flat "
           "zonotope)"),
    Column("harness_overhead_us_median", "us", "float", "runs",
           "median time per step outside the controller's step call (k* reference included)",
           timing=True),
    Column("step_time_median_s", "s", "float", "runs",
           "median wall time of one control step of the loop (kinematics, the QP, k*, the "
           "controller, the plant, the trace row); the run's set-up and the scheduled k* "
           "checks after the loop are not in it (they are in wall_s)", timing=True),
    Column("s_final", "s", "float", "runs",
           "path parameter at the end of the run"),
    Column("velocity_limit", "rad/s", "float", "runs",
           "largest joint velocity limit of the run (symmetric ±)"),
    Column("n_joints", "", "int", "both",
           "the robot's joints N (its nq): the columns of J"),
    Column("task_dim", "", "int", "both",
           "task dimension m: the rows of J (3: position task; 6: position and orientation)"),
    # the swept values of a run (docs/design.md §6, §7): one axis moves at a time
    Column("sweep_axis", "", "str", "runs",
           "the axis this run moves off the nominal point: noise_scale | frequency_scale | "
           "epsilon | control_dt | feedback_gain | velocity_limit ('' : the nominal run)",
           config=True),
    Column("noise_scale", "-", "float", "runs",
           "multiplier of the noise case's amplitudes and bias (1.0 when not swept)",
           config=True),
    Column("frequency_scale", "-", "float", "runs",
           "multiplier of the noise frequencies; the -nt compensators keep the nominal ones "
           "(1.0 when not swept)", config=True),
    Column("epsilon", "s", "float", "runs",
           "epsilon of the networks and of the state-noise lag", config=True),
    Column("control_dt", "s", "float", "runs",
           "control period", config=True),
    Column("feedback_gain", "1/s", "float", "runs",
           "position feedback gain of the desired velocity (0: none)", config=True),
    Column("hard_stops", "", "int", "runs",
           "steps whose acceleration/position/k-rate box was empty or left (5) infeasible"),
    Column("fallback_steps", "", "int", "runs",
           "steps where (5) under the step's box was infeasible: a QP solver got the "
           "box-keeping least-squares fallback, a network kept the box"),
    Column("orient_err_max_rad", "rad", "float", "runs",
           "pose tasks (task_dim 6): max angle between the end effector's orientation and its "
           "start orientation, which the task holds, over the step starts and the end (NaN: a "
           "position task)"),
    # the robot's dynamics (docs/design.md §5, "Dynamics", "Plants"; §6)
    Column("plant", "", "str", "runs",
           "how the robot follows the command: kinematic (the joints move exactly as "
           "commanded) | dynamic (the rigid-body model under a velocity servo saturated at "
           "the effort limits)"),
    Column("torque_limit", "", "bool", "runs",
           "each step kept the motor limit |M (qdot - qdot_prev)/dt + h| <= tau_max: its "
           "rows for the QP solvers and exact, the largest per-joint box inside them for "
           "the networks and toppra-track"),
    Column("torque_ratio_max", "-", "float", "runs",
           "max over steps and joints of |tau_j| / tau_max,j: kinematic plant: tau = "
           "RNEA(theta, qdot, qddot) of the applied motion (velocities and accelerations as "
           "accel_max takes them, gravity included); dynamic plant: the servo's torque "
           "(<= 1). NaN without dynamics or effort limits (torque_reason)"),
    Column("torque_excess_max", "N*m", "float", "runs",
           "max over steps and joints of (|tau_j| - tau_max,j)+ (as torque_ratio_max)"),
    Column("torque_reason", "", "str", "runs",
           "why torque_ratio_max is NaN: the robot has no inertial data or no effort limits "
           "('' when it is not)"),
    Column("vel_tracking_err_max", "rad/s", "float", "runs",
           "dynamic plant: max over control periods of |qdot_servo_cmd_j - qdot_j| at the "
           "period's end (NaN under the kinematic plant)"),
    Column("torque_saturated_share", "-", "float", "runs",
           "dynamic plant: share of the plant's substeps where some joint's servo torque was "
           "at its effort limit (NaN under the kinematic plant)"),
    Column("toppra_time_s", "s", "float", "runs",
           "TOPP-RA minimum time of the run's own joint path under its limits, and under a "
           "finite k_max the same path speed bound k <= k_max as the loop (completed)"),
    Column("time_ratio_toppra", "-", "float", "runs",
           "task_time_s / toppra_time_s (1 = time-optimal along this joint path)"),
    Column("toppra_reason", "", "str", "runs",
           "why toppra_time_s is NaN: not completed, or where TOPP-RA's stage LP found no "
           "solution and how many joints are at their acceleration limit there ('' when it "
           "is not NaN)"),
    Column("toppra_time_torque_s", "s", "float", "runs",
           "TOPP-RA minimum time of the run's own joint path under its limits and the joint "
           "torque limits (toppra's JointTorqueConstraint, pinocchio's RNEA), from rest, "
           "under a finite k_max with k <= k_max too (completed runs of robots with dynamics "
           "and effort limits)"),
    Column("time_ratio_toppra_torque", "-", "float", "runs",
           "task_time_s / toppra_time_torque_s (< 1: faster than the motors allow along this "
           "joint path)"),
    Column("toppra_torque_reason", "", "str", "runs",
           "why toppra_time_torque_s is NaN: not completed, no dynamics or effort limits, or "
           "where TOPP-RA's stage LP found no solution ('' when it is not NaN)"),
    # the task's judgement (docs/design.md §6): set when runs.csv is built from the records,
    # with the suite's [task] tolerances from meta.json (an edit of a tolerance: no rerun)
    Column("meets_task", "", "bool", "runs",
           "completed, and the applied motion over the whole run within the suite's task "
           "tolerances: pos_err_max_m <= position, vel_violation_max <= velocity_excess, "
           "accel_excess_max <= acceleration_excess, torque_excess_max <= torque_excess "
           "(judged where the robot has dynamics and effort limits), orient_err_max_rad <= "
           "orientation (pose tasks)"),
    Column("task_reason", "", "str", "runs",
           "the first failing task test with its value and the tolerance; for a run that "
           "meets the task '', or 'met; torque not judged: <torque_reason>'"),
    Column("pareto", "", "bool", "runs",
           "on the time-accuracy front of its suite and case: no other completed run of the "
           "case has task_time_s and pos_err_max_m both <= and one < its own (NaN: not on it)"),
    # -- what produced a run or a snapshot table (docs/design.md §7): --resume reruns on a new
    # solver_version
    Column("solver_version", "", "str", "both",
           "the package(s) that solved the run with their versions ('osqp 1.1.3', 'cvxpy 1.9.4 "
           "+ scs 3.4.0'; toknet-bench for exact and the networks)", provenance=True),
    Column("toknet_bench_version", "", "str", "both",
           "toknet-bench's version", provenance=True),
    Column("toknet_bench_commit", "", "str", "both",
           "toknet-bench's git commit ('-dirty': tracked files edited; '' outside git)",
           provenance=True),
    Column("numpy_version", "", "str", "both",
           "numpy's version", provenance=True),
    Column("pinocchio_version", "", "str", "both",
           "pinocchio's version (the pin package)", provenance=True),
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
#: Provenance columns (package versions, commit): what produced a row, not a result.
PROVENANCE_COLUMNS = tuple(c.name for c in COLUMNS if c.provenance)
#: Column order of columns.csv: runs.csv's columns, then snapshots.csv's others.
DOC_COLUMNS = (*RUN_COLUMNS, *(n for n in SNAPSHOT_COLUMNS if n not in RUN_COLUMNS))
#: Row order of runs.csv and snapshots.csv (diff-friendly).
RUN_SORT = ("suite", "robot", "path", "noise", "channel", "seed", "solver", "run_id")
SNAPSHOT_SORT = ("suite", "solver", "mode", "instance_id")


#: Columns of breakdown.csv (docs/design.md §6): one row per (suite, robot, path, noise case,
#: solver, swept axis) of the suites with sweeps.
BREAKDOWN_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("suite", "", "suite name"),
    ("robot", "", "robot name"),
    ("path", "", "path name in the suite"),
    ("noise", "", "noise case name in the suite"),
    ("solver", "", "solver name"),
    ("axis", "", "swept axis (a runs.csv column: noise_scale, frequency_scale, epsilon, "
                 "control_dt, feedback_gain, velocity_limit)"),
    ("breakdown_value", "axis",
     "hardest swept value up to which the solver held at every value, from the easiest on "
     "(largest; velocity_limit: smallest; frequency_scale: the mismatch factor max(f, 1/f)); "
     "empty when it did not hold at the easiest"),
    ("held_all", "", "true when the solver held at every swept value of the axis"),
)

#: Columns of performance_profiles.csv (docs/design.md §6, ``results.perf_profiles``): one row
#: per (suite, problem set, mode, solver, τ), the Dolan–Moré profile of the snapshot instances
#: and of the closed-loop cases.
PROFILE_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("suite", "", "suite name"),
    ("set", "", "the problems: the snapshot instances of a source (rollout | random) or all of "
                "the mode's (all); cases: the suite's closed-loop cases (robot, path, noise, "
                "channel, seed, swept value) of the solvers that share the most; "
                "cases-of-every-solver: every solver on the cases they all ran (when the "
                "first leaves some out)"),
    ("mode", "", "cold | warm (snapshots); closed-loop (the runs' median solver time per step)"),
    ("solver", "", "solver name"),
    ("tau", "-", "performance ratio bound: 1, then 2^(j/8), the powers of ten, and the largest "
                 "finite ratio of the set"),
    ("rho", "-", "share of the set's problems the solver solved (snapshots: success; closed "
                 "loop: solver_valid) within tau x the fastest solver's time on each"),
)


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
    for name in (*RUN_SORT, *SNAPSHOT_SORT, *COUNT_COLUMNS):
        assert name in BY_NAME, name


_check()


class TraceColumns:
    """A trace's columns as float arrays, ``cols[name]`` (the values of
    ``trace[name].to_numpy(float)``): its float64 columns come from one pandas call, as views
    of its float block (a column read through pandas costs ~30 µs on a fresh frame, and a run's
    TOPP-RA reference and Parquet bytes read ~50), the others through pandas."""

    def __init__(self, trace: pd.DataFrame) -> None:
        self.trace = trace
        floats = trace.select_dtypes(include=[np.float64])
        self.floats: dict[str, np.ndarray] = (
            dict(zip(floats.columns, floats.to_numpy().T, strict=True))
            if floats.columns.is_unique else {})

    def __getitem__(self, name: str) -> np.ndarray:
        col = self.floats.get(name)
        return self.trace[name].to_numpy(float) if col is None else col

    def __contains__(self, name: str) -> bool:
        return name in self.trace.columns
