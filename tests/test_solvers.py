"""Discrete QP solvers: registry, failures as data, accuracy against k*, native vs cold twins."""

from __future__ import annotations

import math
import time
from collections import defaultdict
from functools import cache

import numpy as np
import pytest

from toknet_bench.errors import ToknetError
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.reference.kstar import solve_reference
from toknet_bench.solvers import (
    QPSolver,
    Solution,
    available_solvers,
    make_solver,
    register_solver,
    validate_profile,
    verify,
)
from toknet_bench.solvers.profiles import Profile, load_profile, parse_profile
from toknet_bench.solvers.timing import circle_sequence, random_instances

REQUIRED = (
    "osqp", "clarabel", "proxqp", "daqp", "highs", "piqp", "scs", "quadprog",
    "osqp-native", "proxqp-native", "clarabel-native", "cvxpy", "cvxpy:clarabel", "exact",
)
#: HiGHS's QP solver stalls with dual tolerance 1e-9 on the paper arm (docs/design.md §5); the
#: high-accuracy profile gives it 1 s per solve, shrunk here so the test stays fast. Running
#: into the limit is the expected, recorded failure.
TEST_TIME_LIMIT_S = 0.005


@cache
def instances() -> tuple[tuple[KinematicQP, float], ...]:
    """200 random instances of (5) per robot (paper arm, Panda) with their exact k*."""
    out = []
    for robot, seed in (("paper-arm", 1), ("panda", 2)):
        for qp in random_instances(robot, 200, seed=seed):
            ref = solve_reference(qp, "daqp")
            assert ref.status == "optimal", ref.message
            out.append((qp, ref.k))
    return tuple(out)


@cache
def sequence() -> tuple[KinematicQP, ...]:
    return tuple(circle_sequence(1000))


def one_instance() -> KinematicQP:
    return instances()[0][0]


def test_every_required_solver_is_registered_and_available():
    avail = available_solvers()
    for name in REQUIRED:
        assert name in avail, name
        assert avail[name] == (True, ""), (name, avail[name])
    # every backend qpsolvers reports as installed is registered under its own name
    import qpsolvers

    for backend in qpsolvers.available_solvers:
        assert backend in avail


def test_unknown_solver_lists_known_names():
    with pytest.raises(ToknetError) as exc:
        make_solver("no-such-solver")
    msg = str(exc.value)
    assert "no-such-solver" in msg and "osqp-native" in msg and "\n" not in msg


def test_register_user_solver_and_failures_are_data():
    class Exploding(QPSolver):
        def _solve(self, qp, warm_start):
            raise RuntimeError("boom\nsecond line")

    class NaNSolver(QPSolver):
        def _solve(self, qp, warm_start):
            return Solution(w=np.full(qp.n + 1, np.nan), status="ok", found=True)

    register_solver("test-exploding", Exploding)
    register_solver("test-nan", NaNSolver)
    qp = one_instance()
    sol = make_solver("test-exploding").solve(qp)
    assert not sol.found and sol.w is None
    assert sol.reason == "RuntimeError: boom second line"
    sol = make_solver("test-nan").solve(qp)
    assert not sol.found and "NaN" in sol.reason
    assert "test-exploding" in available_solvers()


def test_quadprog_refuses_singular_P_with_a_reason():
    sol = make_solver("quadprog").solve(one_instance())
    assert not sol.found
    assert "positive definite" in sol.reason


def test_daqp_accepts_read_only_arrays():
    src = one_instance()
    arrays = [np.array(a) for a in (src.J, src.rdot_d, src.lower, src.upper, src.b)]
    for arr in arrays:
        arr.setflags(write=False)
    qp = KinematicQP(*arrays[:4], b=arrays[4])
    assert not qp.J.flags.writeable
    sol = make_solver("daqp", "high-accuracy").solve(qp)
    assert sol.found, sol.reason
    assert abs(sol.k - solve_reference(qp).k) <= 1e-6 * sol.k


def test_solution_fields_and_timings():
    qp = one_instance()
    for name in ("osqp", "osqp-native", "proxqp-native", "clarabel-native", "cvxpy", "exact"):
        sol = make_solver(name, "high-accuracy").solve(qp)
        assert sol.found, (name, sol.reason)
        assert sol.w.shape == (qp.n + 1,)
        assert sol.solve_time_s > 0 and sol.build_time_s >= 0
        if name != "exact":
            assert sol.y.shape == (qp.m,) and sol.z_box.shape == (qp.n + 1,), name


def test_time_limit_failure_is_reported():
    prof = load_profile("high-accuracy").with_overrides("highs", time_limit=0.01)
    # the paper arm instance where HiGHS stalls at dual tolerance 1e-9
    qp = next(qp for qp, _ in instances())
    sol = make_solver("highs", prof).solve(qp)
    assert not sol.found
    assert "time limit of 0.01 s reached" in sol.reason
    assert 0.009 <= sol.solve_time_s < 1.0


#: Instances (of 400) within 1e-6 of k* under high-accuracy; measured (2026-12): 400 for
#: exact, clarabel(-native), piqp, daqp, scs and every cvxpy route except those below; osqp 287,
#: osqp-native 287, cvxpy:osqp 290, proxqp 309, proxqp-native 234, cvxpy:proxqp 325, highs 152,
#: cvxpy:highs 156 (time-limited), quadprog 0.
MIN_CLOSE = {
    **{name: 400 for name in ("exact", "clarabel", "clarabel-native", "piqp", "daqp", "scs",
                              "cvxpy", "cvxpy:clarabel", "cvxpy:scs", "cvxpy:piqp",
                              "cvxpy:daqp")},
    "osqp": 260, "osqp-native": 260, "cvxpy:osqp": 260,
    "proxqp": 280, "proxqp-native": 200, "cvxpy:proxqp": 290,
    "highs": 60, "cvxpy:highs": 60, "quadprog": 0,
}


def _high_accuracy_for_test():
    prof = load_profile("high-accuracy")
    for name in ("highs", "cvxpy:highs"):
        prof = prof.with_overrides(name, time_limit=TEST_TIME_LIMIT_S)
    return prof


def test_high_accuracy_k_or_a_recorded_failure():
    """Every solver under high-accuracy: k within 1e-6 relative of k*, or a failure with a
    reason (never a silent miss), on 200 random instances of the paper arm and the Panda."""
    prof = _high_accuracy_for_test()
    names = [n for n, (ok, _) in available_solvers().items() if ok and not n.startswith("test-")]
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    t0 = time.perf_counter()
    for name in names:
        solver = make_solver(name, prof)
        for qp, k_star in instances():
            sol = solver.solve(qp)
            v = verify(qp, sol, k_star, prof.tolerance)
            close = sol.found and abs(v.k_gap) <= 1e-6 and v.primal_residual <= 1e-6
            counts[name][0 if close else 1] += 1
            if not close:
                # a miss is recorded: the solver said it failed and why, or verification did
                assert not v.success
                assert v.reason, (name, sol.status)
                if not sol.found:
                    assert sol.reason, (name, sol.status)
            if v.success:
                assert abs(v.k_gap) <= prof.tolerance
    summary = {n: f"{c[0]}/{sum(c)}" for n, c in counts.items()}
    print(f"\nhigh-accuracy k within 1e-6 ({time.perf_counter() - t0:.1f} s):", summary)
    # each solver's share of the 400 within 1e-6, pinned below what it measures (a solver that
    # starts missing is caught); HiGHS's share depends on the time limit, hence its low floor
    assert set(REQUIRED) <= set(MIN_CLOSE)
    for name in names:  # solvers other tests register (the README's exact-90) are not pinned
        floor = MIN_CLOSE.get(name)
        if floor is not None:
            assert counts[name][0] >= floor, (name, summary[name], floor)
    assert counts["quadprog"][0] == 0  # P = ΥᵀΥ is singular


@pytest.mark.parametrize("family", ["osqp", "proxqp", "clarabel"])
def test_native_adapter_agrees_with_cold_twin_on_circle_sequence(family):
    """Warm native adapter vs its cold qpsolvers twin on the 1,000-step circle sequence, at
    the high-accuracy tolerance: where both claim success, each is within tol of k*, so they
    agree within 2·tol (relative to max(1, |k|))."""
    prof = load_profile("high-accuracy")
    tol = prof.tolerance
    twin, native = make_solver(family, prof), make_solver(f"{family}-native", prof)
    seq = sequence()
    assert len(seq) == 1000
    both = 0
    native_found = 0
    for qp in seq:
        a, b = twin.solve(qp), native.solve(qp)
        assert a.found or a.reason
        assert b.found or b.reason
        native_found += b.found
        if a.found and b.found:
            both += 1
            assert abs(a.k - b.k) <= 2 * tol * max(1.0, abs(a.k)), (family, a.k, b.k)
            assert max(qp.residuals(b.w)) <= 10 * tol
    assert both >= 0.5 * len(seq)
    assert native_found >= 0.9 * len(seq)


def test_native_warm_start_and_reset():
    seq = sequence()
    for name in ("osqp-native", "proxqp-native", "clarabel-native"):
        solver = make_solver(name, "high-accuracy")
        first = solver.solve(seq[0])
        second = solver.solve(seq[1])
        assert second.info.get("setup", second.info.get("init")) is False, name
        solver.reset()
        third = solver.solve(seq[1], warm_start=first.w)
        assert third.found and math.isclose(third.k, second.k, rel_tol=1e-7), name


def test_cvxpy_compiles_once_and_backends_agree():
    seq = sequence()[:5]
    for name in ("cvxpy", "cvxpy:osqp", "cvxpy:daqp"):
        solver = make_solver(name, "high-accuracy")
        for qp in seq:
            sol = solver.solve(qp)
            assert sol.found, (name, sol.reason)
            assert abs(sol.k - solve_reference(qp).k) <= 1e-6 * sol.k
        assert len(solver._compiled) == 1  # one compiled problem for the whole sequence
    # a finite k_max is a new structure, still compiled once
    qp = seq[0]
    capped = KinematicQP(qp.J, qp.rdot_d, qp.lower, qp.upper, k_max=0.5)
    sol = make_solver("cvxpy").solve(capped)
    assert sol.found and abs(sol.k - 0.5) < 1e-6


#: Per solver, a native setting (from the solver's own settings object or signature) that
#: changes the outcome of one solve observably: an iteration cap of 1 for iterative solvers,
#: quadprog's ``factorized`` (P is then read as R⁻¹, which it accepts where it refused P), the
#: exact reference's LP method.
OBSERVABLE = {
    "osqp": {"max_iter": 1}, "proxqp": {"max_iter": 1}, "clarabel": {"max_iter": 1},
    "daqp": {"iter_limit": 1}, "highs": {"qp_iteration_limit": 1}, "piqp": {"max_iter": 1},
    "scs": {"max_iters": 1}, "osqp-native": {"max_iter": 1}, "proxqp-native": {"max_iter": 1},
    "clarabel-native": {"max_iter": 1}, "cvxpy": {"max_iter": 1},
    "cvxpy:clarabel": {"max_iter": 1}, "cvxpy:osqp": {"max_iter": 1},
    "cvxpy:scs": {"max_iters": 1}, "cvxpy:highs": {"qp_iteration_limit": 1},
    "cvxpy:piqp": {"max_iter": 1}, "cvxpy:proxqp": {"max_iter": 1},
    "cvxpy:daqp": {"iter_limit": 1},
}


@pytest.mark.parametrize("name", list(OBSERVABLE))
def test_a_native_iteration_cap_reaches_the_solver(name):
    """Cold qpsolvers backends, native adapters and cvxpy backends: a cap of one iteration
    turns a solved instance into a failure (or an inaccurate one, for SCS)."""
    qp = one_instance()
    base = Profile("plain", 1e-6)
    free = make_solver(name, base).solve(qp)
    assert free.found, (name, free.reason)
    capped = make_solver(name, base.with_overrides(name, **OBSERVABLE[name])).solve(qp)
    assert not capped.found or "inaccurate" in capped.status, (name, capped.status)
    if capped.iterations is not None:
        assert capped.iterations <= (5 if "highs" in name else 1), name


def test_quadprog_and_exact_settings_reach_the_solver():
    qp = one_instance()
    refused = make_solver("quadprog").solve(qp)
    assert not refused.found
    # factorized: G is taken as R⁻¹ with G = RᵀR; quadprog no longer factors (and refuses) P
    taken = make_solver("quadprog", Profile("p", 1e-6, {"quadprog": {"factorized": True}}))
    assert taken.solve(qp).found
    highs = make_solver("exact", Profile("p", 1e-6, {"exact": {"method": "highs"}})).solve(qp)
    assert highs.info["method"] == "highs"
    assert abs(highs.k - solve_reference(qp, "daqp").k) <= 1e-9 * highs.k


#: ProxQP's infeasibility-detection tolerances (``proxqp.Settings``; ProxQP's defaults are 1e-4),
#: tightened. They are not keywords of ``proxqp.dense.solve``, which qpsolvers calls.
TIGHT_INFEASIBILITY = {"eps_primal_inf": 1e-10, "eps_dual_inf": 1e-10}


def proxqp_solver(name: str, section: dict) -> QPSolver:
    """A cold ProxQP path (``proxqp``, or ``proxqp-native`` with a new model each call) with the
    ProxQP settings ``section`` and ProxQP's own tolerances otherwise."""
    solver = make_solver(name, Profile("p", 1e-6, {name: section}, map_tolerance=False))
    if name == "proxqp-native":
        solver.warm = False  # a new model each call: each instance on its own, as when cold
    return solver


def test_proxqp_infeasibility_tolerances_reach_cold_and_native_paths(monkeypatch):
    """The tightened tolerances are accepted by the profile check and are the settings of the
    ProxQP object that solves the step, on the cold path and the native adapter alike (read
    back from the ``proxqp.dense.QP`` each path builds)."""
    from proxsuite import proxqp

    built: list = []
    real_qp = proxqp.dense.QP

    def recording_qp(*args):  # the real ProxQP model, kept to read its settings back
        model = real_qp(*args)
        built.append(model)
        return model

    monkeypatch.setattr(proxqp.dense, "QP", recording_qp)
    qp = sequence()[540]
    prof = Profile("tight", 1e-6, {"proxqp": TIGHT_INFEASIBILITY}, map_tolerance=False)
    validate_profile(prof)
    shipped = real_qp(2, 0, 0).settings
    assert (shipped.eps_primal_inf, shipped.eps_dual_inf) != (1e-10, 1e-10)
    for name in ("proxqp", "proxqp-native"):
        built.clear()
        tight = proxqp_solver(name, TIGHT_INFEASIBILITY)
        assert tight.settings == TIGHT_INFEASIBILITY
        sol = tight.solve(qp)
        assert sol.status != "exception", sol.reason
        assert len(built) == 1, (name, len(built))  # one ProxQP object of ours per cold solve
        used = built[0].settings
        assert (used.eps_primal_inf, used.eps_dual_inf) == (1e-10, 1e-10), name
        assert used.eps_abs == shipped.eps_abs  # everything else as ProxQP ships it


def false_infeasible(solver: QPSolver, qps: list[KinematicQP]) -> list[int]:
    """Indices of the feasible instances (exact reference: optimal) ProxQP calls infeasible."""
    flagged = [i for i, qp in enumerate(qps)
               if solver.status_causes.get(solver.solve(qp).status) == "infeasible"]
    return [i for i in flagged if solve_reference(qps[i]).status == "optimal"]


@pytest.mark.parametrize("name", ["proxqp", "proxqp-native"])
def test_proxqp_tight_infeasibility_tolerances_remove_false_infeasibility(name):
    """Measured on this machine: of the circle sequence's feasible instances of (5) that ProxQP
    with its default settings calls infeasible, the tightened tolerances solve at least half
    (a tighter tolerance asks ProxQP for a stronger infeasibility certificate). Which
    instances, and how many, depend on the machine (and vary by a few from run to run)."""
    qps = list(sequence())
    default = false_infeasible(proxqp_solver(name, {}), qps)
    if not default:
        pytest.skip(f"{name} with ProxQP's default settings reports no false infeasibility "
                    "on the circle sequence on this machine: nothing to remove")
    tight = proxqp_solver(name, TIGHT_INFEASIBILITY)
    unsolved = [i for i in default if not tight.solve(qps[i]).found]
    assert len(unsolved) <= len(default) // 2, (name, len(default), unsolved)


def test_proxqp_cold_route_for_any_setting_matches_qpsolvers():
    """The cold ProxQP call used for settings qpsolvers cannot forward solves the same
    problem as qpsolvers' own ProxQP call: same iterations, same answer."""
    import qpsolvers

    from toknet_bench.solvers.qpsolvers_backend import proxqp_cold, writable_problem

    for pname in ("default", "high-accuracy"):
        settings = make_solver("proxqp", pname).settings
        for qp, _ in instances()[:20]:
            ours = proxqp_cold(writable_problem(qp), settings)
            theirs = qpsolvers.solve_problem(writable_problem(qp), solver="proxqp", **settings)
            assert ours.found == theirs.found
            assert ours.extras["info"].iter == theirs.extras["info"].iter
            assert np.abs(ours.x - theirs.x).max() <= 1e-8
            assert np.abs(ours.z_box - theirs.z_box).max() <= 1e-6


def test_a_misspelled_setting_names_the_valid_ones_for_every_family():
    for name, key, valid in (("proxqp", "eps_primal_infeas", "eps_primal_inf"),
                             ("proxqp-native", "eps_dual_infeas", "eps_dual_inf"),
                             ("cvxpy:clarabel", "max_iters", "max_iter"),
                             ("scs", "max_iter", "max_iters")):
        prof = Profile("typo", 1e-6, {name: {key: 1}})
        for check, args in ((validate_profile, (prof,)), (make_solver, (name, prof))):
            with pytest.raises(ToknetError) as exc:
                check(*args)
            msg = str(exc.value)
            assert "\n" not in msg and repr(key) in msg and valid in msg.split("valid:")[1]


@pytest.mark.parametrize("name", ["osqp", "osqp-native", "cvxpy:osqp"])
def test_osqp_paths_resolve_the_algebra_once(name, monkeypatch):
    """Every OSQP construction of a cold path takes the algebra OSQP's own default picks (the
    first available), resolved once: later solves search no algebra that is not installed
    (osqp_module), and give the same answer."""
    from osqp import interface

    from toknet_bench import load_robot

    robot = load_robot("paper-arm")
    qp = KinematicQP(robot.jacobian(robot.q0), np.array([0.05, -0.02, 0.01]),
                     -0.3 * np.ones(robot.nq), 0.3 * np.ones(robot.nq))
    def cold_solver() -> QPSolver:
        solver = make_solver(name, "default")
        if name == "osqp-native":
            solver.warm = False  # the cold native path: a new OSQP each call
        return solver

    first = cold_solver().solve(qp)
    chosen = interface.OSQP_ALGEBRA_BACKEND
    assert chosen == interface.algebras_available()[0]
    searched: list[str] = []
    real = interface.algebra_available

    def counting(algebra):
        searched.append(algebra)
        return real(algebra)

    monkeypatch.setattr(interface, "algebra_available", counting)
    again = cold_solver().solve(qp)
    assert searched and set(searched) == {chosen}  # a new OSQP confirms the chosen one
    assert first.found and np.array_equal(first.w, again.w)


@pytest.mark.parametrize("name", ["chain-14", "chain-28", "chain-56"])
def test_daqp_solves_pose_tasks_with_its_required_proximal_regularization(name):
    """(5)'s H = ΥᵀΥ is singular (rank 6 < n + 1): DAQP factors H + eps_prox·I, so eps_prox =
    0 fails (not found) and every profile gives DAQP a positive eps_prox; with it the pose
    task's start QP is solved to its exact k* (the LP by HiGHS) with Υw = b."""
    from toknet_bench.problem.robots import load_robot

    robot = load_robot(name)
    _, J = robot.kinematics(robot.q0, orientation=True)
    lim = robot.velocity_limit
    qp = KinematicQP(J, np.r_[0.05, 0.0, 0.0, 0.0, 0.0, 0.0], -lim, lim)
    k_star = solve_reference(qp, "highs").k
    for prof in ("default", "high-accuracy", "low-accuracy"):
        sol = make_solver("daqp", prof).solve(qp)
        assert sol.found, (prof, sol.reason)
        assert sol.w[-1] == pytest.approx(k_star, rel=1e-9)
        assert qp.residuals(sol.w)[1] <= 1e-9
    unregularized = make_solver("daqp", parse_profile("tolerance = 1e-6\n[solvers.daqp]\n"
                                                      "eps_prox = 0.0\n"))
    assert not unregularized.solve(qp).found


def test_daqp_solves_large_pose_tasks_whose_hessian_is_singular():
    """(5)'s Hessian ΥᵀΥ has rank m < n + 1: on chain-14 pose QPs (m = 6) DAQP's automatic
    proximal choice exits "nonconvex" (49 of 50 random states); the explicit proximal weight
    every profile gives it solves them to the LP's k* (scipy's HiGHS, built from J here)."""
    from scipy.optimize import linprog

    from toknet_bench.problem.robots import load_robot

    robot, rng = load_robot("chain-14"), np.random.default_rng(3)
    lim, kin = robot.velocity_limit, robot.kinematics_function(True)
    solver = make_solver("daqp", load_profile("default"))
    for _ in range(8):
        _, J = kin(robot.random_configuration(rng))
        d = rng.normal(size=6)
        qp = KinematicQP(J, 0.08 * d / np.linalg.norm(d), -lim, lim)
        c = np.zeros(15)
        c[-1] = -1.0
        lp = linprog(c, A_eq=np.hstack([J, -qp.rdot_d[:, None]]), b_eq=np.zeros(6),
                     bounds=[(-v, v) for v in lim] + [(0.0, None)], method="highs")
        sol = solver.solve(qp)
        assert sol.found, sol.reason
        assert sol.w[-1] == pytest.approx(lp.x[-1], rel=1e-8)
