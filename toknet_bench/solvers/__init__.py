"""Discrete QP solvers of formulation (5) behind one interface (see :mod:`.base`).

``make_solver(name, profile)`` builds one; ``available_solvers()`` lists them all with their
availability; ``register_solver`` adds user solvers; ``verify`` checks any answer
independently of what the solver claims. :mod:`.profiles` loads settings profiles.

Imports: ``problem`` and ``reference`` (``exact`` is the closed form).
"""

from .base import (
    QPSolver,
    Solution,
    available_solvers,
    make_solver,
    register_solver,
    run_settings,
    solver_names,
    validate_profile,
)
from .verify import Verification, verify

__all__ = [
    "QPSolver",
    "Solution",
    "Verification",
    "available_solvers",
    "make_solver",
    "register_solver",
    "run_settings",
    "solver_names",
    "validate_profile",
    "verify",
]
