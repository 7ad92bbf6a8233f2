"""One interface for discrete QP solvers of formulation (5), and the solver registry.

Every solver — a ``qpsolvers`` backend called cold, a native adapter that keeps its solver
object across control steps, cvxpy, the exact reference — is a :class:`QPSolver` whose
:meth:`QPSolver.solve` takes a :class:`~toknet_bench.problem.formulation.KinematicQP` and returns a
:class:`Solution`. ``solve`` never raises: exceptions, refusals (quadprog's "P is not positive
definite"), iteration or time limits and NaN come back as ``found=False`` with a ``reason``.

The registry maps the CLI names (``osqp``, ``osqp-native``, ``cvxpy:clarabel``, ...) to
factories; :func:`available_solvers` says which are importable and why not;
:func:`register_solver` adds user solvers from the library API.
"""

from __future__ import annotations

import importlib
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numba
import numpy as np

from ..errors import ToknetError
from ..problem.formulation import KinematicQP
from .causes import native_cause

if TYPE_CHECKING:
    from .profiles import Profile
    from .settings import Library


@dataclass
class Solution:
    """What a discrete solver returns for one instance of (5).

    Attributes:
        w: the command ``[θ̇; k]``, (n+1,) [rad/s; -], or ``None`` when the solver gave nothing.
        status: the solver's own status string.
        found: whether the solver claims success.
        solve_time_s: solver-only time [s].
        build_time_s: time to build or update the problem data (matrices, setup/update calls) [s].
        iterations: the solver's iteration count, when it reports one.
        y: equality multipliers (m,), in qpsolvers' sign convention, when the solver gives them.
        z_box: bound multipliers (n+1,), qpsolvers' convention (< 0 at a lower bound, > 0 at an
            upper bound), when the solver gives them.
        reason: ``""`` or why the solve failed (exception text, time limit, NaN, ...).
        info: raw solver information (JSON-friendly scalars where possible).
        cause: ``""`` on a claimed success, else the adapter's claim of why it failed (one of
            :data:`.causes.CLAIMS`, set by :meth:`QPSolver.solve`; :func:`.causes.failure_cause`
            turns the claim ``infeasible`` into ``false_infeasible`` when k* exists).
        z: the multipliers of the QP's rows G w ≤ h_G (r,), qpsolvers' convention (≥ 0),
            when it has rows and the solver gives them.
    """

    w: np.ndarray | None
    status: str
    found: bool
    solve_time_s: float = math.nan
    build_time_s: float = math.nan
    iterations: int | None = None
    y: np.ndarray | None = None
    z_box: np.ndarray | None = None
    reason: str = ""
    info: dict = field(default_factory=dict)
    cause: str = ""
    z: np.ndarray | None = None

    @property
    def k(self) -> float:
        """The speed factor ``k = w[-1]`` [-] (NaN without a solution)."""
        if self.w is None or len(self.w) == 0:
            return math.nan
        return float(self.w[-1])


def failure(status: str, reason: str, **kwargs: Any) -> Solution:
    """A failed :class:`Solution` (``found=False``, no ``w`` unless given)."""
    kwargs.setdefault("w", None)
    return Solution(status=status, found=False, reason=reason or status, **kwargs)


def one_line(exc: BaseException) -> str:
    """``"ExcType: message"`` on one line, for ``Solution.reason``."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class QPSolver(ABC):
    """A discrete solver of formulation (5).

    Subclasses implement :meth:`_solve`; :meth:`solve` wraps it so that nothing escapes and a
    claimed solution with NaN or the wrong shape is turned into a failure.

    A solver names its solver library at class level (:attr:`library`): the library gives
    the native setting names it accepts and maps a profile's tolerance and time limit onto
    them; a subclass whose path accepts other names overrides :meth:`valid_settings`.

    Attributes:
        name: registry name (``osqp``, ``osqp-native``, ...).
        continuous: ``False`` for discrete solvers (the recurrent networks set ``True``).
        library: the solver library whose native settings it takes (``None``: none known).
        settings: native solver settings (names of the solver's own documentation).
    """

    name: str = "solver"
    continuous = False
    library: Library | None = None
    #: The solver's own failure statuses → cause claims (docs/design.md §6); statuses not
    #: listed are classified by keywords (:func:`.causes.cause_from_status`).
    status_causes: ClassVar[dict[str, str]] = {}
    #: Whether :meth:`_solve`'s arrays (``w``, ``y``, ``z_box``) are new 1-D float arrays that
    #: no solver state shares (views into one new array count): :meth:`solve` then checks
    #: them without copying them (docs/design.md §5, "Step budget").
    fresh_answers: ClassVar[bool] = False
    #: The qpsolvers backend that solves this solver's box-keeping fallback ("" = the
    #: solver's own ``backend``; docs/design.md §5).
    fallback_backend: ClassVar[str] = ""

    def __init__(self, settings: dict | None = None) -> None:
        self.settings: dict = dict(settings or {})

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        """Native parameter names this solver accepts (``None``: not checkable)."""
        return None if cls.library is None else cls.library.names()

    @classmethod
    def accepts_setting(cls, key: str) -> bool:
        """Whether this solver accepts native setting ``key`` (no known list: yes)."""
        if cls.library is not None:
            return cls.library.accepts(key)
        valid = cls.valid_settings()
        return valid is None or key in valid

    @classmethod
    def native_settings(cls, tolerance: float | None, time_limit_s: float | None) -> dict:
        """A profile's tolerance [-] and per-solve time limit [s] in native names.

        ``tolerance=None`` keeps the solver's default tolerances, ``time_limit_s=None`` sets
        no limit. Without a :attr:`library`: no settings.
        """
        if cls.library is None:
            return {}
        return cls.library.native_settings(tolerance, time_limit_s)

    def reset(self) -> None:
        """Forget warm-start state and any kept solver object (stateless solvers: nothing)."""
        return None

    @abstractmethod
    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        """Solve one instance; may raise (the caller turns exceptions into failures)."""

    def solve(self, qp: KinematicQP, warm_start: np.ndarray | None = None) -> Solution:
        """Solve one instance of (5); never raises.

        Args:
            qp: the instance.
            warm_start: an initial guess for ``w`` (n+1,), used by solvers that can.
        """
        t0 = time.perf_counter()
        try:
            if qp.least_squares:  # the box-keeping fallback (toknet_bench.loop.limits)
                sol = self._solve_fallback(qp, warm_start)
            else:
                sol = self._solve(qp, warm_start)
        except Exception as exc:  # failures are data
            self._after_failure()
            sol = failure("exception", one_line(exc), solve_time_s=time.perf_counter() - t0,
                          build_time_s=0.0)
        else:
            sol = _sanitize(sol, qp.n + 1, self.fresh_answers)
        sol.cause = "" if sol.found else native_cause(sol.status, sol.reason, self.status_causes)
        return sol

    def _solve_fallback(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        """Solve the box-keeping fallback of an infeasible step
        (:class:`toknet_bench.loop.limits.BoxLeastSquares`: least squares over the box, no
        equality) by this solver's library, through its cold qpsolvers backend
        (:attr:`fallback_backend`) with the settings that backend accepts; may raise."""
        cold = getattr(self, "_fallback_solver", None)
        if cold is None:
            backend = self.fallback_backend or getattr(self, "backend", "")
            if not backend:
                return failure("refused", f"{self.name}: no solver for the box-keeping fallback")
            entry = solver_entry(backend)  # the cold qpsolvers backend of that name
            accepts = entry.cls.accepts_setting if entry.cls is not None else (lambda k: True)
            cold = entry.factory({k: v for k, v in self.settings.items() if accepts(k)})
            self._fallback_solver = cold
        return cold._solve(qp, warm_start)

    def _after_failure(self) -> None:
        """Hook after an exception: by default drop the kept solver state."""
        try:
            self.reset()
        except Exception:  # pragma: no cover - reset must not raise either
            pass

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


def _as_vector(value: Any) -> np.ndarray:
    """A fresh 1-D float copy of ``value``."""
    arr = np.array(value, dtype=float)
    return arr if arr.ndim == 1 else arr.reshape(-1)


#: numpy's float64 dtype (arrays numpy creates share it: an identity test first).
_F64 = np.dtype(np.float64)


def _as_fresh_vector(value: np.ndarray) -> np.ndarray:
    """``value`` itself when it is a 1-D float64 array, else :func:`_as_vector`'s copy."""
    if type(value) is np.ndarray and value.ndim == 1:
        dtype = value.dtype
        if dtype is _F64 or dtype == _F64:
            return value
    return _as_vector(value)


@numba.njit(cache=True)
def _all_finite(w: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether every entry of the 1-D float array ``w`` is finite (``np.isfinite(w).all()``
    without numpy's two small-array calls)."""
    for x in w:
        if not math.isfinite(x):
            return False
    return True


def _sanitize(sol: Solution, size: int, fresh: bool = False) -> Solution:
    """Normalize arrays (fresh 1-D float copies; an empty ``y``/``z_box`` becomes None) and
    turn a claimed-but-invalid answer into a failure. ``fresh``: the arrays are already new
    1-D float arrays (:attr:`QPSolver.fresh_answers`) and are kept as they are."""
    w = sol.w
    as_vector = _as_fresh_vector if fresh else _as_vector
    if w is not None:
        w = sol.w = as_vector(w)
    if sol.y is not None:
        y = as_vector(sol.y)
        sol.y = y if y.size else None
    if sol.z_box is not None:
        z = as_vector(sol.z_box)
        sol.z_box = z if z.size else None
    if sol.found:
        if w is None:
            sol.found, sol.reason = False, "solver claimed success but returned no solution"
        elif w.shape != (size,):
            sol.found, sol.reason = False, f"solution has shape {w.shape}, expected ({size},)"
        elif not _all_finite(w):
            sol.found, sol.reason = False, "NaN or inf in the solution"
    elif not sol.reason:
        sol.reason = f"solver status: {sol.status}"
    return sol


# --------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class SolverEntry:
    """A registered solver: how to build it and how to tell whether it can run here.

    Attributes:
        factory: ``factory(settings) -> QPSolver``.
        modules: Python modules it needs (for :func:`available_solvers`).
        cls: the solver class when known (gives :meth:`QPSolver.valid_settings`).
        twin: the registry name whose profile settings it inherits when it has none.
    """

    factory: Callable[..., QPSolver]
    modules: tuple[str, ...] = ()
    cls: type[QPSolver] | None = None
    twin: str | None = None


_REGISTRY: dict[str, SolverEntry] = {}
#: Name prefix → ``entry(name) -> SolverEntry | None`` for families of names built on demand
#: (``cvxpy:<any backend>``).
_PREFIXES: dict[str, Callable[[str], SolverEntry | None]] = {}
_BUILTINS_LOADED = False
_BUILTIN_MODULES = (
    "qpsolvers_backend", "osqp_native", "proxqp_native", "clarabel_native", "cvxpy_backend",
    "exact",
)


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if _BUILTINS_LOADED:
        return
    _BUILTINS_LOADED = True
    for mod in _BUILTIN_MODULES:
        importlib.import_module(f"{__package__}.{mod}")


def register_solver(name: str, factory: Callable[..., QPSolver], *,
                    modules: tuple[str, ...] = (), cls: type[QPSolver] | None = None,
                    twin: str | None = None) -> None:
    """Register a solver under ``name`` (overwrites an existing entry of that name).

    Args:
        name: the registry/CLI name.
        factory: ``factory(settings: dict | None) -> QPSolver``; a :class:`QPSolver` subclass
            works as is.
        modules: modules needed at run time (reported by :func:`available_solvers`).
        cls: the solver class, if ``factory`` is not one (for settings validation).
        twin: a registry name whose profile section is used when the profile has none for
            ``name`` (native adapters inherit from their qpsolvers twin).
    """
    if not isinstance(name, str) or not name or any(c.isspace() for c in name):
        raise ToknetError(f"solver name must be a non-empty string without spaces, got {name!r}")
    if not callable(factory):
        raise ToknetError(f"solver factory for {name!r} is not callable")
    if cls is None and isinstance(factory, type) and issubclass(factory, QPSolver):
        cls = factory
    _REGISTRY[name] = SolverEntry(factory, tuple(modules), cls, twin)


def register_prefix(prefix: str, make_entry: Callable[[str], SolverEntry | None]) -> None:
    """Resolve unregistered names starting with ``prefix`` by ``make_entry(name)``."""
    _PREFIXES[prefix] = make_entry


def solver_entry(name: str) -> SolverEntry:
    """The registry entry of ``name``; unknown → :class:`ToknetError` listing known names."""
    _load_builtins()
    entry = _REGISTRY.get(name)
    for prefix, make_entry in _PREFIXES.items():
        if entry is None and name.startswith(prefix):
            entry = make_entry(name)
    if entry is None:
        raise ToknetError(f"unknown solver {name!r}; known solvers: {', '.join(solver_names())}")
    return entry


def solver_names() -> list[str]:
    """Every registered solver name, in registration order."""
    _load_builtins()
    return list(_REGISTRY)


def _importable(modules: tuple[str, ...]) -> tuple[bool, str]:
    for mod in modules:
        try:
            importlib.import_module(mod)
        except Exception as exc:  # ImportError, or a broken binary
            return False, f"cannot import {mod}: {one_line(exc)}"
    return True, ""


def available_solvers() -> dict[str, tuple[bool, str]]:
    """Every registered solver → (importable, reason if not)."""
    return {name: _importable(solver_entry(name).modules) for name in solver_names()}


def twin_chain(name: str) -> list[str]:
    """``name``, its twin, its twin's twin, ... (``cvxpy:scs`` → ``[cvxpy:scs, scs]``)."""
    chain: list[str] = []
    current: str | None = name
    while current is not None and current not in chain:
        chain.append(current)
        try:
            current = solver_entry(current).twin
        except ToknetError:
            break
    return chain


def profile_settings(name: str, profile: Profile) -> dict:
    """The native settings solver ``name`` gets from ``profile``.

    Its adapter's mapping of the profile's tolerance (unless ``map_tolerance`` is false) and
    time limit (:meth:`QPSolver.native_settings`), overlaid by the profile's explicit
    sections: its twin's (``osqp-native`` → ``osqp``, ``cvxpy:scs`` → ``scs``, ``cvxpy`` →
    ``clarabel``), then its own.
    """
    entry = solver_entry(name)
    tol = profile.tolerance if profile.map_tolerance else None
    settings = {} if entry.cls is None else entry.cls.native_settings(tol, profile.time_limit_s)
    for solver in reversed(twin_chain(name)):
        settings.update(profile.section(solver))
    return settings


def run_settings(name: str, profile: Profile) -> dict:
    """What a run of controller ``name`` takes from ``profile`` (what its ``run_id`` hashes):
    ``tolerance``, the verification threshold [-], and ``native``, the native settings its
    adapter is given (:func:`profile_settings`; ``{}`` for the networks and user controllers,
    which take none)."""
    try:
        native = profile_settings(name, profile)
    except ToknetError:  # not a registered QP solver: a network or a user controller
        native = {}
    return {"tolerance": profile.tolerance, "native": native}


def validate_profile(profile: Profile, solvers: list[str] | None = None) -> None:
    """Check ``profile``'s tolerance and every solver and parameter name of its sections.

    Parameter names are checked against what the installed solver accepts (its settings
    object or signature, see :mod:`.settings`); a solver whose package is missing is checked
    by name only.

    Args:
        profile: the profile.
        solvers: check only these sections (default: all).

    Raises:
        ToknetError: one line naming the profile, the solver and the parameter, and listing
            the valid names.
    """
    from .profiles import check_tolerance

    check_tolerance(profile)
    for solver, settings in profile.solvers.items():
        if solvers is not None and solver not in solvers:
            continue
        try:
            entry = solver_entry(solver)
        except ToknetError:
            raise ToknetError(
                f"profile {profile.name!r}: unknown solver {solver!r}; "
                f"known solvers: {', '.join(solver_names())}"
            ) from None
        if not isinstance(settings, dict):
            raise ToknetError(f"profile {profile.name!r}: [solvers.{solver}] must be a table")
        if not settings or entry.cls is None or not _importable(entry.modules)[0]:
            continue
        for key in settings:
            if not entry.cls.accepts_setting(key):
                valid = entry.cls.valid_settings() or frozenset()
                raise ToknetError(
                    f"profile {profile.name!r}: solver {solver!r} has no parameter {key!r} "
                    f"(valid: {', '.join(sorted(valid))})"
                )


def make_solver(name: str, profile: Profile | str = "default") -> QPSolver:
    """Build solver ``name`` with its settings from ``profile`` (a name, path or Profile).

    Raises:
        ToknetError: unknown solver (the message lists the known ones), a solver whose package
            is missing, or a bad profile (its sections for ``name`` and its twins are checked).
    """
    from .profiles import load_profile

    entry = solver_entry(name)
    ok, why = _importable(entry.modules)
    if not ok:
        raise ToknetError(f"solver {name!r} is not available: {why}")
    prof = load_profile(profile)
    validate_profile(prof, twin_chain(name))
    solver = entry.factory(profile_settings(name, prof))
    if not getattr(solver, "name", None) or solver.name == QPSolver.name:
        solver.name = name
    return solver
