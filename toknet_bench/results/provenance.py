"""What produced a result, as the results folder keeps it: package versions and the commit of
this checkout, each suite's definition, and the machine speed figure.

meta.json keeps each suite's definition (:func:`suite_definition`), so that a ``run`` can name
what changed in a folder holding results of another version of it
(:func:`definition_changes`). A folder's machine speed figure (:func:`speed_figure`) is made of
the measurements :func:`~toknet_bench.run.stamp.measure_speed` took at each run's start and
end; ``compare`` divides timing ratios by its ratio between two folders when both figures
are stable."""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np


@functools.cache
def package_version(dist: str) -> str:
    """The installed version of distribution ``dist`` ("" when it is not installed)."""
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return ""


def _git(*args: str) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, timeout=5,
                              cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None


@functools.cache
def git_commit() -> str:
    """The commit of this package's checkout ("" outside a git checkout, e.g. a wheel)."""
    head = _git("rev-parse", "HEAD")
    return head.stdout.strip() if head is not None and head.returncode == 0 else ""


@functools.cache
def git_dirty() -> bool:
    """Whether tracked files of this package's checkout differ from its commit."""
    diff = _git("diff", "--quiet", "HEAD", "--", ".")
    return bool(git_commit()) and diff is not None and diff.returncode == 1


# -- the suite's definition ---------------------------------------------------------------------

#: Fields (class, field) that do not define a suite's results: where its file and profile
#: were read from, their texts, the file's digest, a URDF's path (its ``urdf_sha256`` is kept).
_NOT_DEFINING = frozenset({("Suite", "source"), ("Suite", "description"), ("Suite", "digest"),
                           ("Profile", "source"), ("Profile", "description"),
                           ("RobotSpec", "urdf")})


def _plain(value: Any) -> Any:
    """``value`` as the JSON data meta.json stores (±inf as "inf"/"-inf", NaN as None): a
    dataclass as its init fields (without :data:`_NOT_DEFINING` ones), a sequence of uniquely
    named dataclasses as a mapping name → the rest (so that a change reads
    ``paths.circle.size``)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls = type(value).__name__
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)
                if f.init and (cls, f.name) not in _NOT_DEFINING}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        items = [_plain(v) for v in value]
        names = [x.get("name") if isinstance(x, dict) else None for x in items]
        if items and all(isinstance(n, str) for n in names) and len(set(names)) == len(names):
            return {n: {k: v for k, v in x.items() if k != "name"} for n, x in zip(
                names, items, strict=True)}
        return items
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):  # as meta.json stores it
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value if value is None or isinstance(value, bool | int | float | str) else str(value)


def suite_definition(suite: Any) -> dict:
    """What defines a suite's results (meta.json's ``definition`` of the suite): its robots,
    paths and noise cases by name, settings, seeds, solvers, profile (name and settings),
    snapshot set, sweeps and task tolerances, as JSON data; what ``run`` names when a results
    folder holds results of another version of the suite (:func:`definition_changes`)."""
    return _plain(suite)


def _short(value: Any, width: int = 40) -> str:
    text = json.dumps(value, sort_keys=True, ensure_ascii=False)
    return text if len(text) <= width else text[: width - 1] + "…"


def definition_changes(old: Any, new: Any, key: str = "") -> list[str]:
    """The changes from definition ``old`` to ``new`` (:func:`suite_definition`), one text
    each: ``paths.circle.size 0.025 → 0.03``, ``paths.square added``, ``noise.base removed``."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in [*old, *(k for k in new if k not in old)]:
            sub = f"{key}.{k}" if key else str(k)
            if k not in new:
                out.append(f"{sub} removed")
            elif k not in old:
                out.append(f"{sub} added")
            else:
                out += definition_changes(old[k], new[k], sub)
        return out
    if old == new:
        return []
    key = key or "definition"
    if isinstance(old, list) and isinstance(new, list) and all(
            isinstance(x, str) for x in [*old, *new]):
        gone, more = [x for x in old if x not in new], [x for x in new if x not in old]
        out = [f"{key} {', '.join(gone)} removed"] if gone else []
        out += [f"{key} {', '.join(more)} added"] if more else []
        if out:  # else: the same names in another order
            return out
    return [f"{key} {_short(old)} → {_short(new)}"]


# -- the machine speed figure -------------------------------------------------------------------

#: A folder's figure is stable when its measurements (a run's start and end, and those of
#: earlier runs whose results it keeps) confirm it to this relative spread [-]
#: (:func:`speed_figure`); ``compare`` normalizes timing ratios by the figures only when both
#: folders' are stable.
SPEED_STABLE = 0.05


def speed_figure(measurements: list[dict]) -> dict:
    """A results folder's machine speed figure (meta.json ``machine_speed``) from its
    :func:`measure_speed` ``measurements`` (each run's, named by their ``run``: its start,
    its end, and a retry or two where they disagree; a folder keeps those of every run whose
    results it holds): the fastest one's figures (``speed_s``, ``daqp_solve_s``,
    ``python_loop_s``, ``samples``, ``blocks``), the smallest ``cpu_share``; ``spread`` [-],
    how far the figure is from confirmed: the largest, over the runs, of the second fastest
    measurement over the fastest, and over all, of the slowest run's fastest over the fastest
    run's, minus 1 (a slow spell that slowed one measurement is passed over; a machine that
    changed speed between or during runs is not); ``single``: the runs with one measurement
    only (interrupted before their end); ``stable``: none such, and ``spread`` within
    :data:`SPEED_STABLE`."""
    runs: dict[object, list[float]] = {}
    for i, m in enumerate(measurements):
        runs.setdefault(m.get("run", f"#{i}"), []).append(m["speed_s"])
    best = [min(v) for v in runs.values()]
    spread = max([max(best) / min(best) - 1,
                  *(sorted(v)[1] / min(v) - 1 for v in runs.values() if len(v) > 1)])
    single = sum(len(v) == 1 for v in runs.values())
    fastest = min(measurements, key=lambda m: m["speed_s"])
    return {**{k: fastest[k] for k in ("speed_s", "daqp_solve_s", "python_loop_s", "samples",
                                        "blocks", "loop_iterations") if k in fastest},
            "cpu_share": min(m.get("cpu_share", 1.0) for m in measurements),
            "spread": spread, "single": single,
            "stable": single == 0 and spread <= SPEED_STABLE,
            "measurements": list(measurements)}
