"""Solver settings profiles: plain data, one tolerance and one time limit for every solver.

A profile is a TOML file (bundled ones live in the repository's ``solvers/`` folder, shipped
as the package ``toknet_bench.bundled_profiles``)::

    name = "high-accuracy"
    tolerance = 1e-9          # verification's success threshold, mapped onto every solver
    time_limit_s = 1.0        # per-solve limit [s], mapped where the solver has one
    map_tolerance = true      # false: solvers keep their own default tolerances

    [solvers.osqp]            # native names, from the solver's own docs: anything the
    polishing = true          # solver accepts, on top of the mapping

Each solver adapter maps ``tolerance`` and ``time_limit_s`` onto its own native names, then
the profile's section for the solver's twin (``osqp-native`` → ``osqp``, ``cvxpy:scs`` →
``scs``, ``cvxpy`` → ``clarabel``) and its own are laid over them
(:func:`toknet_bench.solvers.base.profile_settings`, docs/design.md §7). This module reads the
structure only: solver and parameter names are checked by
:func:`toknet_bench.solvers.validate_profile`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..bundled import profiles_dir
from ..errors import ToknetError

BUNDLED_PROFILES = ("default", "high-accuracy", "low-accuracy")
_TOP_KEYS = {"name", "description", "tolerance", "time_limit_s", "map_tolerance", "solvers"}


def _bundled_dir() -> Path | None:
    """Folder of the bundled profiles (see :mod:`toknet_bench.bundled`)."""
    path = profiles_dir()
    return path if path.is_dir() else None


def profile_names() -> list[str]:
    """Names of the bundled profiles."""
    d = _bundled_dir()
    if d is None:
        return []
    return sorted(p.stem for p in d.glob("*.toml"))


@dataclass(frozen=True)
class Profile:
    """A solver settings profile.

    Attributes:
        name: profile name.
        tolerance: the one tolerance [-] (absolute on residuals, relative on ``k``) used by
            :func:`~toknet_bench.solvers.verify.verify` for ``success``, and mapped onto every
            solver's native tolerances when ``map_tolerance`` is true.
        solvers: solver name → explicit native settings, laid over the mapping.
        description: free text.
        time_limit_s: per-solve time limit [s], mapped onto every solver that has one
            (``None``: no limit).
        source: the file it was read from, if any.
        map_tolerance: ``False`` keeps every solver's own default tolerances.
    """

    name: str
    tolerance: float
    solvers: dict[str, dict] = field(default_factory=dict)
    description: str = ""
    time_limit_s: float | None = None
    source: str | None = None
    map_tolerance: bool = True

    def section(self, solver: str) -> dict:
        """A copy of the profile's explicit section for ``solver`` (``{}`` without one)."""
        return dict(self.solvers.get(solver, {}))

    def with_overrides(self, solver: str, **settings: object) -> Profile:
        """A copy with ``settings`` merged into ``solver``'s explicit section (not validated:
        see :func:`toknet_bench.solvers.validate_profile`)."""
        solvers = {k: dict(v) for k, v in self.solvers.items()}
        solvers[solver] = {**self.section(solver), **settings}
        return replace(self, solvers=solvers)


def check_tolerance(profile: Profile) -> None:
    """Raise :class:`ToknetError` unless the tolerance is a finite number > 0 [-]."""
    tol = profile.tolerance
    if not (isinstance(tol, float) and math.isfinite(tol) and tol > 0):
        raise ToknetError(f"profile {profile.name!r}: tolerance must be a number > 0, got {tol!r}")


def _from_dict(data: dict, name: str, source: str | None) -> Profile:
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise ToknetError(
            f"profile {name!r}: unknown top-level key(s) {', '.join(sorted(unknown))}; "
            f"allowed: {', '.join(sorted(_TOP_KEYS))}"
        )
    if "tolerance" not in data:
        raise ToknetError(f"profile {name!r}: missing 'tolerance'")
    tol = data["tolerance"]
    if isinstance(tol, bool) or not isinstance(tol, int | float):
        raise ToknetError(f"profile {name!r}: tolerance must be a number, got {tol!r}")
    solvers = data.get("solvers", {})
    if not isinstance(solvers, dict):
        raise ToknetError(f"profile {name!r}: 'solvers' must be a table of solver tables")
    for key, value in solvers.items():
        if not isinstance(value, dict):
            raise ToknetError(f"profile {name!r}: [solvers.{key}] must be a table")
    tl = data.get("time_limit_s")
    if tl is not None and (isinstance(tl, bool) or not isinstance(tl, int | float)
                           or not tl > 0):
        raise ToknetError(f"profile {name!r}: time_limit_s must be a number > 0, got {tl!r}")
    mapped = data.get("map_tolerance", True)
    if not isinstance(mapped, bool):
        raise ToknetError(f"profile {name!r}: map_tolerance must be true or false")
    prof = Profile(
        name=str(data.get("name", name)), tolerance=float(tol),
        solvers={str(k): dict(v) for k, v in solvers.items()},
        description=str(data.get("description", "")),
        time_limit_s=None if tl is None else float(tl), source=source, map_tolerance=mapped,
    )
    check_tolerance(prof)
    return prof


def parse_profile(text: str, name: str = "<string>") -> Profile:
    """A profile from TOML text (its structure checked; solver names: see
    :func:`toknet_bench.solvers.validate_profile`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ToknetError(f"profile {name!r}: invalid TOML: {exc}") from None
    return _from_dict(data, name, None)


def load_profile(name_or_path: str | Path | Profile = "default") -> Profile:
    """A bundled profile by name (``default``, ``high-accuracy``, ``low-accuracy``) or a TOML
    file path; a :class:`Profile` is returned as is.

    Raises:
        ToknetError: unknown profile name, unreadable file, invalid TOML, a malformed
            structure (solver and parameter names are checked by
            :func:`toknet_bench.solvers.validate_profile`).
    """
    if isinstance(name_or_path, Profile):
        return name_or_path
    text_name = str(name_or_path)
    path = Path(text_name)
    if path.suffix != ".toml" or not path.exists():
        d = _bundled_dir()
        candidate = d / f"{text_name}.toml" if d is not None else None
        if candidate is not None and candidate.is_file():
            path = candidate
        elif path.suffix == ".toml":
            raise ToknetError(f"profile file not found: {text_name}")
        else:
            raise ToknetError(
                f"unknown profile {text_name!r}; bundled profiles: {', '.join(profile_names())}"
                " (or give a path to a .toml file)"
            )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ToknetError(f"cannot read profile {str(path)!r}: {exc.strerror}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ToknetError(f"profile {str(path)!r}: invalid TOML: {exc}") from None
    return _from_dict(data, path.stem, str(path))
