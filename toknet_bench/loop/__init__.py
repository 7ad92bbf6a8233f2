"""The closed-loop wing: a controller drives a simulated robot along a path.

:mod:`.rollout` (``simulate``), :mod:`.controllers` (one interface over QP solvers, networks
and planners), :mod:`.limits` (the step's box), :mod:`.trace` (the per-step recorder),
:mod:`.metrics` (a run's figures from its trace) and :mod:`.toppra_track` (plan, then track).

Imports: ``problem``, ``reference``, ``solvers``, ``networks``.
"""
