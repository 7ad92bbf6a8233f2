"""The results folder: records written atomically, CSVs rebuilt from them (DESIGN §7).

Layout of a results folder::

    records/runs/<run_id>.json          one per finished run (keys + metrics), atomic
    records/snapshots/<suite>__<solver>.parquet   one per (suite, solver) snapshot task
    traces/<run_id>.parquet             one row per control step
    runs.csv, snapshots.csv             rebuilt from the records (sorted, diff cleanly)
    columns.csv                         column dictionary with units
    meta.json                           versions, CPU, date, git commit, suite hashes
    index.html, pages/<run_id>.html     the report
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import subprocess
import tempfile
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import pandas as pd

from .errors import ToknetError
from .metrics import RUN_METRICS

#: Run keys of runs.csv (DESIGN §7), in order.
RUN_KEYS = ("run_id", "suite", "robot", "path", "noise", "channel", "seed", "solver", "profile")
#: Extra columns of runs.csv after the DESIGN §6 metrics.
RUN_EXTRA = (
    "reason",
    "kstar_checks",
    "kstar_disagreements",
    "kstar_check_max_rel_diff",
    "harness_overhead_us_median",
    "s_final",
    "velocity_limit",
)
RUN_COLUMNS = (*RUN_KEYS, *RUN_METRICS, *RUN_EXTRA)
SNAPSHOT_COLUMNS = (
    "run_id",
    "suite",
    "robot",
    "path",
    "noise",
    "channel",
    "instance_id",
    "source",
    "solver",
    "profile",
    "mode",
    "k",
    "k_star",
    "k_gap",
    "primal_residual",
    "dual_residual",
    "duality_gap",
    "solve_time_s",
    "build_time_s",
    "iterations",
    "status",
    "success",
    "reason",
    "settle_time_eps",
    "settle_time_s",
)
#: Text columns of snapshots.csv (everything else is numeric or boolean).
SNAPSHOT_STRING_COLUMNS = (
    "run_id",
    "suite",
    "robot",
    "path",
    "noise",
    "channel",
    "instance_id",
    "source",
    "solver",
    "profile",
    "mode",
    "status",
    "reason",
)
#: Timing columns: they differ between otherwise identical runs.
TIMING_COLUMNS = (
    "solve_time_median_s",
    "solve_time_p95_s",
    "build_time_median_s",
    "wall_s",
    "harness_overhead_us_median",
    "solve_time_s",
    "build_time_s",
)

#: Column dictionary: name → (unit, meaning). Written to columns.csv.
COLUMN_DOC: dict[str, tuple[str, str]] = {
    "run_id": ("", "hash of the run's whole configuration (12 hex digits)"),
    "suite": ("", "suite name"),
    "robot": ("", "robot name"),
    "path": ("", "path name in the suite"),
    "noise": ("", "noise case name in the suite"),
    "channel": ("", "noise channel: state | actuation | measurement"),
    "seed": ("", "seed of the controller's random initial state"),
    "solver": ("", "solver name"),
    "profile": ("", "solver settings profile"),
    "status": ("", "completed | timeout | failed (runs); solver status (snapshots)"),
    "task_time_s": ("s", "time at which the path parameter s reached S (NaN if not)"),
    "k_opt_mean": ("-", "mean over steps of k_applied / k*(theta), k* exact at the true state"),
    "k_opt_min": ("-", "minimum over steps of k_applied / k*(theta)"),
    "pos_err_max_m": ("m", "max of ||r_d(s) - r(theta)||"),
    "pos_err_rms_m": ("m", "root mean square of ||r_d(s) - r(theta)||"),
    "vel_violation_max": (
        "rad/s",
        "largest excursion of an applied joint velocity beyond its limits",
    ),
    "eq_residual_max": ("m/s", "max ||J thetadot - k rdot_d - b||_inf of the command"),
    "solve_time_median_s": ("s", "median solver-only time per control step"),
    "solve_time_p95_s": ("s", "95th percentile solver-only time per control step"),
    "build_time_median_s": ("s", "median QP build/update time per control step"),
    "failures": ("", "control steps whose solve failed"),
    "steps": ("", "control steps run"),
    "wall_s": ("s", "wall time of the run (simulation loop)"),
    "reason": ("", "why the run or the solve failed ('' otherwise)"),
    "kstar_checks": ("", "steps where k* was cross-checked by the second exact method"),
    "kstar_disagreements": ("", "cross-checks where DAQP and HiGHS disagreed (> 1e-9 relative)"),
    "kstar_check_max_rel_diff": ("-", "largest relative difference seen in the cross-checks"),
    "harness_overhead_us_median": ("us", "median time per step outside solver and k* reference"),
    "s_final": ("s", "path parameter at the end of the run"),
    "velocity_limit": ("rad/s", "largest joint velocity limit of the run (symmetric ±)"),
    "instance_id": ("", "snapshot instance id (= 'name' in the qpbenchmark export)"),
    "source": ("", "instance source: rollout (exact rollout states) | random"),
    "mode": ("", "cold (solver reset per instance) | warm (warm-started from the previous)"),
    "k": ("-", "speed factor of the answer"),
    "k_star": ("-", "exact optimum k* (LP, DAQP with vertex purification)"),
    "k_gap": ("-", "(k* - k) / k*"),
    "primal_residual": ("-", "max of bound violation and ||Upsilon w - b||_inf"),
    "dual_residual": (
        "-",
        "qpsolvers' dual residual (networks: ||xi||_inf); NaN without multipliers",
    ),
    "duality_gap": ("-", "qpsolvers' duality gap; NaN without multipliers"),
    "solve_time_s": ("s", "solver-only time (networks: wall time of the snapshot integration)"),
    "build_time_s": ("s", "problem build/update time"),
    "iterations": ("", "solver iterations (networks: fine integration steps)"),
    "success": (
        "",
        "residuals and |k_gap| under the profile's tolerance (and the solver claims success)",
    ),
    "settle_time_eps": ("epsilon", "networks: simulated time to settle, in units of epsilon"),
    "settle_time_s": ("s", "networks: simulated time to settle"),
}


_UMASK = os.umask(0o022)
os.umask(_UMASK)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600 would keep a web server out
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def parquet_bytes(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, engine="pyarrow", index=False, compression="zstd")
    return buf.getvalue()


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if hasattr(value, "item"):
        return _clean(value.item())
    return value


class ResultsStore:
    """A results folder on disk."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.run_dir = self.root / "records" / "runs"
        self.snap_dir = self.root / "records" / "snapshots"
        self.trace_dir = self.root / "traces"

    @classmethod
    def open_existing(cls, root: str | Path) -> ResultsStore:
        store = cls(root)
        if not store.root.is_dir():
            raise ToknetError(f"results folder does not exist: {store.root}")
        if not store.run_dir.is_dir() and not (store.root / "runs.csv").is_file():
            raise ToknetError(
                f"not a toknet-bench results folder (no records/ or runs.csv): {store.root}"
            )
        return store

    # -- runs ----------------------------------------------------------------------------------
    def has_run(self, run_id: str) -> bool:
        return (self.run_dir / f"{run_id}.json").is_file()

    def save_run(self, record: dict, trace: bytes | None) -> None:
        """Trace first, then the record: a record on disk means the run is complete."""
        if trace is not None:
            atomic_write_bytes(self.trace_dir / f"{record['run_id']}.parquet", trace)
        blob = json.dumps({k: _clean(v) for k, v in record.items()}, sort_keys=True, indent=1)
        atomic_write_bytes(self.run_dir / f"{record['run_id']}.json", blob.encode())

    def prune_suite(self, suite: str, profile: str, keep: set[str]) -> int:
        """Remove the records and traces of ``suite`` run with ``profile`` whose run_id is not
        in ``keep``: runs of an earlier version of the suite file, which would otherwise mix
        into its tables (runs with another profile are kept). Returns how many were removed."""
        removed = 0
        for p in self.run_dir.glob("*.json"):
            try:
                rec = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            stale = rec.get("run_id") not in keep and rec.get("profile") == profile
            if rec.get("suite") == suite and stale:
                (self.trace_dir / f"{rec.get('run_id')}.parquet").unlink(missing_ok=True)
                p.unlink(missing_ok=True)
                removed += 1
        return removed

    def prune_snapshots(self, suite: str, keep_solvers: set[str]) -> int:
        """Remove ``suite``'s snapshot tables of solvers not in ``keep_solvers``."""
        keep = {self.snapshot_path(suite, s).name for s in keep_solvers}
        stale = [p for p in self.snap_dir.glob(f"{suite}__*.parquet") if p.name not in keep]
        for p in stale:
            p.unlink(missing_ok=True)
        return len(stale)

    def run_records(self) -> pd.DataFrame:
        rows = []
        for p in sorted(self.run_dir.glob("*.json")):
            rows.append(json.loads(p.read_text()))
        df = (
            pd.DataFrame(rows, columns=list(RUN_COLUMNS))
            if rows
            else pd.DataFrame(columns=list(RUN_COLUMNS))
        )
        for col in df.columns:
            if df[col].dtype == object:
                df[col] = df[col].replace({"inf": math.inf, "-inf": -math.inf})
        return df

    def trace(self, run_id: str) -> pd.DataFrame:
        return pd.read_parquet(self.trace_dir / f"{run_id}.parquet")

    # -- snapshots -----------------------------------------------------------------------------
    def snapshot_path(self, suite: str, solver: str) -> Path:
        safe = solver.replace(":", "_").replace("/", "_")
        return self.snap_dir / f"{suite}__{safe}.parquet"

    def has_snapshots(self, suite: str, solver: str) -> bool:
        return self.snapshot_path(suite, solver).is_file()

    def save_snapshots(self, suite: str, solver: str, table: bytes) -> None:
        atomic_write_bytes(self.snapshot_path(suite, solver), table)

    def snapshot_records(self) -> pd.DataFrame:
        parts = [pd.read_parquet(p) for p in sorted(self.snap_dir.glob("*.parquet"))]
        parts = [p for p in parts if len(p)]
        if not parts:
            return pd.DataFrame(columns=list(SNAPSHOT_COLUMNS))
        return pd.concat(parts, ignore_index=True).reindex(columns=list(SNAPSHOT_COLUMNS))

    # -- tables --------------------------------------------------------------------------------
    def rebuild_tables(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Rebuild runs.csv, snapshots.csv and columns.csv from the records (sorted by keys)."""
        runs = self.run_records()
        if len(runs):
            runs = runs.sort_values(
                ["suite", "robot", "path", "noise", "channel", "seed", "solver", "run_id"],
                kind="stable",
            )
        snaps = self.snapshot_records()
        if len(snaps):
            snaps = snaps.sort_values(["suite", "solver", "mode", "instance_id"], kind="stable")
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self.root / "runs.csv", runs.to_csv(index=False).encode())
        atomic_write_bytes(self.root / "snapshots.csv", snaps.to_csv(index=False).encode())
        doc = pd.DataFrame(
            [(name, unit, text) for name, (unit, text) in COLUMN_DOC.items()],
            columns=["column", "unit", "meaning"],
        )
        atomic_write_bytes(self.root / "columns.csv", doc.to_csv(index=False).encode())
        return runs, snaps

    # -- meta ----------------------------------------------------------------------------------
    def write_meta(self, suites: dict[str, str]) -> dict:
        """meta.json: versions, CPU, date, git commit, and {suite: digest} (merged)."""
        path = self.root / "meta.json"
        old = json.loads(path.read_text()) if path.is_file() else {}
        meta = collect_meta()
        meta["suites"] = {**old.get("suites", {}), **suites}
        atomic_write_bytes(path, json.dumps(meta, indent=1, sort_keys=True).encode())
        return meta


_PACKAGES = (
    "toknet-bench",
    "numpy",
    "scipy",
    "pandas",
    "pyarrow",
    "pin",
    "example-robot-data",
    "qpsolvers",
    "osqp",
    "clarabel",
    "proxsuite",
    "cvxpy",
    "daqp",
    "highspy",
    "piqp",
    "scs",
    "quadprog",
    "numba",
    "plotly",
    "jinja2",
    "dask",
    "distributed",
)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            timeout=5,
        )
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def collect_meta() -> dict:
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu(),
        "cpu_count": os.cpu_count(),
        "git_commit": _git_commit(),
        "versions": versions,
    }
