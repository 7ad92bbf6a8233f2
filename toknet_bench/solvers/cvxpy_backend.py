"""``cvxpy`` and ``cvxpy:<backend>``: (5) compiled ONCE by cvxpy with Parameters.

The objective is written ``½‖Υw‖² − k (+ ρ/2 ‖w‖²)`` with ``Υ`` a Parameter (P = ΥᵀΥ), which
is DPP, so cvxpy compiles the problem on the first call and each later step only sets
parameter values (Υ, b, the bounds) and re-solves (``warm_start=True``). One compiled problem
is kept per structure (m, n, ρ > 0, finite k_max, σ > 0, the number r of rows G w ≤ h_G: the
torque limit's, Parameters G and h_G). ``cvxpy`` alone uses Clarabel. Settings are
the backend's native names (a ``cvxpy:<backend>`` profile section, else the backend's own
section), passed through cvxpy's ``solve(**solver_opts)``. cvxpy's interface forwards every
setting to most backends, but only some to two of them (:func:`cvxpy_forwarded`): a
``cvxpy:daqp`` or ``cvxpy:proxqp`` section accepts only those.
"""

from __future__ import annotations

import functools
import inspect
import re
import time
import warnings

import numpy as np

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, SolverEntry, register_prefix, register_solver
from .osqp_native import osqp_module
from .settings import LIBRARIES

#: cvxpy backends registered by default (lower-case registry suffix → cvxpy solver name).
CVXPY_BACKENDS = {
    "clarabel": "CLARABEL", "osqp": "OSQP", "scs": "SCS", "highs": "HIGHS", "piqp": "PIQP",
    "proxqp": "PROXQP", "daqp": "DAQP",
}
DEFAULT_BACKEND = "clarabel"


@functools.cache
def cvxpy_forwarded(backend: str) -> frozenset[str] | None:
    """The settings cvxpy's interface passes on to ``backend`` (``None``: all of them).

    cvxpy's DAQP interface keeps only its ``ALLOWED_SOLVER_OPTS``; its ProxQP interface
    reads a fixed set of keys from ``solver_opts`` in ``solve_via_data`` (read from that
    method's source) and drops the rest.
    """
    from cvxpy.reductions.solvers import defines

    name = CVXPY_BACKENDS.get(backend, backend.upper())
    iface = defines.SOLVER_MAP_QP.get(name) or defines.SOLVER_MAP_CONIC.get(name)
    if iface is None:
        return None
    allowed = getattr(iface, "ALLOWED_SOLVER_OPTS", None)
    if allowed is not None:
        return frozenset(allowed)
    if name == "PROXQP":
        src = inspect.getsource(iface.solve_via_data)
        return frozenset(re.findall(r"solver_opts\[['\"](\w+)['\"]\]", src))
    return None


class _Compiled:
    """A parametrized cvxpy problem for one structure."""

    def __init__(self, m: int, n: int, rho: bool, kmax: bool, sigma: bool = False,
                 rows: int = 0) -> None:
        import cvxpy as cp

        N = n + 1
        self.w = cp.Variable(N)
        self.U = cp.Parameter((m, N))
        self.b = cp.Parameter(m)
        self.lo = cp.Parameter(n)
        self.hi = cp.Parameter(n)
        obj = 0.5 * cp.sum_squares(self.U @ self.w) - self.w[n]
        self.rho = cp.Parameter(nonneg=True) if rho else None
        if self.rho is not None:
            obj = obj + 0.5 * self.rho * cp.sum_squares(self.w)
        # smoothing (σ/2)(k − k_prev)² = (σ/2)k² − (σ k_prev) k + const (DPP: two Parameters)
        self.sigma = cp.Parameter(nonneg=True) if sigma else None
        self.sk = cp.Parameter() if sigma else None
        if self.sigma is not None:
            obj = obj + 0.5 * self.sigma * cp.square(self.w[n]) - self.sk * self.w[n]
        self.kmin = cp.Parameter(nonneg=True)
        self.eq = self.U @ self.w == self.b
        self.c_lo = self.w[:n] >= self.lo
        self.c_hi = self.w[:n] <= self.hi
        self.c_k0 = self.w[n] >= self.kmin
        cons = [self.eq, self.c_lo, self.c_hi, self.c_k0]
        self.kmax = cp.Parameter() if kmax else None
        self.c_kmax = None
        if self.kmax is not None:
            self.c_kmax = self.w[n] <= self.kmax
            cons.append(self.c_kmax)
        self.G = cp.Parameter((rows, N)) if rows else None
        self.h_G = cp.Parameter(rows) if rows else None
        self.c_rows = None
        if self.G is not None:
            self.c_rows = self.G @ self.w <= self.h_G
            cons.append(self.c_rows)
        self.problem = cp.Problem(cp.Minimize(obj), cons)

    def set(self, qp: KinematicQP) -> None:
        self.U.value = qp.upsilon
        self.b.value = qp.b
        self.lo.value = qp.lower
        self.hi.value = qp.upper
        self.kmin.value = qp.k_min
        if self.rho is not None:
            self.rho.value = qp.rho
        if self.sigma is not None:
            self.sigma.value, self.sk.value = qp.sigma, qp.sigma * qp.k_prev
        if self.kmax is not None:
            self.kmax.value = qp.k_max
        if self.G is not None:
            self.G.value, self.h_G.value = qp.G, np.minimum(qp.h_G, 1e20)

    def multipliers(self, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """(y, z_box) in qpsolvers' convention, or Nones when cvxpy has no duals."""
        y = self.eq.dual_value
        parts = [self.c_lo.dual_value, self.c_hi.dual_value, self.c_k0.dual_value]
        if y is None or any(p is None for p in parts):
            return None, None
        z = np.zeros(n + 1)
        z[:n] = np.asarray(self.c_hi.dual_value) - np.asarray(self.c_lo.dual_value)
        z[n] = -float(np.asarray(self.c_k0.dual_value))
        if self.c_kmax is not None and self.c_kmax.dual_value is not None:
            z[n] += float(np.asarray(self.c_kmax.dual_value))
        return np.asarray(y, dtype=float), z


#: cvxpy's failure statuses → cause claims (docs/design.md §6). ``user_limit`` is an iteration
#: or time cap; the adapter's reason names a reached time limit, which takes precedence.
CVXPY_STATUS_CAUSES = {
    "optimal_inaccurate": "inaccurate",
    "infeasible": "infeasible",
    "unbounded": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "unbounded_inaccurate": "infeasible",
    "infeasible_or_unbounded": "infeasible",
    "user_limit": "max_iter",
    "solver_error": "error",
}


class CvxpySolver(QPSolver):
    """(5) through cvxpy with a fixed backend, compiled once per structure."""

    backend: str = DEFAULT_BACKEND
    library = LIBRARIES[DEFAULT_BACKEND]
    status_causes = CVXPY_STATUS_CAUSES

    def __init__(self, settings: dict | None = None, backend: str | None = None) -> None:
        super().__init__(settings)
        if backend is not None:
            self.backend = backend
        self.name = "cvxpy" if backend is None and type(self) is CvxpySolver else \
            f"cvxpy:{self.backend}"
        self._compiled: dict[tuple, _Compiled] = {}
        if self.backend == "osqp":
            osqp_module()  # resolve OSQP's algebra once (cvxpy may build an OSQP per solve)

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        forwarded = cvxpy_forwarded(cls.backend)
        return super().valid_settings() if forwarded is None else forwarded

    @classmethod
    def accepts_setting(cls, key: str) -> bool:
        forwarded = cvxpy_forwarded(cls.backend)
        return super().accepts_setting(key) if forwarded is None else key in forwarded

    def reset(self) -> None:
        self._compiled.clear()

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        t0 = time.perf_counter()
        key = (qp.m, qp.n, qp.rho > 0, bool(np.isfinite(qp.k_max)), qp.sigma > 0,
               0 if qp.G is None else qp.G.shape[0])
        comp = self._compiled.get(key)
        if comp is None:
            comp = self._compiled[key] = _Compiled(*key)
        comp.set(qp)
        if warm_start is not None:
            comp.w.value = np.asarray(warm_start, dtype=float)
        t1 = time.perf_counter()
        cvx_name = CVXPY_BACKENDS.get(self.backend, self.backend.upper())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            comp.problem.solve(solver=cvx_name, warm_start=True, verbose=False, **self.settings)
        t2 = time.perf_counter()
        stats = comp.problem.solver_stats
        solver_time = getattr(stats, "solve_time", None)
        if solver_time is None or not solver_time > 0:  # some interfaces report 0 or nothing
            solver_time = None
        solve_time = float(solver_time) if solver_time is not None else t2 - t1
        status = str(comp.problem.status)
        found = status == "optimal"
        limit = self.settings.get(self.library.time_limit_key or "") if self.library else None
        reason = "" if found else f"cvxpy ({cvx_name}) status: {status}"
        if not found and limit and (t2 - t1) >= 0.95 * float(limit):
            reason = f"cvxpy ({cvx_name}): time limit of {float(limit):g} s reached ({status})"
        w = comp.w.value
        y, z_box = comp.multipliers(qp.n) if found else (None, None)
        z = None if comp.c_rows is None or not found else comp.c_rows.dual_value
        iters = getattr(stats, "num_iters", None)
        return Solution(
            w=None if w is None else np.array(w, dtype=float), status=status, found=found,
            solve_time_s=solve_time, build_time_s=(t1 - t0) + max(0.0, (t2 - t1) - solve_time),
            iterations=None if iters is None else int(iters), y=y, z_box=z_box,
            reason=reason,
            info={"status": status, "backend": cvx_name, "call_time_s": t2 - t1,
                  "solver_time_reported": solver_time is not None},
            z=None if z is None else np.array(z, dtype=float),
        )


def _backend_class(backend: str) -> type[CvxpySolver]:
    return type(f"Cvxpy_{backend}", (CvxpySolver,),
                {"backend": backend, "library": LIBRARIES.get(backend)})


def _cvxpy_module_check(backend: str) -> tuple[str, ...]:
    from .qpsolvers_backend import _BACKEND_MODULE

    return ("cvxpy", _BACKEND_MODULE.get(backend, backend))


def cvxpy_entry(name: str) -> SolverEntry | None:
    """A registry entry for any ``cvxpy:<backend>`` name not registered by default."""
    backend = name.split(":", 1)[1].lower()
    if not backend:
        return None
    cls = _backend_class(backend)
    return SolverEntry(lambda settings=None: cls(settings, backend), _cvxpy_module_check(backend),
                       cls, backend)


register_prefix("cvxpy:", cvxpy_entry)
register_solver("cvxpy", CvxpySolver, modules=_cvxpy_module_check(DEFAULT_BACKEND),
                twin=DEFAULT_BACKEND)
for _b in CVXPY_BACKENDS:
    _cls = _backend_class(_b)
    register_solver(f"cvxpy:{_b}", _cls, modules=_cvxpy_module_check(_b), twin=_b)
