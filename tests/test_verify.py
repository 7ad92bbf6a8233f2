"""Independent verification flags corrupted answers, whatever the solver claims."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.reference.kstar import solve_reference
from toknet_bench.solvers import Solution, make_solver, verify
from toknet_bench.solvers.timing import random_instances
from toknet_bench.solvers.verify import k_gap


@pytest.fixture(scope="module")
def case():
    qp = random_instances("paper-arm", 1, seed=11)[0]
    k_star = solve_reference(qp).k
    sol = make_solver("clarabel-native", "high-accuracy").solve(qp)
    assert sol.found
    return qp, k_star, sol


def test_correct_answer_verifies(case):
    qp, k_star, sol = case
    v = verify(qp, sol, k_star, 1e-8)
    assert v.success and v.reason == ""
    assert abs(v.k_gap) < 1e-8 and v.primal_residual < 1e-8
    assert v.dual_residual < 1e-8 and v.duality_gap < 1e-8
    exact = make_solver("exact").solve(qp)
    ve = verify(qp, exact, k_star, 1e-9)
    assert ve.success and math.isnan(ve.dual_residual)  # no multipliers: undefined, not failed


def test_corrupted_k_is_flagged_even_if_solver_claims_success(case):
    qp, k_star, sol = case
    w = sol.w.copy()
    w[-1] *= 1.01  # claims a faster speed than possible
    bad = dataclasses.replace(sol, w=w)
    assert bad.found
    v = verify(qp, bad, k_star, 1e-6)
    assert not v.success
    assert v.k_gap == pytest.approx(-0.01, rel=1e-3)
    assert "k_gap" in v.reason and "primal_residual" in v.reason


def test_corrupted_joint_velocities_and_bounds_are_flagged(case):
    qp, k_star, sol = case
    w = sol.w.copy()
    w[0] += 1e-3
    v = verify(qp, dataclasses.replace(sol, w=w), k_star, 1e-6)
    assert not v.success and v.primal_residual >= 1e-5
    w = sol.w.copy()
    w[1] = qp.upper[1] + 0.1  # bound violation
    v = verify(qp, dataclasses.replace(sol, w=w), k_star, 1e-6)
    assert not v.success and v.primal_residual >= 0.1 - 1e-12


def test_corrupted_multipliers_are_flagged(case):
    qp, k_star, sol = case
    v = verify(qp, dataclasses.replace(sol, y=-sol.y), k_star, 1e-6)
    assert not v.success and "dual_residual" in v.reason


def test_failed_or_missing_answers(case):
    qp, k_star, _ = case
    none = Solution(w=None, status="error", found=False, reason="solver crashed")
    v = verify(qp, none, k_star, 1e-6)
    assert not v.success and v.reason.startswith("solver crashed")
    assert math.isnan(v.k) and math.isinf(v.primal_residual)
    ref = solve_reference(qp)
    unclaimed = Solution(w=ref.w, status="max iter", found=False, reason="max iter")
    v = verify(qp, unclaimed, k_star, 1e-6)
    assert not v.success and abs(v.k_gap) < 1e-9  # good numbers, but the solver disowned them


def test_k_gap_definition():
    assert k_gap(0.9, 1.0) == pytest.approx(0.1)
    assert k_gap(0.0, 0.0) == 0.0 and k_gap(-1e-3, 0.0) == pytest.approx(1e-3)
    assert math.isnan(k_gap(1.0, math.inf)) and math.isnan(k_gap(math.nan, 1.0))


def test_unbounded_instance_is_not_a_success():
    qp0 = random_instances("panda", 1, seed=5)[0]
    qp = KinematicQP(qp0.J, np.zeros(3), qp0.lower, qp0.upper)  # ṙ_d = 0 → k unbounded
    w = np.zeros(qp.n + 1)
    w[-1] = 1e6
    v = verify(qp, Solution(w=w, status="ok", found=True), math.inf, 1e-6)
    assert not v.success and "unbounded" in v.reason


def _one_joint(u: float) -> KinematicQP:
    """θ̇ = k (J = e_x, ṙ_d = e_x), |θ̇| ≤ u: k* = u, w* = (u, u); P = ΥᵀΥ, q = (0, −1); the
    multipliers y = (−1, 0, 0), z_box = (1, 0) by hand (q + Υᵀy + z = 0, Pw* = 0)."""
    J = np.array([[1.0], [0.0], [0.0]])
    return KinematicQP(J, np.array([1.0, 0.0, 0.0]), np.array([-u]), np.array([u]))


def _answer(u: float, y1: float, z: tuple[float, float]) -> Solution:
    return Solution(w=np.array([u, u]), status="solved", found=True,
                    y=np.array([y1, 0.0, 0.0]), z_box=np.array(z))


def test_duality_gap_within_what_the_residual_tolerance_allows():
    """Exact w, multipliers off by δ = 0.9e-6 < tol: dual residual δ, duality gap u·δ = 2.7e-6
    (by hand: |wᵀPw + qᵀw + ubᵀz⁺| = |0 − u + u(1 + δ)|). The answer is as good as the
    tolerance asks (gap = wᵀr, r the dual residual's vector): a success, although the gap
    exceeds 1e-6 in absolute terms (DAQP's case on the xArm7)."""
    u, d, tol = 3.0, 0.9e-6, 1e-6
    qp = _one_joint(u)
    assert solve_reference(qp).k == pytest.approx(u, rel=1e-12)
    v = verify(qp, _answer(u, -1.0, (1.0 + d, 0.0)), u, tol)
    assert v.dual_residual == pytest.approx(d, rel=1e-6)
    assert v.duality_gap == pytest.approx(u * d, rel=1e-6) and v.duality_gap > tol
    assert v.success and v.cause == "", v.reason


def test_duality_gap_flags_a_complementarity_violation():
    """Multipliers with zero dual residual but c = 1e-4 on k's inactive lower bound (k = u > 0):
    y1 = −1 − c, z = (1 + c, −c). Gap by hand: |−u + u(1 + c)| = u·c = 3e-4, all of it
    complementarity ((0 − k)·z_k⁻): inaccurate, whatever the scaling of the residuals."""
    u, c, tol = 3.0, 1e-4, 1e-6
    v = verify(_one_joint(u), _answer(u, -1.0 - c, (1.0 + c, -c)), u, tol)
    assert v.dual_residual <= 1e-15 and v.primal_residual <= 1e-15 and v.k_gap == 0.0
    assert v.duality_gap == pytest.approx(u * c, rel=1e-9)
    assert not v.success and v.cause == "inaccurate" and "duality_gap" in v.reason


def test_daqp_exact_answers_at_large_velocity_limits_are_successes():
    """DAQP (the default profile) on 200 random xArm7 states (±3.14 rad/s): every answer whose
    k, primal and dual residuals are within 1e-6 verifies (all 200); one of them has an
    absolute duality gap above 1e-6 (1.9e-6, counted 'inaccurate' by an absolute gap test;
    4 of 1.1-2.6e-6 before issue 34 gave DAQP its eps_prox)."""
    tol = 1e-6
    daqp = make_solver("daqp", "default")
    above = 0
    for qp in random_instances("xarm7", 200, seed=3):
        k_star = solve_reference(qp).k
        v = verify(qp, daqp.solve(qp), k_star, tol)
        good = abs(v.k_gap) <= tol and v.primal_residual <= tol and v.dual_residual <= tol
        if good:
            above += v.duality_gap > tol
            assert v.success, v.reason
    assert above >= 1
