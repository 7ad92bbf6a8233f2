"""What produced a result: package versions per run, the commit, the suite's definition and
the machine speed figure.

Every run record carries schema.py's ``provenance`` columns (``PROVENANCE_COLUMNS``): the
package that solved it (:func:`solver_version`), toknet-bench's version and commit, numpy's
and pinocchio's. ``--resume`` reruns a run whose
``solver_version`` is not the installed one (docs/design.md §7). meta.json keeps each suite's
definition (:func:`suite_definition`), so that a ``run`` can name what changed in a folder
holding results of another version of it (:func:`definition_changes`).

The machine speed figure (:func:`measure_speed`, :func:`speed_figure`) is a fixed workload
timed at the start and the end of a ``run``: DAQP solves of one fixed instance of (5) through
the benchmark's own adapter, and a fixed pure-Python loop; ``compare`` divides timing ratios
by its ratio between two folders when both figures are stable.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import statistics
import subprocess
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .schema import PROVENANCE_COLUMNS

#: The distribution of each solver library (settings.py's :class:`Library` names).
_DISTRIBUTIONS = {
    "osqp": "osqp", "proxqp": "proxsuite", "clarabel": "clarabel", "daqp": "daqp",
    "highs": "highspy", "piqp": "piqp", "scs": "scs", "quadprog": "quadprog",
}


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


def solver_packages(solver: str) -> tuple[str, ...]:
    """The distributions whose code solves a run of ``solver``: its library (``osqp-native``
    → ``osqp``), ``cvxpy`` and its backend for the cvxpy solvers, ``toknet-bench`` for
    ``exact``, the networks and user controllers."""
    from .errors import ToknetError
    from .solvers.base import solver_entry

    if solver == "exact":
        return ("toknet-bench",)
    try:
        entry = solver_entry(solver)
    except ToknetError:  # a network or a user controller
        return ("toknet-bench",)
    lib = getattr(entry.cls, "library", None)
    dist = _DISTRIBUTIONS.get(lib.name) if lib is not None else None
    out = ("cvxpy",) if solver.startswith("cvxpy") else ()
    return (*out, dist) if dist else (out or ("toknet-bench",))


def solver_version(solver: str) -> str:
    """``solver``'s packages with their installed versions: ``"osqp 1.0.4"``,
    ``"cvxpy 1.7.1 + scs 3.2.7"`` (a missing package: ``"osqp ?"``)."""
    return " + ".join(f"{d} {package_version(d) or '?'}" for d in solver_packages(solver))


def run_versions(solver: str) -> dict[str, str]:
    """The version columns of a run of ``solver`` in this process (``PROVENANCE_COLUMNS``)."""
    out = {
        "solver_version": solver_version(solver),
        "toknet_bench_version": package_version("toknet-bench"),
        "toknet_bench_commit": git_commit() + ("-dirty" if git_dirty() else ""),
        "numpy_version": np.__version__,
        "pinocchio_version": package_version("pin"),
    }
    assert tuple(out) == PROVENANCE_COLUMNS
    return out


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

#: Timed calls of each workload per block (interleaved); each block's figure is their median.
#: Each call is short (tens of µs to a tenth of a millisecond), as a control step is: a median
#: of short calls, like the benchmark's median step times, is not moved by the time slices
#: another process takes.
SPEED_SAMPLES = 500
#: Blocks per measurement; a measurement's figure is the smallest block median of each
#: workload (a block slowed by another process's burst, or a core's sibling at work, is
#: passed over: the figure is the machine's own speed, not its load's).
SPEED_BLOCKS = 5
#: A folder's figure is stable when its measurements (a run's start and end, and those of
#: earlier runs whose results it keeps) confirm it to this relative spread [-]
#: (:func:`speed_figure`); ``compare`` normalizes timing ratios by the figures only when both
#: folders' are stable.
SPEED_STABLE = 0.05
#: Measurements more at a run's end when its start and end disagree (a slow spell of the
#: machine, e.g. another process's burst on the core's sibling, can slow one whole
#: measurement twofold).
SPEED_RETRIES = 2
#: Iterations of the pure-Python loop per timed call.
_LOOP = 2000


def _fixed_instance():
    """A fixed instance of (5): a 6×7 Jacobian and a path velocity drawn from a seeded
    generator [m/rad, m/s], joint limits ±0.3 rad/s (the same on every machine)."""
    from .formulation import KinematicQP

    rng = np.random.default_rng(20260101)
    J = rng.normal(0.0, 0.3, (6, 7))
    rdot = rng.normal(0.0, 0.05, 6)
    lim = np.full(7, 0.3)
    return KinematicQP(J, rdot, -lim, lim)


def _python_loop(n: int) -> int:
    total = 0
    for i in range(n):
        total += (i * i) % 7
    return total


def _median_times(fns: tuple, samples: int) -> list[float]:
    """The median over ``samples`` rounds of each of ``fns``' wall time [s]; the calls are
    interleaved (one of each per round), so that every median spans the whole workload's
    time and a slow spell shorter than half of it moves none."""
    clock = time.perf_counter
    out = [[0.0] * samples for _ in fns]
    for i in range(samples):
        for times, fn in zip(out, fns, strict=True):
            t0 = clock()
            fn()
            times[i] = clock() - t0
    return [statistics.median(t) for t in out]


def measure_speed(samples: int = SPEED_SAMPLES, blocks: int = SPEED_BLOCKS) -> dict:
    """Time the fixed workload now (about half a second), in ``blocks`` blocks of ``samples``
    interleaved calls: ``daqp_solve_s``, the smallest block median of one DAQP solve of
    :func:`_fixed_instance` through the ``daqp`` adapter [s]; ``python_loop_s``, that of a
    fixed pure-Python loop [s]; ``speed_s``, their geometric mean [s] (what ``compare``
    normalizes by: smaller is faster); ``block_spread``, the largest block's geometric mean
    over the smallest's, minus 1 [-]; ``cpu_share``, this process's CPU time over the wall
    time of the workload [-] (about 1 on a free core, 0.5 when another process shares it:
    then wall times, not medians, are slowed); ``date``, when (UTC, ISO 8601)."""
    from datetime import UTC, datetime

    from .solvers import make_solver

    solver = make_solver("daqp", "default")
    qp = _fixed_instance()
    solver.solve(qp)  # the first call pays the imports
    wall0, cpu0 = time.perf_counter(), time.process_time()
    medians = [_median_times((lambda: solver.solve(qp), lambda: _python_loop(_LOOP)), samples)
               for _ in range(blocks)]
    share = (time.process_time() - cpu0) / (time.perf_counter() - wall0)
    daqp_s, loop_s = (min(m[i] for m in medians) for i in (0, 1))
    means = [math.sqrt(d * lp) for d, lp in medians]
    return {"daqp_solve_s": daqp_s, "python_loop_s": loop_s,
            "speed_s": math.sqrt(daqp_s * loop_s), "block_spread": max(means) / min(means) - 1,
            "cpu_share": share, "samples": samples, "blocks": blocks, "loop_iterations": _LOOP,
            "date": datetime.now(UTC).isoformat(timespec="seconds")}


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
