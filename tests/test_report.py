"""The HTML report and the CSVs a script reads.

A real `quick` run (solvers exact, daqp, rnn-nt) is made once per session and shared with
test_browser.py through :func:`quick_results`.
"""

from __future__ import annotations

import ast
import html.parser
import json
import math
import re
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import (
    BY_NAME,
    DOC_COLUMNS,
    PROFILE_COLUMNS,
    RUN_COLUMNS,
    RUN_METRICS,
    RUN_SORT,
    SNAPSHOT_COLUMNS,
    SNAPSHOT_SORT,
)
from toknet_bench.report import build_report, downsample, minmax_indices
from toknet_bench.report.build import RUN_TABLE_METRICS
from toknet_bench.report.data import (
    SUMMARY_SPEC,
    load_results,
    mark_best,
    sgm_rows,
    summary_rows,
)
from toknet_bench.results.store import ResultsStore

ROOT = Path(__file__).resolve().parent.parent
QUICK_SOLVERS = ["exact", "daqp", "rnn-nt"]
#: Joint velocity limit [rad/s] of both noise cases of problems/quick.toml.
QUICK_LIMIT = 0.3
_CACHE: dict[str, Path] = {}


def quick_results(tmp_path_factory) -> Path:
    """A results folder of the `quick` suite with the report built (made once)."""
    if "root" not in _CACHE:
        from toknet_bench.run.runner import run_suite
        from toknet_bench.suite.load import load_suite

        root = tmp_path_factory.mktemp("quick-results")
        run_suite(load_suite("quick"), root, solvers=QUICK_SOLVERS, report=False, progress=False)
        build_report(root)
        _CACHE["root"] = root
    return _CACHE["root"]


def test_runner_records_what_the_report_reads(tmp_path_factory):
    """The report reads the suite's order and profile from meta.json and per-joint limits
    from the run records: the runner writes them."""
    root = quick_results(tmp_path_factory)
    entry = json.loads((root / "meta.json").read_text())["suites"]["quick"]
    suite = tomllib.loads((ROOT / "problems" / "quick.toml").read_text())
    assert entry["order"]["noise"] == [n["name"] for n in suite["noise"]]
    assert entry["order"]["solvers"] == suite["solvers"]
    assert entry["profile"]["name"] == suite["profile"]
    assert entry["description"] == suite["description"]
    for rec_path in (root / "records" / "runs").glob("*.json"):
        assert json.loads(rec_path.read_text())["velocity_limits"] == [QUICK_LIMIT] * 7


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    return quick_results(tmp_path_factory)


# -- downsampling ------------------------------------------------------------------------------


def test_minmax_keeps_extremes_of_every_bucket():
    rng = np.random.default_rng(1)
    y = rng.normal(size=100_003)
    y[12_345] = 40.0  # a one-sample spike
    y[77_777] = -35.0
    buckets = 250
    idx = minmax_indices(y, buckets)
    assert len(idx) <= 2 * buckets + 2
    assert np.all(np.diff(idx) > 0)  # sorted, unique: time order kept
    assert idx[0] == 0 and idx[-1] == len(y) - 1
    assert 12_345 in idx and 77_777 in idx
    assert y[idx].max() == y.max() and y[idx].min() == y.min()
    edges = np.linspace(0, len(y), buckets + 1).astype(int)
    kept = set(idx.tolist())
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        seg = y[a:b]
        assert a + int(np.argmax(seg)) in kept
        assert a + int(np.argmin(seg)) in kept


def test_minmax_short_series_and_nan():
    y = np.arange(10.0)
    assert np.array_equal(minmax_indices(y, 5), np.arange(10))
    y = np.full(1000, np.nan)
    y[500] = 3.0
    y[700] = -1.0
    idx = minmax_indices(y, 10)
    assert 500 in idx and 700 in idx
    assert np.nanmax(y[idx]) == 3.0 and np.nanmin(y[idx]) == -1.0
    x, yd = downsample(np.linspace(0, 1, 1000), y, 10)
    assert len(x) == len(yd) == len(idx)
    with pytest.raises(ValueError):
        minmax_indices(y, 0)


def test_mark_best_directions():
    assert mark_best([3.0, 1.0, 1.0, math.nan], "low") == [False, True, True, False]
    assert mark_best([0.5, 0.9, math.nan], "high") == [False, True, False]
    assert mark_best([1.06, 0.999, 0.98], "one") == [False, True, False]
    assert mark_best([math.nan, math.nan], "low") == [False, False]


# -- CSVs --------------------------------------------------------------------------------------


def _check_dtypes(df: pd.DataFrame, table: str) -> None:
    """Every column of ``df`` holds what the schema says: text, integers, floats, booleans.
    Keys and status are never empty; an integer column of snapshots may hold NaN (a solver
    that reports no iteration count)."""
    for c in df.columns:
        col = BY_NAME[c]
        values = df[c]
        if col.dtype == "str":
            present = values.dropna()
            assert present.map(type).eq(str).all(), c
            if (col.key and (table, c) != ("snapshots", "channel")) or c == "status":
                assert len(present) == len(values), c
        elif col.dtype == "float":
            assert pd.api.types.is_float_dtype(values), c
        elif col.dtype == "int":
            if table == "runs":
                assert pd.api.types.is_integer_dtype(values), c
            else:
                finite = values.dropna()
                assert np.array_equal(finite, np.round(finite)), c
        else:
            assert pd.api.types.is_bool_dtype(values), c


def test_runs_csv_columns_and_dtypes(results):
    runs = pd.read_csv(results / "runs.csv")
    cols = list(runs.columns)
    assert cols == list(RUN_COLUMNS)
    assert len(runs) == 2 * len(QUICK_SOLVERS)  # noise none + base
    assert sorted(set(runs["solver"])) == sorted(QUICK_SOLVERS)
    assert runs["run_id"].is_unique
    assert runs["run_id"].map(lambda s: bool(re.fullmatch(r"[0-9a-f]{12}", str(s)))).all()
    _check_dtypes(runs, "runs")
    assert set(runs["status"]) <= {"completed", "t_max_reached", "failed"}
    done = runs[runs["status"] == "completed"]
    assert (done["pos_err_max_m"] >= done["pos_err_rms_m"]).all()
    assert (runs["solve_time_p95_s"] >= runs["solve_time_median_s"]).all()
    exact = runs[runs["solver"] == "exact"]
    assert np.allclose(exact["k_opt_mean"], 1.0, atol=2e-3)
    assert (runs["velocity_limit"] == QUICK_LIMIT).all()
    # rows sorted by the keys: diff-friendly
    keys = list(RUN_SORT)
    assert keys == ["suite", "robot", "path", "noise", "channel", "seed", "solver", "run_id"]
    assert list(runs["run_id"]) == list(runs.sort_values(keys, kind="stable")["run_id"])


def test_snapshots_csv_columns_and_dtypes(results):
    snaps = pd.read_csv(results / "snapshots.csv")
    assert list(snaps.columns) == list(SNAPSHOT_COLUMNS)
    assert len(snaps)
    assert set(snaps["mode"]) == {"cold", "warm"}
    assert sorted(set(snaps["solver"])) == sorted(QUICK_SOLVERS)
    _check_dtypes(snaps, "snapshots")
    assert pd.api.types.is_bool_dtype(snaps["success"])
    ok = snaps[np.isfinite(snaps["k"]) & (snaps["k_star"] > 0)]
    assert np.allclose(ok["k_gap"], (ok["k_star"] - ok["k"]) / ok["k_star"], atol=1e-9)
    # one row per instance x solver x mode, sorted
    keys = list(SNAPSHOT_SORT)
    assert keys == ["suite", "solver", "mode", "instance_id"]
    assert not snaps.duplicated(keys).any()
    assert snaps[keys].equals(snaps.sort_values(keys, kind="stable")[keys])


def test_column_dictionary_covers_the_csvs(results):
    doc = pd.read_csv(results / "columns.csv", keep_default_na=False)
    assert list(doc.columns) == ["column", "unit", "meaning"]
    named = set(doc["column"])
    runs = pd.read_csv(results / "runs.csv", nrows=1)
    snaps = pd.read_csv(results / "snapshots.csv", nrows=1)
    assert set(runs.columns) <= named and set(snaps.columns) <= named
    units = dict(zip(doc["column"], doc["unit"], strict=True))
    assert units["pos_err_max_m"] == "m" and units["task_time_s"] == "s"
    assert units["vel_violation_max"] == "rad/s" and units["harness_overhead_us_median"] == "us"
    # runs.csv's columns, then snapshots.csv's others, then performance_profiles.csv's own;
    # units and meanings of the schema
    own = {n: (u, f"performance_profiles.csv: {m}") for n, u, m in PROFILE_COLUMNS
           if n not in BY_NAME}
    assert list(doc["column"]) == [*DOC_COLUMNS, *own] and list(own) == ["set", "tau", "rho"]
    assert list(doc["column"])[:len(DOC_COLUMNS)] == [
        *runs.columns, *(c for c in snaps.columns if c not in runs)]
    for name, u, text in doc.itertuples(index=False):
        want = own[name] if name in own else (BY_NAME[name].unit, BY_NAME[name].meaning)
        assert (u, text) == want, name
        assert text, name


# -- the report --------------------------------------------------------------------------------


class _Tables(html.parser.HTMLParser):
    """Collects, per table id, the rows of its tbody (cells' text and classes)."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[tuple[str, str]]]] = {}
        self.attrs: dict[str, dict] = {}
        self._table = None
        self._in_body = False
        self._cell = None
        self.scripts: list[dict] = []
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._table = a.get("id", f"t{len(self.tables)}")
            self.tables[self._table] = []
            self.attrs[self._table] = a
        elif tag == "tbody":
            self._in_body = True
        elif tag == "tr" and self._in_body and self._table:
            self.tables[self._table].append([])
        elif tag in ("td", "th") and self._in_body and self._table:
            self._cell = [a.get("class", ""), ""]
        elif tag == "script":
            self.scripts.append(a)
        elif tag in ("a", "link") and "href" in a:
            self.links.append(a["href"])

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[self._table][-1].append((self._cell[0], self._cell[1].strip()))
            self._cell = None
        elif tag == "tbody":
            self._in_body = False
        elif tag == "table":
            self._table = None


def _parse(path: Path) -> _Tables:
    p = _Tables()
    p.feed(path.read_text())
    return p


def test_index_page(results):
    index = results / "index.html"
    assert index.is_file()
    p = _parse(index)
    summary = [t for t, a in p.attrs.items() if "summary" in a.get("class", "")]
    assert summary == ["summary-quick"]
    rows = p.tables["summary-quick"]
    assert [r[0][1] for r in rows] == QUICK_SOLVERS  # one row per solver, suite order
    assert all(len(r) == 22 for r in rows)  # solver + 21 aggregates
    assert all(r[1][1] == "2/2" for r in rows)  # completed
    # best marked in every numeric column that has a finite entry (among the runs that meet
    # the task; the paper arm has no dynamics: its torque columns have none)
    names = [c for c, _, _ in SUMMARY_SPEC]
    torque = {"torque_ratio_max", "time_ratio_toppra_torque"}
    for j in [1 + i for i, c in enumerate(names[:19]) if c not in torque]:
        assert any("best" in r[j][0] for r in rows), names[j - 1]
    for c in torque:
        assert all(r[1 + names.index(c)][1] == "–" for r in rows), c  # fmt(NaN)
    # shifted geometric means: best = 1 per mode, shift stated
    text = index.read_text()
    assert "shift <b>sh = 1.000e-05 s</b>" in text
    for mode in ("cold", "warm"):
        sgm = p.tables[f"sgm-quick-{mode}"]
        assert len(sgm) == len(QUICK_SOLVERS)
        assert any(r[4][1] == "1" for r in sgm) and any(r[6][1] == "1" for r in sgm)
    runs = p.tables["runs-table"]
    assert len(runs) == 2 * len(QUICK_SOLVERS)
    # every run page linked and present
    linked = sorted(h for h in p.links if h.startswith("pages/"))
    assert len(linked) == len(runs)
    for href in linked:
        assert (results / href).is_file()
    # offline: plotly from the folder, no CDN, no inlined bundle
    srcs = [s.get("src") for s in p.scripts if s.get("src")]
    assert srcs == ["plotly.min.js", "report.js"]
    # no address of another host anywhere, and no link or source naming a CDN (the plots'
    # base64 data may spell "cdn" by chance, but never "://": ':' is not a base64 character)
    assert "://" not in text
    assert not any("cdn" in ref.lower() for ref in [*srcs, *p.links])
    assert len(text) < 500_000


def test_run_pages(results):
    runs = pd.read_csv(results / "runs.csv")
    for run_id, solver in zip(runs["run_id"], runs["solver"], strict=True):
        page = results / "pages" / f"{run_id}.html"
        text = page.read_text()
        assert '<script defer src="../plotly.min.js"></script>' in text
        for fid in ("path", "pos_err", "velocity", "k", "solve_time"):
            assert f'<div class="plot" id="{fid}">' in text, (run_id, fid)
        if solver == "rnn-nt":
            assert 'id="lambda"' in text and "Network state λ" in text
        assert "Joint velocities with their limits" in text
        assert len(text) < 1_000_000
    assert sorted(p.name for p in (results / "pages").glob("*.html")) == sorted(
        f"{r}.html" for r in runs["run_id"]
    )
    # plotly.js written once, in the results folder
    assert (results / "plotly.min.js").stat().st_size > 1_000_000
    assert len(list(results.rglob("plotly*.js"))) == 1


def test_report_is_deterministic(results, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    for f in list(copy.rglob("*.html")):
        f.unlink()
    build_report(copy)
    for f in sorted(results.rglob("*.html")):
        rel = f.relative_to(results)
        assert (copy / rel).read_bytes() == f.read_bytes(), rel


def test_run_pages_written_by_forked_processes_are_the_same_files(results, tmp_path,
                                                                  monkeypatch):
    """``build_report(jobs=2)`` splits the run pages over two forked writers: every page is
    written, byte for byte the serial report's, prev/next links included; a writer's
    exception reaches the caller."""
    import toknet_bench.report.build as build

    monkeypatch.setattr(build, "PAGES_PER_PROCESS", 1)  # the quick results have few runs
    copy = tmp_path / "copy"
    shutil.copytree(results, copy)
    for f in list(copy.rglob("*.html")):
        f.unlink()
    build_report(copy, jobs=2)
    pages = sorted((results / "pages").glob("*.html"))
    assert len(pages) >= 2 and len(list((copy / "pages").glob("*.html"))) == len(pages)
    for f in sorted(results.rglob("*.html")):
        rel = f.relative_to(results)
        assert (copy / rel).read_bytes() == f.read_bytes(), rel

    def broken(ctx, i, run):
        raise RuntimeError(f"page {i} broke")

    monkeypatch.setattr(build, "_run_page", broken)
    with pytest.raises(RuntimeError, match=r"page \d+ broke"):
        build_report(copy, jobs=2)


def test_aggregates(results):
    res = load_results(results)
    rows = summary_rows(res, "quick")
    by = {r["solver"]: r["cells"] for r in rows}
    runs = res.runs
    exact = runs[runs["solver"] == "exact"]
    assert by["exact"]["pos_err_max_m"]["value"] == pytest.approx(exact["pos_err_max_m"].max())
    assert by["exact"]["k_opt_min"]["value"] == pytest.approx(exact["k_opt_min"].min())
    assert by["exact"]["task_time_s"]["value"] == pytest.approx(exact["task_time_s"].median())
    assert (
        by["rnn-nt"]["failures"]["value"] == runs.loc[runs["solver"] == "rnn-nt", "failures"].sum()
    )
    for block in sgm_rows(res, "quick", penalty_s=1.0):
        norms = [r["norm_pen"] for r in block["rows"]]
        assert min(norms) == pytest.approx(1.0) and all(n >= 1.0 for n in norms)
        for r in block["rows"]:
            if r["success"] < 1.0:  # failures charged the time limit
                assert r["sgm_pen"] >= r["sgm_raw"] or math.isnan(r["sgm_raw"])


def test_report_without_snapshots_or_traces(results, tmp_path):
    """A results folder with runs only (no snapshots, a missing trace) still builds."""
    root = tmp_path / "partial"
    root.mkdir()
    shutil.copy(results / "runs.csv", root)
    shutil.copy(results / "meta.json", root)
    runs = pd.read_csv(root / "runs.csv")
    (root / "traces").mkdir()
    first = runs["run_id"].iloc[0]
    shutil.copy(results / "traces" / f"{first}.parquet", root / "traces")
    runs.drop(columns=[c for c in ("velocity_limit",) if c in runs.columns]).to_csv(
        root / "runs.csv", index=False
    )
    index = build_report(root)
    text = index.read_text()
    assert "summary-quick" in text and "sgm-quick" not in text
    other = runs["run_id"].iloc[1]
    assert "No trace recorded" in (root / "pages" / f"{other}.html").read_text()
    assert 'id="velocity"' in (root / "pages" / f"{first}.html").read_text()


# -- what the report reads ---------------------------------------------------------------------


def test_report_reads_only_the_results_folder():
    """report/ imports, of this package, only the results wing (the store, its aggregates and
    the task's judgement), the columns, the errors and its own modules; of the rest, the
    standard library, jinja2, numpy, pandas and scipy (scipy.signal.welch: the noise
    families' spectra, issue 33; tests/test_house.py holds every wing so)."""
    allowed_pkg = {"results", "columns", "errors"}
    third_party = {"jinja2", "numpy", "pandas", "scipy"}
    stdlib = set(__import__("sys").stdlib_module_names)
    for path in sorted((ROOT / "toknet_bench" / "report").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                mod = (node.module or "").split(".")[0]
                if node.level == 1:  # a sibling inside report/
                    assert (path.parent / f"{mod}.py").is_file() or not mod, (path.name, mod)
                else:
                    assert mod in allowed_pkg, (path.name, mod)
            elif isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [
                    node.module or ""
                ]
                for name in names:
                    top = name.split(".")[0]
                    assert top in stdlib | third_party | {"__future__"}, (path.name, name)
                    assert top != "toknet_bench", (path.name, name)


def test_report_columns_are_schema_columns():
    spec_cols = [c for c, _, _ in SUMMARY_SPEC if c != "completed"]
    # every summary column is a run metric, or the TOPP-RA ratio computed where runs finish, or
    # the task's judgement decided where runs.csv is built, or the fallback steps the loop counts
    # (and the torque columns of the robot's dynamics, computed where the loop ends)
    late = {"time_ratio_toppra", "meets_task", "fallback_steps", "torque_ratio_max",
            "time_ratio_toppra_torque"}
    assert set(spec_cols) - late <= set(RUN_METRICS)
    assert all(BY_NAME[c].in_table("runs") for c in late)
    assert BY_NAME["fallback_steps"].in_table("runs")
    assert BY_NAME["meets_task"].in_table("runs")
    assert BY_NAME["time_ratio_toppra"].in_table("runs")
    assert set(RUN_TABLE_METRICS) <= set(RUN_METRICS)
    assert BY_NAME["pos_err_max_m"].unit == "m" and BY_NAME["task_time_s"].unit == "s"


def test_meta_suites_merge_and_old_digests(tmp_path):
    store = ResultsStore(tmp_path)
    (tmp_path / "meta.json").write_text(json.dumps({"suites": {"old": "0123456789abcdef"}}))
    assert store.meta()["suites"] == {"old": {"digest": "0123456789abcdef"}}
    a = {"digest": "aa", "description": "A", "order": {"solvers": ["z", "a"]}}
    store.write_meta({"a": a})
    store.write_meta({"b": {"digest": "bb"}})
    suites = store.meta()["suites"]
    assert suites == {"old": {"digest": "0123456789abcdef"}, "a": a, "b": {"digest": "bb"}}
    store.write_meta({"a": {"digest": "a2"}})  # a re-run replaces its suite's entry whole
    assert store.meta()["suites"]["a"] == {"digest": "a2"}
    assert ResultsStore(tmp_path / "none").meta() == {"suites": {}}


def test_index_shows_the_suite_as_it_ran(results):
    text = (results / "index.html").read_text()
    suite = tomllib.loads((ROOT / "problems" / "quick.toml").read_text())
    assert suite["description"] in text
    assert "tolerance 1e-06, time limit 1 s" in text
    assert "±0.3 rad/s" in text  # the noise cases' limits, from the run records


def test_run_page_draws_per_joint_limits(results, tmp_path):
    """The run page takes the per-joint limits from the run's record; without them, the
    largest limit of runs.csv."""
    root = tmp_path / "limits"
    shutil.copytree(results, root)
    runs = pd.read_csv(root / "runs.csv")
    first, second = runs["run_id"].iloc[0], runs["run_id"].iloc[1]
    limits = [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4]
    rec_path = root / "records" / "runs" / f"{first}.json"
    rec = json.loads(rec_path.read_text())
    rec["velocity_limits"] = limits
    rec_path.write_text(json.dumps(rec))
    (root / "records" / "runs" / f"{second}.json").unlink()
    build_report(root)
    page = (root / "pages" / f"{first}.html").read_text()
    assert "±[0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4] rad/s" in page
    assert "from run record (per joint)" in page
    figs = json.loads(re.search(r'id="figures">(.*?)</script>', page, re.S).group(1))
    vel = dict(figs)["velocity"] if isinstance(figs, list) else figs["velocity"]
    drawn = sorted({abs(tr["y"][0]) for tr in vel["data"] if tr.get("legendgroup") == "limits"})
    assert drawn == pytest.approx(limits)
    other = (root / "pages" / f"{second}.html").read_text()
    assert "±[0.3] rad/s" in other and "runs.csv velocity_limit" in other


def test_report_of_a_folder_without_suite_details(results, tmp_path):
    """meta.json of an older folder ({suite: digest}): names in sorted order, no description,
    the default time-limit penalty."""
    root = tmp_path / "old-meta"
    shutil.copytree(results, root)
    meta = json.loads((root / "meta.json").read_text())
    meta["suites"] = {"quick": meta["suites"]["quick"]["digest"]}
    (root / "meta.json").write_text(json.dumps(meta))
    build_report(root)
    p = _parse(root / "index.html")
    assert [r[0][1] for r in p.tables["summary-quick"]] == sorted(QUICK_SOLVERS)
    res = load_results(root)
    assert res.suite("quick").digest == meta["suites"]["quick"]
    assert res.suite("quick").order == {} and res.suite("quick").profile == {}


def test_failure_penalty_is_the_time_limit_that_ran(results, tmp_path):
    root = tmp_path / "limit"
    shutil.copytree(results, root)
    meta = json.loads((root / "meta.json").read_text())
    meta["suites"]["quick"]["profile"]["time_limit_s"] = 0.25
    (root / "meta.json").write_text(json.dumps(meta))
    build_report(root)
    text = (root / "index.html").read_text()
    assert "charged the profile's time limit, <b>0.25 s</b>" in text


def test_failures_link_to_the_tuned_settings_that_remove_them(results, tmp_path):
    """tuning.json in the folder: the solvers whose tuned settings removed failures get a link
    from their failures cell to the "Tuned settings" table; the others do not."""
    root = tmp_path / "tuned"
    shutil.copytree(results, root)
    entry = {"instances": 10, "objective": 1.0, "sgm_s": 1e-4, "failed_statuses": {}}
    (root / "tuning.json").write_text(json.dumps({"solvers": [
        {"solver": "daqp", "changed": True, "settings": {"primal_tol": 1e-9},
         "default": {**entry, "successes": 7}, "tuned": {**entry, "successes": 10},
         "closed_loop": {"runs": 2, "default_completed": 1, "tuned_completed": 2,
                         "default_failures": 40, "tuned_failures": 0}},
        {"solver": "exact", "changed": False, "settings": {},
         "default": {**entry, "successes": 10}, "tuned": {**entry, "successes": 10},
         "closed_loop": None},
    ]}))
    html = build_report(root).read_text()
    assert '<section id="tuning">' in html and "primal_tol = 1.000e-09" in html
    assert "7/10 → 10/10" in html and "1/2 → 2/2" in html and "40 → 0" in html
    rows = {m.group(1): m.group(2) for m in re.finditer(
        r'<tr data-solver="([^"]+)"[^>]*>(.*?)</tr>', html, re.S)}
    assert 'href="#tuning"' in rows["daqp"]
    assert 'href="#tuning"' not in rows["exact"] and 'href="#tuning"' not in rows["rnn-nt"]
    (root / "tuning.json").unlink()
    assert '<section id="tuning">' not in build_report(root).read_text()


def test_sgm_compares_the_shared_instances(results, tmp_path):
    """A solver without rows for some instances (here daqp's cold rows of two of them
    removed): the normalized SGMs and the marks are over the instances every solver has, the
    note says on how many, and each solver's own SGM still covers all its instances."""
    root = tmp_path / "partial-snaps"
    shutil.copytree(results, root)
    snaps = pd.read_csv(root / "snapshots.csv")
    ids = sorted(set(snaps["instance_id"]))
    keep = set(ids[2:])
    drop = (snaps["solver"] == "daqp") & (snaps["mode"] == "cold") & ~snaps["instance_id"].isin(
        keep)
    snaps[~drop].to_csv(root / "snapshots.csv", index=False)
    res = load_results(root)
    shift, penalty = 1e-5, 1.0
    cold = {b["mode"]: b for b in sgm_rows(res, "quick", penalty, shift)}["cold"]
    assert cold["notes"] == [
        f"with failures: compared on the {len(keep)} instances shared by 3 solvers",
        f"raw: compared on the {len(keep)} instances with a measured time shared by 3 solvers",
    ]
    m = snaps[(snaps["mode"] == "cold") & snaps["instance_id"].isin(keep)]
    t = m["solve_time_s"].to_numpy(float)
    ok = m["success"].map(lambda v: str(v).lower() == "true").to_numpy(bool)
    pen = np.where(ok & np.isfinite(t), t, np.fmax(np.nan_to_num(t, nan=0.0), penalty))
    shifted = pd.Series(np.log(pen + shift)).groupby(m["solver"].to_numpy()).mean().map(np.exp)
    by = {r["solver"]: r for r in cold["rows"]}
    for solver, v in (shifted / shifted.min()).items():
        assert by[solver]["norm_pen"] == pytest.approx(v, rel=1e-12), solver
    assert by["daqp"]["instances"] == len(keep)
    others = snaps[(snaps["mode"] == "cold") & (snaps["solver"] == "exact")]
    assert by["exact"]["instances"] == len(others) == len(ids)
    warm = {b["mode"]: b for b in sgm_rows(res, "quick", penalty, shift)}["warm"]
    assert warm["notes"] == []  # every solver has every warm instance
    text = " ".join(build_report(root).read_text().split())
    assert (f'<p class="note sgm-note">cold start: with failures: compared on the {len(keep)} '
            "instances shared by 3 solvers; raw:") in text
    assert "warm start:" not in text
