"""What a run is stamped with as it runs: the versions of the packages that produced it and the
machine speed figure measured around it.

Every run record carries columns.py's ``provenance`` columns (:func:`run_versions`): the
package that solved it (:func:`solver_version`), toknet-bench's version and commit, numpy's
and pinocchio's; ``--resume`` reruns a run whose ``solver_version`` is not the installed one.
:func:`measure_speed` times a fixed workload at the start and the end of a ``run``: DAQP solves
of one fixed instance of (5) through the benchmark's own adapter, and a fixed pure-Python loop
(:func:`~toknet_bench.results.provenance.speed_figure` makes a folder's figure of them).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from ..columns import PROVENANCE_COLUMNS
from ..results.provenance import git_commit, git_dirty, package_version

#: Timed calls of each workload per block (interleaved); each block's figure is their median.
#: Each call is short (tens of µs to a tenth of a millisecond), as a control step is: a median
#: of short calls, like the benchmark's median step times, is not moved by the time slices
#: another process takes.
SPEED_SAMPLES = 500
#: Blocks per measurement; a measurement's figure is the smallest block median of each
#: workload (a block slowed by another process's burst, or a core's sibling at work, is
#: passed over: the figure is the machine's own speed, not its load's).
SPEED_BLOCKS = 5
#: Measurements more at a run's end when its start and end disagree (a slow spell of the
#: machine, e.g. another process's burst on the core's sibling, can slow one whole
#: measurement twofold).
SPEED_RETRIES = 2
#: Iterations of the pure-Python loop per timed call.
_LOOP = 2000

#: The distribution of each solver library (settings.py's :class:`Library` names).
_DISTRIBUTIONS = {
    "osqp": "osqp", "proxqp": "proxsuite", "clarabel": "clarabel", "daqp": "daqp",
    "highs": "highspy", "piqp": "piqp", "scs": "scs", "quadprog": "quadprog",
}



def solver_packages(solver: str) -> tuple[str, ...]:
    """The distributions whose code solves a run of ``solver``: its library (``osqp-native``
    → ``osqp``), ``cvxpy`` and its backend for the cvxpy solvers, ``toknet-bench`` for
    ``exact``, the networks and user controllers."""
    from ..errors import ToknetError
    from ..solvers.base import solver_entry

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


def _fixed_instance():
    """A fixed instance of (5): a 6×7 Jacobian and a path velocity drawn from a seeded
    generator [m/rad, m/s], joint limits ±0.3 rad/s (the same on every machine)."""
    from ..problem.formulation import KinematicQP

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

    from ..solvers import make_solver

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
