"""Every installed ``qpsolvers`` backend, called cold through ``qpsolvers.solve_problem``.

Registered under its qpsolvers name (``osqp``, ``clarabel``, ``proxqp``, ``daqp``, ``highs``,
``piqp``, ``scs``, ``quadprog``, and any other installed backend). Each call builds the
``qpsolvers.Problem`` of (5) from fresh, writable copies (DAQP refuses read-only arrays) and
solves it from scratch: these are the cold twins of the native adapters. ``warm_start`` is
ignored on purpose.

Settings are the backend's native names (:mod:`.settings`), forwarded by qpsolvers as keyword
arguments. qpsolvers hands ProxQP's to ``proxsuite.proxqp.dense.solve``, whose keywords are
only part of ProxQP's settings; a profile with any other ProxQP setting (the infeasibility
tolerances ``eps_primal_inf``, ``eps_dual_inf``, ...) is solved by :func:`proxqp_cold` instead:
the same problem and the same defaults, through a ProxQP object built for that one call.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ..formulation import KinematicQP
from .base import QPSolver, Solution, failure, one_line, register_solver
from .settings import LIBRARIES, PROXQP, proxqp_solve_keywords

#: The backends docs/design.md §7 names; others found in ``qpsolvers.available_solvers`` are added.
KNOWN_BACKENDS = ("osqp", "clarabel", "proxqp", "daqp", "highs", "piqp", "scs", "quadprog")
_BACKEND_MODULE = {"proxqp": "proxsuite", "highs": "highspy"}
def writable_problem(qp: KinematicQP) -> Any:
    """``qp.to_problem()`` with every array a fresh, writable, C-contiguous float copy."""
    import qpsolvers

    p = qp.to_problem()
    def c(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.array(a, dtype=float, order="C", copy=True)

    return qpsolvers.Problem(c(p.P), c(p.q), None, None, c(p.A), c(p.b), c(p.lb), c(p.ub))


def _status_and_iterations(backend: str, extras: dict) -> tuple[str | None, int | None]:
    """The backend's own status string and iteration count from ``Solution.extras``."""
    status: Any = None
    iters: Any = None
    info = extras.get("info")
    if info is not None:
        status = getattr(info, "status", None)
        iters = getattr(info, "iter", None)
    if isinstance(info, dict) or backend == "scs":
        d = info if isinstance(info, dict) else extras
        status = d.get("status", status)
        iters = d.get("iter", iters)
    if "status" in extras and status is None:
        status = extras["status"]
    if "iterations" in extras and iters is None:
        iters = extras["iterations"]
    try:
        iters = None if iters is None else int(np.asarray(iters).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        iters = None
    return (None if status is None else str(status)), iters


class QpsolversSolver(QPSolver):
    """One qpsolvers backend, cold: a new problem and a new solver object every call."""

    backend: str = ""

    def __init__(self, settings: dict | None = None, backend: str | None = None) -> None:
        super().__init__(settings)
        if backend is not None:
            self.backend = backend
        self.name = self.backend

    def _call(self, problem: Any) -> Any:
        """``qpsolvers.solve_problem`` with the native settings: a ``qpsolvers.Solution``."""
        import qpsolvers

        return qpsolvers.solve_problem(problem, solver=self.backend, **self.settings)

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        t0 = time.perf_counter()
        problem = writable_problem(qp)
        t_problem = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = self._call(problem)
        except Exception as exc:
            return failure("exception", one_line(exc), solve_time_s=time.perf_counter() - t1,
                           build_time_s=t_problem)
        extras = res.extras if isinstance(res.extras, dict) else {}
        status, iters = _status_and_iterations(self.backend, extras)
        found = bool(res.found)
        if status is None:
            status = "found" if found else "not found"
        status = status.split(".")[-1]
        w = None if res.x is None else np.asarray(res.x, dtype=float)
        solve_time = float(res.solve_time) if res.solve_time is not None else \
            time.perf_counter() - t1
        reason = "" if found else f"{self.backend} status: {status}"
        limit = self.settings.get(self.library.time_limit_key or "") if self.library else None
        if not found and limit and solve_time >= 0.95 * float(limit):
            reason = f"{self.backend}: time limit of {float(limit):g} s reached ({status})"
        info = {"status": status}
        if "solve_time" in extras:
            info["solver_solve_time_s"] = extras["solve_time"]
        return Solution(
            w=w, status=status, found=found,
            solve_time_s=solve_time,
            build_time_s=t_problem + float(res.build_time or 0.0),
            iterations=iters,
            y=res.y, z_box=res.z_box, reason=reason, info=info,
        )


class ProxqpCold(QpsolversSolver):
    """ProxQP through qpsolvers, cold; any ProxQP setting (see :func:`proxqp_cold`)."""

    backend = "proxqp"
    library = PROXQP

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        return PROXQP.names() | proxqp_solve_keywords()

    @classmethod
    def accepts_setting(cls, key: str) -> bool:
        return key in cls.valid_settings()

    def _call(self, problem: Any) -> Any:
        if set(self.settings) <= proxqp_solve_keywords():
            return super()._call(problem)
        return proxqp_cold(problem, self.settings)


#: ``proxsuite.proxqp.dense.solve`` keywords that are ``QP.init`` arguments, not settings.
_PROXQP_INIT_ARGS = ("compute_preconditioner", "rho", "mu_eq", "mu_in")


def proxqp_cold(problem: Any, settings: dict) -> Any:
    """qpsolvers' ProxQP call with any ProxQP setting: a ``qpsolvers.Solution``.

    What ``qpsolvers.solvers.proxqp_.proxqp_solve_problem`` and ``proxqp.dense.solve`` do
    (box bounds stacked under the inequality rows, a dense ``QP`` with the ``PrimalDualLDLT``
    backend, ``dense.solve``'s defaults, ``init`` then ``solve``), except that every setting
    is written into ``QP.settings`` (init arguments are passed to ``init``).
    """
    import qpsolvers
    from proxsuite import proxqp
    from qpsolvers.conversions import combine_linear_box_inequalities

    build_start = time.perf_counter()
    P, q, G, h, A, b, lb, ub = problem.unpack()
    n = q.shape[0]
    C, u, l = combine_linear_box_inequalities(G, h, lb, ub, n, False)
    init = {k: settings[k] for k in _PROXQP_INIT_ARGS if k in settings}
    init["manual_minimal_H_eigenvalue"] = settings.get("default_H_eigenvalue_estimate", 0.0)
    solve_start = time.perf_counter()
    dense = proxqp.dense
    model = dense.QP(n, 0 if A is None else A.shape[0], C.shape[0], False,
                     dense.HessianType.Dense, dense.DenseBackend.PrimalDualLDLT)
    s = model.settings
    s.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
    s.check_duality_gap = False
    s.compute_timings = False
    s.primal_infeasibility_solving = False
    s.verbose = False
    for key, value in settings.items():
        if key not in _PROXQP_INIT_ARGS:
            setattr(s, key, value)
    model.init(P, q, A, b, C, l, u, **init)
    model.solve()
    solve_end = time.perf_counter()
    result = model.results
    sol = qpsolvers.Solution(problem)
    sol.extras = {"info": result.info}
    sol.found = result.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
    sol.x, sol.y = result.x, result.y
    sol.z, sol.z_box = result.z[:-n], result.z[-n:]
    sol.build_time = solve_start - build_start
    sol.solve_time = solve_end - solve_start
    return sol


def _backend_class(backend: str) -> type[QpsolversSolver]:
    if backend == "proxqp":
        return ProxqpCold
    return type(f"Qpsolvers_{backend}", (QpsolversSolver,),
                {"backend": backend, "library": LIBRARIES.get(backend)})


def installed_backends() -> list[str]:
    """The known backends plus any other one qpsolvers reports as installed."""
    try:
        import qpsolvers

        extra = [s for s in qpsolvers.available_solvers if s not in KNOWN_BACKENDS]
    except Exception:  # qpsolvers itself missing: still list the known names
        extra = []
    return list(KNOWN_BACKENDS) + sorted(extra)


for _b in installed_backends():
    register_solver(
        _b, _backend_class(_b), modules=("qpsolvers", _BACKEND_MODULE.get(_b, _b)),
    )
