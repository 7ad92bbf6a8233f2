"""The torque limit as general rows G w ≤ h_G for the QP solvers (docs/design.md §5,
"Dynamics"; issue 32 item 3): independent checks.

* the loop's exact k* under the rows equals an LP built here from J, ṙ_d, b, the box and
  pinocchio's M and h directly, in N·m (scipy's ``linprog``, HiGHS's interior point: another
  method than the loop's dual simplex, on rows the test writes itself);
* every QP adapter's answer on such a step keeps the rows within its own tolerance;
* a Panda run under the torque limit keeps the trace's τ (RNEA of the applied motion) within
  the effort limits at every step for DAQP and OSQP, and finishes no later than the box
  version of the limit (the polytope contains the box).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from toknet_bench import RolloutSettings, load_robot, make_controller, make_path, simulate
from toknet_bench.loop.limits import StepBounds
from toknet_bench.loop.rollout import problem_builder
from toknet_bench.reference.kstar import closed_form
from toknet_bench.solvers import make_solver

DT = 1e-3
#: Panda states: (start pose offset [rad], the previous period's path speed k_prev [-]).
STATES = [(0.0, 0.0), (0.05, 0.2), (0.1, 0.5), (-0.08, 0.8)]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _step(robot, offset: float, speed: float, seed: int = 0, rows: bool = True):
    """One loop step under the torque limit at a Panda state near the start pose, on the
    fast circle from there, after a period at path speed ``speed`` along it (θ̇_prev = the
    last period's mean velocity v = J⁺ṙ_d·speed): the QP the loop gives a QP solver (with
    rows), and (q, v, J, ṙ_d, b, the velocity box)."""
    rng = np.random.default_rng(seed)
    n = robot.nq
    q = robot.q0 + offset * rng.normal(size=n)
    path = make_path("circle", robot.position(q), 0.15, 0.8, "xy")
    v = np.linalg.pinv(robot.kinematics(q, False)[1]) @ path.velocity(0.0) * speed
    st = RolloutSettings(k_max=1.0, feedback_gain=10.0, torque_limit=True)
    upper = np.asarray(robot.velocity_limit, float) * np.ones(n)
    bounds = StepBounds.build(-upper, upper, DT, 1.0, torque=robot, rows=rows)
    bounds.applied(np.append(v, speed), v)
    problems = problem_builder(path, -upper, upper, st, 3)
    r, J = robot.kinematics(q, False)
    rd, qp, _, _ = bounds.step(problems, False, q, (0.0, J, r, J, r), None)
    return qp, (q, v, J, path.velocity(0.0), 10.0 * (rd - r), upper)


def _linprog_kstar(robot, q, v, J, rdot, b, upper, k_max: float) -> float:
    """max k s.t. Jθ̇ − kṙ_d = b, |θ̇| ≤ θ̇⁺, 0 ≤ k ≤ k_max, |M(θ̇ − v)/dt + h| ≤ τ_max [N·m]
    (M = CRBA, h = nonLinearEffects, pinocchio), by scipy's HiGHS interior point."""
    m, d = robot.model, robot.model.createData()
    M = pin.crba(m, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(m, d, q, v)
    tmax = robot.effort_limit
    n = len(q)
    zero = np.zeros((n, 1))
    A_ub = np.vstack([np.hstack([M / DT, zero]), np.hstack([-M / DT, zero])])
    b_ub = np.concatenate([tmax - h + M @ v / DT, tmax + h - M @ v / DT])
    A_eq = np.hstack([J, -rdot[:, None]])
    c = np.zeros(n + 1)
    c[-1] = -1.0
    bounds = [(-u, u) for u in upper] + [(0.0, k_max)]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b, bounds=bounds, method="highs-ipm")
    assert res.status == 0, res.message
    return float(res.x[-1])


@pytest.mark.parametrize("offset, speed", STATES)
def test_loop_kstar_under_the_rows_is_the_lp_built_from_the_dynamics(panda, offset, speed):
    """The loop's k* under the torque rows equals the LP written here in N·m from J, ṙ_d, b,
    the box and pinocchio's M, h (1e-7 relative: the interior point's accuracy), and lies
    above the box version's k* where the box binds (the polytope contains the box)."""
    qp, (q, v, J, rdot, b, upper) = _step(panda, offset, speed)
    assert qp.G is not None and qp.G.shape == (2 * panda.nq, panda.nq + 1)
    k, status, _ = closed_form(qp)
    assert status == "optimal"
    expected = _linprog_kstar(panda, q, v, J, rdot, b, upper, 1.0)
    assert k == pytest.approx(expected, rel=1e-7, abs=1e-9)
    boxed, _ = _step(panda, offset, speed, rows=False)
    assert boxed.G is None
    k_box, status_box, _ = closed_form(boxed)
    assert status_box == "optimal" and k_box <= k * (1 + 1e-12)


def _adapter_tolerance(name: str, qp, w: np.ndarray) -> float:
    """The row violation [rad/s] solver ``name``'s own default tolerance allows at ``w``:
    OSQP's and SCS's eps_abs + eps_rel·max(‖Gw‖∞, ‖h_G‖∞) (1e-3 and 1e-4, their defaults),
    ProxQP's eps_abs (1e-5), else the profile's 1e-6."""
    scale = max(np.abs(qp.G @ w).max(), np.abs(qp.h_G).max())
    if name == "proxqp-native":
        return 1e-5
    eps = {"osqp": 1e-3, "osqp-native": 1e-3, "scs": 1e-4}.get(name)
    return 1e-6 if eps is None else eps + eps * scale


#: The QP adapters (every interface: DAQP's own call, qpsolvers' (G, h), OSQP's stacked A,
#: Clarabel's nonnegative cone, ProxQP's (C, l, u), cvxpy's Parameters, the exact LP).
#: quadprog refuses (5) (ΥᵀΥ is singular); ProxQP answers PRIMAL_INFEASIBLE on most of these
#: feasible steps (a finding: its answers are checked where it claims success).
ADAPTERS = ["exact", "daqp", "highs", "piqp", "clarabel", "clarabel-native", "osqp",
            "osqp-native", "scs", "proxqp-native", "cvxpy"]


@pytest.mark.parametrize("name", ADAPTERS)
def test_every_qp_adapter_keeps_the_rows(panda, name):
    """On torque-limited Panda steps every adapter's claimed answer keeps G w ≤ h_G within
    its tolerance, its k within the same tolerance of k* (a violated row would buy more k),
    and the adapters that must answer do."""
    solver = make_solver(name)
    answered = 0
    for offset, speed in STATES:
        qp, _ = _step(panda, offset, speed)
        sol = solver.solve(qp)
        if not sol.found and name == "proxqp-native":
            continue
        assert sol.found, sol.reason
        answered += 1
        w = sol.w
        G, h = qp.G, qp.h_G
        tol = _adapter_tolerance(name, qp, w)
        assert np.max(G @ w - h) <= tol
        k_star = closed_form(qp)[0]
        assert w[-1] <= k_star * (1 + 1e3 * tol) + 1e3 * tol
    assert answered or name == "proxqp-native"


def _circle_run(robot, name: str, limit: bool, rows: bool = True, profile: str = "default"):
    path = make_path("circle", robot.position(robot.q0), 0.15, 0.8, "xy")
    st = RolloutSettings(t_max=2.0, k_max=1.0, k_rate_limit=2.0, feedback_gain=10.0,
                         torque_limit=limit)
    ctrl = make_controller(name, profile)
    if not rows:
        ctrl.takes_rows = False  # the box form of the limit, as the networks get it
    return simulate(robot, path, ctrl, st)


@pytest.mark.parametrize("name, profile, slack", [("daqp", "default", 1e-9),
                                                  ("osqp-native", "high-accuracy", 1e-6)])
def test_rows_keep_the_runs_torque_within_the_effort_limits(panda, name, profile, slack):
    """The Panda's fast circle (1.2 m/s) under the torque rows: the trace's τ (RNEA of the
    applied motion) stays within the effort limits at every step (to ``slack`` relative: the
    solver's tolerance times M_jj/dt over τ_max; OSQP at its high-accuracy profile: at its
    default eps 1e-3 it reaches 1.018 τ_max), and the run completes. DAQP finishes no later
    than under the box version of the same limit (task time to 1e-9 s). That is measured, not
    a theorem: each step's k* under the rows is at least the box's (the test above), but the
    greedy loop's task time is not monotone in it (OSQP's is 2.2 ms later with the rows)."""
    res = _circle_run(panda, name, True, profile=profile)
    assert res.metrics["status"] == "completed"
    tau = res.trace[[f"tau_{j}" for j in range(panda.nq)]].to_numpy()
    assert (np.abs(tau) <= panda.effort_limit * (1 + slack)).all()
    if name == "daqp":
        box = _circle_run(panda, name, True, rows=False, profile=profile)
        assert box.metrics["status"] == "completed"
        assert res.metrics["task_time_s"] <= box.metrics["task_time_s"] + 1e-9
        assert math.isfinite(res.metrics["task_time_s"])


def test_highs_keeps_solving_after_its_time_limit_in_total(panda, monkeypatch):
    """HiGHS's ``time_limit`` counts against the instance's run clock, which adds up over the
    process-wide instance's solves: each solve gets the limit anew (a per-solve limit of
    0.05 s here, 0.2 s of solves), and every one is optimal, with the rows and without."""
    from dataclasses import replace

    from toknet_bench.reference import kstar

    monkeypatch.setattr(kstar, "HIGHS_TIME_LIMIT", 0.05)
    h = kstar._highs()
    h.setOptionValue("time_limit", kstar.HIGHS_TIME_LIMIT)  # as the instance is set up
    qp, _ = _step(panda, 0.05, 0.5)
    plain = replace(qp, G=None, h_G=None)
    start = h.getRunTime()
    while h.getRunTime() < start + 0.2:
        assert kstar.solve_reference(qp, "highs").status == "optimal"
        assert kstar.solve_reference(plain, "highs").status == "optimal"
