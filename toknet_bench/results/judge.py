"""Task tolerances (docs/design.md §6): what the robot's applied motion must meet over a run,
apart from the solver's accuracy.

A suite's ``[task]`` table sets them (``position``, ``velocity_excess``,
``acceleration_excess``, ``torque_excess``); a suite without it gets these defaults.
``meets_task`` and ``task_reason`` are decided when runs.csv is built from the run records
(:meth:`toknet_bench.results.store.ResultsStore.rebuild_tables`), with the tolerances meta.json
records per suite, so that editing a tolerance needs a rebuild of the tables, not a rerun.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd

from ..errors import ToknetError


@dataclass(frozen=True)
class TaskTolerances:
    """Tolerances of the task, on the applied motion over the whole run.

    Attributes:
        position: max end-effector position error ‖r_d − r‖ [m].
        velocity_excess: max excess of the applied joint velocity over its limit [rad/s].
        acceleration_excess: max excess of the applied joint acceleration |Δθ̇|/dt over the
            acceleration limit [rad/s²] (runs with an acceleration limit only).
        orientation: max angle between the end effector's orientation and its start
            orientation [rad] (pose tasks only: a position task leaves it free).
        torque_excess: max excess of the joint torque over the effort limit [N·m] (robots
            with dynamics and effort limits only; ``torque_excess_max``).
    """

    position: float = 1e-3
    velocity_excess: float = 1e-3
    acceleration_excess: float = 1e-2
    orientation: float = 1e-2
    torque_excess: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position", "velocity_excess", "acceleration_excess", "orientation",
                     "torque_excess"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and not isinstance(v, bool)
                    and math.isfinite(v) and v >= 0):
                raise ToknetError(f"task.{name} must be a finite number >= 0, got {v!r}")

    def as_dict(self) -> dict[str, float]:
        """The tolerances as meta.json records them (``[task]``'s keys)."""
        return {k: float(v) for k, v in asdict(self).items()}

    @classmethod
    def from_meta(cls, entry: Mapping | None) -> TaskTolerances:
        """The tolerances of a meta.json suite entry's ``task`` (the defaults when absent)."""
        task = (entry or {}).get("task") or {}
        return cls(**{k: v for k, v in task.items() if k in cls.__dataclass_fields__})


#: The tests of the task, in the order ``task_reason`` names the first that fails:
#: (runs.csv column, tolerance attribute, label, unit).
TESTS = (
    ("pos_err_max_m", "position", "position error", "m"),
    ("vel_violation_max", "velocity_excess", "velocity excess", "rad/s"),
    ("accel_excess_max", "acceleration_excess", "acceleration excess", "rad/s²"),
    ("orient_err_max_rad", "orientation", "orientation error", "rad"),
    ("torque_excess_max", "torque_excess", "torque excess", "N·m"),
)
#: The tests whose empty cell passes: the run had no such requirement (no acceleration limit;
#: a position task's orientation).
_OPTIONAL = ("accel_excess_max", "orient_err_max_rad")
#: Tests a run skips where its value is NaN (not measured: the robot has no dynamics or no
#: effort limits), with the column that says why.
SKIPPED_WHEN_NAN = {"torque_excess_max": ("torque", "torque_reason")}


def _metric(runs: pd.DataFrame, col: str, missing: float) -> np.ndarray:
    """Column ``col`` as floats; ``missing`` where the table lacks it (a results folder
    written before it existed)."""
    if col not in runs.columns:
        return np.full(len(runs), missing)
    return pd.to_numeric(runs[col], errors="coerce").to_numpy(float, copy=True)


def judge_task(runs: pd.DataFrame, tol: TaskTolerances) -> tuple[np.ndarray, list[str]]:
    """``(meets_task, task_reason)`` per run of ``runs`` under ``tol``: a run meets the task
    when it completed and its applied motion stayed within every tolerance of :data:`TESTS`
    over the whole run; the reason names the first failing test with its value and the
    tolerance ('' when met). A run without ``accel_excess_max`` had no acceleration limit
    (0 excess), one without ``orient_err_max_rad`` a position task; a NaN position error or
    velocity excess (never measured) fails. A NaN torque
    excess (no dynamics or no effort limits: :data:`SKIPPED_WHEN_NAN`) skips that test, and a
    run that meets the task says why when the table gives a reason: 'met; torque not judged:
    <torque_reason>'."""
    status = runs["status"].astype(str).to_numpy() if len(runs) else np.array([], dtype=str)
    values = {col: _metric(runs, col, 0.0 if col in _OPTIONAL else math.nan)
              for col, _, _, _ in TESTS}
    for col in _OPTIONAL:  # an empty cell: a run without the limit, a position task
        values[col] = np.where(np.isnan(values[col]), 0.0, values[col])
    why = {col: (runs[src].astype(object).where(runs[src].notna(), "").astype(str).to_numpy()
                 if src in runs.columns else np.full(len(runs), "", dtype=object))
           for col, (_, src) in SKIPPED_WHEN_NAN.items()}
    meets, reasons = np.ones(len(runs), dtype=bool), [""] * len(runs)
    for i in range(len(runs)):
        if status[i] != "completed":
            meets[i], reasons[i] = False, f"not completed ({status[i]})"
            continue
        skipped = []
        for col, attr, label, unit_ in TESTS:
            v, limit = values[col][i], getattr(tol, attr)
            if col in SKIPPED_WHEN_NAN and math.isnan(v):
                if why[col][i]:  # (a table without the column: no reason, nothing to say)
                    skipped.append(f"{SKIPPED_WHEN_NAN[col][0]} not judged: {why[col][i]}")
                continue
            if not v <= limit:  # NaN fails
                meets[i], reasons[i] = False, f"{label} {v:.2e} {unit_} > {limit:.2g} {unit_}"
                break
        if meets[i] and skipped:
            reasons[i] = "met; " + "; ".join(skipped)
    return meets, reasons


def task_columns(runs: pd.DataFrame, suites: Mapping[str, Mapping]) -> pd.DataFrame:
    """``runs`` with ``meets_task`` and ``task_reason`` set, each run judged with its suite's
    tolerances (``suites``: meta.json's suite entries; defaults for a suite without
    ``task``)."""
    runs = runs.copy()
    meets = pd.Series(False, index=runs.index, dtype=bool)
    reason = pd.Series("", index=runs.index, dtype=object)
    if len(runs):
        for name, g in runs.groupby(runs["suite"].astype(str), sort=False):
            m, r = judge_task(g, TaskTolerances.from_meta(suites.get(name)))
            meets.loc[g.index], reason.loc[g.index] = m, r
    runs["meets_task"], runs["task_reason"] = meets, reason
    return runs
