"""Solver-only speed on a realistic, slowly varying instance sequence (``toknet-bench perf``).

:func:`circle_sequence` steps the exact solution along a circle of the paper arm
(θ += θ̇·dt, s += k·dt, at the default control period of 1 ms, docs/design.md §5), giving the
sequence of instances (5) a closed-loop controller meets. :func:`solver_perf` runs every available
solver over it — cold ``qpsolvers`` backends, native adapters both cold (rebuilt every step)
and warm (kept object, data updates, warm start) — and reports medians of the solver-only time.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Iterable

import numpy as np

from ..problem.formulation import KinematicQP

#: Circle of the sequence (as in the bundled `paper` suite): radius [m], duration S [s], plane.
CIRCLE_RADIUS_M = 0.15
CIRCLE_S = 12.0
CIRCLE_PLANE = "xy"
NATIVE = ("osqp-native", "proxqp-native", "clarabel-native")


def circle_sequence(steps: int = 1000, robot: str = "paper-arm", dt: float = 1e-3,
                    radius: float = CIRCLE_RADIUS_M, S: float = CIRCLE_S) -> list[KinematicQP]:
    """Instances of (5) along an exact-solver rollout of a circle (b = 0, k_max = ∞).

    Args:
        steps: number of control steps.
        robot: robot name for :func:`toknet_bench.problem.robots.load_robot`.
        dt: control period [s].
        radius: circle radius [m], starting at the robot's nominal end-effector position.
        S: nominal duration of the circle [s].
    """
    from ..problem.paths import Circle
    from ..problem.robots import load_robot
    from ..reference.kstar import solve_reference

    rob = load_robot(robot)
    q = np.array(rob.q0, dtype=float)
    path = Circle(rob.position(q), radius, S, CIRCLE_PLANE)
    s = 0.0
    out: list[KinematicQP] = []
    lim = np.asarray(rob.velocity_limit, dtype=float)
    for _ in range(steps):
        J = rob.jacobian(q)
        qp = KinematicQP(J, path.velocity(min(s, S * (1 - 1e-9))), -lim, lim)
        out.append(qp)
        ref = solve_reference(qp)
        if ref.w is None or not math.isfinite(ref.k):
            break
        q = q + ref.w[:-1] * dt
        s += ref.k * dt
    return out


def random_instances(robot: str, count: int, seed: int = 0, speed: float = 0.05,
                     ) -> list[KinematicQP]:
    """``count`` random instances of (5): random configurations of ``robot``, ``ṙ_d`` a
    random direction of norm ≈ ``speed`` [m/s] (±20 %), the robot's velocity limits, b = 0."""
    from ..problem.robots import load_robot

    rob = load_robot(robot)
    rng = np.random.default_rng(seed)
    lim = np.asarray(rob.velocity_limit, dtype=float)
    out = []
    for _ in range(count):
        q = rob.random_configuration(rng)
        d = rng.normal(size=3)
        d *= speed * rng.uniform(0.8, 1.2) / np.linalg.norm(d)
        out.append(KinematicQP(rob.jacobian(q), d, -lim, lim))
    return out


def _median_us(values: Iterable[float]) -> float:
    vals = [v for v in values if math.isfinite(v)]
    return statistics.median(vals) * 1e6 if vals else math.nan


def sequence_solutions(solver: object, seq: list[KinematicQP]) -> list:
    """The solutions of ``seq``, solved in order by one solver object (warm state carries
    over)."""
    return [solver.solve(qp) for qp in seq]  # type: ignore[attr-defined]


def solver_perf(steps: int = 1000, profile: str = "default",
                solvers: Iterable[str] | None = None) -> dict:
    """Median solver-only time per step [µs] for every available solver on the sequence.

    Returns flat keys: ``solve_us_median_<name>`` (native adapters: warm),
    ``solve_us_median_<name>-cold`` (native adapters rebuilt every step),
    ``build_us_median_<name>[-cold]``, ``found_rate_<name>[-cold]``, and the ratios
    ``warm_cold_ratio_<family>`` = warm native / cold qpsolvers twin and
    ``warm_cold_ratio_<family>_native`` = warm native / cold native; plus ``perf_steps``,
    ``perf_profile`` and ``perf_wall_s``.
    """
    from .base import available_solvers, make_solver

    t_start = time.perf_counter()
    seq = circle_sequence(steps)
    avail = available_solvers()
    names = [n for n, (ok, _) in avail.items() if ok] if solvers is None else list(solvers)
    out: dict = {"perf_steps": len(seq), "perf_profile": profile}

    def record(key: str, sols: list) -> None:
        out[f"solve_us_median_{key}"] = _median_us(s.solve_time_s for s in sols)
        out[f"build_us_median_{key}"] = _median_us(s.build_time_s for s in sols)
        out[f"found_rate_{key}"] = sum(s.found for s in sols) / max(1, len(sols))

    for name in names:
        solver = make_solver(name, profile)
        record(name, sequence_solutions(solver, seq))
        if name in NATIVE:
            cold = make_solver(name, profile)
            cold.warm = False  # type: ignore[attr-defined]
            record(f"{name}-cold", sequence_solutions(cold, seq))
    for fam in ("osqp", "proxqp", "clarabel"):
        warm = out.get(f"solve_us_median_{fam}-native")
        if warm is None:
            continue
        if f"solve_us_median_{fam}" in out:
            out[f"warm_cold_ratio_{fam}"] = warm / out[f"solve_us_median_{fam}"]
        out[f"warm_cold_ratio_{fam}_native"] = warm / out[f"solve_us_median_{fam}-native-cold"]
    out["perf_wall_s"] = time.perf_counter() - t_start
    return out


def format_table(perf: dict) -> str:
    """A plain-text table (solver, median solve µs, median build µs, found rate)."""
    rows = [k[len("solve_us_median_"):] for k in perf if k.startswith("solve_us_median_")]
    lines = [f"{'solver':22s} {'solve µs':>10s} {'build µs':>10s} {'found':>6s}"]
    for r in rows:
        lines.append(
            f"{r:22s} {perf[f'solve_us_median_{r}']:10.1f} {perf[f'build_us_median_{r}']:10.1f} "
            f"{perf[f'found_rate_{r}']:6.1%}"
        )
    for k, v in perf.items():
        if k.startswith("warm_cold_ratio_"):
            lines.append(f"{k} = {v:.3f}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - manual benchmark
    import json
    import sys

    res = solver_perf(int(sys.argv[1]) if len(sys.argv) > 1 else 1000,
                      sys.argv[2] if len(sys.argv) > 2 else "default")
    print(format_table(res))
    print(json.dumps(res))
