"""The results folder: records written atomically, CSVs rebuilt from them (docs/design.md §7).

Layout of a results folder::

    records/runs/<run_id>.json          one per finished run (keys, metrics, per-joint
                                        velocity_limits [rad/s]), atomic
    records/snapshots/<suite>__<solver>.parquet   one per (suite, solver) snapshot task
    traces/<run_id>.parquet             one row per control step
    runs.csv, snapshots.csv             rebuilt from the records (sorted, diff cleanly)
    breakdown.csv                       breakdown points of the swept runs (suites with
                                        sweeps only; docs/design.md §6)
    performance_profiles.csv            Dolan–Moré profiles of the snapshot instances and
                                        the closed-loop cases (docs/design.md §6)
    columns.csv                         column dictionary with units (and breakdown.csv's
                                        own columns when there is one)
    meta.json                           versions, CPU, date, git commit, per suite: digest,
                                        description, profile as it ran, display order
    index.html, pages/<run_id>.html     the report
"""

from __future__ import annotations

import functools
import io
import json
import math
import os
import platform
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..columns import (
    BREAKDOWN_COLUMNS,
    BY_NAME,
    DOC_COLUMNS,
    PROFILE_COLUMNS,
    RUN_COLUMNS,
    RUN_SORT,
    SNAPSHOT_COLUMNS,
    SNAPSHOT_SORT,
    TraceColumns,
)
from ..errors import ToknetError
from .breakdown import breakdown_table
from .judge import task_columns
from .perf_profiles import profile_table, run_profiles, snapshot_profiles
from .provenance import git_commit, git_dirty, package_version
from .stats import pareto

#: Record keys renamed since (old → new): a results folder written before reads as today's.
LEGACY_NAMES = {"valid": "solver_valid", "invalid_reason": "solver_invalid_reason"}

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def read_table(path: Path | str) -> pd.DataFrame:
    """A CSV table of a results folder (``runs.csv``, ``snapshots.csv``, ...) as written: only
    an empty cell is missing. pandas' default would also read the text ``null``, ``NA`` or
    ``None`` as missing, and with it a controller of that name (``null``)."""
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    stage_bytes(path, data).publish()


class StagedFile:
    """Bytes written durably (fsync) to a temporary file beside ``path``, not yet renamed to
    it: the slow half of :func:`atomic_write_bytes`; :meth:`publish` is the rename."""

    def __init__(self, path: Path, tmp: Path) -> None:
        self.path, self.tmp = path, tmp

    def publish(self) -> None:
        """Rename the temporary file to ``path`` (atomic)."""
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        """Remove the temporary file (``path`` is left as it was)."""
        self.tmp.unlink(missing_ok=True)


def stage_bytes(path: Path, data: bytes) -> StagedFile:
    """``data`` in a new temporary file in ``path``'s folder (mode ``0666 & ~umask``: mkstemp's
    0600 would keep a web server out), flushed to disk."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return StagedFile(path, Path(tmp))


#: The Parquet codec of traces and snapshot tables: LZ4 writes a trace in about half zstd's
#: time for ~13 % more bytes (docs/design.md §7); any codec reads back the same.
PARQUET_COMPRESSION = "lz4"


def parquet_bytes(df: pd.DataFrame, columns: TraceColumns | None = None) -> bytes:
    """``df`` as Parquet (:data:`PARQUET_COMPRESSION`), without its index: the file pandas'
    ``to_parquet(index=False)`` writes; dictionary encoding for the text columns only (a float
    trace column rarely repeats, and encoding it costs ~40 % of the write for no size gain).

    A frame of numeric and ``str`` columns (a trace) is converted in about a third of
    ``pyarrow.Table.from_pandas``'s time, to the same table: each column as ``from_pandas``
    converts it (NaN → null), from its NumPy array (the float ones as views of the frame's
    float block: :class:`~toknet_bench.loop.metrics.TraceColumns`) rather than a Series, and the
    pandas metadata, which depends on the names and dtypes only, made once per signature.
    Other frames (object or categorical columns, ``attrs``, non-text, repeated or named
    column labels) go through ``to_parquet``. ``columns``: ``df``'s :class:`TraceColumns`, when
    the caller has them. No column statistics are written (min/max/null
    counts per column chunk: a third of the write; nothing here filters on them)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = df.columns
    names, dtypes = tuple(cols), tuple(df.dtypes)
    simple = (not df.attrs and type(cols) is pd.Index and cols.name is None and cols.is_unique
              and all(isinstance(c, str) for c in names)
              and all((isinstance(t, np.dtype) and t.kind in "biuf")
                      or isinstance(t, pd.StringDtype) for t in dtypes))
    if simple:  # the text columns: the str ones (a numeric dtype is none)
        text = [c for c, t in zip(names, dtypes, strict=True) if isinstance(t, pd.StringDtype)]
    else:
        text = [str(c) for c, t in zip(names, dtypes, strict=True)
                if t == np.dtype(object) or pd.api.types.is_string_dtype(t)]
    options = {"compression": PARQUET_COMPRESSION, "use_dictionary": text,
               "write_statistics": False}
    if not simple:
        buf = io.BytesIO()
        df.to_parquet(buf, engine="pyarrow", index=False, **options)
        return buf.getvalue()
    floats = (columns or TraceColumns(df)).floats  # the float block's columns, in one call

    def column(name: str) -> object:
        if name in floats:
            return floats[name]
        s = df[name]
        return s.to_numpy() if isinstance(s.dtype, np.dtype) else s

    arrays = [pa.array(column(c), from_pandas=True) for c in names]
    table = pa.Table.from_arrays(arrays, names=list(names))
    table = table.replace_schema_metadata(_pandas_metadata(names, dtypes, cols.dtype))
    out = pa.BufferOutputStream()
    pq.write_table(table, out, **options)
    return out.getvalue().to_pybytes()


@functools.lru_cache(maxsize=64)
def _pandas_metadata(names: tuple, dtypes: tuple, names_dtype) -> dict:
    """The schema metadata ``from_pandas`` gives a frame of these column names (an unnamed
    ``pd.Index`` of dtype ``names_dtype``) and dtypes (numeric and ``str``: the metadata does
    not depend on the values)."""
    import pyarrow as pa

    empty = pd.DataFrame({n: pd.Series([], dtype=t) for n, t in zip(names, dtypes, strict=True)},
                         columns=pd.Index(list(names), dtype=names_dtype))
    return pa.Schema.from_pandas(empty, preserve_index=False).metadata


def _clean(value: Any) -> Any:
    """A JSON-safe copy of ``value``: NaN → null, ±inf → "inf"/"-inf", numpy → Python."""
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return _clean(value.tolist())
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

    def trace_path(self, run_id: str) -> Path:
        return self.trace_dir / f"{run_id}.parquet"

    def stage_trace(self, run_id: str, trace: bytes) -> StagedFile:
        """The trace of run ``run_id`` written durably but not yet in place (:meth:`save_run`
        renames it): a worker's trace is written while it still computes its record."""
        return stage_bytes(self.trace_path(run_id), trace)

    def save_run(self, record: dict, trace: bytes | StagedFile | None) -> None:
        """Trace first (its bytes, or the :meth:`stage_trace` file of this run, renamed into
        place), then the record: a record on disk means the run is complete."""
        if isinstance(trace, StagedFile):
            if trace.path != self.trace_path(record["run_id"]):
                raise ValueError(f"staged {trace.path.name} is not run {record['run_id']}'s")
            trace.publish()
        elif trace is not None:
            atomic_write_bytes(self.trace_path(record["run_id"]), trace)
        blob = json.dumps(_clean(record), sort_keys=True, indent=1)
        atomic_write_bytes(self.run_dir / f"{record['run_id']}.json", blob.encode())

    def stale_runs(self, suite: str, profile: str, keep: set[str]) -> list[tuple[Path, dict]]:
        """The record files (and records) of ``suite`` run with ``profile`` whose run_id is not
        in ``keep``: runs of another version of the suite file, which would otherwise mix into
        its tables (runs with another profile, and unreadable files, are not stale)."""
        out = []
        for p in self.run_dir.glob("*.json"):
            try:
                rec = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            stale = rec.get("run_id") not in keep and rec.get("profile") == profile
            if rec.get("suite") == suite and stale:
                out.append((p, rec))
        return out

    def prune_suite(self, suite: str, profile: str, keep: set[str]) -> int:
        """Remove the :meth:`stale_runs` records and their traces. Returns how many."""
        stale = self.stale_runs(suite, profile, keep)
        for p, rec in stale:
            self.trace_path(str(rec.get("run_id"))).unlink(missing_ok=True)
            p.unlink(missing_ok=True)
        return len(stale)

    def stale_snapshots(self, suite: str, keep_solvers: set[str]) -> list[Path]:
        """``suite``'s snapshot tables of solvers not in ``keep_solvers``."""
        keep = {self.snapshot_path(suite, s).name for s in keep_solvers}
        return [p for p in self.snap_dir.glob(f"{suite}__*.parquet") if p.name not in keep]

    def prune_snapshots(self, suite: str, keep_solvers: set[str]) -> int:
        """Remove the :meth:`stale_snapshots` tables. Returns how many."""
        stale = self.stale_snapshots(suite, keep_solvers)
        for p in stale:
            p.unlink(missing_ok=True)
        return len(stale)

    def run_records(self) -> pd.DataFrame:
        rows = []
        for p in sorted(self.run_dir.glob("*.json")):
            rec = json.loads(p.read_text())
            for old, new in LEGACY_NAMES.items():  # a record written before the rename
                if old in rec and new not in rec:
                    rec[new] = rec.pop(old)
            rows.append(rec)
        df = (
            pd.DataFrame(rows, columns=list(RUN_COLUMNS))
            if rows
            else pd.DataFrame(columns=list(RUN_COLUMNS))
        )
        for col in df.columns:  # pandas ≥ 3 gives an all-text column the "str" dtype
            if df[col].dtype == object or pd.api.types.is_string_dtype(df[col].dtype):
                df[col] = df[col].replace({"inf": math.inf, "-inf": -math.inf})
        return df

    def trace(self, run_id: str) -> pd.DataFrame:
        return pd.read_parquet(self.trace_path(run_id))

    # -- snapshots -----------------------------------------------------------------------------
    def snapshot_path(self, suite: str, solver: str) -> Path:
        safe = solver.replace(":", "_").replace("/", "_")
        return self.snap_dir / f"{suite}__{safe}.parquet"

    def has_snapshots(self, suite: str, solver: str) -> bool:
        return self.snapshot_path(suite, solver).is_file()

    def snapshot_solver_version(self, suite: str, solver: str) -> str:
        """The ``solver_version`` of ``solver``'s snapshot table of ``suite`` ("" when the
        table has none, or cannot be read)."""
        import pyarrow.parquet as pq

        try:
            col = pq.read_table(self.snapshot_path(suite, solver), columns=["solver_version"])
        except (OSError, KeyError, ValueError):  # missing, unreadable, without the column
            return ""
        values = col.column(0).drop_null().to_pylist() if col.num_rows else []
        return str(values[0]) if values else ""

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
        """Rebuild runs.csv, snapshots.csv and columns.csv from the records (sorted by keys),
        breakdown.csv when some runs are swept (removed when none is) and
        performance_profiles.csv when there is a profile (removed when not). The task's
        judgement (``meets_task``, ``task_reason``, with each suite's tolerances in meta.json)
        and the time-accuracy front (``pareto``) are decided here, from the records."""
        runs = self.run_table()
        snaps = self.snapshot_records()
        if len(snaps):
            snaps = snaps.sort_values(list(SNAPSHOT_SORT), kind="stable")
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self.root / "runs.csv", runs.to_csv(index=False).encode())
        atomic_write_bytes(self.root / "snapshots.csv", snaps.to_csv(index=False).encode())
        rows = [(n, BY_NAME[n].unit, BY_NAME[n].meaning) for n in DOC_COLUMNS]
        if self._write_breakdown(runs):
            rows += [
                (n, u, f"breakdown.csv: {m}") for n, u, m in BREAKDOWN_COLUMNS if n not in BY_NAME
            ]
        if self._write_profiles(runs, snaps):
            rows += [(n, u, f"performance_profiles.csv: {m}") for n, u, m in PROFILE_COLUMNS
                     if n not in BY_NAME]
        doc = pd.DataFrame(rows, columns=["column", "unit", "meaning"])
        atomic_write_bytes(self.root / "columns.csv", doc.to_csv(index=False).encode())
        return runs, snaps

    def run_table(self) -> pd.DataFrame:
        """runs.csv's rows from the records, sorted by keys, with the task's judgement
        (``meets_task``, ``task_reason``: each suite's tolerances in meta.json) and the
        time-accuracy front (``pareto``) decided here."""
        runs = self.run_records()
        if len(runs):
            runs = runs.sort_values(list(RUN_SORT), kind="stable")
        runs = task_columns(runs, self.meta()["suites"])
        runs["pareto"] = pareto(runs)
        return runs

    def _write_breakdown(self, runs: pd.DataFrame) -> bool:
        """Write breakdown.csv from ``runs`` and meta.json's thresholds; True when written."""
        thresholds = {n: e.get("breakdown") or {} for n, e in self.meta()["suites"].items()}
        table = breakdown_table(runs, thresholds)
        path = self.root / "breakdown.csv"
        if not len(table):
            path.unlink(missing_ok=True)
            return False
        atomic_write_bytes(path, table.to_csv(index=False).encode())
        return True

    def _write_profiles(self, runs: pd.DataFrame, snaps: pd.DataFrame) -> bool:
        """Write performance_profiles.csv (:mod:`.perf_profiles`: the snapshot instances' and
        the closed-loop cases' profiles, solvers in each suite's display order); True when
        written (removed when there is no profile)."""
        orders = {n: list((e.get("order") or {}).get("solvers") or [])
                  for n, e in self.meta()["suites"].items()}
        table = profile_table(snapshot_profiles(snaps, orders) + run_profiles(runs, orders))
        path = self.root / "performance_profiles.csv"
        if not len(table):
            path.unlink(missing_ok=True)
            return False
        atomic_write_bytes(path, table.to_csv(index=False).encode())
        return True

    # -- meta ----------------------------------------------------------------------------------
    def write_meta(self, suites: dict[str, dict], machine_speed: dict | None = None) -> dict:
        """meta.json: versions, CPU, date, git commit, the machine speed figure of this run
        (``machine_speed``, :func:`~toknet_bench.results.provenance.speed_figure`; the previous
        one is kept when None) and what the report shows of each suite, merged with the suites
        already there (a suite's entry is replaced whole)::

            {"digest", "description", "source",
             "profile": {"name", "tolerance", "time_limit_s", "description", "solvers"},
             "order": {"robots", "paths", "noise", "solvers"}}
        """
        old = self.meta()
        meta = collect_meta()
        meta["suites"] = {**old.get("suites", {}), **suites}
        speed = machine_speed if machine_speed is not None else old.get("machine_speed")
        if speed is not None:
            meta["machine_speed"] = speed
        if "run_versions" in old:
            meta["run_versions"] = old["run_versions"]
        self._put_meta(meta)
        return meta

    def record_versions(self, runs: pd.DataFrame) -> dict:
        """Write into meta.json the versions the folder's runs were made with
        (``run_versions``): per solver its ``solver_version`` values, and the values of the
        other version columns over all runs; ``mixed`` lists the columns with more than one
        value (a solver's: more than one for that solver). Returns ``run_versions``."""
        from ..columns import PROVENANCE_COLUMNS

        def values(col: pd.Series) -> list[str]:
            return sorted({str(v) for v in col if isinstance(v, str) and v})

        out: dict[str, Any] = {}
        if len(runs):
            out["solver_version"] = {str(solver): values(group["solver_version"])
                                     for solver, group in runs.groupby("solver", sort=True)}
            for c in PROVENANCE_COLUMNS[1:]:
                out[c] = values(runs[c])
        mixed = [c for c, v in out.items()
                 if (len(v) > 1 if isinstance(v, list) else any(len(x) > 1 for x in v.values()))]
        out["mixed"] = mixed
        meta = self.meta()
        meta["run_versions"] = out
        self._put_meta(meta)
        return out

    def _put_meta(self, meta: dict) -> None:
        blob = json.dumps(_clean(meta), indent=1, sort_keys=True)
        atomic_write_bytes(self.root / "meta.json", blob.encode())

    def meta(self) -> dict:
        """meta.json (``{}`` when absent) with every ``suites`` entry a dict: the digest string
        of a folder written before the entries were dicts becomes ``{"digest": ...}`` (no
        profile, no order)."""
        path = self.root / "meta.json"
        meta = json.loads(path.read_text()) if path.is_file() else {}
        meta["suites"] = {
            name: entry if isinstance(entry, dict) else {"digest": str(entry)}
            for name, entry in meta.get("suites", {}).items()
        }
        return meta

    def tuning(self) -> dict:
        """``tuning.json`` (written by ``toknet-bench tune --results DIR``): solver → its entry
        (``changed``, ``settings``, ``default``/``tuned`` snapshot figures, ``closed_loop``);
        ``{}`` when the folder has none or it cannot be read."""
        path = self.root / "tuning.json"
        try:
            data = json.loads(path.read_text()) if path.is_file() else {}
        except (OSError, ValueError):
            return {}
        entries = data.get("solvers", []) if isinstance(data, dict) else []
        return {e["solver"]: e for e in entries if isinstance(e, dict) and "solver" in e}

    def run_record(self, run_id: str) -> dict | None:
        """The record of run ``run_id`` (``records/runs/<run_id>.json``): the runs.csv row and
        ``velocity_limits``, the per-joint limits [rad/s]; ``None`` when there is none."""
        path = self.run_dir / f"{run_id}.json"
        if not path.is_file():
            return None
        return json.loads(path.read_text())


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


def collect_meta() -> dict:
    versions = {name: package_version(name) or None for name in _PACKAGES}
    return {
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu": _cpu(),
        "cpu_count": os.cpu_count(),
        "git_commit": git_commit(),
        "git_dirty": git_dirty(),
        "versions": versions,
    }
