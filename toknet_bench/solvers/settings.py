"""Each solver library's native settings: the names it accepts, and a profile's mapping.

A :class:`Library` knows, for one solver library (OSQP, ProxQP, Clarabel, DAQP, HiGHS, PIQP,
SCS, quadprog):

- the setting names the *installed* library accepts, read from its own settings object or
  function signature (never a hand-kept list), so that a profile may use any of them;
- how a profile's one tolerance and per-solve time limit map onto its native names
  (docs/design.md §7).

The adapters (cold qpsolvers backends, native adapters, cvxpy backends) declare their library
at class level; a library's module is imported only when its names are asked for.
"""

from __future__ import annotations

import functools
import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def attributes(obj: object) -> frozenset[str]:
    """Public data attributes of a settings object (its setting names)."""
    return frozenset(
        a for a in dir(obj) if not a.startswith("_") and not callable(getattr(obj, a, None))
    )


def parameters(fn: Callable, data: set[str]) -> frozenset[str]:
    """Keyword parameters of ``fn`` (from its signature) other than the problem ``data``."""
    return frozenset(set(inspect.signature(fn).parameters) - data)


@dataclass(frozen=True)
class Library:
    """One solver library's native settings.

    Attributes:
        name: the library's qpsolvers name (``osqp``, ``proxqp``, ...).
        read_names: returns the setting names the installed library accepts.
        tolerance: the native settings for a tolerance T [-] (absolute tolerances = T,
            relative ones = 0 where that is safe).
        time_limit_key: the native per-solve time-limit name [s], ``None`` without one.
        probe: asks the installed library whether it accepts a name beyond ``read_names``
            (for a library whose names cannot all be read).
    """

    name: str
    read_names: Callable[[], frozenset[str]]
    tolerance: Callable[[float], dict] = lambda tol: {}
    time_limit_key: str | None = None
    probe: Callable[[str], bool] | None = None

    def names(self) -> frozenset[str]:
        """Setting names the installed library accepts (read once)."""
        return _names(self)

    def accepts(self, key: str) -> bool:
        """Whether the installed library accepts setting ``key``."""
        return key in self.names() or (self.probe is not None and self.probe(key))

    def native_settings(self, tolerance: float | None, time_limit_s: float | None) -> dict:
        """A profile's tolerance [-] and time limit [s] in this library's native names.

        ``tolerance=None`` keeps the library's own default tolerances; ``time_limit_s=None``
        sets no limit.
        """
        out = {} if tolerance is None else self.tolerance(float(tolerance))
        if time_limit_s is not None and self.time_limit_key is not None:
            out[self.time_limit_key] = float(time_limit_s)
        return out


@functools.cache
def _names(lib: Library) -> frozenset[str]:
    return lib.read_names()


# --------------------------------------------------------------------------- names


def _osqp() -> frozenset[str]:
    import osqp

    return attributes(osqp.OSQP().ext.OSQPSettings())


def _proxqp() -> frozenset[str]:
    from proxsuite import proxqp

    return attributes(proxqp.Settings())


def proxqp_solve_keywords() -> frozenset[str]:
    """Keywords of ``proxsuite.proxqp.dense.solve`` (what qpsolvers forwards), not data.

    proxsuite's bindings have no Python signature: the names are read from the first line
    of its docstring (``solve(H: ..., g: ..., ...)``).
    """
    from proxsuite import proxqp

    first = (proxqp.dense.solve.__doc__ or "").splitlines()[0]
    return frozenset(set(re.findall(r"(\w+): ", first)) - {
        "H", "g", "A", "b", "C", "l", "u", "l_box", "u_box", "x", "y", "z"})


def _clarabel() -> frozenset[str]:
    import clarabel

    return attributes(clarabel.DefaultSettings()) - {"default"}


def _daqp() -> frozenset[str]:
    import daqp

    return parameters(daqp.solve, {"H", "f", "A", "bupper", "blower", "sense", "primal_start",
                                   "dual_start", "break_points", "is_avi"})


def _highs() -> frozenset[str]:
    import highspy

    return attributes(highspy.HighsOptions())


def _piqp() -> frozenset[str]:
    import piqp

    return attributes(piqp.DenseSolver().settings)


#: SCS's documented settings (https://www.cvxgrp.org/scs/api/settings.html). SCS's Python
#: interface has no settings object: each name is kept only if the installed SCS accepts it
#: as a keyword (:func:`scs_accepts`), and any other name SCS accepts is valid too.
SCS_DOCUMENTED = (
    "normalize", "scale", "adaptive_scale", "rho_x", "max_iters", "eps_abs", "eps_rel",
    "eps_infeas", "alpha", "time_limit_secs", "verbose", "warm_start", "acceleration_lookback",
    "acceleration_interval", "write_data_filename", "log_csv_filename", "linear_solver",
)


@functools.cache
def scs_accepts(key: str) -> bool:
    """Whether the installed SCS accepts ``key`` as a setting (asked of SCS itself).

    A one-variable problem is set up with ``key = None``: SCS's argument parser rejects an
    unknown keyword (or a removed one) with a ``TypeError`` naming it, before any work; a known
    name fails on its value's type instead, or sets up.
    """
    import scipy.sparse as sp
    import scs

    data = {"A": sp.csc_matrix(np.ones((1, 1))), "b": np.ones(1), "c": np.ones(1)}
    try:
        scs.SCS(data, {"l": 1}, **{"verbose": False, key: None})
    except TypeError as exc:
        text = str(exc)
        return not ("invalid keyword" in text or "removed" in text)
    except Exception:  # noqa: BLE001 - a known key with a bad value
        return True
    return True


def _scs() -> frozenset[str]:
    return frozenset(k for k in SCS_DOCUMENTED if scs_accepts(k))


def _quadprog() -> frozenset[str]:
    import quadprog

    return parameters(quadprog.solve_qp, {"G", "a", "C", "b", "meq"})


# --------------------------------------------------------------------------- the mapping
# Absolute tolerances are set to T and relative ones to 0 (as in qpbenchmark's
# high_accuracy), except Clarabel's relative gap (0 would never terminate).

OSQP = Library("osqp", _osqp, lambda t: {"eps_abs": t, "eps_rel": 0.0}, "time_limit")
PROXQP = Library("proxqp", _proxqp, lambda t: {
    "eps_abs": t, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": t,
    "eps_duality_gap_rel": 0.0})
CLARABEL = Library("clarabel", _clarabel,
                   lambda t: {"tol_feas": t, "tol_gap_abs": t, "tol_gap_rel": t}, "time_limit")
DAQP = Library("daqp", _daqp, lambda t: {"primal_tol": t}, "time_limit")
HIGHS = Library("highs", _highs, lambda t: {
    "primal_feasibility_tolerance": t, "dual_feasibility_tolerance": t}, "time_limit")
PIQP = Library("piqp", _piqp, lambda t: {
    "eps_abs": t, "eps_rel": 0.0, "eps_duality_gap_abs": t, "eps_duality_gap_rel": 0.0})
SCS = Library("scs", _scs, lambda t: {"eps_abs": t, "eps_rel": 0.0}, "time_limit_secs",
              scs_accepts)
QUADPROG = Library("quadprog", _quadprog)  # no tolerance, no time limit

#: Libraries by qpsolvers backend name.
LIBRARIES = {lib.name: lib for lib in (OSQP, PROXQP, CLARABEL, DAQP, HIGHS, PIQP, SCS, QUADPROG)}

