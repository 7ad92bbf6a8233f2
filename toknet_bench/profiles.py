"""Solver settings profiles: one tolerance mapped onto every solver's native parameters.

A profile is a TOML file (bundled ones live in the repository's ``solvers/`` folder, shipped
as the package ``toknet_bench.bundled_profiles``)::

    name = "high-accuracy"
    tolerance = 1e-9          # used by verification for ``success``
    time_limit_s = 10.0       # documentation of the per-solve limit mapped below

    [solvers.osqp]            # native parameter names, from the solver's own docs
    eps_abs = 1e-9
    time_limit = 10.0

A solver without a section inherits the section of its *twin* (``osqp-native`` → ``osqp``,
``cvxpy:scs`` → ``scs``, ``cvxpy`` → ``clarabel``), else gets no settings (its defaults).
Unknown solver names or parameter names raise :class:`~toknet_bench.errors.ToknetError`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from .bundled import profiles_dir
from .errors import ToknetError

BUNDLED_PROFILES = ("default", "high-accuracy", "low-accuracy")
_TOP_KEYS = {"name", "description", "tolerance", "time_limit_s", "solvers"}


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
            :func:`~toknet_bench.solvers.verify.verify` for ``success``.
        solvers: solver name → native settings dict.
        description: free text.
        time_limit_s: per-solve time limit [s] the profile maps where the solver has one
            (informational; the limit itself is in each solver's section).
        source: the file it was read from, if any.
    """

    name: str
    tolerance: float
    solvers: dict[str, dict] = field(default_factory=dict)
    description: str = ""
    time_limit_s: float | None = None
    source: str | None = None

    def settings_for(self, solver: str) -> dict:
        """Native settings for ``solver``: its section, else its twin's, else ``{}``."""
        from .solvers.base import solver_entry

        seen: set[str] = set()
        name: str | None = solver
        while name is not None and name not in seen:
            if name in self.solvers:
                return dict(self.solvers[name])
            seen.add(name)
            try:
                name = solver_entry(name).twin
            except ToknetError:
                break
        return {}

    def with_overrides(self, solver: str, **settings: object) -> Profile:
        """A copy with ``settings`` merged into ``solver``'s section (validated)."""
        solvers = {k: dict(v) for k, v in self.solvers.items()}
        solvers[solver] = {**self.settings_for(solver), **settings}
        prof = Profile(self.name, self.tolerance, solvers, self.description, self.time_limit_s,
                       self.source)
        validate_profile(prof)
        return prof


def validate_profile(profile: Profile) -> None:
    """Check every solver and parameter name of ``profile`` against the registry.

    Parameter names are checked against what the installed solver accepts (its settings
    object or signature); a solver whose package is missing is checked by name only.

    Raises:
        ToknetError: one line naming the profile, the solver and the parameter.
    """
    from .solvers.base import _importable, solver_entry, solver_names

    if not (isinstance(profile.tolerance, float) and math.isfinite(profile.tolerance)
            and profile.tolerance > 0):
        raise ToknetError(
            f"profile {profile.name!r}: tolerance must be a number > 0, got {profile.tolerance!r}"
        )
    for solver, settings in profile.solvers.items():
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
        valid = entry.cls.valid_settings()
        if valid is None:
            continue
        for key in settings:
            if key not in valid:
                raise ToknetError(
                    f"profile {profile.name!r}: solver {solver!r} has no parameter {key!r} "
                    f"(valid: {', '.join(sorted(valid))})"
                )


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
    tl = data.get("time_limit_s")
    prof = Profile(
        name=str(data.get("name", name)), tolerance=float(tol),
        solvers={str(k): dict(v) if isinstance(v, dict) else v for k, v in solvers.items()},
        description=str(data.get("description", "")),
        time_limit_s=None if tl is None else float(tl), source=source,
    )
    validate_profile(prof)
    return prof


def parse_profile(text: str, name: str = "<string>") -> Profile:
    """A profile from TOML text (validated)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ToknetError(f"profile {name!r}: invalid TOML: {exc}") from None
    return _from_dict(data, name, None)


def load_profile(name_or_path: str | Path | Profile = "default") -> Profile:
    """A bundled profile by name (``default``, ``high-accuracy``, ``low-accuracy``) or a TOML
    file path; a :class:`Profile` is returned as is.

    Raises:
        ToknetError: unknown profile name, unreadable file, invalid TOML, unknown solver or
            parameter.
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
