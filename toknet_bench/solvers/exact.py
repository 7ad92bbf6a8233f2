"""``exact``: the reference ``k*`` (the LP equivalent of (5), docs/design.md §1) as a solver.

Wraps :func:`toknet_bench.reference.solve_reference` (DAQP's active set by default, HiGHS's
simplex with ``method = "highs"``). It returns an optimal ``[θ̇; k*]``, no multipliers.
"""

from __future__ import annotations

import time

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
