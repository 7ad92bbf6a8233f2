"""The exact reference k*: the closed form, DAQP and HiGHS against an independent LP; w*
feasible; LP properties; degenerate cases; the cross-check counts disagreements.

Expected values come from ``lp_k`` below: the LP written out directly from J, ṙ_d, b and the
bounds and solved by ``scipy.optimize.linprog`` (not the package's ``KinematicQP``/upsilon),
from hand-derived cases, or (ρ > 0) from the regularized QP written out in cvxpy.
"""

import math

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from toknet_bench import KinematicQP, ToknetError, load_robot, optimal_k, robot_names
from toknet_bench.reference.kstar import (
    FLAT_TOL,
    ReferenceSolution,
    check_reference,
    compare_solutions,
    fast_optimal_k,
    relative_difference,
    solve_reference,
)

ROUTES = ("closed-form", "daqp", "highs")


def lp_k(J, rdot, lower, upper, b=None, k_max=math.inf, k_min=0.0):
    """k* of ``max k s.t. Jθ̇ − kṙ_d = b, lower ≤ θ̇ ≤ upper, k_min ≤ k ≤ k_max`` by linprog:
    variables [θ̇; k]; ``inf`` when unbounded, ``nan`` when infeasible."""
    J = np.asarray(J, dtype=float)
    m, n = J.shape
    b = np.zeros(m) if b is None else np.asarray(b, dtype=float)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    A_eq = np.hstack([J, -np.asarray(rdot, dtype=float).reshape(m, 1)])
    bounds = [(lo, hi) for lo, hi in zip(lower, upper, strict=True)]
    bounds.append((k_min, None if math.isinf(k_max) else k_max))
    res = linprog(cost, A_eq=A_eq, b_eq=b, bounds=bounds, method="highs",
                  options={"primal_feasibility_tolerance": 1e-10,
                           "dual_feasibility_tolerance": 1e-10})
    if res.status == 0:
        return float(res.x[-1])
    assert res.status in (2, 3), res.message
    return math.nan if res.status == 2 else math.inf


def assert_same_k(got, expected, rel=1e-9):
    if math.isnan(expected):
        assert math.isnan(got), got
    elif math.isinf(expected):
        assert got == expected
    else:
        assert abs(got - expected) <= rel * max(abs(expected), 1e-12), (got, expected)


def all_routes(J, rdot, lower, upper, b=None, k_max=math.inf, rho=0.0, k_min=0.0):
    """k* by every route: fast_optimal_k and solve_reference with each method."""
    qp = KinematicQP(J, rdot, lower, upper, b, k_max, rho, k_min=k_min)
    out = {m: solve_reference(qp, m) for m in ROUTES}
    fast = fast_optimal_k(qp.J, qp.rdot_d, qp.lower, qp.upper, qp.b, qp.k_max, qp.k_min)
    return out, fast


#: Each exact method's status text per LP status (DAQP's exit flags, HiGHS's model status).
MESSAGES = {
    "daqp": {"optimal": "optimal", "infeasible": "infeasible (exitflag -1)",
             "unbounded": "unbounded (exitflag -3)"},
    "highs": {"optimal": "Optimal", "infeasible": "Infeasible", "unbounded": "Unbounded"},
}
TRIVIAL = "rdot_d = 0 and k_max = inf: k is unbounded"


def expected_message(route, status, rdot, lower, upper, b, k_max, fell_back):
    """The message ``solve_reference(qp, route)`` must give, derived from the LP's status."""
    if route == "closed-form":
        return f"{status} (closed form fell back to DAQP)" if fell_back else status
    if np.any(np.asarray(rdot) != 0) or math.isfinite(k_max):
        return MESSAGES[route][status]
    # ṙ_d = 0, k_max = inf: unbounded at once when θ̇ = 0 meets b = 0, else the text of the
    # route's own solve of the LP with k pinned (its status: optimal ↔ unbounded)
    if not np.any(np.asarray(b) != 0) and np.all(lower <= 0) and np.all(upper >= 0):
        return TRIVIAL
    return MESSAGES[route]["optimal" if status == "unbounded" else status]


def assert_solution_fields(sol, route, status, message, n1, fell_back=False):
    """Every field of a ReferenceSolution: k/w consistent with the status, the method that
    produced k, the solver's text, a wall time."""
    assert sol.status == status, (route, sol.status, status)
    assert sol.method == ("daqp" if fell_back or route == "daqp" else route), (route, sol.method)
    assert sol.message == message, (route, sol.message, message)
    assert sol.fell_back is fell_back
    assert isinstance(sol.time_s, float) and 0.0 <= sol.time_s < 30.0, sol.time_s
    assert isinstance(sol.k, float)
    if status == "optimal" and route != "closed-form":
        assert isinstance(sol.w, np.ndarray) and sol.w.dtype == float and sol.w.shape == (n1,)
        assert sol.k == sol.w[-1]
    else:
        assert sol.w is None
    if status == "infeasible" or status == "error":
        assert math.isnan(sol.k)
    if status == "unbounded":
        assert sol.k == math.inf


def assert_routes_match_lp(J, rdot, lower, upper, b=None, k_max=math.inf, fell_back=False,
                           k_min=0.0):
    expected = lp_k(J, rdot, lower, upper, b, k_max, k_min)
    sols, (k, status, fb) = all_routes(J, rdot, lower, upper, b, k_max, k_min=k_min)
    assert fb is fell_back
    assert_same_k(k, expected)
    lp_status = ("infeasible" if math.isnan(expected) else
                 "unbounded" if math.isinf(expected) else "optimal")
    assert status == lp_status
    b0 = np.zeros(len(rdot)) if b is None else b
    for name, sol in sols.items():
        assert_same_k(sol.k, expected)
        fb_route = fell_back and name == "closed-form"
        text = expected_message(name, status, rdot, np.asarray(lower), np.asarray(upper), b0,
                                k_max, fb_route)
        assert_solution_fields(sol, name, status, text, np.shape(J)[1] + 1, fb_route)
    return expected, sols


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
        assert check.agree, (check.first, check.second)
        for sol in (check.first, check.second):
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
    for method in ROUTES:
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


# --- the closed form, DAQP and HiGHS against the independent LP -----------------------------

PAPER = load_robot("paper-arm")
Q0_J = PAPER.jacobian(PAPER.q0)
LIM = np.full(7, 0.3)
V = np.array([0.0, 0.05, 0.0])  # the circle's start direction [m/s]


def test_box_zonotope_by_hand_with_zero_and_parallel_columns():
    """J = [e₁, 2e₂, e₃, 0, 2e₁]: Z is the box x ∈ [lo₁ + 2lo₅, hi₁ + 2hi₅], y ∈ 2[lo₂, hi₂],
    z ∈ [lo₃, hi₃]; each axis bounds k to an interval, k* is the top of their intersection."""
    J = np.array([[1.0, 0, 0, 0, 2], [0, 2, 0, 0, 0], [0, 0, 1, 0, 0]])
    lower = np.array([-0.1, -0.3, 0.1, -1.0, -0.2])
    upper = np.array([0.2, 0.4, 0.5, 1.0, 0.1])
    L, U = np.array([-0.5, -0.6, 0.1]), np.array([0.4, 0.8, 0.5])
    rdot = np.array([0.1, -0.2, 0.1])

    def by_hand(b):
        ends = np.sort(np.stack([(L - b) / rdot, (U - b) / rdot]), axis=0)
        bottom, top = max(0.0, ends[0].max()), ends[1].min()
        return top if bottom <= top else math.nan

    b = np.array([0.05, 0.1, 0.25])
    assert by_hand(b) == pytest.approx(2.5)  # z binds: (0.5 − 0.25)/0.1
    _, sols = assert_routes_match_lp(J, rdot, lower, upper, b)
    assert_same_k(sols["closed-form"].k, by_hand(b), rel=1e-12)
    # b puts z below its range at k = 0 (−0.1 < 0.1), yet k ∈ [2, 3] is feasible
    b_low = np.array([0.0, 0.0, -0.1])
    assert by_hand(b_low) == pytest.approx(3.0)  # y binds: −0.6/−0.2
    assert math.isnan(lp_k(J, rdot, lower, upper, b_low, k_max=1.5))
    _, sols = assert_routes_match_lp(J, rdot, lower, upper, b_low)
    assert_same_k(sols["closed-form"].k, by_hand(b_low), rel=1e-12)
    assert_routes_match_lp(J, rdot, lower, upper, b_low, k_max=1.5)
    # ... and beyond the box at every k: infeasible
    b_out = np.array([0.0, 0.0, -0.5])
    assert math.isnan(by_hand(b_out))
    _, sols = assert_routes_match_lp(J, rdot, lower, upper, b_out)
    assert sols["closed-form"].status == "infeasible"


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_feedback_b_along_the_path_shifts_k_by_hand(sign):
    """With b = ∓αṙ_d the LP's k* moves by ±α: k*(b = −αṙ_d) = k*(0) + α, and with b = +αṙ_d
    the symmetric Z gives k*(0) − α, infeasible once α > k*(0)."""
    k0 = lp_k(Q0_J, V, -LIM, LIM)
    for alpha in (0.1 * k0, 0.5 * k0, 2.0 * k0):
        b = -sign * alpha * V
        expected = k0 + sign * alpha if sign > 0 or alpha <= k0 else math.nan
        got, _ = assert_routes_match_lp(Q0_J, V, -LIM, LIM, b)
        assert_same_k(got, expected, rel=1e-9)
    # b = +2k*(0)ṙ_d puts b outside Z and no k ≥ 0 brings it back
    assert math.isnan(optimal_k(Q0_J, V, -LIM, LIM, 2.0 * k0 * V))


@pytest.mark.parametrize("seed", range(8))
def test_b_nonzero_both_signs_against_lp(seed):
    rng = np.random.default_rng(seed)
    q = PAPER.random_configuration(rng)
    J = PAPER.jacobian(q)
    b = rng.normal(size=3) * 0.03
    k_plus, _ = assert_routes_match_lp(J, V, -LIM, LIM, b)
    k_minus, _ = assert_routes_match_lp(J, V, -LIM, LIM, -b)
    if math.isfinite(k_plus) and math.isfinite(k_minus):
        assert k_plus != pytest.approx(k_minus, rel=1e-6)  # the sign of b matters here


def test_asymmetric_limits_and_limits_excluding_zero():
    lower, upper = np.linspace(-0.5, -0.1, 7), np.linspace(0.2, 0.6, 7)
    assert_routes_match_lp(Q0_J, V, lower, upper)
    assert_routes_match_lp(Q0_J, V, lower, upper, np.array([0.01, -0.02, 0.005]))
    # θ̇ ∈ [0.1, 0.3] excludes θ̇ = 0; a direction reachable from J·0.2 is feasible only for
    # k in an interval away from 0, and the routes must find its top
    mid = Q0_J @ np.full(7, 0.2)
    k_mid, _ = assert_routes_match_lp(Q0_J, mid, np.full(7, 0.1), np.full(7, 0.3))
    assert k_mid > 1.0  # k = 1 is feasible (θ̇ = 0.2), the optimum is beyond
    assert math.isnan(lp_k(Q0_J, -mid, np.full(7, 0.1), np.full(7, 0.3)))
    assert_routes_match_lp(Q0_J, -mid, np.full(7, 0.1), np.full(7, 0.3))


def test_finite_k_max_binding_and_not():
    k0 = lp_k(Q0_J, V, -LIM, LIM)
    got, _ = assert_routes_match_lp(Q0_J, V, -LIM, LIM, k_max=0.5 * k0)
    assert got == pytest.approx(0.5 * k0, rel=1e-12)
    got, _ = assert_routes_match_lp(Q0_J, V, -LIM, LIM, k_max=2.0 * k0)
    assert got == pytest.approx(k0, rel=1e-9)
    b = np.array([0.01, -0.01, 0.02])
    assert_routes_match_lp(Q0_J, V, -LIM, LIM, b, k_max=0.3 * k0)


def test_rho_does_not_change_k_star_and_the_regularized_qp_loses():
    """k* is the LP's optimum whatever ρ: the reference against which a regularized solver's
    loss is measured. The regularized QP (5) + (ρ/2)‖w‖², solved independently in cvxpy, has
    k_ρ ≤ k*: equal for small ρ (an LP's regularization is exact below a threshold), smaller
    and decreasing in ρ beyond it."""
    b = np.array([0.004, -0.003, 0.002])
    expected = lp_k(Q0_J, V, -LIM, LIM, b)
    n = Q0_J.shape[1]
    U = np.hstack([Q0_J, -V[:, None]])
    k_rho = []
    for rho in (1e-3, 0.3, 1.0, 3.0):
        qp = KinematicQP(Q0_J, V, -LIM, LIM, b, rho=rho)
        for method in ROUTES:
            assert_same_k(solve_reference(qp, method).k, expected)
        assert_same_k(check_reference(qp).first.k, expected)
        w = cp.Variable(n + 1)
        objective = 0.5 * cp.sum_squares(U @ w) - w[n] + 0.5 * rho * cp.sum_squares(w)
        cons = [U @ w == b, w[:n] >= -LIM, w[:n] <= LIM, w[n] >= 0]
        cp.Problem(cp.Minimize(objective), cons).solve(solver=cp.CLARABEL)
        k_rho.append(float(w.value[n]))
    assert k_rho[0] == pytest.approx(expected, rel=1e-6)
    assert expected > k_rho[1] > k_rho[2] > k_rho[3] > 0
    assert k_rho[2] < 0.5 * expected  # ρ = 1 costs most of k


def test_m6_falls_back_and_matches_lp():
    rng = np.random.default_rng(6)
    for _ in range(5):
        J6 = PAPER.jacobian(PAPER.random_configuration(rng), orientation=True)
        rdot6 = np.concatenate([V, np.zeros(3)])  # desired angular velocity 0
        assert J6.shape == (6, 7)
        assert_routes_match_lp(J6, rdot6, -LIM, LIM, fell_back=True)
        b6 = np.concatenate([rng.normal(size=3) * 0.01, np.zeros(3)])
        assert_routes_match_lp(J6, rdot6, -LIM, LIM, b6, fell_back=True)


def test_degenerate_columns_are_exact():
    """A zero column and two parallel columns: the closed form skips those pairs and stays
    exact (no fallback), with b = 0 and b ≠ 0."""
    J = Q0_J.copy()
    J[:, 2] = 0.0
    assert_routes_match_lp(J, V, -LIM, LIM)
    J[:, 4] = -1.5 * J[:, 1]
    assert_routes_match_lp(J, V, -LIM, LIM)
    assert_routes_match_lp(J, V, -LIM, LIM, np.array([0.01, 0.0, -0.01]))
    # a joint with θ̇⁻ = θ̇⁺ is a zero generator that shifts the centre only
    lower, upper = -LIM.copy(), LIM.copy()
    lower[3] = upper[3] = 0.1
    assert_routes_match_lp(Q0_J, V, lower, upper)


def test_rank_deficient_j_falls_back():
    """Rank 2 (a planar Z) and rank 1 (a segment): not full-dimensional, DAQP decides."""
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 2))
    J2 = A @ rng.normal(size=(2, 7)) * 0.3
    in_plane = A @ np.array([0.04, -0.02])
    assert_routes_match_lp(J2, in_plane, -LIM, LIM, fell_back=True)
    assert_routes_match_lp(J2, in_plane, -LIM, LIM, A @ [0.01, 0.01], fell_back=True)
    off_plane = in_plane + 0.01 * np.cross(A[:, 0], A[:, 1])
    assert_routes_match_lp(J2, off_plane, -LIM, LIM, fell_back=True)
    planar = Q0_J.copy()
    planar[2] = 0.0  # a robot whose Z lies in z = 0
    assert_routes_match_lp(planar, V, -LIM, LIM, fell_back=True)
    J1 = np.outer([0.2, -0.1, 0.3], rng.normal(size=7))
    assert_routes_match_lp(J1, J1[:, 0] * 0.1, -LIM, LIM, fell_back=True)
    # a full-rank J whose only out-of-plane joints are locked (θ̇⁻ = θ̇⁺): Z is planar too
    J3 = np.hstack([J2[:, :5], rng.normal(size=(3, 2)) * 0.3])
    lower, upper = -LIM.copy(), LIM.copy()
    lower[5:] = upper[5:] = [0.05, -0.1]
    shift = J3[:, 5:] @ [0.05, -0.1]
    assert np.linalg.matrix_rank(J3) == 3
    assert_routes_match_lp(J3, in_plane, lower, upper, shift, fell_back=True)
    assert_routes_match_lp(J3, in_plane, lower, upper, shift + A @ [0.02, 0.0], fell_back=True)


def test_nearly_flat_z_falls_back_below_flat_tol():
    """A Z of relative thickness ~4e-13 is flatter than FLAT_TOL: the closed form falls back.
    At ~4e-8 and ~4e-6 it is exact and agrees with the LP (DAQP itself fails at 4e-8)."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 2))
    normal = np.cross(A[:, 0], A[:, 1])
    base = A @ rng.normal(size=(2, 7)) * 0.3
    rdot = A @ np.array([0.04, -0.02])
    tilt = np.random.default_rng(5).normal(size=7)
    assert 4e-13 < FLAT_TOL < 4e-8
    assert_routes_match_lp(base + 1e-12 * np.outer(normal, tilt), rdot, -LIM, LIM,
                           fell_back=True)
    assert_routes_match_lp(base + 1e-5 * np.outer(normal, tilt), rdot, -LIM, LIM)
    J = base + 1e-7 * np.outer(normal, tilt)
    k, status, fell_back = fast_optimal_k(J, rdot, -LIM, LIM)
    assert not fell_back and status == "optimal"
    assert_same_k(k, lp_k(J, rdot, -LIM, LIM))


def test_rdot_zero():
    """ṙ_d = 0: unbounded if b ∈ Z, k_max when capped, infeasible if b ∉ Z; closed form exact."""
    zero = np.zeros(3)
    assert_routes_match_lp(Q0_J, zero, -LIM, LIM)
    assert math.isinf(optimal_k(Q0_J, zero, -LIM, LIM))
    got, _ = assert_routes_match_lp(Q0_J, zero, -LIM, LIM, k_max=3.0)
    assert got == 3.0
    inside = Q0_J @ np.full(7, 0.1)
    assert_routes_match_lp(Q0_J, zero, -LIM, LIM, inside)
    assert_routes_match_lp(Q0_J, zero, -LIM, LIM, inside, k_max=3.0)
    outside = Q0_J @ np.full(7, 1.0)
    got, _ = assert_routes_match_lp(Q0_J, zero, -LIM, LIM, outside)
    assert math.isnan(got)


@pytest.mark.parametrize("name", ["paper-arm", "panda", "ur5"])
def test_random_robot_states_three_routes_agree_with_lp(name):
    """200 random states per robot (600 in all): random configurations, ṙ_d directions, b of
    feedback size, asymmetric limits and k_max in a third of them."""
    robot = load_robot(name)
    rng = np.random.default_rng(11)
    vmax = robot.velocity_limit
    fallbacks = optimal = 0
    for i in range(200):
        J = robot.jacobian(robot.random_configuration(rng))
        d = rng.normal(size=3)
        rdot = rng.uniform(0.02, 0.2) * d / np.linalg.norm(d)
        b = rng.normal(size=3) * 0.01 if i % 2 else np.zeros(3)
        lower, upper = -vmax, vmax
        if i % 3 == 1:
            lower, upper = -vmax * rng.uniform(0.2, 1.0, vmax.size), vmax * rng.uniform(
                0.2, 1.0, vmax.size)
        k_max = rng.uniform(0.1, 3.0) if i % 3 == 2 else math.inf
        expected = lp_k(J, rdot, lower, upper, b, k_max)
        k, status, fb = fast_optimal_k(J, rdot, lower, upper, b, k_max)
        fallbacks += fb
        optimal += status == "optimal"
        assert_same_k(k, expected)
        assert_same_k(optimal_k(J, rdot, lower, upper, b, k_max, method="daqp"), expected)
    assert fallbacks <= 2  # random configurations are almost never singular
    assert optimal >= 150


# --- the cross-check compares k* -------------------------------------------------------------


def test_compare_solutions_counts_a_k_disagreement():
    qp = KinematicQP(Q0_J, V, -LIM, LIM)
    perturbed = KinematicQP(Q0_J, V * (1 + 1e-6), -LIM, LIM)  # k* smaller by 1e-6 relative
    a, b = solve_reference(qp, "daqp"), solve_reference(perturbed, "highs")
    assert a.status == b.status == "optimal"
    rel, agree = compare_solutions(a, b, rtol=1e-9)
    assert not agree
    assert rel == pytest.approx(1e-6, rel=1e-3)
    assert compare_solutions(a, b, rtol=1e-5)[1]
    same, ok = compare_solutions(a, solve_reference(qp, "highs"))
    assert ok and same <= 1e-9
    # two hand-made solutions: equal statuses, different k
    s1 = ReferenceSolution(0.5, None, "optimal", "daqp", "", 0.0)
    s2 = ReferenceSolution(0.6, None, "optimal", "highs", "", 0.0)
    assert compare_solutions(s1, s2) == (pytest.approx(0.1 / 0.6), False)
    s3 = ReferenceSolution(math.nan, None, "infeasible", "highs", "", 0.0)
    assert compare_solutions(s1, s3) == (math.inf, False)
    assert compare_solutions(s3, s3) == (0.0, True)


@pytest.mark.parametrize("methods", [("daqp", "highs"), ("closed-form", "highs"),
                                     ("closed-form", "daqp")])
def test_check_reference_with_each_pair(methods):
    b = np.array([0.01, -0.02, 0.0])
    check = check_reference(KinematicQP(Q0_J, V, -LIM, LIM, b), methods=methods)
    assert check.agree and check.rel_diff <= 1e-9
    assert (check.first.method, check.second.method) == methods
    assert_same_k(check.first.k, lp_k(Q0_J, V, -LIM, LIM, b))
    with pytest.raises(ToknetError, match="two different methods"):
        check_reference(KinematicQP(Q0_J, V, -LIM, LIM), methods=("highs", "highs"))


def test_check_reference_counts_a_real_k_disagreement():
    """On a Z of relative thickness ~4e-8 the closed form and HiGHS (feasibility tolerance
    1e-10) both report optimal but their k* differ by ~1e-10: a check at rtol = 1e-12 must count
    that as a disagreement; one comparing statuses only would not."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 2))
    J = A @ rng.normal(size=(2, 7)) * 0.3
    J += 1e-7 * np.outer(np.cross(A[:, 0], A[:, 1]), np.random.default_rng(5).normal(size=7))
    qp = KinematicQP(J, A @ np.array([0.04, -0.02]), -LIM, LIM)
    check = check_reference(qp, rtol=1e-12, methods=("closed-form", "highs"))
    assert check.first.status == check.second.status == "optimal"
    assert not check.first.fell_back
    assert 1e-12 < check.rel_diff < 1e-8
    assert not check.agree
    assert check_reference(qp, rtol=1e-8, methods=("closed-form", "highs")).agree


# --- every branch of the exact methods: k_min, infinite limits, DAQP/HiGHS errors -----------


def test_k_min_by_hand_closed_form_and_fallback():
    """k ≥ k_min (the step's lower bound, docs/design.md §5): below k* it changes nothing,
    above k* the LP is infeasible; on the box zonotope with k feasible in [2, 3] only (see the
    by-hand test above) k_min = 2.5 keeps k* = 3 and k_min = 3.5 is infeasible. The same on
    m = 6 and a rank-deficient J (DAQP fallback), with b left out and a finite k_max."""
    J = np.array([[1.0, 0, 0, 0, 2], [0, 2, 0, 0, 0], [0, 0, 1, 0, 0]])
    lower = np.array([-0.1, -0.3, 0.1, -1.0, -0.2])
    upper = np.array([0.2, 0.4, 0.5, 1.0, 0.1])
    rdot, b_low = np.array([0.1, -0.2, 0.1]), np.array([0.0, 0.0, -0.1])
    got, _ = assert_routes_match_lp(J, rdot, lower, upper, b_low, k_min=2.5)
    assert got == pytest.approx(3.0, rel=1e-12)
    got, _ = assert_routes_match_lp(J, rdot, lower, upper, b_low, k_min=3.5)
    assert math.isnan(got)
    k0 = lp_k(Q0_J, V, -LIM, LIM)
    got, _ = assert_routes_match_lp(Q0_J, V, -LIM, LIM, k_min=0.5 * k0)
    assert got == pytest.approx(k0, rel=1e-9)
    assert math.isnan(assert_routes_match_lp(Q0_J, V, -LIM, LIM, k_min=1.5 * k0)[0])
    # the fallback passes b (default 0), k_max and k_min on to DAQP
    J6 = PAPER.jacobian(PAPER.q0, orientation=True)
    rdot6 = np.concatenate([V, np.zeros(3)])
    k6 = lp_k(J6, rdot6, -LIM, LIM)
    assert 0 < k6 < math.inf
    assert fast_optimal_k(J6, rdot6, -LIM, LIM) == (pytest.approx(k6, rel=1e-9), "optimal", True)
    k, status, fb = fast_optimal_k(J6, rdot6, -LIM, LIM, k_max=0.5 * k6)
    assert (k, status, fb) == (pytest.approx(0.5 * k6, rel=1e-12), "optimal", True)
    k, status, fb = fast_optimal_k(J6, rdot6, -LIM, LIM, k_min=1.5 * k6)
    assert math.isnan(k) and status == "infeasible" and fb
    assert_routes_match_lp(J6, rdot6, -LIM, LIM, k_max=0.5 * k6, fell_back=True)
    assert_routes_match_lp(J6, rdot6, -LIM, LIM, k_min=1.5 * k6, fell_back=True)
    planar = Q0_J.copy()
    planar[2] = 0.0
    kp = lp_k(planar, V, -LIM, LIM)
    assert_routes_match_lp(planar, V, -LIM, LIM, k_min=0.5 * kp, fell_back=True)
    assert_routes_match_lp(planar, V, -LIM, LIM, k_min=1.5 * kp, fell_back=True)


def test_one_joint_by_hand_where_the_daqp_bound_is_tight():
    """J = e₁ (3×1), ṙ_d = 0.2e₁, θ̇ ∈ [θ̇⁻, θ̇⁺]: k* = (θ̇⁺ − b₁)/0.2. Here k* equals the
    bound (‖J‖_F‖θ̇‖_max + ‖b‖)/‖ṙ_d‖ DAQP's iterations get for k_max = inf (b along −ṙ_d),
    so a smaller bound would cut k*."""
    J, rdot = np.array([[1.0], [0.0], [0.0]]), np.array([0.2, 0.0, 0.0])
    for lo, hi, b1, expected in ((-0.1, 0.1, 0.0, 0.5), (-0.1, 0.1, -0.2, 1.5),
                                 (-0.1, 0.1, 0.05, 0.25), (-0.3, 0.05, 0.0, 0.25),
                                 (-0.1, 0.1, -1.0, 5.5)):
        got, _ = assert_routes_match_lp(J, rdot, [lo], [hi], np.array([b1, 0.0, 0.0]),
                                        fell_back=True)
        assert got == pytest.approx(expected, rel=1e-12)


def test_infinite_joint_limits():
    """θ̇ unbounded: k is unbounded when ṙ_d ∈ range(J) (DAQP exit flag −3, HiGHS
    "Unbounded"), k_max when capped; one unbounded joint leaves k* finite if the others bind."""
    inf = np.full(7, math.inf)
    got, sols = assert_routes_match_lp(Q0_J, V, -inf, inf)
    assert got == math.inf and sols["daqp"].message == "unbounded (exitflag -3)"
    assert_routes_match_lp(Q0_J, V, -inf, inf, np.array([0.01, 0.0, -0.02]))
    got, _ = assert_routes_match_lp(Q0_J, V, -inf, inf, k_max=2.0)
    assert got == 2.0
    upper = LIM.copy()
    upper[0] = math.inf
    got, _ = assert_routes_match_lp(Q0_J, V, -LIM, upper)
    assert math.isfinite(got) and got > lp_k(Q0_J, V, -LIM, LIM)


def test_rdot_zero_with_limits_touching_or_excluding_zero():
    """ṙ_d = 0, k_max = inf, b = 0: θ̇ = 0 is feasible when every θ̇⁻ ≤ 0 ≤ θ̇⁺ (limits equal
    to 0 included): unbounded at once. With θ̇ ≥ 0.1 and J = [I, I, e₁] (Jθ̇ > 0 entrywise),
    Jθ̇ = 0 is impossible: infeasible."""
    zero = np.zeros(3)
    lower, upper = -LIM.copy(), LIM.copy()
    lower[2], upper[4] = 0.0, 0.0
    got, sols = assert_routes_match_lp(Q0_J, zero, lower, upper)
    assert got == math.inf and sols["highs"].message == TRIVIAL
    J = np.hstack([np.eye(3), np.eye(3), np.eye(3)[:, :1]])
    got, sols = assert_routes_match_lp(J, zero, np.full(7, 0.1), np.full(7, 0.3))
    assert math.isnan(got) and sols["daqp"].message == "infeasible (exitflag -1)"
    # b ∈ Z: each route's own pinned solve decides (HiGHS's text, not DAQP's)
    got, sols = assert_routes_match_lp(Q0_J, zero, -LIM, LIM, Q0_J @ np.full(7, 0.1))
    assert got == math.inf and sols["highs"].message == "Optimal"


def _thin_z(thickness):
    """A Z of relative thickness ~``thickness`` (a planar Jacobian tilted out of its plane)."""
    rng = np.random.default_rng(4)
    A = rng.normal(size=(3, 2))
    J = A @ rng.normal(size=(2, 7)) * 0.3
    J += thickness * np.outer(np.cross(A[:, 0], A[:, 1]), np.random.default_rng(5).normal(size=7))
    return J, A @ np.array([0.04, -0.02])


def test_daqp_error_is_reported_and_the_default_route_is_the_closed_form():
    """On a Z of thickness ~1e-7 DAQP stops with an error exit flag; k is NaN, never a number.
    ``optimal_k`` defaults to the closed form (exact there, as the LP says); ``solve_reference``
    defaults to DAQP; the default check (DAQP vs HiGHS) counts the mismatch."""
    J, rdot = _thin_z(1e-7)
    qp = KinematicQP(J, rdot, -LIM, LIM)
    expected = lp_k(J, rdot, -LIM, LIM)
    sol = solve_reference(qp)
    assert sol.method == "daqp" and sol.status == "error" and sol.message.startswith(
        "DAQP exitflag ")
    assert sol.message != "DAQP exitflag 1"
    assert_solution_fields(sol, "daqp", "error", sol.message, 8)
    assert_same_k(optimal_k(J, rdot, -LIM, LIM), expected)
    assert math.isnan(optimal_k(J, rdot, -LIM, LIM, method="daqp"))
    check = check_reference(qp)
    assert (check.first.method, check.second.method) == ("daqp", "highs")
    assert check.rel_diff == math.inf and not check.agree


def test_highs_model_error_is_reported():
    """HiGHS rejects a matrix entry ≥ 1e15 (its large_matrix_value): the highs route says
    ``error`` with k NaN; DAQP solves it (joint 1 must stay ≈ 0: the LP without that joint);
    the shared HiGHS instance solves the next LP normally."""
    J = Q0_J.copy()
    J[0, 0] = 1e16
    qp = KinematicQP(J, V, -LIM, LIM)
    sol = solve_reference(qp, "highs")
    assert sol.status == "error" and isinstance(sol.message, str) and sol.message
    assert_solution_fields(sol, "highs", "error", sol.message, 8)
    without = lp_k(Q0_J[:, 1:], V, -LIM[1:], LIM[1:])
    assert solve_reference(qp, "daqp").k == pytest.approx(without, rel=1e-9)
    assert not check_reference(qp).agree
    assert_routes_match_lp(Q0_J, V, -LIM, LIM)


def test_unknown_method_names_the_known_ones():
    qp = KinematicQP(Q0_J, V, -LIM, LIM)
    with pytest.raises(ToknetError) as exc:
        solve_reference(qp, "simplex")
    assert str(exc.value) == "unknown reference method 'simplex'; known: closed-form, daqp, highs"


def test_relative_difference_and_the_rtol_boundary():
    inf, nan = math.inf, math.nan
    for a, b in ((1.0, inf), (inf, 1.0), (1.0, nan), (nan, 1.0), (nan, nan), (-inf, inf)):
        assert relative_difference(a, b) == inf, (a, b)
    assert relative_difference(inf, inf) == 0.0
    assert relative_difference(0.0, -0.0) == 0.0
    assert relative_difference(-2.0, -1.0) == 0.5
    assert relative_difference(0.0, 4.0) == 1.0
    # agree means rel ≤ rtol: a difference of exactly rtol still agrees
    s1 = ReferenceSolution(0.5, None, "optimal", "daqp", "", 0.0)
    s2 = ReferenceSolution(1.0, None, "optimal", "highs", "", 0.0)
    assert compare_solutions(s1, s2, rtol=0.5) == (0.5, True)
    assert compare_solutions(s1, s2, rtol=0.4999) == (0.5, False)


def test_check_reference_default_rtol_is_1e_9():
    """Thickness 1e-8: the closed form and HiGHS both say optimal and differ by ~1.3e-9, just
    above the default rtol of 1e-9 (a check at rtol 1e-8 agrees)."""
    J, rdot = _thin_z(1e-8)
    qp = KinematicQP(J, rdot, -LIM, LIM)
    check = check_reference(qp, methods=("closed-form", "highs"))
    assert check.first.status == check.second.status == "optimal"
    assert 1e-9 < check.rel_diff < 1e-8
    assert not check.agree
    assert check_reference(qp, rtol=1e-8, methods=("closed-form", "highs")).agree


def test_daqp_w_star_lies_exactly_inside_the_bounds():
    """w* from DAQP is feasible to the last bit for the bounds: lower ≤ θ̇ ≤ upper and
    0 ≤ k ≤ k_max exactly (DAQP's own iterate can sit ~1e-15 outside), Jθ̇ − kṙ_d = b to 1e-9,
    on 600 random paper-arm states with asymmetric limits, b ≠ 0 and finite k_max."""
    rng = np.random.default_rng(0)
    lim = PAPER.velocity_limit
    for i in range(600):
        J = PAPER.jacobian(PAPER.random_configuration(rng))
        d = rng.normal(size=3)
        rdot = 0.05 * d / np.linalg.norm(d)
        lower, upper = -lim * rng.uniform(0.2, 1, 7), lim * rng.uniform(0.2, 1, 7)
        b = rng.normal(size=3) * 0.01 if i % 2 else np.zeros(3)
        k_max = rng.uniform(0.1, 3) if i % 3 == 0 else math.inf
        sol = solve_reference(KinematicQP(J, rdot, lower, upper, b, k_max), "daqp")
        if sol.status != "optimal":
            continue
        th, k = sol.w[:7], sol.w[7]
        assert np.all(th >= lower) and np.all(th <= upper), i
        assert 0.0 <= k <= k_max, i
        assert np.abs(J @ th - k * rdot - b).max() <= 1e-9, i


def test_many_joints_fall_back_to_daqp_past_the_closed_forms_size():
    """chain-N at its start pose: the closed form up to CLOSED_FORM_MAX_JOINTS = 32 joints,
    DAQP beyond (the facet enumeration costs n³), both equal to the LP."""
    from toknet_bench.reference.kstar import CLOSED_FORM_MAX_JOINTS

    assert CLOSED_FORM_MAX_JOINTS == 32
    for n, falls in ((32, False), (33, True), (112, True)):
        robot = load_robot(f"chain-{n}")
        J = robot.jacobian(robot.q0)
        lim = robot.velocity_limit
        assert_routes_match_lp(J, np.array([0.1, -0.05, 0.02]), -lim, lim, fell_back=falls)
