"""Independent verification of a solver's answer to (5), whatever the solver says.

Definitions: docs/design.md §6.

``primal_residual`` = max(bound violation, ‖Υw − b‖∞); ``k_gap = (k* − k)/k*``; dual residual
and duality gap in qpsolvers' definitions (``qpsolvers.Solution.dual_residual`` and
``duality_gap``, the columns qpbenchmark reports) when the solver gave multipliers, else NaN.
``success`` requires the solver's claim (``found``), a finite ``k``, the primal and dual
residuals ≤ the tolerance (absolute), |k_gap| ≤ it (relative), and the duality gap ≤ the
tolerance times :func:`gap_scale`, ``max(1, ‖w‖₁ + ‖y‖₁ + ‖z_box‖₁)``. With r the dual
residual's vector and e = Υw − b, the gap is exactly ``wᵀr − eᵀy + c``, c the
complementarity term ``Σ (ub − w)·z⁺ + (lb − w)·z⁻``: an answer within the tolerance on both
residuals, with exact complementarity, has a gap up to tol·(‖w‖₁ + ‖y‖₁) (+ tol·‖z‖₁ from a
bound violation), so the gap's own test is on what only it measures, c. qpbenchmark tests
the gap absolutely, but at a tolerance it asks every solver to meet (``eps_abs``,
``eps_rel = 0``, gap checks on); the profiles here keep the solvers' own defaults, and an
absolute test failed exact answers at large velocity limits (design §6).
``cause`` says why a solve failed (:func:`.causes.failure_cause`).
With rows G w ≤ h_G (the torque limit) the bound violation includes theirs
(:meth:`~toknet_bench.problem.formulation.KinematicQP.residuals`), and the dual measures need
the rows' multipliers (``Solution.z``; NaN without them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..problem.formulation import KinematicQP
from .base import Solution
from .causes import failure_cause


@dataclass(frozen=True)
class Verification:
    """Verified quality of one answer.

    Attributes:
        k: the answer's speed factor [-] (NaN without an answer).
        k_star: the exact optimum [-] (``inf`` if unbounded, NaN if infeasible).
        k_gap: ``(k* − k)/k*`` [-]; ``k* − k`` when ``k* = 0``; NaN when undefined.
        primal_residual: max(bound violation, ‖Υw − b‖∞) [rad/s, m/s] (inf without an answer).
        dual_residual: ‖Pw + q + Υᵀy + z_box‖∞, NaN without multipliers.
        duality_gap: qpsolvers' duality gap, NaN without multipliers.
        success: found, finite k, primal residual, |k_gap| and (when defined) dual residual
            ≤ ``tol``, and duality gap ≤ ``tol`` × :func:`gap_scale`.
        reason: ``""`` when successful, else what failed (the solver's reason first).
        tol: the tolerance used.
        cause: ``""`` when successful, else the failure cause (:data:`.causes.CAUSES`).
    """

    k: float
    k_star: float
    k_gap: float
    primal_residual: float
    dual_residual: float
    duality_gap: float
    success: bool
    reason: str
    tol: float
    cause: str = ""

    def as_dict(self) -> dict:
        """The fields as a flat dict (snapshot CSV columns)."""
        return {
            "k": self.k, "k_star": self.k_star, "k_gap": self.k_gap,
            "primal_residual": self.primal_residual, "dual_residual": self.dual_residual,
            "duality_gap": self.duality_gap, "success": self.success,
            "failure_cause": self.cause,
        }


def k_gap(k: float, k_star: float) -> float:
    """``(k* − k)/k*`` [-]; the absolute gap when ``k* = 0``; NaN if either is not finite."""
    if not (math.isfinite(k) and math.isfinite(k_star)):
        return math.nan
    if k_star == 0.0:
        return k_star - k
    return (k_star - k) / k_star


def gap_scale(w: np.ndarray, y: np.ndarray, z_box: np.ndarray) -> float:
    """``max(1, ‖w‖₁ + ‖y‖₁ + ‖z_box‖₁)``: the duality gap that residuals within a tolerance
    of 1 allow a complementary answer (module docstring); the gap's tolerance is relative to
    it [-]."""
    return float(max(1.0, np.abs(w).sum() + np.abs(y).sum() + np.abs(z_box).sum()))


def _dual_measures(qp: KinematicQP, sol: Solution) -> tuple[float, float, float]:
    """(dual residual, duality gap, :func:`gap_scale`); NaN without usable multipliers."""
    n1 = qp.n + 1
    if sol.w is None or sol.y is None or sol.z_box is None:
        return math.nan, math.nan, 1.0
    if sol.y.shape != (qp.m,) or sol.z_box.shape != (n1,) or sol.w.shape != (n1,):
        return math.nan, math.nan, 1.0
    r = 0 if qp.G is None else qp.G.shape[0]
    z = np.empty(0) if r == 0 else sol.z
    if z is None or np.shape(z) != (r,):
        return math.nan, math.nan, 1.0
    if not (np.isfinite(sol.y).all() and np.isfinite(sol.z_box).all() and np.isfinite(z).all()):
        return math.inf, math.inf, 1.0
    import qpsolvers

    problem = qp.to_problem()
    qs = qpsolvers.Solution(problem)
    qs.x, qs.y, qs.z, qs.z_box = sol.w, sol.y, np.asarray(z, dtype=float), sol.z_box
    qs.found = True
    try:
        dual, gap = float(qs.dual_residual()), float(qs.duality_gap())
    except Exception:  # a malformed multiplier: report as undefined
        return math.nan, math.nan, 1.0
    y_all = sol.y if r == 0 else np.concatenate((sol.y, z))  # the rows' multipliers count
    scale = gap_scale(sol.w, y_all, sol.z_box) if np.isfinite(sol.w).all() else 1.0
    return dual, gap, scale


def verify(qp: KinematicQP, sol: Solution, k_star: float, tol: float) -> Verification:
    """Verify ``sol`` against ``qp`` and the exact optimum ``k_star`` at tolerance ``tol``.

    Args:
        qp: the instance.
        sol: any solver's answer.
        k_star: the exact optimal k of ``qp`` (from :mod:`toknet_bench.reference.kstar`).
        tol: tolerance [-], absolute on residuals, relative on k (the profile's ``tolerance``).
    """
    w = sol.w
    k = math.nan if w is None or len(w) != qp.n + 1 else float(w[-1])
    bound, eq = qp.residuals(w) if w is not None else (math.inf, math.inf)
    primal = max(bound, eq)
    gap = k_gap(k, float(k_star))
    dual, dgap, scale = _dual_measures(qp, sol)
    problems: list[str] = []
    if not sol.found:
        problems.append(sol.reason or f"solver status: {sol.status}")
    if not math.isfinite(k):
        problems.append("no finite k")
    if not primal <= tol:
        problems.append(f"primal_residual {primal:.3g} > tol {tol:g}")
    if math.isnan(gap):
        if not (math.isinf(k_star) and k_star > 0):
            problems.append(f"k_gap undefined (k={k:.6g}, k*={k_star:.6g})")
        else:
            problems.append("k* is unbounded")
    elif not abs(gap) <= tol:
        problems.append(f"|k_gap| {abs(gap):.3g} > tol {tol:g}")
    if not math.isnan(dual) and not dual <= tol:
        problems.append(f"dual_residual {dual:.3g} > tol {tol:g}")
    if not math.isnan(dgap) and not dgap <= tol * scale:
        problems.append(f"duality_gap {dgap:.3g} > tol {tol:g} × gap scale {scale:.3g}")
    success = not problems
    ok = sol.found and math.isfinite(k)
    return Verification(
        k=k, k_star=float(k_star), k_gap=gap, primal_residual=primal, dual_residual=dual,
        duality_gap=dgap, success=success, reason="; ".join(problems), tol=float(tol),
        cause=failure_cause(sol.cause, ok, float(k_star), success),
    )
