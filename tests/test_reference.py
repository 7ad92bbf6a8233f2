"""The exact reference k*: two independent methods agree; w* feasible; LP properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toknet_bench import KinematicQP, ToknetError, load_robot, optimal_k, robot_names
from toknet_bench.reference import check_reference, solve_reference


def _random_qp(robot, rng, scale=0.05):
    q = robot.random_configuration(rng)
    d = rng.normal(size=3)
    return KinematicQP(
        robot.jacobian(q),
        scale * d / np.linalg.norm(d),
        -robot.velocity_limit,
        robot.velocity_limit,
    )


@pytest.mark.parametrize("name", robot_names())
def test_two_methods_agree_and_w_star_is_feasible(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    for _ in range(40):
        qp = _random_qp(robot, rng)
        check = check_reference(qp, rtol=1e-9)
        assert check.agree, (check.daqp, check.highs)
        for sol in (check.daqp, check.highs):
            assert sol.status == "optimal"
            bound, eq = qp.residuals(sol.w)
            assert bound <= 1e-9 and eq <= 1e-9
            assert sol.k == pytest.approx(sol.w[-1])
            assert sol.k > 0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), alpha=st.floats(0.1, 10.0), widen=st.floats(1.0, 3.0))
def test_scaling_and_monotonicity(seed, alpha, widen):
    robot = load_robot("paper-arm")
    qp = _random_qp(robot, np.random.default_rng(seed))
    k = optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper)
    k_scaled = optimal_k(qp.J, alpha * qp.rdot_d, qp.lower, qp.upper)
    assert k_scaled == pytest.approx(k / alpha, rel=1e-9)
    k_wide = optimal_k(qp.J, qp.rdot_d, widen * qp.lower, widen * qp.upper, method="highs")
    assert k_wide >= k * (1 - 1e-9)


def test_k_max_caps_k():
    robot = load_robot("panda")
    qp = _random_qp(robot, np.random.default_rng(0))
    k = optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper)
    assert optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper, k_max=k / 2) == pytest.approx(k / 2)


def test_unbounded_and_infeasible_are_reported():
    J = load_robot("paper-arm").jacobian(load_robot("paper-arm").q0)
    lim = np.full(7, 0.3)
    for method in ("daqp", "highs"):
        sol = solve_reference(KinematicQP(J, np.zeros(3), -lim, lim), method)
        assert sol.status == "unbounded" and math.isinf(sol.k)
        # limits that exclude θ̇ = 0 while b = 0 and the path needs k ≥ 0: infeasible
        sol = solve_reference(KinematicQP(J, [0.05, 0, 0], lim, 2 * lim), method)
        assert sol.status == "infeasible" and math.isnan(sol.k)
        capped = solve_reference(KinematicQP(J, np.zeros(3), -lim, lim, k_max=2.0), method)
        assert capped.status == "optimal" and capped.k == pytest.approx(2.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"J": np.ones((3, 7, 1))}, "J must be a 2-D"),
        ({"rdot_d": np.ones(4)}, "rdot_d must have length 3"),
        ({"rdot_d": [np.nan, 0, 0]}, "rdot_d contains NaN"),
        ({"lower": np.full(7, 2.0)}, "lower > upper at joint 0"),
        ({"upper": np.ones(6)}, "upper must have length 7"),
        ({"J": np.full((3, 7), np.inf)}, "J contains NaN or inf"),
        ({"k_max": -1.0}, "k_max"),
    ],
)
def test_bad_input_names_the_argument(kwargs, match):
    args = {
        "J": np.eye(3, 7),
        "rdot_d": [0.05, 0, 0],
        "lower": -np.ones(7),
        "upper": np.ones(7),
        **kwargs,
    }
    with pytest.raises(ToknetError, match=match):
        optimal_k(**args)
