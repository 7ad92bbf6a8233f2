"""Charts a reader can read: the run page's acceleration panel, zeros on log axes, and noise
cases drawn as categories (docs/design.md §6). The browser checks of the drawn layout (titles
clear of their tick labels, the legend clear of the axes' labels) are in test_browser.py."""

from __future__ import annotations

import json
import math
import re
import shutil

import numpy as np
import pandas as pd
import pytest

from toknet_bench.report import build_report
from toknet_bench.report import figures as F
from toknet_bench.report import run_figures as RF

try:  # the quick run made once by test_report.py
    from test_report import quick_results
except ImportError:  # pragma: no cover - other import modes
    from tests.test_report import quick_results


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return quick_results(tmp_path_factory)


def _figs(page: str) -> dict:
    return dict(json.loads(re.search(r'id="figures">(.*?)</script>', page, re.S).group(1)))


def _decode(spec) -> np.ndarray:
    if isinstance(spec, dict):
        import base64

        return np.frombuffer(base64.b64decode(spec["bdata"]), dtype=np.float32).astype(float)
    return np.array([math.nan if v is None else v for v in spec], dtype=float)


def test_joint_accelerations_of_a_constant_acceleration():
    """θ(t) = ½ a t² per joint (a = 2 and −3 rad/s²), sampled at the periods' starts t = i·dt:
    the mean velocity over period i is a·(i + ½)·dt, so from rest the first step's
    acceleration is a/2 and every later one a; the last period's command θ̇ is its mean
    velocity (held over the period)."""
    dt, n, a = 1e-3, 50, np.array([2.0, -3.0])
    t = np.arange(n) * dt
    tr = pd.DataFrame({"t": t})
    for j in range(2):
        tr[f"theta_{j}"] = 0.5 * a[j] * t**2
        tr[f"thetadot_{j}"] = a[j] * (t + 0.5 * dt)
    acc = RF.joint_accelerations(tr, dt)
    assert acc.shape == (n, 2)
    assert acc[0] == pytest.approx(a / 2, rel=1e-9)
    assert acc[1:] == pytest.approx(np.tile(a, (n - 1, 1)), rel=1e-6)


def test_run_pages_draw_the_applied_acceleration(results, tmp_path):
    """Every run page has the acceleration panel; its max |θ̈ᵢ| envelope peaks at the run's
    accel_max (runs.csv, measured from the joints' motion; float32 on the page). A record with
    acceleration limits gets ±a lines at them; one without says none is recorded."""
    root = tmp_path / "acc"
    shutil.copytree(results, root)
    runs = pd.read_csv(root / "runs.csv")
    first = runs["run_id"].iloc[0]
    rec_path = root / "records" / "runs" / f"{first}.json"
    rec = json.loads(rec_path.read_text())
    limits = [2.0, 2.0, 2.5, 2.5, 3.0, 3.0, 3.0]
    rec["acceleration_limits"] = limits
    rec_path.write_text(json.dumps(rec))
    build_report(root)
    for run_id, peak in zip(runs["run_id"], runs["accel_max"], strict=True):
        page = (root / "pages" / f"{run_id}.html").read_text()
        acc = _figs(page)["acceleration"]
        env = next(tr for tr in acc["data"] if tr["name"] == "max |θ̈ᵢ|")
        assert np.nanmax(_decode(env["y"])) == pytest.approx(peak, rel=1e-6), run_id
        lines = sorted({abs(tr["y"][0]) for tr in acc["data"] if tr.get("legendgroup") == "limits"})
        text = " ".join(page.split())
        if run_id == first:
            assert lines == pytest.approx(sorted(set(limits)))
            assert acc["layout"]["title"]["text"].endswith("with their limits")
            assert "against the run's limits ±[2, 2, 2.5, 2.5, 3, 3, 3] rad/s²" in text
        else:
            assert lines == []
            assert "no acceleration limit recorded" in acc["layout"]["title"]["text"]
            assert "the run's record states no acceleration limit" in text


def test_zeros_sit_on_a_labelled_floor():
    """The floor is a decade below the smallest positive value, rounded down to a power of ten
    (3e-9 and 2e-12: 1e-13); zeros are drawn there, positives where they are."""
    assert F.zero_floor([0.0, 3e-9, 2e-12], [math.nan]) == pytest.approx(1e-13)
    assert F.zero_floor([0.0, 0.0]) == F.LOG_FLOOR
    assert list(F.at_floor([0.0, 5e-17, math.nan], 1e-13)[:2]) == [1e-13, 5e-17]
    assert math.isnan(F.at_floor([math.nan], 1e-13)[0])
    base = {"robot": "r", "path": "p", "channel": "state", "status": "completed",
            "pos_err_max_m": 1e-4, "task_time_s": 8.7}
    runs = pd.DataFrame([
        {**base, "solver": "exact", "noise": "velocity", "vel_violation_max": 0.0},
        {**base, "solver": "daqp", "noise": "velocity", "vel_violation_max": 3e-9},
        {**base, "solver": "exact", "noise": "accel", "vel_violation_max": 2e-12},
        {**base, "solver": "daqp", "noise": "accel", "vel_violation_max": 0.0},
    ])
    fig = F.noise_figure(runs, ["velocity", "accel"], ["exact", "daqp"],
                         {"exact": "#000", "daqp": "#111"}, "t")
    lay = fig["layout"]
    # one floor line, on the velocity-excess panel (x2/y2) only: the other panels have no zero
    assert [(s["yref"], s["y0"]) for s in lay["shapes"]] == [("y2", pytest.approx(1e-13))]
    assert [(a["yref"], a["text"], a["y"]) for a in lay["annotations"]] == [
        ("y2", F.ZERO_TEXT, pytest.approx(-13.0))]  # annotations on a log axis: log10
    vel = {tr["name"]: tr for tr in fig["data"] if tr["yaxis"] == "y2"}
    assert vel["exact"]["y"] == [pytest.approx(1e-13), pytest.approx(2e-12)]
    assert vel["exact"]["text"] == ["0", "2e-12"] and vel["daqp"]["text"] == ["3e-09", "0"]


def test_noise_cases_are_categories_not_a_line():
    """The noise robustness chart joins nothing: a marker per solver and case, side by side,
    on a category axis (limit settings and channels are not a scale)."""
    base = {"robot": "r", "path": "p", "channel": "state", "status": "completed",
            "pos_err_max_m": 1e-4, "vel_violation_max": 1e-6, "task_time_s": 8.7}
    runs = pd.DataFrame([{**base, "solver": s, "noise": n}
                         for s in ("exact", "daqp") for n in ("velocity", "accel", "k-rate")])
    fig = F.noise_figure(runs, ["velocity", "accel", "k-rate"], ["exact", "daqp"],
                         {"exact": "#000", "daqp": "#111"}, "t")
    assert {tr["mode"] for tr in fig["data"]} == {"markers"}
    assert fig["layout"]["scattermode"] == "group"
    assert all(fig["layout"][f"xaxis{s}"]["type"] == "category" for s in ("", "2", "3"))
    # the linear task-time panel spans the values (grouped markers would stretch it to 0)
    lo, hi = fig["layout"]["yaxis3"]["range"]
    assert 8.0 < lo < 8.7 < hi < 9.5
