"""The control step's cheaper data (docs/design.md §5 "Step budget"): the same bits as the
routes they replace, and inputs DAQP leaves alone."""

import math

import daqp
import numpy as np
import pytest
import qpsolvers

from toknet_bench.loop.controllers import QPController
from toknet_bench.loop.limits import Box
from toknet_bench.loop.rollout import RolloutSettings, problem_builder
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.paths import Circle, Polyline, Square
from toknet_bench.problem.robots import load_robot
from toknet_bench.reference.kstar import closed_form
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
        m, n1 = U.shape  # ΥᵀΥ summed over the rows in order, then + ρ on the diagonal
        P = np.array([[sum(U[i, a] * U[i, b] for i in range(m)) for b in range(n1)]
                      for a in range(n1)])
        P = P + qp.rho * np.eye(qp.n + 1) if qp.rho > 0 else P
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


@pytest.mark.parametrize("kp", [0.0, 10.0])
def test_compiled_step_vectors_keep_the_bits_of_the_numpy_route(kp):
    """The loop's QP for a circle or square (one compiled call: r_d, ṙ_d, e, b and k*) holds
    the numpy expressions' bits: ṙ_d = ``velocity(s)``, e = r_d − r, b = K_p·e (the zeros'
    signs: b = +0 without feedback, where K_p·e would give −0), the box, and the k* the
    closed form gives on those arrays; k* is the LP's optimum (scipy's HiGHS, 1e-9). The
    true state's QP under a measured θ gets its own vectors and k*, and s ≥ S the end's."""
    from scipy.optimize import linprog

    from toknet_bench.reference.kstar import fast_optimal_k

    robot, rng = load_robot("paper-arm"), np.random.default_rng(11)
    lim = robot.velocity_limit
    st = RolloutSettings(feedback_gain=kp, k_max=2.5)
    for path in (Circle([0.3, 0.1, 0.4], 0.02, 2.0), Square([0.3, 0.1, 0.4], 0.03, 2.0)):
        neg = -lim
        at = problem_builder(path, neg, lim, st, 3)
        for i in range(30):
            J, J2 = (robot.jacobian(robot.random_configuration(rng)) for _ in range(2))
            r, r2 = path.position(0.0) + 1e-3 * rng.normal(size=(2, 3))
            s = float(rng.uniform(0.0, path.S)) if i < 28 else path.S + 0.5 * (i - 28)
            box = None
            if i % 3 == 1:  # a step box: other bounds, k_min > 0, a finite k_max
                box = Box(-0.7 * lim, 0.9 * lim, 0.01, 1.5, 0.2)
            rd, qp, qp_true = at(s, J, r, J2, r2, box)
            lo, hi, k_lo, k_hi = ((neg, lim, 0.0, 2.5) if box is None else
                                  (box.lo, box.hi, box.k_lo, box.k_hi))
            want_rd, want_v = path.position(s), path.velocity(s)
            assert _bits(rd) == _bits(want_rd)
            for q_, J_, r_ in ((qp, J, r), (qp_true, J2, r2)):
                e = want_rd - r_
                assert q_.J is J_ and q_.lower is lo and q_.upper is hi
                assert (q_.k_min, q_.k_max) == (k_lo, k_hi)
                assert q_.k_prev == (0.0 if box is None else box.k_prev)
                assert _bits(q_.rdot_d) == _bits(want_v)
                assert _bits(q_.pos_error) == _bits(e)
                assert _bits(q_.b) == _bits(kp * e if kp > 0 else np.zeros(3))
                k = fast_optimal_k(J_, want_v, lo, hi, q_.b, k_hi, k_lo)
                assert closed_form(q_)[:2] == k[:2] or (math.isnan(k[0]) and
                                                        closed_form(q_)[1] == k[1])
                if k[1] == "optimal":  # the LP max k s.t. Jθ̇ − kṙ_d = b in the box
                    A = np.hstack([J_, -want_v[:, None]])
                    lp = linprog(np.r_[np.zeros(7), -1.0], A_eq=A, b_eq=q_.b,
                                 bounds=[*zip(lo, hi, strict=True), (k_lo, k_hi)])
                    assert lp.status == 0 and abs(-lp.fun - k[0]) <= 1e-9 * max(1.0, k[0])
            same = at(s, J, r, J, r, box)
            assert same[1] is same[2]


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


def test_upsilon_keeps_the_numpy_bits_on_every_layout():
    """Υ = [J, −ṙ_d] by the compiled builder equals numpy's hstack of J and −ṙ_d bit for bit
    (signed zeros, NaN kept), C-contiguous, for C, Fortran and strided J and ṙ_d."""
    rng = np.random.default_rng(5)
    J = rng.normal(size=(6, 14))
    v = np.array([0.0, -0.0, 0.3, -1e-300, np.inf, 2.0])
    for Jx, vx in ((J[:3, :7], v[:3]), (np.asfortranarray(J[:, :7]), v), (J[::2, ::2], v[::2]),
                   (J[3:], v[3:])):
        U = KinematicQP.trusted(Jx, vx, None, None, None, math.inf, 0.0, None).upsilon
        want = np.hstack([Jx, -vx[:, None]])
        assert U.flags.c_contiguous and U.shape == want.shape
        assert U.tobytes() == np.ascontiguousarray(want).tobytes()


def test_daqp_fills_its_buffers_from_each_qp():
    """The ``daqp`` solver's bound buffers, filled by one compiled call, hold each QP's own
    bounds: a sequence of QPs sharing some of the loop's arrays (the same box with a new b, a
    new box with the same b, another k_max, the first box again) gives, QP by QP, the bits of
    a new solver on that QP alone."""
    robot, rng = load_robot("paper-arm"), np.random.default_rng(8)
    lim = robot.velocity_limit.copy()
    lo, b0 = -lim, np.zeros(3)
    box2 = (-0.5 * lim, 0.6 * lim)
    qps = []
    for i in range(12):
        J = robot.jacobian(robot.random_configuration(rng))
        v = 0.08 * rng.normal(size=3)
        b = b0 if i % 3 == 0 else 1e-3 * rng.normal(size=3)
        low, up = (lo, lim) if i % 4 < 2 else box2
        k_max = math.inf if i % 5 else 0.4
        qps.append(KinematicQP.trusted(J, v, low, up, b, k_max, 0.0, np.zeros(3)))
    kept = make_solver("daqp", "default")
    for qp in qps:
        mine, fresh = kept.solve(qp), make_solver("daqp", "default").solve(qp)
        assert mine.found and fresh.found
        assert [_bits(mine.w), _bits(mine.y), _bits(mine.z_box)] == [
            _bits(fresh.w), _bits(fresh.y), _bits(fresh.z_box)]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_answer_is_a_failure(bad):
    """The compiled finiteness check of ``QPSolver.solve`` turns any NaN or ±inf entry of a
    claimed answer into a failure and keeps a finite one."""
    from toknet_bench.solvers.base import _sanitize

    for j in (0, 3, 7):
        w = np.linspace(-1.0, 1.0, 8)
        w[j] = bad
        sol = _sanitize(Solution(w, "solved", True), 8, fresh=True)
        assert not sol.found and sol.reason == "NaN or inf in the solution"
    sol = _sanitize(Solution(np.linspace(-1.0, 1.0, 8), "solved", True), 8, fresh=True)
    assert sol.found and sol.reason == ""


def _record_steps(rec, rng, lo_scalar: bool = False) -> list[dict]:
    """Three hand-made steps into ``rec`` (n = 7, m = 3); returns what was recorded."""
    from toknet_bench.loop.controllers import StepOutput

    steps = []
    for i, (iters, lam, cmd) in enumerate([(None, rng.normal(size=3), None),
                                           (12, None, rng.normal(size=8)),
                                           (3, rng.normal(size=5), None),
                                           (4, rng.normal(size=3), "w")]):
        J, lim = rng.normal(size=(3, 7)), np.full(7, 0.3)
        qp = KinematicQP.trusted(J, rng.normal(size=3), -lim, lim, rng.normal(size=3), math.inf,
                                 0.0, np.zeros(3))
        w = rng.normal(size=8)
        w[2] = -0.0
        lo = 0.25 if lo_scalar else rng.normal(size=7)
        cmd = w if isinstance(cmd, str) else cmd  # the command is w itself (the same array)
        out = StepOutput(w[:7] * 1e-3, 1e-3 * (i + 1), w, w[:7], w[:7], lam, i != 1, "st", "",
                         1e-5 * i, 2e-6, iters, "", cmd)
        q, r, rd = rng.normal(size=7), rng.normal(size=3), rng.normal(size=3)
        hi = lo if i == 3 else w[:7]  # θ̇'s extremes one array (a QP solver's hold)
        nxt = rec.record(0.1 * i, q, out.dtheta, r, rd, 1.5 + i, qp, out, lo, hi)
        steps.append({"q": q, "rd": rd, "w": w, "cmd": w if cmd is None else cmd, "lam": lam,
                      "iters": iters, "lo": lo, "hi": hi, "ok": i != 1, "next": nxt.copy(),
                      "next_want": q + out.dtheta})
    return steps


def _frame_bits(frame) -> dict:
    return {c: frame[c].to_numpy().tobytes() if frame[c].dtype.kind in "fb" else list(frame[c])
            for c in frame.columns}


@pytest.mark.parametrize("feedback", [False, True])
def test_the_trace_row_writer_gives_numpys_assignments(feedback):
    """A step's trace row written by the compiled call equals numpy's assignment per column
    (the recorder's fallback) bit for bit, and holds what was recorded: θ, r_d, the command
    (w; the pre-noise command where given), λ (NaN when absent or not m long), iterations
    (NaN for None), ok, and returns the next θ = q + ∫θ̇ dt. An argument it cannot take (a
    scalar θ̇ minimum) falls back to numpy (which broadcasts it) for the rest of the run."""
    from toknet_bench.loop.trace import TraceRecorder

    lim = np.full(7, 0.3)
    frames = []
    for compiled in (True, False):
        rec = TraceRecorder(5, 7, 3, 1e-3, feedback)
        rec._compiled = compiled
        steps = _record_steps(rec, np.random.default_rng(11))
        assert rec._compiled is compiled
        frames.append(rec.frame(-lim, lim))
        for i, st in enumerate(steps):  # the applied θ̇'s extremes and the command, as given
            assert _bits(rec.LO[i]) == _bits(st["lo"]) and _bits(rec.HI[i]) == _bits(st["hi"])
            assert _bits(rec.CMD[i]) == _bits(st["cmd"])
    assert _frame_bits(frames[0]) == _frame_bits(frames[1])
    tr = frames[0]
    for i, st in enumerate(steps):
        assert [tr.loc[i, f"theta_{j}"] for j in range(7)] == list(st["q"])
        assert [tr.loc[i, f"rd_{a}"] for a in "xyz"] == list(st["rd"])
        assert [tr.loc[i, f"thetadot_{j}"] for j in range(7)] == list(st["w"][:7])
        assert tr.loc[i, "cmd_k"] == st["cmd"][7] and tr.loc[i, "ok"] == st["ok"]
        lam = st["lam"] if st["lam"] is not None and len(st["lam"]) == 3 else [math.nan] * 3
        assert np.array_equal([tr.loc[i, f"lam_{j}"] for j in range(3)], lam, equal_nan=True)
        its = tr.loc[i, "iterations"]
        assert math.isnan(its) if st["iters"] is None else its == st["iters"]
        assert _bits(st["next"]) == _bits(st["next_want"])  # the next θ = q + ∫θ̇ dt
    assert np.signbit(tr.loc[0, "thetadot_2"])
    rec = TraceRecorder(5, 7, 3, 1e-3, feedback)
    _record_steps(rec, np.random.default_rng(11), lo_scalar=True)
    assert rec._compiled is False and (rec.LO[:3] == 0.25).all()


@pytest.mark.parametrize("m", [3, 6])
def test_the_recorders_declared_columns_are_the_layouts_slots(m):
    """Each column ``TraceRecorder`` declares is a view of its :data:`LAYOUT` slot in the
    float buffer, at the offsets the compiled writer uses: the buffer filled with its column
    numbers, a column's first row reads the slot's numbers; the declarations list LAYOUT's
    names in its order (the widths by hand: n = 7 joints, m task rows)."""
    from toknet_bench.loop.trace import LAYOUT, TraceRecorder

    n = 7
    width = {"TH": n, "R": 3, "RD": 3, "V": m, "E": m, "B": m, "J": m * n, "LAM": m,
             "W": n + 1, "CMD": n + 1, "LO": n, "HI": n}
    names = [name for name, *_ in LAYOUT]
    assert [k for k in TraceRecorder.__annotations__ if k.isupper()] == names
    rec = TraceRecorder(4, n, m, 1e-3, False)
    rec.F[:] = np.arange(rec.F.shape[1])
    start = 0
    for name in names:
        w = width.get(name, 1)
        view = getattr(rec, name)
        assert view.shape[0] == 5 and np.shares_memory(view, rec.F)
        assert list(np.ravel(view[0])) == list(range(start, start + w)), name
        start += w
    assert start == rec.F.shape[1]
    assert rec.J.shape == (5, m, n)
