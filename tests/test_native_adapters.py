"""The native adapters (osqp-native, proxqp-native, clarabel-native) against their solver
libraries called directly.

Each test writes the solver's own data from J, ṙ_d, b and the bounds (not from the package's
Υ, Hessian or bounds), calls OSQP, ProxQP or Clarabel directly the way the adapter documents
(one object set up once, then data updates and warm starts; or set up every call), and
compares iteration counts, answers and duals: the warm start is in use, the settings reach
the solver, the update path gives what a cold solve gives, statuses map to their causes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from toknet_bench import KinematicQP, load_robot
from toknet_bench.reference.kstar import solve_reference
from toknet_bench.solvers import make_solver
from toknet_bench.solvers.clarabel_native import ClarabelNative
from toknet_bench.solvers.osqp_native import OsqpNative
from toknet_bench.solvers.profiles import Profile
from toknet_bench.solvers.proxqp_native import ProxqpNative
from toknet_bench.solvers.timing import circle_sequence

PAPER = load_robot("paper-arm")
LIM = np.asarray(PAPER.velocity_limit, dtype=float)
NATIVE = {"osqp-native": OsqpNative, "proxqp-native": ProxqpNative,
          "clarabel-native": ClarabelNative}
#: Non-default native settings (each changes the iteration counts; checked below).
SETTINGS = {
    "osqp-native": {"eps_abs": 1e-7, "eps_rel": 0.0, "rho": 0.05, "polishing": False,
                    "max_iter": 20000},
    "proxqp-native": {"eps_abs": 1e-10, "eps_rel": 0.0},
    "clarabel-native": {"tol_gap_abs": 1e-10, "tol_gap_rel": 0.0, "tol_feas": 1e-10},
}


def varied_sequence() -> list[KinematicQP]:
    """12 control steps of the circle with everything changing between steps: J and ṙ_d (the
    path), b (feedback), asymmetric limits, the smoothing anchor k_prev (σ = 0.5, so q
    changes), k_max finite on steps 4–6 (binding on 5), one 6-row step (9) with the
    orientation rows, and a last step (11) of the 6-joint UR5."""
    base = circle_sequence(11)
    rng = np.random.default_rng(7)
    out = []
    for i, qp in enumerate(base):
        b = rng.normal(size=3) * 0.004
        lower = -LIM * rng.uniform(0.6, 1.0, LIM.size)
        upper = LIM * rng.uniform(0.6, 1.0, LIM.size)
        k_max = {4: 3.0, 5: 0.8, 6: 2.5}.get(i, math.inf)
        J, rdot = qp.J, qp.rdot_d
        if i == 9:
            J = np.vstack([J, 0.2 * rng.normal(size=(3, J.shape[1]))])
            rdot, b = np.concatenate([rdot, np.zeros(3)]), np.concatenate([b, np.zeros(3)])
        out.append(KinematicQP(J, rdot, lower, upper, b, k_max, sigma=0.5, k_prev=1.0 + 0.05 * i))
    ur5 = load_robot("ur5")
    lim5 = np.asarray(ur5.velocity_limit, dtype=float)
    out.append(KinematicQP(ur5.jacobian(ur5.q0), np.array([0.03, -0.02, 0.01]), -lim5, lim5,
                           sigma=0.5, k_prev=1.0))
    return out


def warm_guesses(seq: list[KinematicQP]) -> list[np.ndarray | None]:
    """An explicit warm start on steps 3 and 7 (a feasible-looking guess), none elsewhere."""
    return [np.r_[np.full(seq[i].n, 0.01), 1.0] if i in (3, 7) else None
            for i in range(len(seq))]


def upsilon(qp: KinematicQP) -> np.ndarray:
    return np.hstack([np.asarray(qp.J), -np.asarray(qp.rdot_d).reshape(-1, 1)])


def objective(qp: KinematicQP) -> tuple[np.ndarray, np.ndarray]:
    """P = ΥᵀΥ + σe_ke_kᵀ and q = −(1 + σk_prev)e_k of (5) with smoothing, written out (ΥᵀΥ
    as the sum of the rows' outer products in row order: each entry's sum in the order
    ``KinematicQP.hessian`` takes, so that a warm-started ProxQP sees the same bits)."""
    U = upsilon(qp)
    P = np.zeros((U.shape[1], U.shape[1]))
    for row in U:
        P += np.outer(row, row)
    P[-1, -1] += qp.sigma
    q = np.zeros(U.shape[1])
    q[-1] = -1.0 - qp.sigma * qp.k_prev
    return P, q


def dense_csc(M: np.ndarray, upper_only: bool = False) -> sp.csc_matrix:
    """CSC of ``M`` storing every entry (explicit zeros kept), or its upper triangle."""
    rows, cols = M.shape
    data, index, ptr = [], [], [0]
    for j in range(cols):
        r = np.arange(j + 1 if upper_only else rows)
        data.append(M[r, j])
        index.append(r)
        ptr.append(ptr[-1] + r.size)
    return sp.csc_matrix((np.concatenate(data), np.concatenate(index), ptr), shape=M.shape)


def osqp_constraints(U: np.ndarray) -> sp.csc_matrix:
    """OSQP's A = [Υ; I] storing every Υ entry (zeros too) and the identity's diagonal."""
    m, N = U.shape
    data = np.concatenate([np.r_[U[:, j], 1.0] for j in range(N)])
    index = np.concatenate([np.r_[np.arange(m), m + j] for j in range(N)])
    return sp.csc_matrix((data, index, np.arange(N + 1) * (m + 1)), shape=(m + N, N))


def bounds(qp: KinematicQP) -> tuple[np.ndarray, np.ndarray]:
    return np.r_[qp.lower, qp.k_min], np.r_[qp.upper, qp.k_max]


def kkt_residual(qp: KinematicQP, w, y, z_box) -> float:
    """‖Pw + q + Υᵀy + z_box‖∞: stationarity in qpsolvers' sign convention."""
    P, q = objective(qp)
    return float(np.abs(P @ w + q + upsilon(qp).T @ y + z_box).max())


# --- OSQP ------------------------------------------------------------------------------------


def osqp_direct(seq, guesses, settings, keep: bool) -> list:
    """OSQP on ``seq``: one object updated in place (``keep``) or set up every step."""
    import osqp

    out, solver, shape = [], None, None
    for qp, guess in zip(seq, guesses, strict=True):
        P, q = objective(qp)
        U = upsilon(qp)
        A = osqp_constraints(U)
        lb, ub = bounds(qp)
        l, u = np.r_[qp.b, lb], np.r_[qp.b, ub]
        if keep and solver is not None and shape == U.shape:
            solver.update(Px=dense_csc(P, True).data, Ax=A.data, q=q, l=l, u=u)
        else:
            solver = osqp.OSQP()
            solver.setup(P=dense_csc(P, True), q=q, A=A, l=l, u=u, verbose=False, **settings)
            shape = U.shape
        if guess is not None:
            solver.warm_start(x=guess)
        res = solver.solve(raise_error=False)
        out.append((int(res.info.iter), np.array(res.x), np.array(res.y), str(res.info.status),
                    float(res.info.obj_val)))
    return out


@pytest.mark.parametrize("warm", [True, False])
def test_osqp_native_is_osqp_called_directly(warm, capfd):
    seq, guesses = varied_sequence(), warm_guesses(varied_sequence())
    settings = SETTINGS["osqp-native"]
    adapter = OsqpNative(settings, warm=warm)
    direct = osqp_direct(seq, guesses, settings, keep=warm)
    setups = []
    for qp, guess, (iters, x, y, status, obj) in zip(seq, guesses, direct, strict=True):
        sol = adapter.solve(qp, warm_start=guess)
        assert sol.found and status == "solved", (sol.status, status)
        assert sol.iterations == iters
        np.testing.assert_allclose(sol.w, x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(sol.y, y[: qp.m], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(sol.z_box, y[qp.m:], rtol=1e-10, atol=1e-12)
        assert sol.status == sol.info["status"] == "solved" and sol.reason == sol.cause == ""
        assert sol.info["obj_val"] == pytest.approx(obj, rel=1e-10)
        assert 0 < sol.info["run_time_s"] < 5.0 and 0 < sol.solve_time_s < 5.0
        assert 0 <= sol.build_time_s < 5.0
        setups.append(sol.info["setup"])
    # set up on the first step and the 6-row step and the step after it, updated otherwise
    assert setups == ([i in (0, 9, 10, 11) for i in range(12)] if warm else [True] * 12)
    assert capfd.readouterr().out == ""  # verbose is off
    # the settings reached OSQP: its defaults take other iteration counts
    assert [d[0] for d in osqp_direct(seq, guesses, {}, warm)] != [d[0] for d in direct]


def test_osqp_warm_start_cuts_iterations_as_osqp_itself():
    """On 40 circle steps the kept object needs far fewer iterations than a setup every step,
    step for step as OSQP itself does."""
    seq = circle_sequence(40)
    settings = make_solver("osqp-native").settings
    for warm in (True, False):
        adapter = OsqpNative(settings, warm=warm)
        ours = [adapter.solve(qp).iterations for qp in seq]
        theirs = [d[0] for d in osqp_direct(seq, [None] * len(seq), settings, warm)]
        assert ours == theirs
        if warm:
            warm_median = float(np.median(ours))
        else:
            assert warm_median < 0.2 * float(np.median(ours)), (warm_median, ours)


# --- ProxQP ----------------------------------------------------------------------------------


def proxqp_direct(seq, guesses, settings, keep: bool) -> list:
    """ProxQP dense on ``seq``: one model updated with the previous result as its start
    (``keep``), or a model initialized every step (equality-constrained initial guess); an
    explicit guess is a WARM_START."""
    from proxsuite import proxqp

    out, model, shape = [], None, None
    G = proxqp.InitialGuess
    for qp, guess in zip(seq, guesses, strict=True):
        P, q = objective(qp)
        U = upsilon(qp)
        lb, ub = bounds(qp)
        ub = np.minimum(ub, 1e20)  # ProxQP takes no inf
        fresh = not keep or model is None or shape != U.shape
        mode = (G.WARM_START if guess is not None else
                G.EQUALITY_CONSTRAINED_INITIAL_GUESS if fresh else
                G.WARM_START_WITH_PREVIOUS_RESULT)
        if fresh:
            model = proxqp.dense.QP(U.shape[1], U.shape[0], 0, True)
            model.settings.verbose = False
            for key, value in settings.items():
                setattr(model.settings, key, value)
            model.settings.initial_guess = mode
            model.init(P, q, U, qp.b, None, None, None, lb, ub)
            shape = U.shape
        else:
            model.settings.initial_guess = mode
            model.update(H=P, g=q, A=U, b=qp.b, l_box=lb, u_box=ub)
        if guess is not None:
            model.solve(guess, None, None)
        else:
            model.solve()
        r = model.results
        out.append((int(r.info.iter), int(r.info.iter_ext), np.array(r.x), np.array(r.y),
                    np.array(r.z), str(r.info.status).split(".")[-1]))
    return out


@pytest.mark.parametrize("warm", [True, False])
def test_proxqp_native_is_proxqp_called_directly(warm, capfd):
    seq, guesses = varied_sequence(), warm_guesses(varied_sequence())
    settings = SETTINGS["proxqp-native"]
    adapter = ProxqpNative(settings, warm=warm)
    direct = proxqp_direct(seq, guesses, settings, keep=warm)
    inits, solved = [], 0
    for qp, guess, (iters, ext, x, y, z, status) in zip(seq, guesses, direct, strict=True):
        sol = adapter.solve(qp, warm_start=guess)
        assert sol.status == status
        solved += sol.found
        inits.append(sol.info["init"])
        if not sol.found:  # ProxQP's false infeasibility (docs/design.md §6), as it is
            assert sol.cause == "infeasible" and sol.reason == f"proxqp status: {status}"
            continue
        assert (sol.iterations, sol.info["iter_ext"]) == (iters, ext)
        np.testing.assert_allclose(sol.w, x, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(sol.y, y, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(sol.z_box, z[-(qp.n + 1):], rtol=1e-6, atol=1e-9)
        assert sol.status == sol.info["status"] == "PROXQP_SOLVED" and sol.reason == ""
        assert 0 < sol.solve_time_s < 5.0 and 0 <= sol.build_time_s < 5.0
        if qp.k_max == 0.8:
            assert sol.k == pytest.approx(0.8, abs=1e-5)  # a finite k_max reaches ProxQP
    assert solved >= 10
    assert inits == ([i in (0, 9, 10, 11) for i in range(12)] if warm else [True] * 12)
    assert capfd.readouterr().out == ""
    assert [d[0] for d in proxqp_direct(seq, guesses, {}, warm)] != [d[0] for d in direct]
    if warm:  # starting from the previous result takes fewer iterations than a cold start
        cold = proxqp_direct(seq, guesses, settings, keep=False)
        for i in (1, 2, 8):
            assert direct[i][0] < cold[i][0], (i, direct[i][0], cold[i][0])


# --- Clarabel --------------------------------------------------------------------------------


def clarabel_direct(qp: KinematicQP, settings: dict):
    """Clarabel set up from scratch: a zero cone for Υw = b, a nonnegative cone for the finite
    bounds (w ≤ ub, −w ≤ −lb)."""
    import clarabel

    P, q = objective(qp)
    U = upsilon(qp)
    N = U.shape[1]
    lb, ub = bounds(qp)
    iu, il = np.flatnonzero(np.isfinite(ub)), np.flatnonzero(np.isfinite(lb))
    G = np.vstack([np.eye(N)[iu], -np.eye(N)[il]])
    A = sp.vstack([dense_csc(U), sp.csc_matrix(G)]).tocsc()  # Υ's zeros stored
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False  # as the adapter must (its data updates need them)
    s.input_sparse_dropzeros = False
    for key, value in settings.items():
        setattr(s, key, value)
    cones = [clarabel.ZeroConeT(U.shape[0]), clarabel.NonnegativeConeT(G.shape[0])]
    res = clarabel.DefaultSolver(sp.csc_matrix(np.triu(P)), q, A,
                                 np.r_[qp.b, ub[iu], -lb[il]], cones, s).solve()
    z = np.array(res.z)
    m = U.shape[0]
    z_box = np.zeros(N)
    z_box[iu] += z[m:m + iu.size]
    z_box[il] -= z[m + iu.size:]
    return int(res.iterations), np.array(res.x), z[:m], z_box, str(res.status).split(".")[-1]


@pytest.mark.parametrize("warm", [True, False])
def test_clarabel_native_updates_give_the_cold_answer(warm, capfd):
    """The kept, updated solver gives what Clarabel set up from scratch gives (an interior
    point method restarts anyway): same iterations, same w and duals; it is set up again only
    when the structure changes (m, or which bounds are finite: k_max inf ↔ finite)."""
    seq = varied_sequence()
    settings = SETTINGS["clarabel-native"]
    adapter = ClarabelNative(settings, warm=warm)
    setups, default_iters, tuned_iters = [], [], []
    for qp in seq:
        iters, x, y, z_box, status = clarabel_direct(qp, settings)
        sol = adapter.solve(qp)
        assert sol.found and status == "Solved", (sol.status, status)
        assert sol.iterations == iters
        # the same optimum: k and the objective to 1e-9, feasible; θ̇ itself may move along
        # the optimal face (P is singular in θ̇), by up to ~3e-5 on the k_max-bound step
        P, q = objective(qp)
        assert sol.k == pytest.approx(x[-1], rel=1e-9)
        assert 0.5 * sol.w @ P @ sol.w + q @ sol.w == pytest.approx(
            0.5 * x @ P @ x + q @ x, rel=1e-9)
        assert np.abs(upsilon(qp) @ sol.w - qp.b).max() <= 1e-8
        np.testing.assert_allclose(sol.w, x, rtol=0, atol=1e-4)
        np.testing.assert_allclose(sol.y, y, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(sol.z_box, z_box, rtol=1e-6, atol=1e-8)
        assert sol.status == sol.info["status"] == "Solved" and sol.reason == ""
        assert 0 < sol.info["solver_solve_time_s"] < 5.0 and 0 < sol.solve_time_s < 5.0
        assert 0 <= sol.build_time_s < 5.0
        setups.append(sol.info["setup"])
        tuned_iters.append(iters)
        default_iters.append(clarabel_direct(qp, {})[0])
    assert setups == ([i in (0, 4, 7, 9, 10, 11) for i in range(12)] if warm else [True] * 12)
    assert capfd.readouterr().out == ""
    assert default_iters != tuned_iters  # the settings reached Clarabel


# --- all three: duals, statuses and causes, recovery -----------------------------------------


@pytest.mark.parametrize("name", list(NATIVE))
def test_duals_satisfy_stationarity(name):
    """Pw + q + Υᵀy + z_box = 0 at the answer (qpsolvers' signs: z_box < 0 at a lower bound,
    > 0 at an upper bound), with k_max binding on step 5."""
    solver = NATIVE[name](SETTINGS[name])
    for i, qp in enumerate(varied_sequence()):
        sol = solver.solve(qp)
        if not sol.found:  # ProxQP's false infeasibility on the warm step 5 (k_max binding)
            assert (name, i, sol.cause) == ("proxqp-native", 5, "infeasible"), sol.reason
            continue
        assert kkt_residual(qp, sol.w, sol.y, sol.z_box) <= 1e-5, (name, i)
        if i == 5:
            assert sol.k == pytest.approx(0.8, abs=1e-6) and sol.z_box[-1] > 0.1


J0 = PAPER.jacobian(PAPER.q0)
V = np.array([0.0, 0.05, 0.0])
FEASIBLE = KinematicQP(J0, V, -LIM, LIM)
#: b = J·(5, …, 5) is far outside Z = J·[−θ̇_max, θ̇_max] and kṙ_d (k ≤ 2) cannot bring it back.
INFEASIBLE = KinematicQP(J0, V, -LIM, LIM, J0 @ np.full(7, 5.0), k_max=2.0)
CASES = {
    "osqp-native": {"infeasible": "primal infeasible", "max_iter": "maximum iterations reached",
                    "time_limit": "run time limit reached"},
    "proxqp-native": {"infeasible": "PROXQP_PRIMAL_INFEASIBLE",
                      "max_iter": "PROXQP_MAX_ITER_REACHED"},
    "clarabel-native": {"infeasible": "PrimalInfeasible", "max_iter": "MaxIterations",
                        "time_limit": "MaxTime"},
}
PREFIX = {"osqp-native": "osqp", "proxqp-native": "proxqp", "clarabel-native": "clarabel"}


@pytest.mark.parametrize("name", list(NATIVE))
def test_statuses_map_to_their_causes_and_the_kept_object_recovers(name):
    """An infeasible step, a one-iteration cap and a tiny time limit (where the solver has
    one) fail with the solver's status, the matching cause and a reason naming the status;
    the kept object then solves a feasible step as a fresh solver does."""
    k_star = solve_reference(FEASIBLE).k
    limits = {"max_iter": {"max_iter": 1}, "time_limit": {"time_limit": 1e-7}}
    for cause, status in CASES[name].items():
        solver = NATIVE[name](limits.get(cause, SETTINGS[name]))
        sol = solver.solve(INFEASIBLE if cause == "infeasible" else FEASIBLE)
        assert not sol.found
        assert (sol.status, sol.cause) == (status, cause)
        assert sol.reason == f"{PREFIX[name]} status: {status}"
        if cause == "max_iter":
            assert sol.iterations == 1
        if cause == "infeasible":
            after = solver.solve(FEASIBLE)
            assert after.found and after.k == pytest.approx(k_star, rel=1e-6)


@pytest.mark.parametrize("name", list(NATIVE))
def test_profile_settings_reach_the_adapter(name):
    """A profile section for the adapter (or its qpsolvers twin) arrives in its settings and
    changes the solve: a one-iteration cap."""
    twin = name.removesuffix("-native")
    for section in (name, twin):
        solver = make_solver(name, Profile("cap", 1e-6, {section: {"max_iter": 1}},
                                           map_tolerance=False))
        assert solver.settings["max_iter"] == 1
        sol = solver.solve(FEASIBLE)
        assert not sol.found and sol.iterations == 1


@pytest.mark.parametrize("name", list(NATIVE))
def test_default_adapter_keeps_its_solver_and_reset_sets_it_up_again(name):
    """Built with defaults (and from the registry) an adapter is warm: the second step is an
    update, not a setup; after ``reset`` the next step is a setup again, with the answer a
    cold adapter gives."""
    key = "init" if name == "proxqp-native" else "setup"
    seq = circle_sequence(3)
    for solver in (NATIVE[name](), make_solver(name)):
        assert solver.warm is True
        assert [solver.solve(qp).info[key] for qp in seq[:2]] == [True, False]
        solver.reset()
        again = solver.solve(seq[2])
        cold = NATIVE[name](solver.settings, warm=False).solve(seq[2])
        assert again.info[key] is True and again.iterations == cold.iterations
        np.testing.assert_allclose(again.w, cold.w, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("name", list(NATIVE))
def test_infinite_joint_limits_with_a_finite_k_max(name):
    """θ̇ unbounded, k ≤ 2: k* = 2 (the LP is bounded by k_max alone); ProxQP gets ±1e20 for
    the infinite bounds, Clarabel leaves their rows out."""
    inf = np.full(7, math.inf)
    qp = KinematicQP(J0, V, -inf, inf, k_max=2.0)
    sol = NATIVE[name](SETTINGS[name]).solve(qp)
    assert sol.found, sol.reason
    assert sol.k == pytest.approx(2.0, abs=1e-6)
    assert np.abs(J0 @ sol.w[:7] - sol.k * V).max() <= 1e-6
