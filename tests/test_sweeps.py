"""Sweeps and breakdown points (issue 14): expansion one axis at a time, run ids, the swept
columns, breakdown points of a hand-made runs table, a tiny swept suite end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from toknet_bench.columns import BREAKDOWN_COLUMNS, BY_NAME, RUN_COLUMNS
from toknet_bench.report.claims import claims_table, eps_slope
from toknet_bench.results.breakdown import breakdown_table
from toknet_bench.suite.load import load_suite, parse_suite, suite_names
from toknet_bench.suite.runs import SWEEP_AXES

BASE = {
    "name": "t",
    "solvers": ["exact", "rnn-nt"],
    "paths": [{"name": "c", "kind": "circle", "size": 0.05, "duration": 2.0}],
    "noise": [{"name": "base", "preset": "base", "velocity_limit": 0.3}],
}


def _with(noise: dict | None = None, **top) -> dict:
    data = {**BASE, **top}
    if noise is not None:
        data["noise"] = [{**BASE["noise"][0], **noise}]
    return data


def test_noise_scale_runs_one_per_value_with_their_own_ids():
    plain = parse_suite(BASE)
    swept = parse_suite(_with({"scale": [0.1, 1.0, 10.0]}))
    # per solver: the nominal run (also the scale-1 value) and two scaled ones
    assert len(swept.runs) == 2 * 3
    assert len({r.run_id for r in swept.runs}) == 6
    nominal = [r for r in swept.runs if r.sweep_axis == ""]
    assert sorted(r.run_id for r in nominal) == sorted(r.run_id for r in plain.runs)
    by_scale = {r.noise.scale: r for r in swept.runs if r.solver == "exact"}
    assert set(by_scale) == {0.1, 1.0, 10.0}
    ten = by_scale[10.0].noise.spec.noise
    # the base preset (docs/design.md §3): amplitudes 20, 30, 10 at 1000, 500, 100 Hz
    assert ten.amplitudes == pytest.approx((200.0, 300.0, 100.0))
    assert ten.frequencies == (1000.0, 500.0, 100.0) and ten.bias == 0.0
    assert by_scale[10.0].keys["noise_scale"] == 10.0
    assert by_scale[10.0].keys["sweep_axis"] == "noise_scale"


def test_scale_multiplies_the_bias():
    cfg = parse_suite(_with({"preset": "none", "bias": 0.5, "scale": [4.0]})).runs[1]
    assert cfg.noise.spec.noise.bias == 2.0 and cfg.noise.scale == 4.0


def test_frequency_scale_keeps_the_design_frequencies():
    s = parse_suite(_with({"frequency_scale": [0.8, 1.25], "design_frequency_scale": 1.1}))
    run = next(r for r in s.runs if r.noise.frequency_scale == 1.25)
    assert run.noise.spec.noise.frequencies == pytest.approx((1250.0, 625.0, 125.0))
    assert run.noise.spec.noise.amplitudes == (20.0, 30.0, 10.0)
    # designed for nominal × design_frequency_scale, whatever the actual frequencies
    assert run.noise.design_frequencies == pytest.approx((1100.0, 550.0, 110.0))
    assert run.canonical()["noise"]["frequency_scale"] == 1.25
    assert "frequency_scale" not in s.runs[0].canonical()["noise"]


def test_suite_sweep_one_axis_at_a_time():
    data = _with(
        {"scale": [2.0]},
        sweep={"epsilon": [3e-4, 1e-4], "velocity_limit": [0.5], "solvers": ["rnn-nt"]},
    )
    s = parse_suite(data)
    exact = [(r.sweep_axis, r.noise.scale) for r in s.runs if r.solver == "exact"]
    assert exact == [("", 1.0), ("noise_scale", 2.0)]  # the [sweep] is rnn-nt's only
    net = [r for r in s.runs if r.solver == "rnn-nt"]
    got = [(r.sweep_axis, r.noise.scale, r.settings.epsilon, r.velocity_limit) for r in net]
    # ε = 1e-4 is the nominal value: the nominal run, not a second one
    assert got == [
        ("", 1.0, 1e-4, 0.3),
        ("noise_scale", 2.0, 1e-4, 0.3),
        ("epsilon", 1.0, 3e-4, 0.3),
        ("velocity_limit", 1.0, 1e-4, 0.5),
    ]
    assert len({r.run_id for r in s.runs}) == len(s.runs)
    assert net[2].keys["epsilon"] == 3e-4 and net[3].canonical()["velocity_limit"] == 0.5
    assert s.describe()["sweep"]["axes"] == {"epsilon": [3e-4, 1e-4], "velocity_limit": [0.5]}
    assert s.describe()["breakdown"] == {"pos_err_max_m": math.inf, "vel_violation_max": math.inf}
    assert "sweep" not in parse_suite(BASE).describe()


def test_sweep_noise_filter_and_feedback_gain_zero():
    data = {
        **BASE,
        "noise": [{"name": "none", "velocity_limit": 0.3}, BASE["noise"][0]],
        "sweep": {"feedback_gain": [0.0, 5.0], "noise": ["base"]},
    }
    s = parse_suite(data)
    swept = [(r.noise.name, r.settings.feedback_gain) for r in s.runs if r.sweep_axis]
    assert swept == [("base", 5.0), ("base", 5.0)]  # gain 0 is the nominal value


def test_swept_columns_in_the_schema():
    for name, u in (("noise_scale", "-"), ("frequency_scale", "-"), ("epsilon", "s"),
                    ("control_dt", "s"), ("feedback_gain", "1/s"), ("velocity_limit", "rad/s")):
        assert name in RUN_COLUMNS and BY_NAME[name].unit == u and BY_NAME[name].meaning
    assert set(SWEEP_AXES) <= set(RUN_COLUMNS) and "sweep_axis" in RUN_COLUMNS
    cfg = parse_suite(BASE).runs[0]
    assert {k: cfg.keys[k] for k in ("noise_scale", "frequency_scale", "epsilon", "control_dt",
                                     "feedback_gain", "sweep_axis")} == {
        "noise_scale": 1.0, "frequency_scale": 1.0, "epsilon": 1e-4, "control_dt": 1e-3,
        "feedback_gain": 0.0, "sweep_axis": ""}
    assert [c for c, _, _ in BREAKDOWN_COLUMNS] == [
        "suite", "robot", "path", "noise", "solver", "axis", "breakdown_value", "held_all"]


def test_bundled_suites_without_sweeps_have_no_swept_runs():
    """Only robustness and noise-families (its scales per family, issue 33) sweep."""
    for name in suite_names():
        s = load_suite(name)
        assert s.swept == (name in ("robustness", "noise-families")), name
        if not s.swept:
            assert all(r.sweep_axis == "" for r in s.runs)


def test_robustness_suite_shape():
    s = load_suite("robustness")
    axes = {(r.noise.name, r.sweep_axis) for r in s.runs if r.sweep_axis}
    assert axes == {("base", "noise_scale"), ("base", "epsilon"), ("mismatch", "frequency_scale")}
    scales = sorted({r.noise.scale for r in s.runs if r.noise.name == "base"})
    assert scales[0] == 0.1 and scales[-1] == 100.0
    eps = sorted({r.settings.epsilon for r in s.runs if r.sweep_axis == "epsilon"})
    assert eps[0] == 1e-5 and eps[-1] == 1e-3
    f = sorted({r.noise.frequency_scale for r in s.runs if r.noise.name == "mismatch"})
    assert f[0] == 0.8 and f[-1] == 1.25
    assert {r.solver for r in s.runs if r.sweep_axis == "epsilon"} == {"rnn-nt"}


# -- breakdown points of a hand-made runs table --------------------------------------------------


def _row(solver, axis, value, err, *, status="completed", vel=0.0, **extra):
    row = {"suite": "s", "robot": "r", "path": "p", "noise": "n", "solver": solver,
           "sweep_axis": axis, "status": status, "pos_err_max_m": err, "vel_violation_max": vel,
           "noise_scale": 1.0, "frequency_scale": 1.0, "epsilon": 1e-4, "control_dt": 1e-3,
           "feedback_gain": 0.0, "velocity_limit": 0.3}
    if axis:
        row[axis] = value
    row.update(extra)
    return row


def test_breakdown_points_of_a_hand_table():
    thr = {"s": {"pos_err_max_m": 1e-3, "vel_violation_max": 0.01}}
    rows = [
        # "a": holds at 0.1 and 1 (nominal), error too large from 10 on → breakdown 1
        _row("a", "", None, 2e-4),
        _row("a", "noise_scale", 0.1, 1e-4),
        _row("a", "noise_scale", 10.0, 5e-3),
        _row("a", "noise_scale", 100.0, 1e-1),
        # "b": holds everywhere → breakdown 100, held_all
        _row("b", "", None, 1e-4),
        _row("b", "noise_scale", 0.1, 1e-4),
        _row("b", "noise_scale", 100.0, 9e-4),
        # "c": fails at the easiest (a velocity violation) → never held; held later does not
        # count (a breakdown point is where it first breaks, from the easiest value on)
        _row("c", "", None, 1e-4),
        _row("c", "noise_scale", 0.1, 1e-4, vel=0.02),
        _row("c", "noise_scale", 100.0, 1e-4),
        # "d": velocity limits: smaller is harder; 0.6 and 0.3 hold, 0.1 times out → 0.3
        _row("d", "", None, 1e-4),
        _row("d", "velocity_limit", 0.6, 1e-4),
        _row("d", "velocity_limit", 0.1, 1e-4, status="t_max_reached"),
        # "e": frequency mismatch: 0.9 and 1.1 hold, 1.25 holds but 0.8 (same mismatch) does
        # not → the largest mismatch factor held: 1/0.9
        _row("e", "", None, 1e-4),
        _row("e", "frequency_scale", 0.9, 1e-4),
        _row("e", "frequency_scale", 1.1, 1e-4),
        _row("e", "frequency_scale", 1.25, 1e-4),
        _row("e", "frequency_scale", 0.8, 2e-3),
        # "f": two seeds at ε = 3e-4, one of them fails → breakdown at the nominal 1e-4
        _row("f", "", None, 1e-4),
        _row("f", "epsilon", 3e-4, 1e-4),
        _row("f", "epsilon", 3e-4, math.nan, status="failed"),
    ]
    bd = breakdown_table(pd.DataFrame(rows), thr)
    got = {(r.solver, r.axis): (r.breakdown_value, r.held_all) for r in bd.itertuples()}
    assert got.keys() == {("a", "noise_scale"), ("b", "noise_scale"), ("c", "noise_scale"),
                          ("d", "velocity_limit"), ("e", "frequency_scale"), ("f", "epsilon")}
    assert got[("a", "noise_scale")] == (1.0, False)
    assert got[("b", "noise_scale")] == (100.0, True)
    assert math.isnan(got[("c", "noise_scale")][0]) and not got[("c", "noise_scale")][1]
    assert got[("d", "velocity_limit")] == (0.3, False)
    assert got[("e", "frequency_scale")][0] == pytest.approx(1 / 0.9)
    assert got[("f", "epsilon")] == (1e-4, False)


def test_breakdown_judges_meets_task():
    """A run holds when it meets the task (the meets_task column), whatever its solver flag;
    a table without the column is judged with the default task tolerances (1 mm)."""
    rows = [_row("a", "", None, 1e-4, meets_task=True, solver_valid=False),
            _row("a", "noise_scale", 10.0, 1e-4, meets_task=False, solver_valid=True)]
    bd = breakdown_table(pd.DataFrame(rows), {})
    assert (bd.breakdown_value.iloc[0], bd.held_all.iloc[0]) == (1.0, False)
    rows = [{**r, "meets_task": True} for r in rows]
    assert breakdown_table(pd.DataFrame(rows), {}).held_all.iloc[0]
    rows = [_row("a", "", None, 1e-4), _row("a", "noise_scale", 10.0, 2e-3)]  # 2 mm > 1 mm
    bd = breakdown_table(pd.DataFrame(rows), {})
    assert (bd.breakdown_value.iloc[0], bd.held_all.iloc[0]) == (1.0, False)


def test_eps_slope_of_a_power_law():
    assert eps_slope({1e-5: 2e-4, 1e-4: 2e-3, 1e-3: 2e-2}) == pytest.approx(1.0)
    assert eps_slope({1e-4: 1e-3, 1e-3: 1e-3 * 10**0.5}) == pytest.approx(0.5)
    assert math.isnan(eps_slope({1e-4: 1e-3}))


# -- a tiny swept suite end to end -----------------------------------------------------------------

TINY = """
name = "tiny-sweep"
robots = ["paper-arm"]
solvers = ["exact", "rnn", "rnn-nt"]
t_max = 1.5
[[paths]]
name = "circle"
kind = "circle"
size = 0.01
duration = 1.0
[[noise]]
name = "base"
preset = "base"
velocity_limit = 0.3
scale = [0.5, 4.0]
[sweep]
epsilon = [3e-4]
solvers = ["rnn-nt"]
[breakdown]
pos_err_max_m = 1.0
vel_violation_max = 1.0
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    from toknet_bench.run.runner import run_suite

    root = tmp_path_factory.mktemp("tiny-sweep")
    src = root / "tiny-sweep.toml"
    src.write_text(TINY)
    run_suite(load_suite(src), root / "out", progress=False, jobs=2)
    return root / "out"


#: Task tolerances the tiny suite's runs are re-judged with (meta.json edited, tables and report
#: rebuilt, no rerun): 5 mm, 0.1 rad/s. Under the defaults (1 mm, 1e-3 rad/s) no run meets the
#: task: the state noise pushes exact's applied velocity 2.6e-3…2.1e-2 rad/s past the limit,
#: and the networks leave the tiny circle by 2.8 mm.
LENIENT = {"position": 5e-3, "velocity_excess": 0.1, "acceleration_excess": 0.01}


@pytest.fixture(scope="module")
def lenient(tiny, tmp_path_factory) -> Path:
    import shutil

    from toknet_bench.report import build_report
    from toknet_bench.results.store import ResultsStore

    out = tmp_path_factory.mktemp("tiny-lenient") / "out"
    shutil.copytree(tiny, out)
    meta = json.loads((out / "meta.json").read_text())
    meta["suites"]["tiny-sweep"]["task"] = LENIENT
    (out / "meta.json").write_text(json.dumps(meta))
    ResultsStore(out).rebuild_tables()
    build_report(out)
    return out


def test_tiny_sweep_tables(tiny):
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False)
    assert list(runs.columns) == list(RUN_COLUMNS)
    assert len(runs) == 3 * 3 + 1  # (nominal + 2 scales) × 3 solvers + one ε for rnn-nt
    assert runs.run_id.is_unique and set(runs.status) == {"completed"}
    assert sorted(runs[runs.solver == "exact"].noise_scale) == [0.5, 1.0, 4.0]
    assert set(runs.frequency_scale) == {1.0} and set(runs.control_dt) == {1e-3}
    assert sorted(runs[runs.solver == "rnn-nt"].epsilon) == [1e-4, 1e-4, 1e-4, 3e-4]
    bd = pd.read_csv(tiny / "breakdown.csv")
    assert [c for c, _, _ in BREAKDOWN_COLUMNS] == list(bd.columns)
    assert sorted(zip(bd.solver, bd.axis, strict=True)) == [
        ("exact", "noise_scale"), ("rnn", "noise_scale"), ("rnn-nt", "epsilon"),
        ("rnn-nt", "noise_scale")]
    # thresholds of 1 m and 1 rad/s: a run holds when it meets the task; under the default
    # tolerances none does (LENIENT), whatever its solver flag (exact's are solver-valid)
    valid = runs.groupby("solver").solver_valid.apply(lambda v: set(v.astype(str)))
    assert valid["exact"] == {"True"} and valid["rnn"] == valid["rnn-nt"] == {"False"}
    assert set(runs.meets_task.astype(str)) == {"False"}
    assert all(r.startswith("velocity excess") for r in runs[runs.solver == "exact"].task_reason)
    assert not bd.held_all.any() and bd.breakdown_value.isna().all()
    doc = pd.read_csv(tiny / "columns.csv", keep_default_na=False)
    assert {"axis", "breakdown_value", "held_all"} <= set(doc.column)
    meta = json.loads((tiny / "meta.json").read_text())["suites"]["tiny-sweep"]
    assert meta["breakdown"] == {"pos_err_max_m": 1.0, "vel_violation_max": 1.0}
    assert meta["sweep"]["noise"] == {"base": {"noise_scale": [0.5, 4.0], "frequency_scale": []}}
    # the scale multiplies the noise that reaches the loop: exact's error grows with it
    e = runs[runs.solver == "exact"].sort_values("noise_scale").pos_err_max_m.to_numpy()
    assert e[0] < e[2]


def test_tiny_sweep_rejudged_with_edited_tolerances(lenient):
    """meta.json's [task] edited, the tables rebuilt: every run within 5 mm and 0.1 rad/s holds
    but rnn-nt at ε = 3e-4 (9.0 mm): its ε breakdown point is the nominal 1e-4."""
    runs = pd.read_csv(lenient / "runs.csv", keep_default_na=False)
    bad = runs[runs.meets_task.astype(str) == "False"]
    assert list(zip(bad.solver, bad.epsilon, strict=True)) == [("rnn-nt", 3e-4)]
    held = pd.read_csv(lenient / "breakdown.csv").set_index(["solver", "axis"])
    for key in (("exact", "noise_scale"), ("rnn", "noise_scale"), ("rnn-nt", "noise_scale")):
        assert (held.loc[key, "breakdown_value"], bool(held.loc[key, "held_all"])) == (4.0, True)
    assert held.loc[("rnn-nt", "epsilon"), "breakdown_value"] == 1e-4
    assert not held.loc[("rnn-nt", "epsilon"), "held_all"]


def test_tiny_sweep_report_section(tiny, lenient):
    html = (tiny / "index.html").read_text()
    assert "Sweeps and breakdown points" in html
    assert 'id="breakdown-tiny-sweep"' in html
    blob = html.split('<script type="application/json" id="figures">', 1)[1]
    figs = json.loads(blob.split("</script>", 1)[0].replace("<\\/", "</"))
    ids = [f"sweep-tiny-sweep-paper-arm-circle-base-{a}" for a in ("epsilon", "noise-scale")]
    for fid in ids:
        assert f'id="{fid}"' in html
    fig = figs[ids[1]]
    assert fig["layout"]["xaxis"]["type"] == "log" and fig["layout"]["yaxis"]["type"] == "log"
    for xa, col in (("x", "pos_err_max_m"), ("x2", "vel_violation_max")):
        panel = [t for t in fig["data"] if t.get("xaxis") == xa]
        lines = [t for t in panel if t.get("mode") == "lines+markers"]
        assert [t["name"] for t in lines] == ["exact", "rnn", "rnn-nt"]
        assert lines[0]["x"] == [0.5, 1.0, 4.0]
        runs = pd.read_csv(tiny / "runs.csv")
        exact = runs[runs.solver == "exact"].sort_values("noise_scale")[col].to_numpy()
        assert lines[0]["y"] == pytest.approx(list(exact))
        stars = [t for t in panel if t["name"].endswith("breakdown")]
        assert stars == []  # the default tolerances: no run meets the task, no star
    html = (lenient / "index.html").read_text()
    blob = html.split('<script type="application/json" id="figures">', 1)[1]
    fig = json.loads(blob.split("</script>", 1)[0].replace("<\\/", "</"))[ids[1]]
    stars = [(t["name"], t["x"]) for t in fig["data"]
             if t["name"].endswith("breakdown") and t.get("xaxis") == "x"]
    # within 5 mm and 0.1 rad/s every solver held up to the largest scale
    assert stars == [("exact breakdown", [4.0]), ("rnn breakdown", [4.0]),
                     ("rnn-nt breakdown", [4.0])]
    # the noise-case figure shows the nominal runs only
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False)
    nominal = runs[(runs.solver == "exact") & (runs.sweep_axis == "")].pos_err_max_m
    noise = figs["noise-tiny-sweep-paper-arm-circle"]["data"]
    assert noise[0]["name"] == "exact" and noise[0]["y"] == pytest.approx([nominal.iloc[0]])


def test_tiny_sweep_claims(tiny):
    table = claims_table(tiny, "tiny-sweep")
    lines = list(table.claim)
    assert any("rnn-nt's joint velocities overshoot their limits less than rnn's over the noise "
               "amplitude sweep 0.5–4" in c for c in lines)
    eps = table[table.claim.str.contains("scales with ε")]
    assert len(eps) == 1 and "log-log slope" in eps.measured.iloc[0]
    runs = pd.read_csv(tiny / "runs.csv")
    net = runs[(runs.solver == "rnn-nt") & (runs.noise_scale == 1.0)].sort_values("epsilon")
    want = np.log(net.pos_err_max_m.to_numpy())
    slope = (want[-1] - want[0]) / (np.log(3e-4) - np.log(1e-4))
    assert f"{slope:.2f}" in eps.measured.iloc[0]


def test_sweeps_do_not_multiply_snapshot_sets():
    from toknet_bench.run.snapshots import instance_sets

    data = {**BASE, "sweep": {"velocity_limit": [0.5], "epsilon": [3e-4]},
            "snapshots": {"rollout_instances": 1}}
    s = parse_suite(data)
    assert len(s.runs) == 2 * 3 and len(instance_sets(s)) == 1
    assert instance_sets(s).popitem()[1].sweep_axis == ""
