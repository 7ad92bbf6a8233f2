"""The control step's cheaper data (docs/design.md §5 "Step budget"): the same bits as the
routes they replace, and inputs DAQP leaves alone."""

import math

import daqp
import numpy as np
import pytest
import qpsolvers

from toknet_bench.controllers import QPController
from toknet_bench.formulation import KinematicQP
from toknet_bench.paths import Circle, Polyline, Square
from toknet_bench.robots import load_robot
from toknet_bench.solvers import Solution, make_solver
from toknet_bench.solvers.base import QPSolver
from toknet_bench.solvers.qpsolvers_backend import writable_problem


def _qps(count: int = 40) -> list[KinematicQP]:
    """Paper-arm QPs with the options of (5): b ≠ 0, finite k_max, k_min > 0, ρ, σ."""
    robot, rng = load_robot("paper-arm"), np.random.default_rng(3)
    lim = robot.velocity_limit
    out = []
    for i in range(count):
        J = robot.jacobian(robot.random_configuration(rng))
        v = rng.normal(size=3)
        v *= 0.08 / np.linalg.norm(v)
        opts = [{}, {"b": 1e-3 * rng.normal(size=3)}, {"k_max": 0.5},
                {"k_min": 0.05, "sigma": 50.0, "k_prev": 0.3}, {"rho": 1e-6}][i % 5]
        out.append(KinematicQP(J, v, -lim, lim, **opts))
    return out


def _bits(x: np.ndarray | None) -> bytes | None:
    return None if x is None else np.ascontiguousarray(x, dtype=float).tobytes()


def test_daqp_direct_call_gives_qpsolvers_bits():
    """The ``daqp`` solver's kept buffers and the QP's own H, f, Υ give what
    ``qpsolvers.solve_problem(..., solver="daqp")`` gives, bit for bit, and DAQP's arrays
    are refilled, not carried over, from one QP to the next (other shapes and options)."""
    solver = make_solver("daqp", "default")
    for qp in _qps():
        mine = solver.solve(qp)
        theirs = qpsolvers.solve_problem(writable_problem(qp), solver="daqp",
                                         **solver.settings)
        assert mine.found and theirs.found
        assert _bits(mine.w) == _bits(theirs.x)
        assert _bits(mine.y) == _bits(theirs.y)
        assert _bits(mine.z_box) == _bits(theirs.z_box)


def test_daqp_writes_none_of_its_inputs():
    """What lets the solver pass the QP's cached arrays and reuse its buffers."""
    for qp in _qps(10):
        H, f, A = qp.hessian.copy(), qp.linear.copy(), qp.upsilon.copy()
        n1, m = qp.n + 1, qp.m
        bu = np.concatenate([qp.ub, qp.b])
        bl = np.concatenate([qp.lb, np.full(m, -1e30)])
        sense = np.r_[np.zeros(n1), np.full(m, 5)].astype(np.intc)
        args = [H.copy(), f.copy(), A.copy(), bu.copy(), bl.copy(), sense.copy()]
        daqp.solve(*args, primal_start=None)
        for before, after in zip((H, f, A, bu, bl, sense), args, strict=True):
            assert before.tobytes() == after.tobytes()


def test_daqp_answers_are_fresh_arrays():
    """What lets ``QPSolver.solve`` keep the ``daqp`` solver's arrays uncopied
    (``fresh_answers``): each solve's w, y and z_box are 1-D float arrays that the next solve
    neither reuses nor overwrites."""
    solver = make_solver("daqp", "default")
    assert type(solver).fresh_answers
    kept = []
    for qp in _qps(10):
        sol = solver.solve(qp)
        arrays = (sol.w, sol.y, sol.z_box)
        assert all(a.ndim == 1 and a.dtype == np.float64 for a in arrays)
        for old, bits in kept:
            assert all(not np.shares_memory(a, o) for a in arrays for o in old)
            assert [_bits(o) for o in old] == bits  # unchanged by the later solves
        kept.append((arrays, [_bits(a) for a in arrays]))


def test_objective_is_the_cached_properties_and_formulation_5():
    """``objective()`` gives P = ΥᵀΥ + ρI + σ e eᵀ, q = −χ − σ k_prev e and Υ = [J, −ṙ_d]
    (built here from the fields), bit for bit, and the very arrays the properties return,
    whichever is asked first."""
    for i, qp in enumerate(_qps(10)):
        U = np.hstack([qp.J, -qp.rdot_d[:, None]])
        P = U.T @ U + qp.rho * np.eye(qp.n + 1) if qp.rho > 0 else U.T @ U
        P[-1, -1] += qp.sigma
        q = -np.r_[np.zeros(qp.n), 1.0]
        q[-1] -= qp.sigma * qp.k_prev
        if i % 2:
            props = (qp.hessian, qp.linear, qp.upsilon)
            got = qp.objective()
        else:
            got = qp.objective()
            props = (qp.hessian, qp.linear, qp.upsilon)
        assert all(a is b for a, b in zip(got, props, strict=True))
        assert [_bits(a) for a in got] == [_bits(P), _bits(q), _bits(U)]


def test_linear_keeps_the_bits_of_minus_chi():
    """q = −χ with its signed zeros, and −χ − σ·k_prev at k with smoothing; a fresh array."""
    J, v, lim = np.ones((3, 4)), np.array([0.1, 0.0, 0.0]), np.ones(4)
    qp = KinematicQP(J, v, -lim, lim)
    assert qp.linear.tobytes() == (-np.array([0.0, 0, 0, 0, 1])).tobytes()
    qp.linear[0] = 7.0  # its own array: the next QP's is untouched
    assert KinematicQP(J, v, -lim, lim).linear.tobytes() == qp.chi.__neg__().tobytes()
    smooth = KinematicQP(J, v, -lim, lim, sigma=50.0, k_prev=0.3)
    assert smooth.linear[-1] == -1.0 - 50.0 * 0.3


@pytest.mark.parametrize("path", [
    Circle([0.3, 0.1, 0.4], 0.15, 12.0, "xy"),
    Circle([0.3, -0.1, 0.2], 0.05, 4.0, [[0, -1, 0], [-1, 0, 0.3]]),
    Square([0.3, 0.1, 0.4], 0.28, 12.0, [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]]),
    Polyline([[0, 0, 0], [0.1, 0.2, 0.3], [0.5, -0.1, 0.2]], 3.0),
])
def test_scalar_path_evaluation_keeps_the_numpy_bits(path):
    """The loop's scalar r_d(s), ṙ_d(s) (``sample``) equal the numpy expressions of the
    formulas (the pre-fast-path code) bit for bit, and the array evaluation to 1e-15 m."""
    rng = np.random.default_rng(0)
    for s in [*rng.uniform(-1.0, path.S + 1.0, 300), 0.0, path.S, *path.corners()]:
        s = float(s)
        pos, vel = path.position(s), path.velocity(s)
        if isinstance(path, Circle):
            phi = 2 * math.pi * min(max(s, 0.0), path.S) / path.S
            ref_p = path.center + path.radius * (math.cos(phi) * path.u + math.sin(phi) * path.v)
            if 0.0 <= s < path.S:
                phi = 2 * math.pi * s / path.S
                w = 2 * math.pi * path.radius / path.S
                ref_v = (-w * math.sin(phi)) * path.u + (w * math.cos(phi)) * path.v
            else:
                ref_v = np.zeros(3)
        else:
            cum = path._cum
            sc = min(max(s, 0.0), path.S)
            i = min(max(int(np.searchsorted(cum, sc, side="right")) - 1, 0), len(cum) - 2)
            ref_p = path.waypoints[i] + (sc - cum[i]) * path._vel[i]
            j = min(max(int(np.searchsorted(cum, s, side="right")) - 1, 0), len(cum) - 2)
            ref_v = path._vel[j] if 0.0 <= s < path.S else np.zeros(3)
        assert pos.tobytes() == ref_p.tobytes() and vel.tobytes() == ref_v.tobytes()
        both = path.sample(s)  # the loop's one call for both
        assert both[0].tobytes() == pos.tobytes() and both[1].tobytes() == vel.tobytes()
        assert np.abs(pos - path.position(np.array([s]))[0]).max() <= 1e-15
        assert np.abs(vel - path.velocity(np.array([s]))[0]).max() <= 1e-15


class _OwnSolve(QPSolver):
    """A solver that bypasses QPSolver.solve's sanitizing and claims a NaN answer."""

    name = "own-solve"

    def _solve(self, qp, warm_start):  # pragma: no cover - never called
        raise AssertionError

    def solve(self, qp, warm_start=None):
        return Solution(np.full(qp.n + 1, np.nan), "solved", True, 0.0, 0.0)


def test_a_solver_with_its_own_solve_is_still_checked_for_finite_answers():
    qp = _qps(1)[0]
    ctrl = QPController(_OwnSolve(), tolerance=1e-6)
    ctrl.reset(qp.n, qp.m, np.random.default_rng(0))
    out = ctrl.step(qp, 0.0, 1e-3, None)
    assert not out.ok and np.array_equal(out.w, np.zeros(qp.n + 1))
    assert out.cause == "error" and out.reason
