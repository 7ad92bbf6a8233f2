"""The report in a real headless Chromium: no console errors, plots rendered, one
summary row per solver and suite, each page within 3 s.

Chromium is driven over the DevTools protocol on a pipe (stdlib only, see tests/chromium.py).
Skipped when no chromium executable is installed, except with ``CI=true`` where that fails
the test (`.ci/run` installs Debian's `chromium`).
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

try:  # test helpers beside this file; share the quick run made by test_report.py
    from chromium import Browser, find_chromium
    from test_report import QUICK_SOLVERS, quick_results
except ImportError:  # pragma: no cover - other import modes
    from tests.chromium import Browser, find_chromium
    from tests.test_report import QUICK_SOLVERS, quick_results



#: In CI (``CI=true``) a missing Chromium is an error, not a silent skip.
IN_CI = os.environ.get("CI", "").strip().lower() == "true"


@pytest.fixture(scope="module", autouse=True)
def _chromium_or_skip() -> None:
    """Skip without Chromium, except in CI where its absence fails the test."""
    if find_chromium() is None:
        msg = "no chromium executable on PATH (install Debian's `chromium` to run the browser test)"
        if IN_CI:
            pytest.fail(f"CI=true: {msg}; .ci/run installs it", pytrace=False)
        pytest.skip(msg)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return quick_results(tmp_path_factory)


@pytest.fixture(scope="module")
def browser():
    b = Browser()
    try:
        yield b
    finally:
        b.close()


@pytest.fixture(scope="module")
def pages(results, browser):
    """Load order: a run page first (warms plotly.js), then index, then another run page."""
    runs = pd.read_csv(results / "runs.csv")
    first, net = runs["run_id"].iloc[0], runs.loc[runs["solver"] == "rnn-nt", "run_id"].iloc[0]
    cold = browser.load(results / "pages" / f"{first}.html")
    index = browser.load(results / "index.html")
    run = browser.load(results / "pages" / f"{net}.html")
    return {"cold": cold, "index": index, "run": run}


def test_no_console_errors(pages):
    for name, page in pages.items():
        assert page.errors == [], (name, page.errors)


def test_index_plots_and_summary_table(pages, results):
    p = pages["index"].probe
    assert p["title"] == "toknet-bench report"
    assert p["plotDivs"] >= 2  # noise robustness + time vs accuracy
    assert p["plotlyPlots"] == p["plotDivs"]
    assert p["mainSvgs"] >= p["plotDivs"]
    assert int(p["rendered"]) == p["plotDivs"]
    assert p["traces"] > 0
    runs = pd.read_csv(results / "runs.csv")
    expected = {
        suite: list(dict.fromkeys(s for s in QUICK_SOLVERS if s in set(g["solver"])))
        for suite, g in runs.groupby("suite")
    }
    assert p["summaryTables"] == expected  # one row per solver and suite
    assert len(p["links"]) == len(runs)


def test_run_page_plots(pages):
    p = pages["run"].probe
    assert p["plotDivs"] >= 6  # path, error, velocities, k, λ, solve time
    assert p["plotlyPlots"] == p["plotDivs"] == int(p["rendered"])
    assert p["mainSvgs"] >= p["plotDivs"]
    assert p["traces"] >= 10


def test_sorting_works(browser, results, pages):
    browser.load(results / "index.html")
    order = browser.evaluate("""(() => {
      const t = document.querySelector("table.summary");
      const th = t.tHead.rows[0].cells[0];
      th.click();
      const a = Array.from(t.tBodies[0].rows).map(r => r.cells[0].textContent.trim());
      th.click();
      const d = Array.from(t.tBodies[0].rows).map(r => r.cells[0].textContent.trim());
      return JSON.stringify([a, d]);
    })()""")
    import json

    asc, desc = json.loads(order)
    assert asc == sorted(QUICK_SOLVERS) and desc == sorted(QUICK_SOLVERS, reverse=True)


#: The drawn layout's collisions, per plot: an axis title over its own tick labels, the legend
#: over any axis's tick labels or title (boxes overlapping by more than 1 px).
OVERLAP_JS = r"""(() => {
  const bad = [];
  const hit = (a, b) => a.left < b.right - 1 && b.left < a.right - 1 && a.top < b.bottom - 1
    && b.top < a.bottom - 1;
  const boxes = (div, sel) => Array.from(div.querySelectorAll(sel))
    .map(e => e.getBoundingClientRect()).filter(r => r.width > 0 && r.height > 0);
  document.querySelectorAll("div.plot").forEach(div => {
    const axes = new Set();
    div.querySelectorAll("g").forEach(g => g.classList.forEach(
      c => { if (/^[xy]\d*tick$/.test(c)) axes.add(c.slice(0, -4)); }));
    const labels = [];
    axes.forEach(ax => {
      const ticks = boxes(div, `g.${ax}tick text`), titles = boxes(div, `g.g-${ax}title text`);
      titles.forEach(t => ticks.forEach(k => {
        if (hit(t, k)) bad.push(`${div.id}: ${ax} title on its tick labels`); }));
      labels.push(...ticks, ...titles);
    });
    boxes(div, "g.legend rect.bg").forEach(l => labels.forEach(k => {
      if (hit(l, k)) bad.push(`${div.id}: legend on an axis label`); }));
  });
  return JSON.stringify(Array.from(new Set(bad)));
})()"""


def test_titles_and_legends_clear_the_labels(browser, results, tmp_path):
    """A narrow log range (errors 9.192–9.198e-5 m: tick labels like 9.198×10⁻⁵) and long
    noise case names (rotated x labels): no axis title covers its tick labels, no legend covers
    an axis's labels, on the index and on a run page. The runs.csv values are edited for the
    drawing only (a rendering input, not a result)."""
    import json
    import shutil

    from toknet_bench.report import build_report

    root = tmp_path / "narrow"
    shutil.copytree(results, root)
    runs = pd.read_csv(root / "runs.csv")
    names = {n: f"{n}-noise-case-with-a-long-descriptive-name" for n in ("none", "base")}
    base = runs["noise"] == "base"
    runs.loc[base, "pos_err_max_m"] = 9.192e-5 + 3e-8 * np.arange(base.sum())
    runs["noise"] = runs["noise"].map(names)
    runs.to_csv(root / "runs.csv", index=False)
    meta = json.loads((root / "meta.json").read_text())
    order = meta["suites"]["quick"]["order"]
    order["noise"] = [names[n] for n in order["noise"]]
    (root / "meta.json").write_text(json.dumps(meta))
    build_report(root)
    pages = [root / "index.html", root / "pages" / f"{runs['run_id'].iloc[0]}.html"]
    for page in pages:
        browser.load(page)
        assert json.loads(browser.evaluate(OVERLAP_JS)) == [], page.name

def test_compare_page_reads_at_1280_px(results, tmp_path):
    """compare.html of two copies of the quick results, B judged with a 1e-5 m position
    tolerance (every run's task_reason becomes another text) and one run's reason set to
    failure texts of 80-odd characters in both: at a 1280 px wide window nothing overflows the
    page, every A and B cell of the changed table ends inside the window, and the page logs
    no error (no missing script or stylesheet)."""
    import json
    import shutil

    from toknet_bench.cli import main

    a, b = tmp_path / "a", tmp_path / "b"
    for side, status in ((a, "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE"),
                         (b, "PROXQP_PRIMAL_INFEASIBLE")):
        shutil.copytree(results, side)
        record = sorted((side / "records" / "runs").glob("*.json"))[0]
        rec = json.loads(record.read_text())
        rec["reason"] = f"50 consecutive solver failures; last: proxqp status: {status}"
        record.write_text(json.dumps(rec))
    meta = json.loads((b / "meta.json").read_text())
    for entry in meta["suites"].values():
        entry["task"]["position"] = 1e-5
    (b / "meta.json").write_text(json.dumps(meta))
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out)]) == 1
    with Browser(width=1280, height=900) as narrow:
        page = narrow.load(out / "compare.html")
        assert page.errors == []
        width = narrow.evaluate("document.documentElement.scrollWidth")
        rights = json.loads(narrow.evaluate("""JSON.stringify(Array.from(
            document.querySelectorAll('#changed tbody tr')).flatMap(r => Array.from(r.cells)
            .slice(4).map(c => c.getBoundingClientRect().right)))"""))
    assert width <= 1280 and len(rights) >= 8 and max(rights) <= 1280, (width, max(rights))
