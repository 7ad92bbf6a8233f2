"""Independent verification flags corrupted answers, whatever the solver claims."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from toknet_bench.formulation import KinematicQP
from toknet_bench.reference import solve_reference
from toknet_bench.solvers import Solution, make_solver, verify
from toknet_bench.solvers.perf import random_instances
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
