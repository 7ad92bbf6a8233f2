"""Each solver library's native settings: the names it accepts, and a profile's mapping.

A :class:`Library` knows, for one solver library (OSQP, ProxQP, Clarabel, DAQP, HiGHS, PIQP,
SCS, quadprog):

- the setting names the *installed* library accepts, read from its own settings object or
  function signature (never a hand-kept list), so that a profile may use any of them;
- how a profile's one tolerance and per-solve time limit map onto its native names
  (docs/design.md §7);
- its search space for ``toknet-bench tune`` (:class:`Param`): the tolerances,
  infeasibility detection, regularization/penalty parameters, step sizes, scaling,
  polishing and iteration caps its documentation names (a test checks that the installed
  library accepts every entry), and its native defaults where the library can tell them.

The adapters (cold qpsolvers backends, native adapters, cvxpy backends) declare their library
at class level; a library's module is imported only when its names are asked for.
"""

from __future__ import annotations

import functools
import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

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
class Param:
    """One tunable native setting of a solver library (``toknet-bench tune``).

    Attributes:
        name: the library's own setting name.
        kind: ``float``, ``int``, ``bool`` or ``choice``.
        low, high: the range (``float``, ``int``), in the setting's unit.
        log: sample on a log scale.
        choices: the values of a ``choice`` setting.
    """

    name: str
    kind: str = "float"
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple = ()

    def suggest(self, trial: Any) -> object:
        """A value for this setting from an Optuna ``trial`` (its ``suggest_*`` methods)."""
        if self.kind == "float":
            return trial.suggest_float(self.name, self.low, self.high, log=self.log)
        if self.kind == "int":
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        if self.kind == "bool":
            return trial.suggest_categorical(self.name, (False, True))
        return trial.suggest_categorical(self.name, self.choices)


def _f(name: str, low: float, high: float, log: bool = True) -> Param:
    return Param(name, "float", low, high, log)


def _i(name: str, low: int, high: int, log: bool = False) -> Param:
    return Param(name, "int", low, high, log)


def _b(name: str) -> Param:
    return Param(name, "bool")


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
        search_space: the settings ``toknet-bench tune`` searches (empty: nothing to tune).
        read_defaults: returns the installed library's own default values (``None``: it
            cannot tell them).
        required: (name, value) pairs: native settings (5) needs from this library under
            every profile (a profile's section overrides them; docs/design.md §7).
    """

    name: str
    read_names: Callable[[], frozenset[str]]
    tolerance: Callable[[float], dict] = lambda tol: {}
    time_limit_key: str | None = None
    probe: Callable[[str], bool] | None = None
    search_space: tuple[Param, ...] = ()
    read_defaults: Callable[[], dict] | None = None
    required: tuple[tuple[str, object], ...] = ()

    def defaults(self) -> dict:
        """The installed library's default values of its settings (``{}``: unknown)."""
        return {} if self.read_defaults is None else dict(_defaults(self))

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
        out = dict(self.required)
        if tolerance is not None:
            out.update(self.tolerance(float(tolerance)))
        if time_limit_s is not None and self.time_limit_key is not None:
            out[self.time_limit_key] = float(time_limit_s)
        return out


@functools.cache
def _names(lib: Library) -> frozenset[str]:
    return lib.read_names()


@functools.cache
def _defaults(lib: Library) -> dict:
    return lib.read_defaults()  # type: ignore[misc]


def values(obj: object) -> dict:
    """The public data attributes of a settings object with their values."""
    return {a: getattr(obj, a) for a in attributes(obj)}


# --------------------------------------------------------------------------- names


def _osqp() -> frozenset[str]:
    import osqp

    return attributes(osqp.OSQP().ext.OSQPSettings())


def _osqp_defaults() -> dict:
    import osqp

    ext = osqp.OSQP().ext
    settings = ext.OSQPSettings()
    ext.osqp_set_default_settings(settings)
    return values(settings)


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


def _proxqp_defaults() -> dict:
    from proxsuite import proxqp

    return values(proxqp.Settings())


def _clarabel() -> frozenset[str]:
    import clarabel

    return attributes(clarabel.DefaultSettings()) - {"default"}


def _clarabel_defaults() -> dict:
    import clarabel

    return values(clarabel.DefaultSettings())


def _daqp() -> frozenset[str]:
    import daqp

    return parameters(daqp.solve, {"H", "f", "A", "bupper", "blower", "sense", "primal_start",
                                   "dual_start", "break_points", "is_avi"})


def _highs() -> frozenset[str]:
    import highspy

    return attributes(highspy.HighsOptions())


def _daqp_defaults() -> dict:
    import daqp

    return {k: p.default for k, p in inspect.signature(daqp.solve).parameters.items()
            if k in _daqp()}


def _piqp() -> frozenset[str]:
    import piqp

    return attributes(piqp.DenseSolver().settings)


def _piqp_defaults() -> dict:
    import piqp

    return values(piqp.DenseSolver().settings)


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

# Search spaces: names from each solver's documentation (OSQP's "Solver settings", ProxQP's
# "ProxQP settings", Clarabel's "Settings", PIQP's "Settings", SCS's "Settings", HiGHS's
# "Options", DAQP's "Settings"); ranges span the defaults by decades.
_TOL = (1e-11, 1e-3)    # termination tolerances [-]
_INF = (1e-12, 1e-2)    # infeasibility-detection tolerances [-]

OSQP = Library("osqp", _osqp, lambda t: {"eps_abs": t, "eps_rel": 0.0}, "time_limit",
               search_space=(
                   _f("eps_abs", *_TOL), _f("eps_rel", *_TOL),
                   _f("eps_prim_inf", *_INF), _f("eps_dual_inf", *_INF),
                   _f("rho", 1e-4, 10.0), _f("sigma", 1e-9, 1e-3), _b("adaptive_rho"),
                   _f("alpha", 1.0, 1.9, log=False), _i("scaling", 0, 25), _b("polishing"),
                   _i("max_iter", 1000, 100_000, log=True)),
               read_defaults=_osqp_defaults)
PROXQP = Library("proxqp", _proxqp, lambda t: {
    "eps_abs": t, "eps_rel": 0.0, "check_duality_gap": True, "eps_duality_gap_abs": t,
    "eps_duality_gap_rel": 0.0},
    search_space=(
        _f("eps_abs", *_TOL), _f("eps_primal_inf", *_INF), _f("eps_dual_inf", *_INF),
        _f("default_rho", 1e-9, 1e-3), _f("default_mu_eq", 1e-5, 1e-1),
        _f("default_mu_in", 1e-3, 1.0), _i("preconditioner_max_iter", 1, 30),
        _i("max_iter", 1000, 100_000, log=True)),
    read_defaults=_proxqp_defaults)
CLARABEL = Library("clarabel", _clarabel,
                   lambda t: {"tol_feas": t, "tol_gap_abs": t, "tol_gap_rel": t}, "time_limit",
                   search_space=(
                       _f("tol_feas", *_TOL), _f("tol_gap_abs", *_TOL), _f("tol_gap_rel", *_TOL),
                       _f("tol_infeas_abs", *_INF), _f("tol_infeas_rel", *_INF),
                       _f("static_regularization_constant", 1e-10, 1e-6),
                       _b("equilibrate_enable"), _i("equilibrate_max_iter", 0, 50),
                       _i("max_iter", 50, 1000, log=True)),
                   read_defaults=_clarabel_defaults)
DAQP = Library("daqp", _daqp, lambda t: {"primal_tol": t}, "time_limit",
               search_space=(
                   _f("primal_tol", *_TOL), _f("dual_tol", 1e-14, 1e-8),
                   _f("zero_tol", 1e-14, 1e-9), _f("pivot_tol", 1e-10, 1e-6),
                   _i("cycle_tol", 1, 50), _i("iter_limit", 1000, 100_000, log=True)),
               read_defaults=_daqp_defaults,
               # (5)'s Hessian ΥᵀΥ is singular (rank m < n + 1 at ρ = 0): DAQP's proximal
               # point iterations with an explicit weight. Its automatic choice (eps_prox < 0,
               # the default) misjudges it for pose tasks at n ≥ 14 and exits -5 (nonconvex)
               # on 49 of 50 random chain-14 pose QPs; eps_prox = 1e-6 solves all of them to
               # HiGHS's k* (docs/design.md §7).
               required=(("eps_prox", 1e-6),))
HIGHS = Library("highs", _highs, lambda t: {
    "primal_feasibility_tolerance": t, "dual_feasibility_tolerance": t}, "time_limit",
    search_space=(
        _f("primal_feasibility_tolerance", *_TOL), _f("dual_feasibility_tolerance", *_TOL),
        _f("optimality_tolerance", *_TOL), Param("presolve", "choice", choices=("on", "off")),
        _i("simplex_scale_strategy", 0, 5), _f("qp_regularization_value", 1e-10, 1e-5)))
PIQP = Library("piqp", _piqp, lambda t: {
    "eps_abs": t, "eps_rel": 0.0, "eps_duality_gap_abs": t, "eps_duality_gap_rel": 0.0},
    search_space=(
        _f("eps_abs", *_TOL), _f("eps_rel", *_TOL), _f("eps_duality_gap_abs", *_TOL),
        _f("eps_primal_inf", *_INF), _f("eps_dual_inf", *_INF),
        _f("rho_init", 1e-9, 1e-3), _f("delta_init", 1e-7, 1e-1),
        _i("preconditioner_iter", 0, 30), _i("max_iter", 50, 1000, log=True)),
    read_defaults=_piqp_defaults)
SCS = Library("scs", _scs, lambda t: {"eps_abs": t, "eps_rel": 0.0}, "time_limit_secs",
              scs_accepts,
              search_space=(
                  _f("eps_abs", *_TOL), _f("eps_rel", *_TOL), _f("eps_infeas", *_INF),
                  _f("scale", 1e-3, 1e2), _b("adaptive_scale"), _f("rho_x", 1e-8, 1e-3),
                  _f("alpha", 1.0, 1.99, log=False), _b("normalize"),
                  _i("acceleration_lookback", 0, 20), _i("max_iters", 1000, 1_000_000, log=True)))
QUADPROG = Library("quadprog", _quadprog)  # no tolerance, no time limit, nothing to tune

#: Libraries by qpsolvers backend name.
LIBRARIES = {lib.name: lib for lib in (OSQP, PROXQP, CLARABEL, DAQP, HIGHS, PIQP, SCS, QUADPROG)}

