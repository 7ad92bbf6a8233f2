"""``exact``: the reference ``k*`` (the LP equivalent of (5), docs/design.md §1) as a solver.

Wraps :func:`toknet_bench.reference.kstar.solve_reference` (DAQP's active set by default, HiGHS's
simplex with ``method = "highs"``) for k*, then picks one point of the optimal face: the
minimum-norm θ̇ at k = k* (docs/design.md §5),

    min ½‖θ̇‖²  s.t.  Jθ̇ = k*ṙ_d + b,  θ̇⁻ ≤ θ̇ ≤ θ̇⁺,

by DAQP (an exact active-set QP). (5) leaves θ̇ free on that face (J's null space: a
redundant arm's self-motion, the paper arm's zero columns); the LP's vertex is an arbitrary
corner of it, a different one from step to step. The minimum-norm point is unique (a strictly
convex QP), depends on the step's data only (no history: snapshots cold and warm agree) and
moves continuously with them, so the command is one a robot can follow. Where that QP fails
(it does not on a feasible face: the LP's vertex is a feasible point) the vertex is returned.
It returns ``[θ̇; k*]``, no multipliers. With rows G w ≤ h_G (the torque limit) the LP is
solved with them (HiGHS or DAQP: no closed form) and the face's QP keeps them
(:func:`min_norm_rows`).

With smoothing σ > 0 (docs/design.md §1) ``exact`` solves the smoothed problem exactly: on the
feasible set the objective is ``−k + (σ/2)(k − k_prev)² + const``, maximal at
``k = min(k*, max(k_min, k_prev + 1/σ))``; a second LP with ``k_max`` lowered to that value
gives its θ̇. (If that LP is infeasible, the feasible k-interval starts above the target and the
LP's k* answer is returned: the target is then never reached in (5)'s bounded steps.)
"""

from __future__ import annotations

import time
from dataclasses import replace

import daqp
import numpy as np

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, register_solver
from .settings import parameters


class ExactSolver(QPSolver):
    """The exact LP reference as a solver; settings: ``method`` (``"daqp"`` | ``"highs"``)."""

    name = "exact"
    fallback_backend = "daqp"

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        from ..reference.kstar import solve_reference

        return parameters(solve_reference, {"qp"})

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        from ..reference.kstar import solve_reference

        method = str(self.settings.get("method", "daqp"))
        t0 = time.perf_counter()
        ref = solve_reference(qp, method=method)
        if qp.sigma > 0 and ref.status == "optimal":
            target = max(qp.k_min, qp.k_prev + 1.0 / qp.sigma)
            if target < ref.k:
                capped = solve_reference(replace(qp, k_max=target), method=method)
                if capped.status == "optimal":
                    ref = capped
        w, t_face = ref.w, 0.0
        if ref.status == "optimal" and w is not None:
            t1 = time.perf_counter()
            w = min_norm_command(qp, float(w[-1]), w)
            t_face = time.perf_counter() - t1  # a solve too: the face's QP
        elapsed = time.perf_counter() - t0
        found = ref.status == "optimal"
        solve_time = float(ref.time_s) + t_face if ref.time_s is not None else elapsed
        return Solution(
            w=None if w is None else np.array(w, dtype=float), status=ref.status,
            found=found, solve_time_s=solve_time, build_time_s=max(0.0, elapsed - solve_time),
            iterations=None, reason="" if found else f"exact ({ref.method}): {ref.status}: "
            f"{ref.message}", info={"method": ref.method, "k_star": ref.k},
        )


def min_norm_command(qp: KinematicQP, k: float, vertex: np.ndarray) -> np.ndarray:
    """``[θ̇; k]`` with θ̇ [rad/s] the minimum-norm point of {Jθ̇ = kṙ_d + b, θ̇ in the box}
    (DAQP; ``vertex``, a point of that set, where DAQP does not return one)."""
    if qp.G is not None:
        return min_norm_rows(qp, k, vertex)
    m, n = qp.J.shape
    rhs = k * qp.rdot_d + qp.b
    sense = np.zeros(n + m, dtype=np.int32)
    sense[n:] = 5  # DAQP's equality flag
    x, _, flag, _ = daqp.solve(
        np.eye(n), np.zeros(n), np.ascontiguousarray(qp.J, dtype=float),
        np.concatenate((qp.upper, rhs)), np.concatenate((qp.lower, rhs)), sense)
    if flag != 1 or not np.isfinite(x).all():
        return vertex
    return np.append(np.clip(x, qp.lower, qp.upper), k)


def min_norm_rows(qp: KinematicQP, k: float, vertex: np.ndarray) -> np.ndarray:
    """:func:`min_norm_command` of a QP with rows: the minimum-norm θ̇ [rad/s] of {Jθ̇ = kṙ_d +
    b, θ̇ in the box, G_θ θ̇ ≤ h_G − G_k k} (DAQP; ``vertex`` where it returns no point)."""
    m, n = qp.J.shape
    r = qp.G.shape[0]
    rhs = k * qp.rdot_d + qp.b
    sense = np.zeros(n + m + r, dtype=np.int32)
    sense[n:n + m] = 5  # DAQP's equality flag
    A = np.ascontiguousarray(np.vstack((qp.J, qp.G[:, :n])), dtype=float)
    h = np.minimum(qp.h_G - qp.G[:, n] * k, 1e30)
    x, _, flag, _ = daqp.solve(
        np.eye(n), np.zeros(n), A, np.concatenate((qp.upper, rhs, h)),
        np.concatenate((qp.lower, rhs, np.full(r, -1e30))), sense)
    if flag != 1 or not np.isfinite(x).all():
        return vertex
    return np.append(np.clip(x, qp.lower, qp.upper), k)


register_solver("exact", ExactSolver, modules=("daqp", "highspy"))
