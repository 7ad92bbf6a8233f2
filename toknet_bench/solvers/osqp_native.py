"""``osqp-native``: OSQP called directly, one solver object kept across control steps.

The constraint matrix is ``[Υ; I]`` with ``l = [b; lb]``, ``u = [b; ub]`` (the layout qpsolvers
uses). The sparsity patterns are fixed: P's upper triangle is dense (n+1)², Υ is a dense
m×(n+1) block; each step only writes new values (``update(Px=, Ax=, q=, l=, u=)``, which
refactors the KKT matrix) and OSQP warm-starts from its previous primal-dual iterate (or from
``warm_start`` when given). With ``warm=False`` the adapter sets OSQP up from scratch every
call (the cold native path).

With rows G w ≤ h_G (the torque limit) they are stacked under Υ, ``[Υ; G; I]`` with
``l = [b; −inf; lb]``, ``u = [b; h_G; ub]`` (G's every entry stored), in a second solver object
kept for that shape: a step with rows and one without each warm-start from their own last
iterate.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, register_solver
from .settings import OSQP


def osqp_module() -> Any:
    """The ``osqp`` module, its default linear-algebra backend resolved once per process.

    ``osqp.OSQP()`` picks its algebra (cuda, mkl, builtin: the first importable) on every
    construction, and a module that is not installed is searched for on ``sys.path`` each
    time: ~0.3 ms per cold solve here, more than OSQP's own solve. The first answer is written
    to ``osqp.interface.OSQP_ALGEBRA_BACKEND`` (the value of OSQP's environment variable of
    that name, which stays in force when set), so later constructions take the same algebra
    without the search. Every OSQP path (native, qpsolvers', cvxpy's) calls this when built.
    """
    import osqp

    interface = getattr(osqp, "interface", None)
    if interface is not None and getattr(interface, "OSQP_ALGEBRA_BACKEND", "") is None:
        interface.OSQP_ALGEBRA_BACKEND = interface.default_algebra()
    return osqp


def triu_pattern(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense upper-triangular CSC pattern of an N×N matrix: (rows, cols, indptr)."""
    cols, rows = np.tril_indices(N)  # column-major upper triangle: row ≤ col
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, N + 1))])
    return rows, cols, indptr


def upsilon_identity_csc(U: np.ndarray) -> sp.csc_matrix:
    """``[Υ; I]`` as CSC with every Υ entry stored (explicit zeros kept)."""
    m, N = U.shape
    data = np.vstack([U, np.ones((1, N))]).ravel(order="F")
    rows = np.concatenate([np.r_[np.arange(m), m + j] for j in range(N)])
    indptr = np.arange(0, (m + 1) * N + 1, m + 1)
    return sp.csc_matrix((data, rows, indptr), shape=(m + N, N))


def ax_values(U: np.ndarray) -> np.ndarray:
    """The nonzero values of :func:`upsilon_identity_csc` in storage order."""
    return np.vstack([U, np.ones((1, U.shape[1]))]).ravel(order="F")


#: OSQP's failure statuses (``str(info.status)``) → cause claims (docs/design.md §6).
OSQP_STATUS_CAUSES = {
    "solved inaccurate": "inaccurate",
    "primal infeasible": "infeasible",
    "primal infeasible inaccurate": "infeasible",
    "dual infeasible": "infeasible",
    "dual infeasible inaccurate": "infeasible",
    "maximum iterations reached": "max_iter",
    "run time limit reached": "time_limit",
    "problem non convex": "refused",
    "interrupted": "error",
    "unsolved": "error",
}


class OsqpNative(QPSolver):
    """OSQP with a persistent solver object, data updates and warm starts."""

    name = "osqp-native"
    fallback_backend = "osqp"
    library = OSQP
    status_causes = OSQP_STATUS_CAUSES

    def __init__(self, settings: dict | None = None, warm: bool = True) -> None:
        super().__init__(settings)
        self.warm = warm
        osqp_module()  # resolve OSQP's algebra once (the cold path builds an OSQP per call)
        self._solver = None
        self._shape: tuple[int, int] | None = None
        self._pattern: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._rows: tuple | None = None

    def reset(self) -> None:
        self._solver = None
        self._shape = None
        self._rows: tuple | None = None  # (solver, (m, N, r)) of the QPs with rows

    def _data(self, qp: KinematicQP) -> tuple[np.ndarray, ...]:
        P, q, U = qp.objective()  # P, q include ρ and the smoothing σ
        rows, cols, _ = self._pattern  # type: ignore[misc]
        l = np.concatenate([qp.b, qp.lb])  # the step's bounds (they change every step under
        u = np.concatenate([qp.b, qp.ub])  # acceleration/position limits and k_rate_limit)
        return U, P, P[rows, cols], q, l, u

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        import osqp

        if qp.G is not None:
            return self._solve_rows(qp, warm_start)
        t0 = time.perf_counter()
        N, m = qp.n + 1, qp.m
        if self._pattern is None or len(self._pattern[2]) != N + 1:
            self._pattern = triu_pattern(N)
        fresh = (not self.warm) or self._solver is None or self._shape != (m, N)
        if not fresh:
            U, _, Px, q, l, u = self._data(qp)
            self._solver.update(Px=Px, Ax=ax_values(U), q=q, l=l, u=u)
            if warm_start is not None:
                self._solver.warm_start(x=np.asarray(warm_start, dtype=float))
        else:
            U, _, Px, q, l, u = self._data(qp)
            rows, _, indptr = self._pattern
            P = sp.csc_matrix((Px, rows, indptr), shape=(N, N))
            solver = osqp.OSQP()
            solver.setup(P=P, q=q, A=upsilon_identity_csc(U), l=l, u=u,
                         **{"verbose": False, **self.settings})
            if warm_start is not None:
                solver.warm_start(x=np.asarray(warm_start, dtype=float))
            self._solver, self._shape = solver, (m, N)
        t1 = time.perf_counter()
        res = self._solver.solve(raise_error=False)
        return _solution(res, t0, t1, time.perf_counter(), m, 0, fresh)

    def _solve_rows(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        """(5) with rows G w ≤ h_G (module docstring): the rows' solver object, updated in
        place while the shape (m, N, r) stays."""
        import osqp

        t0 = time.perf_counter()
        N, m, r = qp.n + 1, qp.m, qp.G.shape[0]
        P, q, U = qp.objective()
        rows, cols, indptr = triu_pattern(N)
        D = np.vstack((U, qp.G))  # the dense block [Υ; G]
        l = np.concatenate([qp.b, np.full(r, -np.inf), qp.lb])
        u = np.concatenate([qp.b, qp.h_G, qp.ub])
        key = (m, N, r)
        fresh = (not self.warm) or self._rows is None or self._rows[1] != key
        if fresh:
            solver = osqp.OSQP()
            solver.setup(P=sp.csc_matrix((P[rows, cols], rows, indptr), shape=(N, N)), q=q,
                         A=upsilon_identity_csc(D), l=l, u=u,
                         **{"verbose": False, **self.settings})
            self._rows = (solver, key)
        else:
            solver = self._rows[0]
            solver.update(Px=P[rows, cols], Ax=ax_values(D), q=q, l=l, u=u)
        if warm_start is not None:
            solver.warm_start(x=np.asarray(warm_start, dtype=float))
        t1 = time.perf_counter()
        res = solver.solve(raise_error=False)
        return _solution(res, t0, t1, time.perf_counter(), m, r, fresh)


def _solution(res, t0: float, t1: float, t2: float, m: int, r: int, fresh: bool) -> Solution:
    """The :class:`Solution` of OSQP's result ``res`` on a problem of m equality rows, then r
    general rows (the torque limit's; 0 without), then the bounds: build t0 → t1, solve
    t1 → t2 [s]; ``fresh``: the solver object was set up for it."""
    import osqp

    info = res.info
    found = info.status_val == osqp.SolverStatus.OSQP_SOLVED
    x = None if res.x is None else np.array(res.x, dtype=float)
    y = None if res.y is None else np.array(res.y, dtype=float)
    status = str(info.status)
    return Solution(
        w=x, status=status, found=found, solve_time_s=t2 - t1, build_time_s=t1 - t0,
        iterations=int(info.iter), y=None if y is None else y[:m],
        z_box=None if y is None else y[m + r:], reason="" if found else f"osqp status: {status}",
        info={"status": status, "setup": fresh, "run_time_s": float(info.run_time),
              "obj_val": float(info.obj_val)},
        z=None if y is None or not r else y[m:m + r],
    )


register_solver("osqp-native", OsqpNative, modules=("osqp",), twin="osqp")
