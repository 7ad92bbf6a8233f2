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
from .controllers import QPController, accurate_answer
from .trace import _put_row

#: ``cfg``'s scalars after the box: k_max, k_min, K_p, ρ.
_K_MAX, _K_MIN, _KP, _RHO = range(4)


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


@numba.njit(cache=True, inline="always")
def _views(ws, n):  # pragma: no cover - compiled
    """The work buffer's parts for n joints (m = 3): r (3,), J₆ (6, n), J (3, n), Υ (3, n+1),
    P (n+1, n+1), q (n+1,), bupper and blower (n+4,)."""
    n1 = n + 1
    o = np.cumsum(np.array([0, 3, 6 * n, 3 * n, 3 * n1, n1 * n1, n1, n1 + 3, n1 + 3]))
    return (ws[o[0]:o[1]], ws[o[1]:o[2]].reshape(6, n), ws[o[2]:o[3]].reshape(3, n),
            ws[o[3]:o[4]].reshape(3, n1), ws[o[4]:o[5]].reshape(n1, n1), ws[o[5]:o[6]],
            ws[o[6]:o[7]], ws[o[7]:o[8]])


def buffer_size(n: int) -> int:
    """The work buffer's length for n joints (:func:`_views`)."""
    n1 = n + 1
    return 3 + 6 * n + 3 * n + 3 * n1 + n1 * n1 + n1 + 2 * (n1 + 3)


@numba.njit(cache=True)
def prepare(spec, kind, table, cfg, q, s, ws, vec):  # pragma: no cover - compiled
    """Step part 1 at θ = ``q`` [rad], progress ``s`` [s]: r, J, the vectors into ``vec``
    (a (4, 3) trace row, :func:`step_vectors`) and DAQP's data into ``ws`` (:func:`_views`);
    ``cfg`` = [θ̇⁻ (n); θ̇⁺ (n); k_max, k_min, K_p, ρ]. Returns the closed form's (k*, code);
    code −1 (s outside [0, S)) or the fallback code leave the QP's data unwritten."""
    n = q.shape[0]
    r, J6, J, U, P, f, bu, bl = _views(ws, n)
    serial_into(spec, q, r, J6)
    for a in range(3):
        for j in range(n):
            J[a, j] = J6[a, j]
    lower, upper = cfg[:n], cfg[n:2 * n]
    k_max, k_min = cfg[2 * n + _K_MAX], cfg[2 * n + _K_MIN]
    k, code = step_vectors(kind, table, s, r, cfg[2 * n + _KP], J, lower, upper, k_max,
                           k_min, vec)
    if code < 0 or code == _FALLBACK:  # outside the sample, or the closed form's fallback
        return k, code
    upsilon_into(J, vec[1], U)
    hessian_into(U, cfg[2 * n + _RHO], 0.0, P)
    for j in range(n):
        f[j] = -0.0  # q = −χ (its signed zeros)
    f[n] = -1.0
    _fill_bounds(bu, bl, upper, lower, k_max, k_min, vec[3])
    return k, code


@numba.njit(cache=True)
def finish(F, off, i, s, k_star, solve, build, q, ws, vec, cfg, x, lam,
           dt):  # pragma: no cover - compiled
    """Step part 3: for DAQP's answer ``x`` (n+1,) and multipliers ``lam``, write trace row
    ``i`` as :meth:`~toknet_bench.loop.trace.TraceRecorder.record` does for a held answer
    (:func:`~toknet_bench.loop.trace._put_row`) and return (written, ds [s], bound
    violation, ‖Υx − b‖∞); nothing is written (False) when ``x`` is not a finite (n+1,)
    vector."""
    n = q.shape[0]
    if x.shape[0] != n + 1 or lam.shape[0] != n + 4:
        return False, math.nan, math.nan, math.nan
    for v in x:
        if not math.isfinite(v):
            return False, math.nan, math.nan, math.nan
    r, _, J, _, _, _, _, _ = _views(ws, n)
    ds = x[n] * dt
    lo = x[:n]
    _put_row(F, off, i, s, ds, k_star, solve, build, True, math.nan, q, lo * dt, r, J, x, None,
            lo, None, lam[n + 1:])
    lower, upper = cfg[:n], cfg[n:2 * n]
    bound, eq = _residuals(J, vec[1], vec[3], lower, upper, cfg[2 * n + _K_MIN],
                             cfg[2 * n + _K_MAX], x)
    return True, ds, bound, eq


class FastStep:
    """The compiled route of one rollout (module docstring): :meth:`build` gives one where it
    applies, :meth:`step` does a step."""

    def __init__(self, robot, path, controller: QPController, lower: np.ndarray,
                 upper: np.ndarray, st, rec, kstar) -> None:
        n = robot.nq
        self.spec, (self.kind, self.table) = robot.serial.spec, path.table
        self.cfg = np.concatenate([lower, upper, [float(st.k_max), 0.0,
                                                  float(st.feedback_gain), float(st.rho)]])
        self.ws = np.zeros(buffer_size(n))
        r, J6, J, U, P, f, bu, bl = _views(self.ws, n)
        bl[n + 1:] = -1e30  # the equality rows' lower bounds (DAQP reads bupper there)
        self.J, self.U, self.P, self.f, self.bu, self.bl, self.r = J, U, P, f, bu, bl, r
        self.sense = np.zeros(n + 4, dtype=np.intc)
        self.sense[n + 1:] = 5  # DAQP's equality flag
        self.controller, self.solver = controller, controller.solver
        self.rec, self.kstar = rec, kstar
        self.lower, self.upper, self.st, self.n = lower, upper, st, n
        self.tol = math.inf if controller.tolerance is None else float(controller.tolerance)

    @classmethod
    def build(cls, robot, path, controller, lower, upper, st, channel, plant, bounds, rec,
              kstar) -> FastStep | None:
        """The route for this rollout, or None where it does not apply (module docstring)."""
        from ..problem.noise import NoiseChannel

        if not (type(controller) is QPController and type(controller.solver) is DaqpCold
                and type(channel) is NoiseChannel and channel.state_noise is None
                and plant is None and bounds is None and not st.orientation
                and path.table is not None and robot.serial is not None and rec.VEC is not None):
            return None
        return cls(robot, path, controller, lower, upper, st, rec, kstar)

    def _qp(self, vec: np.ndarray):
        """The step's QP on copies of its arrays (as the general route's ``qp.copy()``), for a
        scheduled k* check."""
        from ..problem.formulation import KinematicQP

        st = self.st
        return KinematicQP.trusted(self.J.copy(), vec[1].copy(), self.lower.copy(),
                                   self.upper.copy(), vec[3].copy(), float(st.k_max),
                                   float(st.rho), vec[2].copy(), 0.0, 0.0, 0.0)

    def step(self, i: int, q: np.ndarray, s: float, t0: float):
        """Step ``i`` at θ = ``q``, progress ``s``, started at clock ``t0`` [s]: ``(ds, h1,
        h2, h3)``, the step's progress [s] and the loop's clock stamps (h1 = h2: k* is part of
        the build; the controller's part is DAQP's call, the answer check and the trace row),
        the row recorded; or None: the general route does this step."""
        clock, vec, rec = time.perf_counter, self.rec.VEC[i], self.rec
        k, code = prepare(self.spec, self.kind, self.table, self.cfg, q, s, self.ws, vec)
        if code < 0 or code == _FALLBACK:
            return None
        t1 = clock()
        x, exitflag, info, solve = self.solver.call(self.P, self.f, self.U, self.bu, self.bl,
                                                    self.sense)
        if x is None or exitflag <= 0:
            return None
        status = _STATUS[code]
        done, ds, bound, eq = finish(rec.F, rec.off, i, s, self.kstar.used(k, status), solve,
                                     t1 - t0, q, self.ws, vec, self.cfg, x, info["lam"],
                                     self.st.control_dt)
        if not done:
            return None
        self.kstar.observe(k, status, False, lambda: self._qp(vec))
        self.controller.hold(x)
        accurate = accurate_answer(bound, eq, float(x[self.n]), k, self.tol)
        rec.STATUS.append("found")
        rec.CAUSE.append("" if accurate else "inaccurate")
        rec.count = i + 1
        return ds, t1, t1, clock()
