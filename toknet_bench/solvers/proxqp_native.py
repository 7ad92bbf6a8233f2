"""``proxqp-native``: ProxQP's dense backend called directly, one QP object kept across steps.

The model is ``proxqp.dense.QP(n+1, m, 0, box_constraints=True)``: H = ΥᵀΥ (+ρI), g = −χ,
equalities (Υ, b), box (lb, ub). Each step calls ``update`` with the new data and solves with
``initial_guess = WARM_START_WITH_PREVIOUS_RESULT`` (or ``WARM_START`` from ``warm_start``).
With ``warm=False`` a new QP is initialized every call with ProxQP's default initial guess
(as ``qpsolvers`` does): the cold native path. Infinite bounds (k_max = ∞) are passed as
``±1e20``. Rows G w ≤ h_G (the torque limit) are ProxQP's inequalities (C = G, l = −1e20,
u = h_G); the model is rebuilt when their number changes.
"""

from __future__ import annotations

import time

import numpy as np

from ..problem.formulation import KinematicQP
from .base import QPSolver, Solution, register_solver
from .settings import PROXQP

_BIG = 1e20


#: ProxQP's failure statuses (``QPSolverOutput`` names) → cause claims (docs/design.md §6).
PROXQP_STATUS_CAUSES = {
    "PROXQP_PRIMAL_INFEASIBLE": "infeasible",
    "PROXQP_DUAL_INFEASIBLE": "infeasible",
    "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE": "infeasible",
    "PROXQP_MAX_ITER_REACHED": "max_iter",
    "PROXQP_NOT_RUN": "error",
}


class ProxqpNative(QPSolver):
    """ProxQP dense with a persistent model, data updates and warm starts."""

    name = "proxqp-native"
    fallback_backend = "proxqp"
    library = PROXQP
    status_causes = PROXQP_STATUS_CAUSES

    def __init__(self, settings: dict | None = None, warm: bool = True) -> None:
        super().__init__(settings)
        self.warm = warm
        self._qp = None
        self._shape: tuple[int, int] | None = None

    def reset(self) -> None:
        self._qp = None
        self._shape = None

    def _apply_settings(self, model: object) -> None:
        settings = model.settings  # type: ignore[attr-defined]
        settings.verbose = False
        for key, value in self.settings.items():
            setattr(settings, key, value)

    def _solve(self, qp: KinematicQP, warm_start: np.ndarray | None) -> Solution:
        from proxsuite import proxqp

        t0 = time.perf_counter()
        N, m = qp.n + 1, qp.m
        H, g, U = qp.objective()  # H, g include ρ and the smoothing σ
        lb = np.clip(qp.lb, -_BIG, _BIG)
        ub = np.clip(qp.ub, -_BIG, _BIG)
        r = 0 if qp.G is None else qp.G.shape[0]
        C, l, u = (None, None, None) if r == 0 else (
            qp.G, np.full(r, -_BIG), np.clip(qp.h_G, -_BIG, _BIG))
        fresh = (not self.warm) or self._qp is None or self._shape != (m, N, r)
        guess = proxqp.InitialGuess
        # The initial-guess mode must be set BEFORE init/update: switching it to
        # WARM_START_WITH_PREVIOUS_RESULT only after an update left ProxQP 0.8 in a state where
        # it ran 10,000 outer iterations (~100 s) on a feasible instance.
        if warm_start is not None:
            mode = guess.WARM_START
        elif fresh:
            mode = guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        else:
            mode = guess.WARM_START_WITH_PREVIOUS_RESULT
        if fresh:
            model = proxqp.dense.QP(N, m, r, True)
            self._apply_settings(model)
            model.settings.initial_guess = mode
            model.init(H, g, U, qp.b, C, l, u, lb, ub)
            self._qp, self._shape = model, (m, N, r)
        else:
            model = self._qp
            model.settings.initial_guess = mode
            if r:
                model.update(H=H, g=g, A=U, b=qp.b, C=C, l=l, u=u, l_box=lb, u_box=ub)
            else:
                model.update(H=H, g=g, A=U, b=qp.b, l_box=lb, u_box=ub)
        t1 = time.perf_counter()
        if warm_start is not None:
            model.solve(np.asarray(warm_start, dtype=float), None, None)
        else:
            model.solve()
        t2 = time.perf_counter()
        res = model.results
        info = res.info
        found = info.status == proxqp.QPSolverOutput.PROXQP_SOLVED
        status = str(info.status).split(".")[-1]
        z = np.array(res.z, dtype=float)
        return Solution(
            w=np.array(res.x, dtype=float), status=status, found=found, solve_time_s=t2 - t1,
            build_time_s=t1 - t0, iterations=int(info.iter), y=np.array(res.y, dtype=float),
            z_box=z[-N:] if z.size >= N else None,
            reason="" if found else f"proxqp status: {status}",
            info={"status": status, "init": fresh, "iter_ext": int(info.iter_ext)},
            z=z[:r] if r and z.size >= N + r else None,
        )


register_solver("proxqp-native", ProxqpNative, modules=("proxsuite",), twin="proxqp")
