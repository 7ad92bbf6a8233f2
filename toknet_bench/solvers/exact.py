"""``exact``: the reference ``k*`` (the LP equivalent of (5), docs/design.md §1) as a solver.

Wraps :func:`toknet_bench.reference.solve_reference` (DAQP's active set by default, HiGHS's
simplex with ``method = "highs"``). It returns an optimal ``[θ̇; k*]``, no multipliers.

With smoothing σ > 0 (docs/design.md §1) ``exact`` solves the smoothed problem exactly: on the
feasible set the objective is ``−k + (σ/2)(k − k_prev)² + const``, maximal at
``k = min(k*, max(k_min, k_prev + 1/σ))``; a second LP with ``k_max`` lowered to that value
gives its θ̇. (If that LP is infeasible, the feasible k-interval starts above the target and the
LP's k* answer is returned: the target is then never reached in (5)'s bounded steps.)
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..formulation import KinematicQP
from .base import QPSolver, Solution, register_solver
from .settings import parameters


class ExactSolver(QPSolver):
    """The exact LP reference as a solver; settings: ``method`` (``"daqp"`` | ``"highs"``)."""

    name = "exact"

    @classmethod
    def valid_settings(cls) -> frozenset[str] | None:
        from ..reference import solve_reference

        return parameters(solve_reference, {"qp"})

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        from ..reference import solve_reference

        method = str(self.settings.get("method", "daqp"))
        t0 = time.perf_counter()
        ref = solve_reference(qp, method=method)
        if qp.sigma > 0 and ref.status == "optimal":
            target = max(qp.k_min, qp.k_prev + 1.0 / qp.sigma)
            if target < ref.k:
                capped = solve_reference(replace(qp, k_max=target), method=method)
                if capped.status == "optimal":
                    ref = capped
        elapsed = time.perf_counter() - t0
        found = ref.status == "optimal"
        solve_time = float(ref.time_s) if ref.time_s is not None else elapsed
        return Solution(
            w=None if ref.w is None else np.array(ref.w, dtype=float), status=ref.status,
            found=found, solve_time_s=solve_time, build_time_s=max(0.0, elapsed - solve_time),
            iterations=None, reason="" if found else f"exact ({ref.method}): {ref.status}: "
            f"{ref.message}", info={"method": ref.method, "k_star": ref.k},
        )


register_solver("exact", ExactSolver, modules=("daqp", "highspy"))
