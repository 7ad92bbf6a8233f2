"""The compiled control step (docs/design.md §5, "Step budget"): the rollout's step for the
common case, in two compiled calls around DAQP's own.

A rollout takes this route when nothing in it needs the general one: a position task (m = 3)
on a path with a compiled sample, a robot with compiled kinematics
(:attr:`~toknet_bench.problem.robots.Robot.serial`), no noise channel (the base one, no state
noise), the kinematic plant, the fixed box of (5) (no per-step limits), and a
:class:`~toknet_bench.loop.controllers.QPController` over cold DAQP
(:class:`~toknet_bench.solvers.qpsolvers_backend.DaqpCold`). Its step:

1. :func:`prepare`: r and J (:func:`~toknet_bench.problem.serial.serial_into`), the QP's
   vectors and its closed-form k* (:func:`step_vectors`), and DAQP's data Υ, P = ΥᵀΥ + ρI,
   q = −χ and the bound vectors (:func:`~toknet_bench.problem.formulation.upsilon_into`,
   :func:`~toknet_bench.problem.formulation.hessian_into`,
   :func:`~toknet_bench.solvers.qpsolvers_backend._fill_bounds`), into one work buffer;
2. DAQP (:meth:`~toknet_bench.solvers.qpsolvers_backend.DaqpCold.call`);
3. :func:`finish`: the answer's residuals (:func:`~toknet_bench.problem.formulation._residuals`)
   and the trace row (:func:`~toknet_bench.loop.trace._put_row`).

Each is the general route's own compiled code on the same values, so the step's numbers are
the general route's, bit for bit (tests/test_fast.py compares whole traces and metrics). A
step the route cannot finish (s outside the sample, a closed form that falls back to DAQP, a
DAQP failure or an answer that is not finite) is handed to the general route, which does it
again from the start (its timings then include the discarded try).
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from ..problem.formulation import _residuals, hessian_into, upsilon_into
from ..problem.paths import sample_into
from ..problem.serial import serial_into
from ..reference.kstar import _FALLBACK, _STATUS, FLAT_TOL, zonotope_k
from ..solvers.qpsolvers_backend import DaqpCold, _fill_bounds
from ..solvers.verify import k_gap
from .controllers import QPController, accurate_answer
from .trace import LAYOUT, _put_row

#: :func:`~toknet_bench.solvers.verify.k_gap` and
#: :func:`~toknet_bench.loop.controllers.accurate_answer` compiled: the same code.
_k_gap = numba.njit(cache=True)(k_gap)
_accurate = numba.njit(cache=True)(accurate_answer)

#: The buffer's header: n, the kinematics' rows, the path table's length, its kind, dt [s],
#: the answer check's tolerance, k_max, k_min, K_p [1/s], ρ; then the trace's column offsets
#: (:func:`~toknet_bench.loop.trace.offsets`), θ̇⁻, θ̇⁺ (n each), the kinematics
#: (:attr:`~toknet_bench.problem.serial.SerialChain.spec`, flat), the path's table, and the
#: step's work: r (3,), J₆ (6, n), J (3, n), Υ (3, n+1), P (n+1, n+1), q (n+1,), bupper and
#: blower (n+4,) (:func:`_parts`).
_HEAD = 10
_N, _ROWS, _TLEN, _KIND, _DT, _TOL, _K_MAX, _K_MIN, _KP, _RHO = range(_HEAD)
_OFFS = len(LAYOUT) + 1
#: The trace buffer's θ and r_d (then ṙ_d, e, b) columns (:data:`~toknet_bench.loop.trace.LAYOUT`).
_TH, _RD = (next(i for i, c in enumerate(LAYOUT) if c[0] == name) for name in ("TH", "RD"))


@numba.njit(cache=True)
def step_vectors(kind, table, s, r, kp, J, lower, upper, k_max, k_min,
                 out):  # pragma: no cover - compiled
    """The vectors of one step's QP for a path with a compiled sample (m = 3), in one call:
    ``out[0]`` r_d(s) [m], ``out[1]`` ṙ_d(s) [m/s], ``out[2]`` e = r_d − r [m], ``out[3]``
    b = K_p e [m/s] (0 when K_p ≤ 0); returns ``zonotope_k``'s (k*, code) of that QP, or
    (NaN, −1) with nothing written when s is outside [0, S)."""
    if not sample_into(kind, table, s, out):
        return math.nan, -1
    for j in range(3):
        e = out[0, j] - r[j]
        out[2, j] = e
        out[3, j] = kp * e if kp > 0 else 0.0
    return zonotope_k(J, out[1], lower, upper, out[3], k_max, FLAT_TOL, k_min)


def buffer(n: int, spec: np.ndarray, kind: int, table: np.ndarray, dt: float, tol: float,
           k_max: float, kp: float, rho: float, off: np.ndarray, lower: np.ndarray,
           upper: np.ndarray) -> np.ndarray:
    """The step's one buffer (its layout: :data:`_HEAD`), its work part zeroed."""
    n1 = n + 1
    head = [n, spec.shape[0], table.shape[0], kind, dt, tol, k_max, 0.0, kp, rho]
    work = 3 + 6 * n + 3 * n + 3 * n1 + n1 * n1 + n1 + 2 * (n1 + 3)
    return np.concatenate([np.asarray(head, float), off.astype(float), lower, upper,
                           spec.ravel(), table, np.zeros(work)])


@numba.njit(cache=True, inline="always")
def _parts(ws):  # pragma: no cover - compiled
    """The buffer's parts (:data:`_HEAD`): (off, θ̇⁻, θ̇⁺, spec, table, r, J₆, J, Υ, P, q,
    bupper, blower)."""
    n, rows, tlen = int(ws[_N]), int(ws[_ROWS]), int(ws[_TLEN])
    n1 = n + 1
    o1 = _HEAD + _OFFS
    o2 = o1 + n
    o3 = o2 + n
    o4 = o3 + rows * 17
    o5 = o4 + tlen
    o6 = o5 + 3
    o7 = o6 + 6 * n
    o8 = o7 + 3 * n
    o9 = o8 + 3 * n1
    o10 = o9 + n1 * n1
    o11 = o10 + n1
    o12 = o11 + n1 + 3
    off = ws[_HEAD:o1].astype(np.int64)
    return (off, ws[o1:o2], ws[o2:o3], ws[o3:o4].reshape(rows, 17), ws[o4:o5], ws[o5:o6],
            ws[o6:o7].reshape(6, n), ws[o7:o8].reshape(3, n), ws[o8:o9].reshape(3, n1),
            ws[o9:o10].reshape(n1, n1), ws[o10:o11], ws[o11:o12], ws[o12:o12 + n1 + 3])


@numba.njit(cache=True)
def solver_arrays(ws):  # pragma: no cover - compiled
    """DAQP's arrays in the buffer: (Υ, P, q, bupper, blower), views."""
    _, _, _, _, _, _, _, _, U, P, f, bu, bl = _parts(ws)
    return U, P, f, bu, bl


@numba.njit(cache=True, inline="always")
def _row(ws, F, off, i):  # pragma: no cover - compiled
    """θ (n,) [rad] of trace row ``i`` and its (4, 3) vectors r_d, ṙ_d, e, b."""
    n = int(ws[_N])
    return F[i, off[_TH]:off[_TH] + n], F[i, off[_RD]:off[_RD] + 12].reshape(4, 3)


@numba.njit(cache=True)
def prepare(ws, F, i, s):  # pragma: no cover - compiled
    """Step part 1 at θ = trace row ``i``'s [rad] and progress ``s`` [s]: r, J, the row's
    vectors (:func:`step_vectors`) and DAQP's data (:func:`_parts`). Returns the closed
    form's (k*, code); code −1 (s outside [0, S)) or the fallback code leave the QP's data
    unwritten."""
    off, lower, upper, spec, table, r, J6, J, U, P, f, bu, bl = _parts(ws)
    q, vec = _row(ws, F, off, i)
    n = q.shape[0]
    serial_into(spec, q, r, J6)
    for a in range(3):
        for j in range(n):
            J[a, j] = J6[a, j]
    k_max, k_min = ws[_K_MAX], ws[_K_MIN]
    k, code = step_vectors(int(ws[_KIND]), table, s, r, ws[_KP], J, lower, upper, k_max,
                           k_min, vec)
    if code < 0 or code == _FALLBACK:  # outside the sample, or the closed form's fallback
        return k, code
    upsilon_into(J, vec[1], U)
    hessian_into(U, ws[_RHO], 0.0, P)
    for j in range(n):
        f[j] = -0.0  # q = −χ (its signed zeros)
    f[n] = -1.0
    _fill_bounds(bu, bl, upper, lower, k_max, k_min, vec[3])
    return k, code


@numba.njit(cache=True)
def finish(ws, F, i, s, k_star, solve, build, x, lam, k):  # pragma: no cover - compiled
    """Step part 3: for DAQP's answer ``x`` (n+1,) and multipliers ``lam``, write trace row
    ``i`` as :meth:`~toknet_bench.loop.trace.TraceRecorder.record` does for a held answer
    (:func:`~toknet_bench.loop.trace._put_row`) and return (written, ds [s], accurate: the
    answer check of :meth:`~toknet_bench.loop.controllers.QPController.step` against the
    closed-form ``k``); nothing is written (False) when ``x`` is not a finite (n+1,) vector."""
    off, lower, upper, _, _, r, _, J, _, _, _, _, _ = _parts(ws)
    q, vec = _row(ws, F, off, i)
    n = q.shape[0]
    if x.shape[0] != n + 1 or lam.shape[0] != n + 4:
        return False, math.nan, False
    for v in x:
        if not math.isfinite(v):
            return False, math.nan, False
    dt = ws[_DT]
    ds = x[n] * dt
    lo = x[:n]
    _put_row(F, off, i, s, ds, k_star, solve, build, True, math.nan, q, lo * dt, r, J, x, None,
             lo, None, lam[n + 1:])
    bound, eq = _residuals(J, vec[1], vec[3], lower, upper, ws[_K_MIN], ws[_K_MAX], x)
    return True, ds, _accurate(bound, eq, _k_gap(x[n], k), ws[_TOL])


class FastStep:
    """The compiled route of one rollout (module docstring): :meth:`build` gives one where it
    applies, :meth:`step` does a step."""

    def __init__(self, robot, path, controller: QPController, q: np.ndarray,
                 lower: np.ndarray, upper: np.ndarray, st, rec, kstar) -> None:
        n, (kind, table) = robot.nq, path.table
        tol = math.inf if controller.tolerance is None else float(controller.tolerance)
        self.ws = buffer(n, robot.serial.spec, kind, table, float(st.control_dt), tol,
                         float(st.k_max), float(st.feedback_gain), float(st.rho), rec.off,
                         lower, upper)
        self.U, self.P, self.f, self.bu, bl = solver_arrays(self.ws)
        bl[n + 1:] = -1e30  # the equality rows' lower bounds (DAQP reads bupper there)
        self.bl = bl
        self.sense = np.zeros(n + 4, dtype=np.intc)
        self.sense[n + 1:] = 5  # DAQP's equality flag
        self.controller, self.call = controller, controller.solver.call
        self.rec, self.kstar, self.F = rec, kstar, rec.F
        self.lower, self.upper, self.st = lower, upper, st
        rec.TH[0] = q  # step i reads its θ from trace row i (the loop's q is that row after)

    @classmethod
    def build(cls, robot, path, controller, q, lower, upper, st, channel, plant, bounds, rec,
              kstar) -> FastStep | None:
        """The route for this rollout, or None where it does not apply (module docstring)."""
        from ..problem.noise import NoiseChannel

        if not (type(controller) is QPController and type(controller.solver) is DaqpCold
                and type(channel) is NoiseChannel and channel.state_noise is None
                and plant is None and bounds is None and not st.orientation
                and path.table is not None and robot.serial is not None and rec.VEC is not None):
            return None
        return cls(robot, path, controller, q, lower, upper, st, rec, kstar)

    def _qp(self, i: int):
        """Step ``i``'s QP on copies of its arrays (as the general route's ``qp.copy()``), for a
        scheduled k* check."""
        from ..problem.formulation import KinematicQP

        st, vec = self.st, self.rec.VEC[i]
        return KinematicQP.trusted(self.rec.J[i].copy(), vec[1].copy(), self.lower.copy(),
                                   self.upper.copy(), vec[3].copy(), float(st.k_max),
                                   float(st.rho), vec[2].copy(), 0.0, 0.0, 0.0)

    def step(self, i: int, q: np.ndarray, s: float, t0: float):
        """Step ``i`` at θ = ``q`` (trace row i's), progress ``s``, started at clock ``t0``
        [s]: ``(ds, h1, h2, h3)``, the step's progress [s] and the loop's clock stamps (h1 =
        h2: k* is part of the build; the controller's part is DAQP's call, the answer check
        and the trace row), the row recorded; or None: the general route does this step."""
        ws, F = self.ws, self.F
        k, code = prepare(ws, F, i, s)
        if code < 0 or code == _FALLBACK:
            return None
        t1 = time.perf_counter()
        x, exitflag, info, solve = self.call(self.P, self.f, self.U, self.bu, self.bl,
                                             self.sense)
        if x is None or exitflag <= 0:
            return None
        status, kstar = _STATUS[code], self.kstar
        done, ds, accurate = finish(ws, F, i, s, kstar.used(k, status), solve, t1 - t0, x,
                                    info["lam"], k)
        if not done:
            return None
        kstar.observe(k, status, False, lambda: self._qp(i))
        self.controller.hold(x)
        rec = self.rec
        rec.STATUS.append("found")
        rec.CAUSE.append("" if accurate else "inaccurate")
        rec.count = i + 1
        return ds, t1, t1, time.perf_counter()
