"""The DAQP and HiGHS methods of the k* cross-check give, bit for bit, what the straightforward
construction gives: the LP built here from J, ṙ_d, b and the bounds directly (``Υ = [J, −ṙ_d]``
by ``np.hstack``, ``[θ̇⁻; k_min]``, ``[θ̇⁺; k_max]``, cost ``−χ``), passed to HiGHS as a fresh
``HighsLp`` attribute by attribute and to DAQP with ``np.linalg.norm``/``np.clip``/copies, as
``reference.py`` did before its checks were made cheaper. k, w, status, message, and for HiGHS
its simplex iteration count, basis and duals (the same path, not only the same answer), on a
few hundred LPs: random paper-arm states, m = 6, asymmetric bounds, b ≠ 0, finite k_max,
k_min > 0, infeasible, unbounded and error cases.
"""

import math

import daqp
import highspy
import numpy as np
import pytest

from toknet_bench import KinematicQP, load_robot
from toknet_bench.reference.kstar import (
    EXACT_TOL,
    ReferenceSolution,
    _clip,
    _highs,
    _solve_daqp,
    _solve_highs,
    _vertex,
    check_reference,
    compare_solutions,
    solve_reference,
)

PAPER = load_robot("paper-arm")


def lp_data(J, rdot, lower, upper, b, k_max, k_min):
    """The LP of docs/design.md §1 written out: (cost −χ, Υ, lb, ub) for w = [θ̇; k]."""
    n = J.shape[1]
    cost = -np.concatenate([np.zeros(n), [1.0]])
    U = np.hstack([J, -rdot.reshape(-1, 1)])
    return cost, U, np.append(lower, k_min), np.append(upper, k_max)


def highs_before(J, rdot, lower, upper, b, k_max, k_min):
    """The HiGHS method as it was: a fresh ``HighsLp``, set attribute by attribute; returns
    (k, w, status, text) and what HiGHS reports about its path."""
    cost, U, lb, ub = lp_data(J, rdot, lower, upper, b, k_max, k_min)
    m, n1 = U.shape
    inf = highspy.kHighsInf
    h = _highs()
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n1, m
    lp.col_cost_ = cost
    lp.col_lower_ = lb
    lp.col_upper_ = np.where(np.isfinite(ub), ub, inf)
    lp.row_lower_ = b
    lp.row_upper_ = b
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.arange(0, m * n1 + 1, m, dtype=np.int32)
    lp.a_matrix_.index_ = np.tile(np.arange(m, dtype=np.int32), n1)
    lp.a_matrix_.value_ = U.T.ravel()
    h.passModel(lp)
    h.run()
    status = h.getModelStatus()
    text = h.modelStatusToString(status)
    path = highs_path(h)
    if status == highspy.HighsModelStatus.kOptimal:
        w = np.array(h.getSolution().col_value, dtype=float)
        return (float(w[-1]), w, "optimal", text), path
    if status == highspy.HighsModelStatus.kInfeasible:
        return (math.nan, None, "infeasible", text), path
    if status in (highspy.HighsModelStatus.kUnbounded,
                  highspy.HighsModelStatus.kUnboundedOrInfeasible):
        return (math.inf, None, "unbounded", text), path
    return (math.nan, None, "error", text), path


def highs_path(h):
    """What the last HiGHS run did: iterations, presolve status, basis, primal and dual values."""
    info, sol, basis = h.getInfo(), h.getSolution(), h.getBasis()
    return (info.simplex_iteration_count, str(h.getModelPresolveStatus()),
            info.objective_function_value, [str(s) for s in basis.col_status],
            [str(s) for s in basis.row_status],
            *(np.array(v, dtype=float).tobytes() for v in (sol.col_value, sol.col_dual,
                                                           sol.row_value, sol.row_dual)))


def daqp_before(J, rdot, lower, upper, b, k_max, k_min):
    """The DAQP method as it was: bounds by concatenation, the k bound by ``np.linalg.norm``,
    DAQP's iterate copied, purified (``_vertex``, the unchanged purification) and ``np.clip``-ed."""
    cost, U, lb, ub = lp_data(J, rdot, lower, upper, b, k_max, k_min)
    m, n1 = U.shape
    bu = np.concatenate([ub, b])
    if not math.isfinite(k_max):
        vmax = np.linalg.norm(np.maximum(np.abs(lower), np.abs(upper)))
        k_bound = (np.linalg.norm(J) * vmax + np.linalg.norm(b)) / np.linalg.norm(rdot)
        bu[n1 - 1] = 2.0 * k_bound + 1.0
    bl = np.concatenate([lb, b])
    sense = np.zeros(n1 + m, dtype=np.int32)
    sense[n1:] = 5
    x, _, flag, _ = daqp.solve(None, cost, U, bu, bl, sense, primal_tol=EXACT_TOL,
                               iter_limit=10000)
    if flag == 1:
        x = np.asarray(x, dtype=float).copy()
        v, ok = _vertex(U, lb, ub, b, x, 1e-9, EXACT_TOL)
        w = np.clip(v if ok else x, lb, ub)
        return float(w[-1]), w, "optimal", "optimal"
    if flag == -1:
        return math.nan, None, "infeasible", "infeasible (exitflag -1)"
    if flag == -3:
        return math.inf, None, "unbounded", "unbounded (exitflag -3)"
    return math.nan, None, "error", f"DAQP exitflag {flag}"


def reference_before(args, method):
    """``solve_reference`` as it was (its ṙ_d = 0, k_max = inf shortcut included)."""
    J, rdot, lower, upper, b, k_max, k_min = args
    solve = daqp_before if method == "daqp" else highs_before

    def one(k_max):
        out = solve(J, rdot, lower, upper, b, k_max, k_min)
        return out[0] if method == "highs" else out

    if np.any(rdot != 0) or math.isfinite(k_max):
        return one(k_max)
    if not np.any(b != 0) and (lower <= 0).all() and (upper >= 0).all():
        return math.inf, None, "unbounded", "rdot_d = 0 and k_max = inf: k is unbounded"
    _, _, status, text = one(1.0)
    status = "unbounded" if status == "optimal" else status
    return (math.inf if status == "unbounded" else math.nan), None, status, text


def bits(x):
    return None if x is None else np.asarray(x, dtype=float).tobytes()


def assert_same_bits(sol: ReferenceSolution, expected, method):
    k, w, status, text = expected
    assert (sol.status, sol.message, sol.method, sol.fell_back) == (status, text, method, False)
    assert bits(sol.k) == bits(k), (sol.k, k)
    assert bits(sol.w) == bits(w), (sol.w, w)
    if w is not None:
        assert sol.w.dtype == float and sol.w.shape == w.shape


def cases():
    """(J, ṙ_d, θ̇⁻, θ̇⁺, b, k_max, k_min) of ~400 LPs, and the kinds they cover."""
    rng = np.random.default_rng(20261214)
    lim = PAPER.velocity_limit
    out = []
    for i in range(336):
        q = PAPER.random_configuration(rng)
        six = i % 8 == 7
        J = PAPER.jacobian(q, orientation=six)
        d = rng.normal(size=3)
        rdot = rng.uniform(0.01, 0.2) * d / np.linalg.norm(d)
        b = rng.normal(size=3) * 0.01 if i % 2 else np.zeros(3)
        if six:
            rdot, b = np.concatenate([rdot, np.zeros(3)]), np.concatenate([b, np.zeros(3)])
        lower, upper = -lim, lim.copy()
        if i % 3 == 1:
            lower, upper = -lim * rng.uniform(0.2, 1, 7), lim * rng.uniform(0.2, 1, 7)
        k_max = rng.uniform(0.1, 3.0) if i % 5 == 2 else math.inf
        k_min = rng.uniform(0.0, 0.5) if i % 11 == 3 else 0.0
        out.append((J, rdot, lower, upper, b, k_max, k_min))
    J0 = PAPER.jacobian(PAPER.q0)
    v, lim3 = np.array([0.0, 0.05, 0.0]), np.full(7, 0.3)
    inf7 = np.full(7, math.inf)
    zero = np.zeros(3)
    for s in np.linspace(0.5, 3.0, 12):  # b beyond Z for the larger s: infeasible
        out.append((J0, v, -lim3, lim3, s * (J0 @ np.full(7, 0.3)), math.inf, 0.0))
    for s in np.linspace(0.05, 0.3, 6):  # limits excluding θ̇ = 0 with b = 0: infeasible
        out.append((J0, v, np.full(7, s), np.full(7, 2 * s), zero, math.inf, 0.0))
    out += [
        (J0, v, -inf7, inf7, zero, math.inf, 0.0),  # unbounded (DAQP −3, HiGHS Unbounded)
        (J0, v, -inf7, inf7, np.array([0.01, 0.0, -0.02]), math.inf, 0.0),
        (J0, v, -inf7, inf7, zero, 2.0, 0.0),  # capped
        (J0, v, -lim3, np.append(math.inf, lim3[1:]), zero, math.inf, 0.0),
        (J0, zero, -lim3, lim3, zero, math.inf, 0.0),  # ṙ_d = 0: unbounded at once
        (J0, zero, -lim3, lim3, J0 @ np.full(7, 0.1), math.inf, 0.0),  # pinned solve: optimal
        (J0, zero, -lim3, lim3, J0 @ np.full(7, 1.0), math.inf, 0.0),  # pinned: infeasible
        (J0, zero, -lim3, lim3, zero, 3.0, 0.0),
        (J0, v, -lim3, lim3, zero, math.inf, 10.0),  # k_min above k*: infeasible
    ]
    rng = np.random.default_rng(4)  # a Z of thickness ~1e-7: DAQP's error exit
    A = rng.normal(size=(3, 2))
    thin = A @ rng.normal(size=(2, 7)) * 0.3
    thin += 1e-7 * np.outer(np.cross(A[:, 0], A[:, 1]), np.random.default_rng(5).normal(size=7))
    out.append((thin, A @ np.array([0.04, -0.02]), -lim3, lim3, zero, math.inf, 0.0))
    big = J0.copy()
    big[0, 0] = 1e16  # HiGHS rejects the matrix: its error status
    out.append((big, v, -lim3, lim3, zero, math.inf, 0.0))
    return out


CASES = cases()


def qp_of(args):
    J, rdot, lower, upper, b, k_max, k_min = args
    return KinematicQP(J, rdot, lower, upper, b, k_max, k_min=k_min)


def test_daqp_and_highs_give_the_bits_of_the_straightforward_construction():
    statuses = {"daqp": {}, "highs": {}}
    six = 0
    for args in CASES:
        J, rdot, lower, upper, b, k_max, k_min = args
        six += J.shape[0] == 6
        # HiGHS: one LP, the old construction then the new, on the shared instance
        expected, path = highs_before(*args)
        assert_same_bits(_solve_highs(qp_of(args)), expected, "highs")
        assert highs_path(_highs()) == path
        with np.errstate(divide="ignore"):  # ṙ_d = 0, k_max = inf: the k bound is inf
            expected = daqp_before(*args)
            assert_same_bits(_solve_daqp(qp_of(args)), expected, "daqp")
        for method in ("daqp", "highs"):
            sol = solve_reference(qp_of(args), method)
            expected = reference_before(args, method)
            assert_same_bits(sol, expected, method)
            statuses[method][sol.status] = statuses[method].get(sol.status, 0) + 1
    assert len(CASES) >= 360 and six >= 40
    # every kind of outcome is covered, by both methods
    for method in ("daqp", "highs"):
        assert statuses[method]["optimal"] >= 300, statuses
        assert statuses[method]["infeasible"] >= 10, statuses
        assert statuses[method]["unbounded"] >= 3, statuses
    assert statuses["daqp"]["error"] >= 1 and statuses["highs"]["error"] >= 1, statuses


def test_check_reference_gives_the_old_comparison():
    """The check's fields: both solutions bit for bit, and rel_diff/agree as the old
    comparison computes them from the old solutions."""
    for args in CASES[::4] + CASES[-12:]:
        chk = check_reference(qp_of(args))
        first, second = reference_before(args, "daqp"), reference_before(args, "highs")
        assert_same_bits(chk.first, first, "daqp")
        assert_same_bits(chk.second, second, "highs")
        old = [ReferenceSolution(k, w, s, "", t, 0.0) for k, w, s, t in (first, second)]
        assert (chk.rel_diff, chk.agree) == compare_solutions(*old)


def test_clip_is_np_clip_bit_for_bit():
    """Signed zeros, infinities and NaN in the value and in either bound, every combination."""
    special = np.array([-math.inf, -1.5, -0.0, 0.0, 2.5, math.inf, math.nan])
    x, lo, hi = (a.ravel() for a in np.meshgrid(special, special, special, indexing="ij"))
    assert _clip(x, lo, hi).tobytes() == np.clip(x, lo, hi).tobytes()
    rng = np.random.default_rng(1)
    for _ in range(50):
        x, lo, hi = rng.choice(special, size=(3, 8)) * rng.uniform(0.5, 2.0, size=(3, 8))
        assert _clip(x, lo, hi).tobytes() == np.clip(x, lo, hi).tobytes()


@pytest.mark.parametrize("method", ["daqp", "highs"])
def test_the_shared_arrays_stay_untouched(method):
    """The cached read-only pattern arrays and −χ are not written by a solve (a write would
    raise), and the QP's own arrays keep their bits."""
    qp = qp_of(CASES[1])
    before = [a.copy() for a in (qp.upsilon, qp.lb, qp.ub, qp.b)]
    solve_reference(qp, method)
    for a, b in zip((qp.upsilon, qp.lb, qp.ub, qp.b), before, strict=True):
        assert a.tobytes() == b.tobytes()
