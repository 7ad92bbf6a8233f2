"""Failure causes (docs/design.md §6): every solver family provoked for real, the closed loop's
per-step causes and their counts, crashed tasks, and the report's dominant cause."""

from __future__ import annotations

import io
import math
import warnings
from functools import cache

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import linprog

from toknet_bench import Circle, load_robot
from toknet_bench.columns import BY_NAME, CAUSES, COUNT_COLUMNS, RUN_METRICS, SNAPSHOT_COLUMNS
from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.results.stats import dominant
from toknet_bench.solvers import make_solver, verify
from toknet_bench.solvers.causes import failure_cause
from toknet_bench.solvers.profiles import Profile
from toknet_bench.solvers.timing import CIRCLE_PLANE, CIRCLE_RADIUS_M, CIRCLE_S, circle_sequence


@cache
def circle() -> tuple[KinematicQP, ...]:
    return tuple(circle_sequence(541))


def lp_k_star(qp: KinematicQP) -> float:
    """k* of (5) as the LP max k s.t. Jθ̇ − kṙ_d = b, bounds (scipy HiGHS, built from J)."""
    n = qp.n
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A = np.hstack([qp.J, -qp.rdot_d[:, None]])
    bounds = [(lo, hi) for lo, hi in zip(qp.lower, qp.upper, strict=True)] + [(0.0, qp.k_max)]
    res = linprog(c, A_eq=A, b_eq=qp.b, bounds=bounds, method="highs")
    return float(res.x[-1]) if res.status == 0 else math.nan


def cause_of(name: str, settings: dict, qp: KinematicQP, tol: float = 1e-6):
    """(solution, verified cause) of ``name`` with native ``settings`` on ``qp``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sol = make_solver(name, Profile("p", tol, {name: settings}, map_tolerance=False)).solve(qp)
    k_star = lp_k_star(qp)
    return sol, verify(qp, sol, k_star if math.isfinite(k_star) else math.nan, tol).cause


#: (solver, native settings, expected cause) on an easy circle step: each provoked for real.
LIMITS = [
    ("osqp", {"max_iter": 1}, "max_iter"),
    ("osqp-native", {"max_iter": 1}, "max_iter"),
    ("osqp", {"time_limit": 1e-9}, "time_limit"),
    ("osqp-native", {"time_limit": 1e-9}, "time_limit"),
    ("proxqp", {"max_iter": 1}, "max_iter"),
    ("proxqp-native", {"max_iter": 1}, "max_iter"),
    ("clarabel", {"max_iter": 1}, "max_iter"),
    ("clarabel-native", {"time_limit": 1e-9}, "time_limit"),
    ("highs", {"time_limit": 1e-9}, "time_limit"),
    ("piqp", {"max_iter": 1}, "max_iter"),
    ("scs", {"max_iters": 1}, "max_iter"),
    ("scs", {"time_limit_secs": 1e-9}, "time_limit"),
    ("quadprog", {}, "refused"),  # P = ΥᵀΥ is singular: quadprog needs it positive definite
    ("osqp", {"rho": -1.0}, "error"),  # OSQP raises on an invalid setting
    ("cvxpy:osqp", {"max_iter": 1}, "max_iter"),
    ("cvxpy:daqp", {"iter_limit": 1}, "max_iter"),
    ("cvxpy:highs", {"qp_iteration_limit": 1}, "max_iter"),
    ("cvxpy:clarabel", {"max_iter": 1}, "max_iter"),
    # qpsolvers drops DAQP's exit flag: a failure it does not explain is an error
    ("daqp", {"iter_limit": 1}, "error"),
]


@pytest.mark.parametrize(("name", "settings", "expected"), LIMITS,
                         ids=[f"{n}-{e}" for n, _, e in LIMITS])
def test_each_family_reports_its_cause(name, settings, expected):
    qp = circle()[1]
    assert lp_k_star(qp) > 0
    sol, cause = cause_of(name, settings, qp)
    assert not sol.found
    assert cause == expected, (sol.status, sol.reason)


@pytest.mark.parametrize("name", ["proxqp", "proxqp-native", "cvxpy:proxqp"])
def test_proxqp_false_infeasibility_on_the_paper_arm(name):
    """Circle step 540: ProxQP at its defaults says infeasible; the LP has k* > 0."""
    qp = circle()[540]
    k_star = lp_k_star(qp)
    assert math.isfinite(k_star) and k_star > 0
    sol, cause = cause_of(name, {}, qp)
    assert not sol.found and "infeasible" in sol.status.lower()
    assert cause == "false_infeasible"


@pytest.mark.parametrize("name", ["clarabel-native", "osqp-native", "proxqp-native"])
def test_a_truly_infeasible_qp_is_not_a_false_infeasibility(name):
    """b = (100, 0, 0) m/s cannot be reached within the joint limits: the LP is infeasible too."""
    base = circle()[1]
    qp = KinematicQP(base.J, base.rdot_d, base.lower, base.upper, b=np.array([100.0, 0.0, 0.0]))
    assert math.isnan(lp_k_star(qp))
    _, cause = cause_of(name, {}, qp)
    assert cause == "infeasible"


def test_inaccurate_success_above_the_tolerance():
    """OSQP with eps_abs = 1e-2 claims success; its residual or k gap exceeds 1e-9."""
    qp = circle()[1]
    sol, cause = cause_of("osqp", {"eps_abs": 1e-2, "eps_rel": 0.0}, qp, tol=1e-9)
    assert sol.found
    w = sol.w
    eq = np.abs(qp.J @ w[:-1] - w[-1] * qp.rdot_d).max()
    bound = max(0.0, (qp.lower - w[:-1]).max(), (w[:-1] - qp.upper).max(), -w[-1])
    gap = abs(lp_k_star(qp) - w[-1]) / lp_k_star(qp)
    assert max(eq, bound, gap) > 1e-9
    assert cause == "inaccurate"


def test_nan_answer():
    """DAQP (cold, through qpsolvers) claims success with NaN on a QP with a NaN in J."""
    base = circle()[1]
    J = base.J.copy()
    J[0, 0] = np.nan
    qp = KinematicQP.trusted(J, base.rdot_d, base.lower, base.upper, np.zeros(3), math.inf, 0.0,
                             np.zeros(3))
    sol = make_solver("daqp").solve(qp)
    assert not sol.found and sol.cause == "nan"
    assert verify(qp, sol, math.nan, 1e-6).cause == "nan"


def test_classify_by_hand():
    assert failure_cause("", True, 1.0, True) == ""
    assert failure_cause("", True, 1.0, False) == "inaccurate"
    assert failure_cause("infeasible", False, 0.7, False) == "false_infeasible"
    assert failure_cause("infeasible", False, math.nan, False) == "infeasible"
    assert failure_cause("max_iter", False, 0.7, False) == "max_iter"
    assert failure_cause("whatever", False, 0.7, False) == "error"
    assert dominant({"max_iter": 2, "false_infeasible": 5, "nan": math.nan}) == "false_infeasible"
    assert dominant({}) == ""


def test_columns_are_declared():
    assert "failure_cause" in SNAPSHOT_COLUMNS
    assert RUN_METRICS[RUN_METRICS.index("failures") + 1:][: len(CAUSES)] == COUNT_COLUMNS
    for col in COUNT_COLUMNS:
        assert BY_NAME[col].dtype == "int" and BY_NAME[col].meaning


@cache
def paper_rollout(name: str, t_max: float):
    rob = load_robot("paper-arm")
    path = Circle(rob.position(rob.q0), CIRCLE_RADIUS_M, CIRCLE_S, CIRCLE_PLANE)
    st = RolloutSettings(t_max=t_max, max_consecutive_failures=10**9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate(rob, path, make_controller(name, "default"), st)


def test_loop_counts_equal_the_trace_causes_proxqp_native():
    """proxqp-native on the paper circle: real false infeasibilities, counted per step."""
    res = paper_rollout("proxqp-native", 1.0)
    tr, m = res.trace, res.metrics
    per_step = tr["failure_cause"].value_counts()
    for cause, col in zip(CAUSES, COUNT_COLUMNS, strict=True):
        assert m[col] == int(per_step.get(cause, 0)), col
    assert m["fail_false_infeasible"] > 0
    # every failed step has a cause; so have the applied steps found inaccurate
    assert (tr.loc[~tr["ok"], "failure_cause"] != "").all()
    assert set(tr.loc[tr["ok"], "failure_cause"]) <= {"", "inaccurate"}
    applied = int((tr["ok"] & (tr["failure_cause"] == "inaccurate")).sum())
    assert sum(m[c] for c in COUNT_COLUMNS) == m["failures"] + applied
    assert applied > 0  # ProxQP's defaults also return answers outside 1e-6
    fi = tr[tr["failure_cause"] == "false_infeasible"]
    assert (fi["status"] == "PROXQP_PRIMAL_INFEASIBLE").all()
    assert (fi["k_star"] > 0).all()  # the exact optimum at those (noise-free) states exists


def test_loop_inaccurate_steps_are_applied_and_checked_independently():
    """osqp-native at its defaults against the default profile's 1e-6: the flag agrees with the
    trace's own residuals and k ratio (k* by DAQP in the tracker, noise-free: same QP)."""
    res = paper_rollout("osqp-native", 0.2)
    tr, m = res.trace, res.metrics
    assert m["failures"] == 0 and m["fail_inaccurate"] > 0
    tol = 1e-6
    worst = np.maximum(tr["eq_residual"], tr["bound_violation"]).to_numpy()
    gap = np.abs(tr["k_star"] - tr["k_cmd"]).to_numpy() / tr["k_star"].to_numpy()
    off = (worst > tol * (1 + 1e-6)) | (gap > tol * (1 + 1e-6))
    inside = (worst <= tol * (1 - 1e-6)) & (gap <= tol * (1 - 1e-6))
    flagged = (tr["failure_cause"] == "inaccurate").to_numpy()
    assert flagged[off].all() and not flagged[inside].any()
    assert m["fail_inaccurate"] == int(flagged.sum())


def test_report_summary_shows_the_dominant_cause(tmp_path):
    from toknet_bench.report.data import Results, summary_rows

    rows = []
    for name in ("proxqp-native", "exact"):
        rec = dict(paper_rollout(name, 1.0).metrics)
        rec.update(suite="s", solver=name, run_id=name)
        rows.append(rec)
    res = Results(tmp_path, pd.DataFrame(rows), pd.DataFrame(), {})
    by = {r["solver"]: r["cells"]["failures"]["text"] for r in summary_rows(res, "s")}
    n = int(rows[0]["failures"])
    applied = sum(rows[0][c] for c in COUNT_COLUMNS) - n
    assert by["proxqp-native"] == f"{n} (false_infeasible) +{applied} inaccurate"
    assert by["exact"] == "0"


def test_crashed_tasks_get_causes():
    from toknet_bench.run.execution import RunTask, SnapshotTask, failure_outcome
    from toknet_bench.run.snapshots import Instance, failed_snapshot_table
    from toknet_bench.suite.load import load_suite

    suite = load_suite("quick")
    record = failure_outcome(RunTask(suite.runs[0]), "crashed: SIGSEGV")
    assert record["failures"] == 0 and all(record[c] == 0 for c in COUNT_COLUMNS)
    insts = tuple(
        Instance(f"i{j}", "set", "paper-arm", "circle", "rollout", qp, lp_k_star(qp))
        for j, qp in enumerate(circle()[:2])
    )
    table = pd.read_parquet(
        io.BytesIO(failed_snapshot_table(SnapshotTask(suite, "osqp", insts), "x"))
    )
    assert len(table) == 4 and (table["failure_cause"] == "error").all()
