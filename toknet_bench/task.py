"""Task tolerances (docs/design.md §6): what the robot's applied motion must meet over a run,
apart from the solver's accuracy.

A suite's ``[task]`` table sets them (``position``, ``velocity_excess``,
``acceleration_excess``); a suite without it gets these defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ToknetError


@dataclass(frozen=True)
class TaskTolerances:
    """Tolerances of the task, on the applied motion over the whole run.

    Attributes:
        position: max end-effector position error ‖r_d − r‖ [m].
        velocity_excess: max excess of the applied joint velocity over its limit [rad/s].
        acceleration_excess: max excess of the applied joint acceleration |Δθ̇|/dt over the
            acceleration limit [rad/s²] (runs with an acceleration limit only).
    """

    position: float = 1e-3
    velocity_excess: float = 1e-3
    acceleration_excess: float = 1e-2

    def __post_init__(self) -> None:
        for name in ("position", "velocity_excess", "acceleration_excess"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool)
                    and math.isfinite(v) and v >= 0):
                raise ToknetError(f"task.{name} must be a finite number >= 0, got {v!r}")
