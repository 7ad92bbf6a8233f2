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

import numba
import numpy as np

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, failure, one_line, register_solver
from .clarabel_native import CLARABEL_STATUS_CAUSES
from .osqp_native import OSQP_STATUS_CAUSES, osqp_module
from .proxqp_native import PROXQP_STATUS_CAUSES
from .settings import LIBRARIES, PROXQP, proxqp_solve_keywords

#: The backends docs/design.md §7 names; others found in ``qpsolvers.available_solvers`` are added.
KNOWN_BACKENDS = ("osqp", "clarabel", "proxqp", "daqp", "highs", "piqp", "scs", "quadprog")
_BACKEND_MODULE = {"proxqp": "proxsuite", "highs": "highspy"}
#: Each backend's failure statuses, as :func:`_status_and_iterations` reads them, → cause
#: claims (docs/design.md §6). DAQP and HiGHS report no status through qpsolvers ("not
#: found"): a time limit is recognized from the elapsed time, anything else is ``error``.
#: quadprog's "not found" is its "constraints are inconsistent" (its refusal of a P that is
#: not positive definite is qpsolvers' ``ProblemError``: ``refused``).
BACKEND_STATUS_CAUSES: dict[str, dict[str, str]] = {
    "osqp": OSQP_STATUS_CAUSES,
    "proxqp": PROXQP_STATUS_CAUSES,
    "clarabel": CLARABEL_STATUS_CAUSES,
    "daqp": {"not found": "error"},
    "highs": {"not found": "error"},
    "piqp": {
        "PIQP_PRIMAL_INFEASIBLE": "infeasible",
        "PIQP_DUAL_INFEASIBLE": "infeasible",
        "PIQP_MAX_ITER_REACHED": "max_iter",
        "PIQP_NUMERICS": "error",
        "PIQP_UNSOLVED": "error",
        "PIQP_INVALID_SETTINGS": "refused",
    },
    "scs": {
        "infeasible": "infeasible",
        "unbounded": "infeasible",
        "infeasible (inaccurate)": "infeasible",
        "unbounded (inaccurate)": "infeasible",
        "solved (inaccurate - reached max_iters)": "max_iter",
        "solved (inaccurate - reached time_limit_secs)": "time_limit",
        "failure": "error",
        "interrupted": "error",
        "indeterminate": "error",
    },
    "quadprog": {"not found": "infeasible"},
}


def writable_problem(qp: KinematicQP) -> Any:
    """``qp.to_problem()`` with every array a fresh, writable, C-contiguous float copy (its
    rows G w ≤ h_G as qpsolvers' (G, h) where it has them)."""
    import qpsolvers

    p = qp.to_problem()
    def c(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else np.array(a, dtype=float, order="C", copy=True)

    return qpsolvers.Problem(c(p.P), c(p.q), c(p.G), c(p.h), c(p.A), c(p.b), c(p.lb), c(p.ub))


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
        if self.backend == "osqp":
            osqp_module()  # resolve OSQP's algebra once (qpsolvers builds an OSQP per call)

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
            z=res.z if qp.G is not None else None,
        )


class ProxqpCold(QpsolversSolver):
    """ProxQP through qpsolvers, cold; any ProxQP setting (see :func:`proxqp_cold`)."""

    backend = "proxqp"
    library = PROXQP
    status_causes = PROXQP_STATUS_CAUSES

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


class DaqpCold(QpsolversSolver):
    """DAQP, cold: the call ``qpsolvers.solvers.daqp_.daqp_solve_problem`` makes, made here.

    The same dense arrays reach ``daqp.solve`` (H = P, f = q, A = Υ, ``bupper = [ub; b]``,
    ``blower = [lb; −1e30]``, the m equality rows flagged 5, no primal start, the settings as
    keywords), so the answer is the one qpsolvers returns, bit for bit; what is skipped is the
    ``qpsolvers.Problem`` round trip (copies and checks, ~40 µs a step, several times DAQP's
    own solve). ``daqp.solve`` copies its inputs into its own workspace and writes none of
    them (tests/test_step_data.py checks), so H, f and Υ are the QP's own arrays and the bound
    vectors and ``sense`` are buffers kept per shape and refilled each call. ``solve_time_s``
    is the ``daqp.solve`` call, as qpsolvers measures it. Its answers are new arrays each call
    (``fresh_answers``: tests/test_step_data.py checks), kept without copies.
    """

    backend = "daqp"
    fresh_answers = True
    library = LIBRARIES.get("daqp")
    status_causes = BACKEND_STATUS_CAUSES["daqp"]

    def __init__(self, settings: dict | None = None, backend: str | None = None) -> None:
        super().__init__(settings, backend)
        self._buffers: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _data(self, qp: KinematicQP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``bupper = [θ̇⁺; k_max; b]``, ``blower = [θ̇⁻; k_min; −1e30]`` (equality rows read
        bupper only) and ``sense`` (5 on the m equality rows, 0 on the n + 1 bounds)."""
        m, n = qp.J.shape
        buf = self._buffers.get((m, n))
        if buf is None:
            sense = np.zeros(n + 1 + m, dtype=np.intc)
            sense[n + 1:] = 5  # DAQP's equality flag
            buf = self._buffers[(m, n)] = (np.empty(n + 1 + m), np.full(n + 1 + m, -1e30), sense)
        bupper, blower, sense = buf
        _fill_bounds(bupper, blower, qp.upper, qp.lower, float(qp.k_max), float(qp.k_min), qp.b)
        return bupper, blower, sense

    def call(self, H: np.ndarray, f: np.ndarray, A: np.ndarray, bupper: np.ndarray,
             blower: np.ndarray, sense: np.ndarray) -> tuple[Any, int, Any, float]:
        """``daqp.solve`` on these arrays with the settings, timed: ``(x, exitflag, info,
        solve_time [s])``; an exception is ``(None, 0, the exception, time)``."""
        solve, settings = _daqp().solve, self.settings
        t1 = time.perf_counter()
        try:
            x, _, exitflag, info = solve(H, f, A, bupper, blower, sense, primal_start=None,
                                         **settings)
        except Exception as exc:
            return None, 0, exc, time.perf_counter() - t1
        return x, exitflag, info, time.perf_counter() - t1

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        if qp.least_squares:  # the fallback (no equality rows): qpsolvers' own call
            return super()._solve(qp, warm_start)
        if qp.G is not None:
            return self._solve_rows(qp)
        t0 = time.perf_counter()
        n1 = qp.J.shape[1] + 1
        H, f, A = qp.objective()
        bupper, blower, sense = self._data(qp)
        t1 = time.perf_counter()
        x, exitflag, info, solve_time = self.call(H, f, A, bupper, blower, sense)
        if x is None and isinstance(info, Exception):
            return failure("exception", one_line(info), solve_time_s=solve_time,
                           build_time_s=t1 - t0)
        if exitflag > 0:
            lam = info["lam"]
            return Solution(x, "found", True, solve_time, t1 - t0, None, lam[n1:], lam[:n1],
                            "", {"status": "found"})
        reason = "daqp status: not found"
        limit = self.settings.get(self.library.time_limit_key or "") if self.library else None
        if limit and solve_time >= 0.95 * float(limit):
            reason = f"daqp: time limit of {float(limit):g} s reached (not found)"
        return Solution(None, "not found", False, solve_time, t1 - t0, None, None, None, reason,
                        {"status": "not found"})


    def _solve_rows(self, qp: KinematicQP) -> Solution:
        """(5) with rows G w ≤ h_G: the same call with A = [Υ; G], ``bupper = [ub; b; h_G]``,
        ``blower = [lb; −1e30; −1e30]`` (sense 5 on the m equality rows, 0 on the rows), the
        row multipliers returned as ``z``."""
        t0 = time.perf_counter()
        m, n = qp.J.shape
        n1, r = n + 1, qp.G.shape[0]
        H, f, U = qp.objective()
        A = np.vstack((U, qp.G))
        bupper = np.concatenate((qp.ub, qp.b, np.minimum(qp.h_G, 1e30)))
        blower = np.concatenate((qp.lb, np.full(m + r, -1e30)))
        sense = np.zeros(n1 + m + r, dtype=np.intc)
        sense[n1:n1 + m] = 5  # DAQP's equality flag
        t1 = time.perf_counter()
        try:
            x, _, exitflag, info = _daqp().solve(H, f, A, np.minimum(bupper, 1e30),
                                                 np.maximum(blower, -1e30), sense,
                                                 primal_start=None, **self.settings)
        except Exception as exc:
            return failure("exception", one_line(exc), solve_time_s=time.perf_counter() - t1,
                           build_time_s=t1 - t0)
        solve_time = time.perf_counter() - t1
        if exitflag > 0:
            lam = info["lam"]
            return Solution(x, "found", True, solve_time, t1 - t0, None, lam[n1:n1 + m],
                            lam[:n1], "", {"status": "found"}, z=lam[n1 + m:])
        return Solution(None, "not found", False, solve_time, t1 - t0, None, None, None,
                        "daqp status: not found", {"status": "not found"})


@numba.njit(cache=True)
def _fill_bounds(bupper, blower, upper, lower, k_max, k_min, b):  # pragma: no cover - compiled
    """``bupper[:] = [θ̇⁺; k_max; b]``, ``blower[:n + 1] = [θ̇⁻; k_min]`` in one call (copies:
    the bits of numpy's five slice assignments)."""
    n = upper.shape[0]
    if lower.shape[0] != n or bupper.shape[0] != n + 1 + b.shape[0] or blower.shape[0] < n + 1:
        raise ValueError("bound vectors do not fit the buffers")
    for j in range(n):
        bupper[j] = upper[j]
        blower[j] = lower[j]
    bupper[n], blower[n] = k_max, k_min
    for a in range(b.shape[0]):
        bupper[n + 1 + a] = b[a]


def _daqp():
    """The ``daqp`` module (imported on first use)."""
    import daqp

    return daqp


def _backend_class(backend: str) -> type[QpsolversSolver]:
    if backend == "proxqp":
        return ProxqpCold
    if backend == "daqp":
        return DaqpCold
    return type(f"Qpsolvers_{backend}", (QpsolversSolver,),
                {"backend": backend, "library": LIBRARIES.get(backend),
                 "status_causes": BACKEND_STATUS_CAUSES.get(backend, {})})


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
