"""Every installed ``qpsolvers`` backend, called cold through ``qpsolvers.solve_problem``.

Registered under its qpsolvers name (``osqp``, ``clarabel``, ``proxqp``, ``daqp``, ``highs``,
``piqp``, ``scs``, ``quadprog``, and any other installed backend). Each call builds the
``qpsolvers.Problem`` of (5) from fresh, writable copies (DAQP refuses read-only arrays) and
solves it from scratch: these are the cold twins of the native adapters. ``warm_start`` is
ignored on purpose.
"""

from __future__ import annotations

import functools
import inspect
import re
import time
import warnings
from typing import Any

import numpy as np

from ..formulation import KinematicQP
from .base import QPSolver, Solution, failure, one_line, register_solver

#: The backends the issue names; others found in ``qpsolvers.available_solvers`` are added.
KNOWN_BACKENDS = ("osqp", "clarabel", "proxqp", "daqp", "highs", "piqp", "scs", "quadprog")
_BACKEND_MODULE = {"proxqp": "proxsuite", "highs": "highspy"}
#: Each backend's native per-solve time-limit parameter [s], where it has one.
TIME_LIMIT_KEY = {"osqp": "time_limit", "clarabel": "time_limit", "daqp": "time_limit",
                  "highs": "time_limit", "scs": "time_limit_secs"}

#: SCS settings (https://www.cvxgrp.org/scs/api/settings.html) plus the Python-level switches.
SCS_SETTINGS = frozenset({
    "normalize", "scale", "adaptive_scale", "rho_x", "max_iters", "eps_abs", "eps_rel",
    "eps_infeas", "alpha", "time_limit_secs", "verbose", "warm_start", "acceleration_lookback",
    "acceleration_interval", "write_data_filename", "log_csv_filename", "use_indirect", "mkl",
    "gpu",
})


def _attributes(obj: object) -> frozenset[str]:
    return frozenset(
        a for a in dir(obj) if not a.startswith("_") and not callable(getattr(obj, a, None))
    )


@functools.cache
def native_settings(backend: str) -> frozenset[str] | None:
    """Parameter names ``backend`` accepts through qpsolvers (``None``: not checkable).

    Read from the installed solver itself (its settings object or function signature) so the
    list matches the installed version; SCS's documented list is hard-coded.
    """
    if backend == "osqp":
        import osqp

        return _attributes(osqp.OSQP().ext.OSQPSettings())
    if backend == "clarabel":
        import clarabel

        return _attributes(clarabel.DefaultSettings()) - {"default"}
    if backend == "proxqp":
        from proxsuite import proxqp

        first = (proxqp.dense.solve.__doc__ or "").splitlines()[0]
        names = set(re.findall(r"(\w+): ", first))
        return frozenset(names - {"H", "g", "A", "b", "C", "l", "u", "l_box", "u_box", "x", "y",
                                  "z"})
    if backend == "daqp":
        import daqp

        params = set(inspect.signature(daqp.solve).parameters)
        return frozenset(params - {"H", "f", "A", "bupper", "blower", "sense", "primal_start",
                                   "dual_start", "break_points", "is_avi"})
    if backend == "highs":
        import highspy

        return _attributes(highspy.HighsOptions())
    if backend == "piqp":
        import piqp

        return _attributes(piqp.DenseSolver().settings)
    if backend == "scs":
        return SCS_SETTINGS
    if backend == "quadprog":
        return frozenset({"factorized"})
    return None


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

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        return native_settings(cls.backend)

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        import qpsolvers

        t0 = time.perf_counter()
        problem = writable_problem(qp)
        t_problem = time.perf_counter() - t0
        t1 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = qpsolvers.solve_problem(problem, solver=self.backend, **self.settings)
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
        limit = self.settings.get(TIME_LIMIT_KEY.get(self.backend, ""), None)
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


def _backend_class(backend: str) -> type[QpsolversSolver]:
    return type(f"Qpsolvers_{backend}", (QpsolversSolver,), {"backend": backend})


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
