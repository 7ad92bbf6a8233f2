"""``toknet-bench compare A B``: what changed between two results folders of one suite.

Rows of the two folders are matched on the columns that say what was run: columns.py's key
columns (without ``run_id`` and ``profile``, which differ by design between two profiles;
``profile`` too when a folder holds several) and its ``config`` columns (the swept values).
Every other column is judged by its schema entry (docs/design.md §7):

- a result column (neither timing nor provenance) changed when its integers or flags differ,
  its floats differ by more than ``FLOAT_RTOL`` relative (``FLOAT_ATOL`` absolute near 0;
  NaN equals NaN), or its texts differ but for the numbers in them, which are floats so; the
  rows of a solver known not to be bit-reproducible (:data:`NOT_REPRODUCIBLE`) to its stated
  tolerance, and the output names those solvers;
- a timing column is a ratio B/A, raw and divided by the ratio of the two folders' machine
  speed figures (meta.json) when both are stable (else raw, with a note); it is flagged
  when the (normalized) ratio leaves the band of its own run-to-run scatter:
  ``exp(±max(3 σ, log TIMING_FLOOR))``, σ the robust spread (1.4826·MAD) of the column's
  log(B/A) about each solver's median (:func:`_judged_timings`);
- a provenance column (a package version, the commit) is listed when it differs, never judged.

The exit status is 1 when a result column changed (``fail_on_timing``: a flagged timing too),
0 otherwise; folders of different suites or unreadable ones raise :class:`ToknetError`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from ..columns import BY_NAME, RUN_COLUMNS, SNAPSHOT_COLUMNS
from ..errors import ToknetError
from ..results.store import ResultsStore, atomic_write_bytes, read_table


class Tolerance(NamedTuple):
    """How close two result cells must be: floats (and the numbers inside texts) to ``rtol``
    relative [-] with an absolute floor ``atol``, counts to ``rtol`` relative with a floor of
    ``counts`` (0: exactly)."""

    rtol: float
    atol: float
    counts: float = 0.0


#: Relative tolerance of float result columns [-], and its absolute floor near 0.
FLOAT_RTOL = 1e-9
FLOAT_ATOL = 1e-12
STRICT = Tolerance(FLOAT_RTOL, FLOAT_ATOL)
#: Solver packages known not to be bit-reproducible run to run (docs/design.md §8) and the
#: tolerance their rows' result columns are compared to. ProxQP's last-bit differences grow in
#: the closed loop: four pairs of identical runs of the robots suite differed in 109-284 cells,
#: all of proxqp's and proxqp-native's rows, by at most 1.3 % relative (a closed-loop run's
#: k_excess_max, 1.502e-3 → 1.483e-3), 4.4e-4 in the snapshots, 2.7e-9 absolute below 1e-6,
#: and in the count of failed steps of a run by one (39 → 38, 13 → 12); no verdict changed.
#: 5 % relative (4 times that), 1e-8 absolute (1 % of the default verification tolerance,
#: 1e-6, that residuals and gaps are judged against), counts ±1.
NOT_REPRODUCIBLE = {"proxsuite": Tolerance(5e-2, 1e-8, 1.0)}
#: The smallest timing band: a ratio within [1/1.5, 1.5] is never flagged (the run-to-run
#: scatter of single runs of the quick suite on one idle machine, docs/design.md §7).
TIMING_FLOOR = 1.5
#: Rows a timing column needs before its scatter widens its band.
MIN_SCATTER_ROWS = 3
#: A number inside a text: a reason's measured figure (``duality_gap 9.02e-06 > tol 1e-06``).
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
#: Columns that identify a row but differ by design between the two folders.
_UNMATCHED = ("run_id", "profile")


@dataclass
class Folder:
    """One results folder as compare reads it."""

    root: Path
    meta: dict
    tables: dict[str, pd.DataFrame]

    @property
    def suites(self) -> list[str]:
        """The suites the folder holds (meta.json's, else the tables')."""
        names = set(self.meta.get("suites", {}))
        for df in self.tables.values():
            names |= {str(s) for s in df.get("suite", pd.Series(dtype=str)).dropna()}
        return sorted(names)

    @property
    def speed(self) -> dict:
        """meta.json's ``machine_speed`` ({} when the folder has none)."""
        speed = self.meta.get("machine_speed")
        return speed if isinstance(speed, dict) else {}

    @property
    def speed_s(self) -> float:
        """meta.json's machine speed figure [s] (NaN when the folder has none)."""
        value = self.speed.get("speed_s")
        return float(value) if isinstance(value, int | float) else math.nan

    @property
    def speed_unstable(self) -> str:
        """Why the machine speed figure cannot normalize timings ("" when it is stable: at
        least two measurements within ``provenance.SPEED_STABLE``)."""
        from ..results.provenance import SPEED_STABLE

        speed = self.speed
        if math.isnan(self.speed_s):
            return "no machine speed figure"
        if "stable" not in speed:
            return "its figure has no spread: written before spreads were measured"
        n = len(speed.get("measurements") or [])
        if speed.get("single") or n < 2:
            return (f"{speed.get('single') or 1} of its runs measured the figure once only "
                    "(interrupted?): unconfirmed")
        if not speed["stable"]:
            return (f"its {n} measurements confirm the figure to {100 * speed['spread']:.1f} % "
                    f"only (stable: within {100 * SPEED_STABLE:g} %)")
        return ""


def load_folder(path: str | Path) -> Folder:
    """Read a results folder (one-line :class:`ToknetError` when it cannot be read)."""
    store = ResultsStore.open_existing(path)
    try:
        meta = store.meta()
        if store.run_dir.is_dir():
            runs = store.run_table()  # the records with the task's judgement and the front
        else:
            runs = read_table(store.root / "runs.csv")
        snaps = store.snapshot_records()
    except (OSError, ValueError, KeyError) as exc:
        raise ToknetError(f"cannot read results folder {store.root}: {exc}") from None
    return Folder(store.root, meta, {"runs": runs, "snapshots": snaps})


def _columns(table: str) -> list[str]:
    return list(RUN_COLUMNS if table == "runs" else SNAPSHOT_COLUMNS)


def match_columns(table: str) -> list[str]:
    """The columns that match a row of ``table`` in A to one in B (schema-driven)."""
    return [c for c in _columns(table)
            if (BY_NAME[c].key or BY_NAME[c].config) and c not in _UNMATCHED]


def kind(column: str) -> str:
    """How compare judges ``column``: ``timing``, ``provenance`` or ``result``."""
    c = BY_NAME[column]
    return "timing" if c.timing else "provenance" if c.provenance else "result"


def _missing(v: object) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA or v == ""


def tolerance(solver_version: str) -> Tolerance:
    """The :class:`Tolerance` of a row's result columns from its ``solver_version`` (the
    packages that solved it, as recorded: ``"proxsuite 0.7.2"``, ``"cvxpy 1.7.1 + scs
    3.2.7"``): :data:`NOT_REPRODUCIBLE`'s for a row of such a package, else :data:`STRICT`."""
    for part in str(solver_version).split(" + "):
        tol = NOT_REPRODUCIBLE.get(part.split(" ")[0])
        if tol is not None:
            return tol
    return STRICT


def same(column: str, a: object, b: object, tol: Tolerance = STRICT) -> bool:
    """Whether a result or provenance cell is unchanged to ``tol``: floats and counts, and
    texts equal but for the numbers in them, which are floats so; flags exactly."""
    if _missing(a) or _missing(b):
        return _missing(a) and _missing(b)
    if BY_NAME[column].dtype == "float":
        return _close(float(a), float(b), tol.rtol, tol.atol)
    if BY_NAME[column].dtype == "bool":
        return str(a).lower() == str(b).lower()
    if BY_NAME[column].dtype == "int":
        return _close(float(a), float(b), tol.rtol if tol.counts else 0.0, tol.counts)
    x, y = str(a), str(b)
    if x == y:
        return True
    nx, ny = _NUMBER.findall(x), _NUMBER.findall(y)  # a reason's figures, to the tolerance
    return (_NUMBER.sub("#", x) == _NUMBER.sub("#", y) and len(nx) == len(ny)
            and all(_close(float(p), float(q), tol.rtol, tol.atol)
                    for p, q in zip(nx, ny, strict=True)))


def _close(x: float, y: float, rtol: float, atol: float) -> bool:
    """``x`` and ``y`` equal to ``rtol`` relative and ``atol`` absolute."""
    return x == y or (math.isfinite(x) and math.isfinite(y)
                      and abs(y - x) <= rtol * max(abs(x), abs(y)) + atol)


def _ratio(column: str, a: object, b: object) -> float:
    """B/A of two timings (1 when both are 0; NaN when either is missing); a count of
    measured times (unit "", e.g. ``deadline_misses``) as (B + 1)/(A + 1)."""
    if _missing(a) or _missing(b):
        return math.nan
    x, y = float(a), float(b)
    if BY_NAME[column].unit == "":
        x, y = x + 1.0, y + 1.0
    if x == y:
        return 1.0
    return y / x if x > 0 else math.inf


@dataclass
class Comparison:
    """What changed from folder A to folder B."""

    a: Folder
    b: Folder
    #: one row per changed result cell, differing provenance cell and timing cell
    cells: pd.DataFrame
    only: dict[str, list[str]] = field(default_factory=dict)  # "A"/"B" → row labels
    machine_ratio: float = math.nan  # B's speed figure / A's [-]
    notes: list[str] = field(default_factory=list)
    normalized: bool = False  # timing ratios divided by machine_ratio (both figures stable)
    #: solver → its :class:`Tolerance`, of the solvers compared loosely
    loose: dict[str, Tolerance] = field(default_factory=dict)

    @property
    def changed(self) -> pd.DataFrame:
        """The changed result cells."""
        return self.cells[(self.cells["kind"] == "result") & self.cells["flagged"]]

    def exit_code(self, fail_on_timing: bool = False) -> int:
        """1 when a result column changed (or, with ``fail_on_timing``, a timing is flagged)."""
        if len(self.changed):
            return 1
        timing = self.cells[(self.cells["kind"] == "timing") & self.cells["flagged"]]
        return int(fail_on_timing and len(timing) > 0)


def _label(row: pd.Series, cols: list[str]) -> str:
    """A row's case: its key values (robot/path/noise/channel/seed, or the snapshot
    instance), then its swept axis and value when it has one."""
    parts = [str(row[c]) for c in cols
             if BY_NAME[c].key and c not in ("suite", "solver") and not _missing(row[c])]
    axis = row.get("sweep_axis")
    if isinstance(axis, str) and axis:
        parts.append(f"{axis}={_fmt(row[axis])}" if axis in row else axis)
    return "/".join(parts)


def _table_cells(table: str, a: pd.DataFrame, b: pd.DataFrame, machine: float,
                 only: dict[str, list[str]]) -> list[dict]:
    """The cells of ``table`` (rows matched on :func:`match_columns`)."""
    keys = [c for c in match_columns(table) if c in a.columns and c in b.columns]
    if not len(a) and not len(b):
        return []
    if any(x["profile"].nunique() > 1 for x in (a, b) if "profile" in x.columns):
        keys.append("profile")  # a folder of several profiles: each row matches its own
    a = a.assign(_k=a[keys].astype(str).agg("|".join, axis=1)).drop_duplicates("_k")
    b = b.assign(_k=b[keys].astype(str).agg("|".join, axis=1)).drop_duplicates("_k")
    for side, x, y in (("A", a, b), ("B", b, a)):
        lone = x[~x["_k"].isin(set(y["_k"]))]
        only[side] += [f"{table}: {r['solver']} {_label(r, keys)}" for _, r in lone.iterrows()]
    both = a.merge(b, on="_k", suffixes=("_a", "_b"))
    judged = [c for c in _columns(table) if c not in keys and c not in _UNMATCHED
              and f"{c}_a" in both.columns]
    out: list[dict] = []
    for _, row in both.iterrows():
        base = {"table": table, **{k: row[f"{k}_a"] for k in keys}}
        base["case"] = _label(pd.Series({k: row[f"{k}_a"] for k in keys}), keys)
        tol = tolerance(row.get("solver_version_a", ""))
        for c in judged:
            x, y = row[f"{c}_a"], row[f"{c}_b"]
            k = kind(c)
            if k == "timing":
                r = _ratio(c, x, y)
                zero = not (_missing(x) or _missing(y)) and float(x) == 0.0 == float(y)
                norm = r if zero else r / machine if machine == machine else math.nan
                out.append({**base, "column": c, "kind": k, "a": x, "b": y, "ratio": r,
                            "ratio_normalized": norm})
            elif not same(c, x, y, tol if k == "result" else STRICT):
                out.append({**base, "column": c, "kind": k, "a": x, "b": y,
                            "flagged": k == "result"})
    return out


def _judged_timings(cells: pd.DataFrame) -> pd.DataFrame:
    """The cells (a copy) with ``scatter``, ``band`` and ``flagged`` of the timing cells set.
    ``scatter`` σ of a column: the robust spread (1.4826·MAD) of log(B/A) about its solver's
    median, pooled over the solvers (what run-to-run scatter does to one run's figure); the band is
    ``exp(max(3σ, log TIMING_FLOOR))`` around 1 (normalized ratios when both folders have a
    speed figure)."""
    cells = cells.copy()
    for col in ("scatter", "band"):
        cells[col] = math.nan
    cells["flagged"] = cells["flagged"].eq(True)  # NaN (timing cells) -> False
    timing = cells["kind"] == "timing"
    if not timing.any():
        return cells
    judged = cells["ratio_normalized"].where(cells["ratio_normalized"].notna(), cells["ratio"])
    logs = np.log(judged.where((judged > 0) & np.isfinite(judged)).astype(float))
    t = cells[timing].assign(_log=logs[timing])
    t["_res"] = t["_log"] - t.groupby(["table", "solver", "column"])["_log"].transform("median")
    for _, idx in t.groupby(["table", "column"]).groups.items():
        res = t.loc[idx, "_res"].dropna()
        sigma = 0.0
        if len(res) >= MIN_SCATTER_ROWS:
            sigma = 1.4826 * float(np.median(np.abs(res - np.median(res))))
        cells.loc[idx, "scatter"] = sigma
        cells.loc[idx, "band"] = math.exp(max(3.0 * sigma, math.log(TIMING_FLOOR)))
    j = judged[timing]
    band = cells.loc[timing, "band"]
    cells.loc[timing, "flagged"] = (j > band) | (j < 1.0 / band)
    return cells


def compare(a_path: str | Path, b_path: str | Path) -> Comparison:
    """Compare results folder ``b_path`` against ``a_path`` (docs/design.md §7).

    Raises:
        ToknetError: a folder that cannot be read, or folders of different suites.
    """
    a, b = load_folder(a_path), load_folder(b_path)
    if a.suites != b.suites:
        raise ToknetError(
            f"{a.root} holds suite(s) {', '.join(a.suites) or 'none'}, {b.root} holds "
            f"{', '.join(b.suites) or 'none'}: compare needs two folders of one suite")
    notes = []
    for name in a.suites:
        da = a.meta.get("suites", {}).get(name, {}).get("digest")
        db = b.meta.get("suites", {}).get(name, {}).get("digest")
        if da and db and da != db:
            notes.append(f"suite {name!r}: the suite files differ (digest {da} vs {db})")
    machine = b.speed_s / a.speed_s
    unstable = [f"{side}: {why}" for side, f in (("A", a), ("B", b)) if (why := f.speed_unstable)]
    if unstable:
        notes.append(f"timing ratios not normalized by the machine speed figures ("
                     f"{'; '.join(unstable)})")
    only: dict[str, list[str]] = {"A": [], "B": []}
    rows = []
    for table in ("runs", "snapshots"):
        rows += _table_cells(table, a.tables[table], b.tables[table],
                             math.nan if unstable else machine, only)
    cols = ["table", "suite", "solver", "case", "column", "kind", "a", "b", "ratio",
            "ratio_normalized", "flagged"]
    cells = pd.DataFrame(rows)
    cells = cells.reindex(columns=[*cols, *[c for c in cells.columns if c not in cols]])
    cells = _judged_timings(cells)
    versions = {(str(s), str(v)) for f in (a, b) for t in f.tables.values() if "solver" in t
                for s, v in zip(t["solver"], t.get("solver_version", [""] * len(t)), strict=True)}
    loose = {s: tol for s, v in sorted(versions) if (tol := tolerance(v)) != STRICT}
    return Comparison(a, b, cells, only, machine, notes, not unstable, loose)


# -- output ------------------------------------------------------------------------------------


def timing_summary(cmp: Comparison) -> pd.DataFrame:
    """Per table, solver and timing column: the median raw and normalized ratio B/A, the
    scatter σ, the band and how many rows are flagged."""
    t = cmp.cells[cmp.cells["kind"] == "timing"]
    if not len(t):
        return pd.DataFrame(columns=["table", "solver", "column", "runs", "ratio",
                                     "ratio_normalized", "scatter", "band", "flagged"])
    g = t.groupby(["table", "solver", "column"], sort=True)
    out = g.agg(runs=("ratio", "size"), ratio=("ratio", "median"),
                ratio_normalized=("ratio_normalized", "median"), scatter=("scatter", "first"),
                band=("band", "first"), flagged=("flagged", "sum"))
    return out.reset_index()


def _fmt(v: object) -> str:
    if isinstance(v, float | np.floating):
        return "" if math.isnan(v) else f"{v:.6g}"
    return "" if v is None else str(v)


def _speed_text(f: Folder) -> str:
    """A folder's machine speed figure, with its spread when it has one."""
    s, speed = f.speed_s, f.speed
    if math.isnan(s):
        return "no machine speed figure"
    n = len(speed.get("measurements") or [])
    spread = (f", confirmed to {100 * speed['spread']:.1f} % by {n} measurements"
              if isinstance(speed.get("spread"), int | float) and n else "")
    return f"machine speed {s * 1e3:.3g} ms{spread}"


def _table_lines(rows: list[dict], head: list[str]) -> list[str]:
    """``rows`` (``head`` keys, formatted by :func:`_fmt`) as aligned text lines, each column
    as wide as its widest cell: no cell is cut."""
    cells = [[_fmt(r[h]) for h in head] for r in rows]
    width = [max([len(h), *(len(c[i]) for c in cells)]) for i, h in enumerate(head)]
    return ["  ".join(x.ljust(w) for x, w in zip(line, width, strict=True)).rstrip()
            for line in [head, *cells]]


def tolerance_text(cmp: Comparison) -> str:
    """Which solvers were compared loosely, and to what ("" when none was)."""
    if not cmp.loose:
        return ""
    parts = [f"{solver} to {t.rtol:g} relative ({t.atol:g} absolute, counts ±{t.counts:g})"
             for solver, t in cmp.loose.items()]
    return ("compared loosely, not bit-reproducible (docs/design.md §8): " + ", ".join(parts))


def render_text(cmp: Comparison, limit: int = 40) -> str:
    """The terminal table: changed result cells (first ``limit``), differing provenance,
    the timing summary, and the rows present in one folder only."""
    lines = [f"A: {cmp.a.root} ({_speed_text(cmp.a)})",
             f"B: {cmp.b.root} ({_speed_text(cmp.b)})",
             f"suite(s): {', '.join(cmp.a.suites)}; machine speed ratio B/A: "
             f"{_fmt(cmp.machine_ratio) or 'unknown'}", *cmp.notes]
    changed = cmp.changed.sort_values(["table", "solver", "case"], kind="stable")
    lines.append(f"\nresult columns changed: {len(changed)} cells in "
                 f"{changed[['table', 'solver', 'case']].drop_duplicates().shape[0]} rows "
                 f"(floats beyond {FLOAT_RTOL:g} relative)")
    if cmp.loose:
        lines.append(tolerance_text(cmp))
    if len(changed):
        lines += _table_lines(changed.head(limit).to_dict("records"),
                              ["solver", "case", "column", "a", "b"])
        if len(changed) > limit:
            lines.append(f"... {len(changed) - limit} more in compare.csv")
    prov = cmp.cells[cmp.cells["kind"] == "provenance"]
    if len(prov):
        lines.append("\nversions that differ (not judged):")
        for (col, x, y), g in prov.groupby(["column", "a", "b"], dropna=False):
            who = ", ".join(sorted(set(g["solver"])))
            lines.append(f"  {col}: {x} -> {y} ({len(g)} rows: {who})")
    summ = timing_summary(cmp)
    if len(summ):
        how = ("normalized: / machine speed ratio" if cmp.normalized
               else "not normalized: see the note above")
        lines.append(f"\ntimings B/A, median over rows ({how}); flagged: outside the band of "
                     "the solver's own scatter")
        lines += _table_lines(summ.to_dict("records"), ["table", "solver", "column", "runs",
                                                       "ratio", "ratio_normalized", "band",
                                                       "flagged"])
    for side in ("A", "B"):
        if cmp.only[side]:
            lines.append(f"\nonly in {side} ({len(cmp.only[side])}):")
            lines += [f"  {x}" for x in cmp.only[side][:limit]]
    return "\n".join(lines)


def _report_links(cmp: Comparison, out: Path) -> list[tuple[str, str]]:
    """(label, relative href) of A's and B's report index pages, where they exist."""
    import os

    return [(f"{side}'s report", os.path.relpath(f.root / "index.html", out))
            for side, f in (("A", cmp.a), ("B", cmp.b)) if (f.root / "index.html").is_file()]


def _is_number(v: object) -> bool:
    return isinstance(v, int | float | np.number) and not isinstance(v, bool)


def write_outputs(cmp: Comparison, out: str | Path) -> tuple[Path, Path]:
    """Write ``compare.csv`` (every cell row, then the rows of one folder only) and
    ``compare.html`` (the report's base template and stylesheet; its navigation links to
    the two folders' reports where they exist) into the folder ``out``."""
    from .build import _env, _static_text

    root = Path(out)
    root.mkdir(parents=True, exist_ok=True)
    lone = [{"table": x.split(":", 1)[0], "kind": f"only_in_{side.lower()}",
             "case": x.split(":", 1)[1].strip(), "flagged": False}
            for side in ("A", "B") for x in cmp.only[side]]
    table = pd.concat([cmp.cells, pd.DataFrame(lone)], ignore_index=True)
    table = table.reindex(columns=cmp.cells.columns)
    csv_path, html_path = root / "compare.csv", root / "compare.html"
    atomic_write_bytes(csv_path, table.to_csv(index=False).encode())
    html = _env().get_template("compare.html").render(
        title="toknet-bench compare", prefix="", meta={}, cmp=cmp, changed=cmp.changed,
        fmt=_fmt, speed=_speed_text, rtol=FLOAT_RTOL, loose=tolerance_text(cmp),
        provenance=cmp.cells[cmp.cells["kind"] == "provenance"], timings=timing_summary(cmp),
        floor=TIMING_FLOOR, reports=_report_links(cmp, root.resolve()), is_number=_is_number)
    atomic_write_bytes(html_path, html.encode())
    atomic_write_bytes(root / "report.css", _static_text("report.css"))
    return csv_path, html_path
