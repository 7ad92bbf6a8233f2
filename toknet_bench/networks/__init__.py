"""Continuous-time solvers: the paper's recurrent networks in a compiled RK4 integrator.

``NETWORKS`` maps the CLI names (``rnn``, ``rnn-nt``, ``pdnn-minnorm``, ``pdnn-feedback``,
``pdnn-minnorm-nt``, ``pdnn-feedback-nt``) to their classes; :class:`LagFilter` is the lag
model through which discrete QP solvers meet ``state`` noise. See :mod:`.models` (equations,
step rule), :mod:`.kernels` (integrator) and :mod:`.gains` (compensator gains).

Imports: ``problem``.
"""

from .gains import (
    Gains,
    base_step,
    decay_rates,
    error_eigenvalues,
    error_system_matrix,
    tune_gains,
)
from .models import (
    NETWORKS,
    RNN,
    RNNNT,
    Advance,
    LagFilter,
    NetworkSolver,
    PDNNFeedback,
    PDNNFeedbackNT,
    PDNNMinNorm,
    PDNNMinNormNT,
)

__all__ = [
    "NETWORKS",
    "Advance",
    "NetworkSolver",
    "LagFilter",
    "RNN",
    "RNNNT",
    "PDNNMinNorm",
    "PDNNFeedback",
    "PDNNMinNormNT",
    "PDNNFeedbackNT",
    "Gains",
    "base_step",
    "decay_rates",
    "error_eigenvalues",
    "error_system_matrix",
    "tune_gains",
]
