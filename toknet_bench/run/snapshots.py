"""Open-loop snapshots (docs/design.md §5): fixed QP instances, every solver, cold and warm.

Instance sets come from the ``exact`` solver's noise-free rollout (states sampled evenly
along it, in order, so ``warm`` mode warm-starts from the previous instance) and from random
states (random configurations, random path directions at the path's speed). Each instance
has an ``instance_id`` used in ``snapshots.csv`` and as ``name`` in the exports.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ToknetError
from ..loop.controllers import make_controller
from ..loop.rollout import simulate
from ..problem.formulation import KinematicQP
from ..reference.kstar import solve_reference
from ..solvers.profiles import Profile, load_profile
from ..suite.load import Suite
from ..suite.runs import RunConfig

MODES = ("cold", "warm")


@dataclass(frozen=True)
class Instance:
    """One QP instance of (5) with its exact optimum."""

    instance_id: str
    set_id: str
    robot: str
    path: str
    source: str  # "rollout" | "random"
    qp: KinematicQP
    k_star: float


def _set_key(cfg: RunConfig) -> tuple:
    st = cfg.settings
    return (cfg.robot.name, cfg.path, cfg.robot.q0, cfg.velocity_limit, st.control_dt, st.epsilon)


def instance_sets(suite: Suite) -> dict[str, RunConfig]:
    """Distinct (robot, path, limits, start) combinations of the suite → a representative
    run config for each, keyed by a readable set id."""
    out: dict[str, RunConfig] = {}
    seen: set[tuple] = set()
    for cfg in (r for r in suite.runs if not r.sweep_axis):  # sweeps: the nominal sets only
        key = _set_key(cfg)
        if key in seen:
            continue
        seen.add(key)
        vl = "robot" if cfg.velocity_limit is None else f"{np.max(cfg.velocity_limit):g}"
        set_id = f"{cfg.robot.name}-{cfg.path.name}-vl{vl}"
        if set_id in out:
            set_id += "-" + hashlib.sha256(repr(key).encode()).hexdigest()[:6]
        out[set_id] = cfg
    return out


def make_instances(suite: Suite) -> list[Instance]:
    """The suite's snapshot instances (deterministic: same suite → same instances)."""
    spec = suite.snapshots
    instances: list[Instance] = []
    if spec.rollout_instances == 0 and spec.random_instances == 0:
        return instances
    for set_id, cfg in instance_sets(suite).items():
        robot = cfg.robot.load()
        q0 = cfg.start_pose(robot)
        upper = cfg.velocity_limits(robot)
        path = cfg.path.build(robot.position(q0))
        if spec.rollout_instances:
            # the exact solver's noise-free rollout with the set's settings
            res = simulate(robot, path, make_controller("exact"), cfg.settings, None, q0, 0, upper)
            tr = res.trace
            idx = np.unique(np.linspace(0, len(tr) - 1, spec.rollout_instances).round().astype(int))
            theta = tr[[c for c in tr.columns if c.startswith("theta_")]].to_numpy()
            for j, i in enumerate(idx):
                J = robot.jacobian(theta[i])
                qp = KinematicQP(
                    J, path.velocity(min(tr["s"].iat[i], path.S - 1e-9)), -upper, upper
                )
                instances.append(_instance(f"{set_id}-roll-{j:03d}", set_id, cfg, "rollout", qp))
        if spec.random_instances:
            seed = int(hashlib.sha256(set_id.encode()).hexdigest()[:8], 16)
            rng = np.random.default_rng(seed)
            speed = float(
                np.mean(
                    np.linalg.norm(
                        path.velocity(np.linspace(0, path.S, 64, endpoint=False)), axis=1
                    )
                )
            )
            j = 0
            while j < spec.random_instances:
                q = robot.random_configuration(rng)
                d = rng.normal(size=3)
                qp = KinematicQP(robot.jacobian(q), speed * d / np.linalg.norm(d), -upper, upper)
                inst = _instance(f"{set_id}-rand-{j:03d}", set_id, cfg, "random", qp)
                if math.isfinite(inst.k_star) and inst.k_star > 0:
                    instances.append(inst)
                    j += 1
    return instances


def _instance(iid: str, set_id: str, cfg: RunConfig, source: str, qp: KinematicQP) -> Instance:
    ref = solve_reference(qp)
    return Instance(
        iid,
        set_id,
        cfg.robot.name,
        cfg.path.name,
        source,
        qp,
        ref.k if ref.status == "optimal" else math.nan,
    )


def run_snapshots(
    suite: Suite, solver: str, instances: list[Instance], profile: Profile | str | None = None
) -> pd.DataFrame:
    """Every instance with ``solver``, cold and warm; one row per (instance, mode).

    ``profile`` overrides the suite's profile (a name, a file or a :class:`Profile`)."""
    prof = suite.profile if profile is None else load_profile(profile)
    tol = prof.tolerance
    eps = suite.epsilon
    rows = []
    by_set: dict[str, list[Instance]] = {}
    for inst in instances:
        by_set.setdefault(inst.set_id, []).append(inst)
    if instances:  # one untimed solve first: JIT compilation and imports are not solve time
        _solve_one(
            suite, make_controller(solver, prof, eps), instances[0], "cold", True, tol, prof.name
        )
    for mode in MODES:
        for set_insts in by_set.values():
            ctrl = make_controller(solver, prof, eps)
            # warm mode follows the rollout's order; random states are unrelated: cold only
            seq = set_insts if mode == "cold" else [i for i in set_insts if i.source == "rollout"]
            for j, inst in enumerate(seq):
                cold = mode == "cold" or j == 0
                rows.append(_solve_one(suite, ctrl, inst, mode, cold, tol, prof.name))
    return pd.DataFrame(rows)


def _keys(suite: str, inst: Instance, solver: str, profile: str, mode: str) -> dict:
    """The key columns of a snapshot row (open loop: noise-free, no channel) and the
    instance's size (``n_joints``, ``task_dim``: J's columns and rows)."""
    m, n = inst.qp.J.shape
    return {
        "run_id": "",
        "suite": suite,
        "robot": inst.robot,
        "path": inst.path,
        "noise": "none",
        "channel": "",
        "instance_id": inst.instance_id,
        "source": inst.source,
        "solver": solver,
        "profile": profile,
        "mode": mode,
        "n_joints": n,
        "task_dim": m,
    }


def _solve_one(
    suite: Suite, ctrl, inst: Instance, mode: str, cold: bool, tol: float, profile: str
) -> dict:
    row = _keys(suite.name, inst, ctrl.name, profile, mode)
    row.update(
        ctrl.snapshot(inst.qp, inst.k_star, tol, cold=cold, budget_eps=suite.snapshots.budget_eps)
    )
    row["run_id"] = hashlib.sha256(
        f"{suite.name}|{inst.instance_id}|{ctrl.name}|{profile}|{mode}".encode()
    ).hexdigest()[:12]
    return row


# -- export ------------------------------------------------------------------------------------

EXPORT_FORMATS = ("qpbenchmark", "npz")


def export_instances(instances: list[Instance], fmt: str, out: Path) -> Path:
    """Write the instances as a qpbenchmark Parquet problem list (one file; columns P, q, G,
    h, A, b, lb, ub, name; matrices flattened row-major) or as qpsolvers ``.npz`` files (one
    per instance, in the folder ``out``; :func:`npz_arrays`)."""
    if fmt not in EXPORT_FORMATS:
        raise ToknetError(f"unknown export format {fmt!r}; known: {', '.join(EXPORT_FORMATS)}")
    if not instances:
        raise ToknetError("the suite defines no snapshot instances ([snapshots] section)")
    out = Path(out)
    if fmt == "npz" and out.exists() and not out.is_dir():
        raise ToknetError(f"--out {out} is an existing file; npz export writes a folder")
    try:
        return _export(instances, fmt, out)
    except OSError as exc:
        raise ToknetError(f"cannot write {out}: {exc.strerror or exc}") from None


def _export(instances: list[Instance], fmt: str, out: Path) -> Path:
    if fmt == "qpbenchmark":
        rows = {key: [] for key in ("P", "q", "G", "h", "A", "b", "lb", "ub", "name")}
        for inst in instances:
            pb = inst.qp.to_problem()
            for key in ("P", "q", "A", "b", "lb", "ub"):
                rows[key].append(np.asarray(getattr(pb, key), dtype=float).flatten())
            rows["G"].append(None)
            rows["h"].append(None)
            rows["name"].append(inst.instance_id)
        if out.suffix != ".parquet":
            out = out.with_suffix(".parquet") if not out.is_dir() else out / "problems.parquet"
        out.parent.mkdir(parents=True, exist_ok=True)
        pd.DataFrame(rows).to_parquet(out, engine="pyarrow", index=False)
        return out
    out.mkdir(parents=True, exist_ok=True)
    for inst in instances:
        np.savez(out / f"{inst.instance_id}.npz", **npz_arrays(inst.qp))
    return out


def npz_arrays(qp: KinematicQP) -> dict[str, np.ndarray]:
    """The arrays of ``qpsolvers.Problem.save`` (P, q, G, h, A, b, lb, ub) as plain float
    arrays: (5) has no inequality rows, so G is (0, n+1) and h is (0,), not ``None`` (whose
    object arrays a plain ``np.load``, ``allow_pickle=False``, cannot read).
    ``qpsolvers.Problem.load`` reads them back."""
    pb = qp.to_problem()
    n1 = pb.q.size
    arrays = {key: np.asarray(getattr(pb, key), dtype=float)
              for key in ("P", "q", "A", "b", "lb", "ub")}
    return {**arrays, "G": np.zeros((0, n1)), "h": np.zeros(0)}


def failed_snapshot_table(task, reason: str) -> bytes:
    """Parquet rows (one per instance and mode) for a snapshot task that produced nothing."""
    from ..columns import SNAPSHOT_COLUMNS
    from ..results.store import parquet_bytes
    from .stamp import run_versions

    rows = []
    for inst in task.instances:
        for mode in MODES if inst.source == "rollout" else ("cold",):
            row = _keys(task.suite.name, inst, task.solver, task.suite.profile.name, mode)
            row.update(k_star=inst.k_star, status="failed", success=False, reason=reason,
                       failure_cause="error",  # the task crashed: an exception
                       **run_versions(task.solver))
            rows.append(row)
    return parquet_bytes(pd.DataFrame(rows).reindex(columns=list(SNAPSHOT_COLUMNS)))
