"""Failure causes: one per failed QP step and per failed snapshot (docs/design.md §6).

Two stages:

1. **The adapter's claim** (:func:`native_cause`, called by :meth:`QPSolver.solve`): each
   adapter declares a small map ``status_causes`` from its solver's own status strings to a
   claim (one of :data:`CLAIMS`); an exception, a refusal or a NaN answer is classified
   generically, and an unknown status by keywords (:func:`cause_from_status`). The claim is
   stored in ``Solution.cause``.
2. **The verdict** (:func:`failure_cause`): the claim ``infeasible`` (the solver reports the QP
   infeasible or unbounded) becomes ``false_infeasible`` when k* of the QP the solver was
   given exists, else ``infeasible``; a solve the solver calls a success whose residual or
   |k_gap| exceeds the tolerance becomes ``inaccurate``.
"""

from __future__ import annotations

import math

from ..columns import CAUSES

#: The claim an adapter maps an infeasibility status to (resolved by :func:`failure_cause`).
INFEASIBLE = "infeasible"
#: What an adapter's ``status_causes`` may map to.
CLAIMS = frozenset(CAUSES) - {"false_infeasible"}

_REFUSAL_TEXT = ("not positive definite", "non convex", "nonconvex", "not convex")


def cause_from_status(status: str) -> str:
    """The generic claim of a solver status nobody declared, by keywords [-]."""
    s = status.lower()
    if "infeas" in s or "unbounded" in s:
        return INFEASIBLE
    if "time" in s:
        return "time_limit"
    if "iter" in s or "limit" in s:
        return "max_iter"
    if "inaccurate" in s or "almost" in s:
        return "inaccurate"
    if any(t in s for t in _REFUSAL_TEXT):
        return "refused"
    if "nan" in s.split():
        return "nan"
    return "error"


def native_cause(status: str, reason: str, status_causes: dict[str, str]) -> str:
    """The adapter's claim for a failed solve with ``status`` and ``reason``.

    ``exception`` (raised inside the adapter): ``refused`` when qpsolvers' ``ProblemError`` or
    a "not positive definite"/"non convex" text says the solver rejects the problem, else
    ``error``; a reason saying the time limit was reached (the adapters' own check of the
    elapsed time against the limit): ``time_limit``; else the declared map, else
    :func:`cause_from_status`.
    """
    text = reason.lower()
    if status == "exception":
        refused = reason.startswith("ProblemError") or any(t in text for t in _REFUSAL_TEXT)
        return "refused" if refused else "error"
    if "nan or inf in the solution" in text:
        return "nan"
    if "time limit of" in text:
        return "time_limit"
    if status in status_causes:
        return status_causes[status]
    return cause_from_status(status)


def failure_cause(claim: str, ok: bool, k_star: float, accurate: bool) -> str:
    """The failure cause of one solve ("" when it is a success).

    Args:
        claim: the adapter's claim (``Solution.cause``), ``""`` for a claimed success.
        ok: the solver claims success with a finite answer.
        k_star: exact optimum of the QP the solver was given (NaN: infeasible; inf: unbounded).
        accurate: the answer's residual and |k_gap| are within the tolerance (ignored unless
            ``ok``).
    """
    if ok:
        return "" if accurate else "inaccurate"
    if claim == INFEASIBLE:
        return "false_infeasible" if math.isfinite(k_star) else INFEASIBLE
    return claim if claim in CLAIMS else "error"
