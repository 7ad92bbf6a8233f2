"""Solver settings profiles: bundled files, the tolerance mapping, validation errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from toknet_bench.errors import ToknetError
from toknet_bench.profiles import (
    BUNDLED_PROFILES,
    Profile,
    _bundled_dir,
    load_profile,
    parse_profile,
    profile_names,
)
from toknet_bench.solvers import available_solvers, make_solver
from toknet_bench.solvers.perf import random_instances
from toknet_bench.solvers.qpsolvers_backend import TIME_LIMIT_KEY

REPO = Path(__file__).resolve().parent.parent


def test_bundled_profiles_exist_at_repo_root_and_load():
    assert set(BUNDLED_PROFILES) <= set(profile_names())
    for name in BUNDLED_PROFILES:
        assert (REPO / "solvers" / f"{name}.toml").is_file()
    assert _bundled_dir() is not None
    assert load_profile("default").tolerance == 1e-6
    assert load_profile("high-accuracy").tolerance == 1e-9
    assert load_profile("low-accuracy").tolerance == 1e-3


@pytest.mark.parametrize("name", ["high-accuracy", "low-accuracy"])
def test_one_tolerance_mapped_onto_every_solver(name):
    prof = load_profile(name)
    tol = prof.tolerance
    expected = {
        "osqp": ("eps_abs",), "proxqp": ("eps_abs", "eps_duality_gap_abs"),
        "clarabel": ("tol_feas", "tol_gap_abs", "tol_gap_rel"), "daqp": ("primal_tol",),
        "highs": ("primal_feasibility_tolerance", "dual_feasibility_tolerance"),
        "piqp": ("eps_abs", "eps_duality_gap_abs"), "scs": ("eps_abs",),
    }
    for solver, keys in expected.items():
        for key in keys:
            assert prof.solvers[solver][key] == tol, (solver, key)
    # a per-solve time limit wherever the solver has one
    for solver, key in TIME_LIMIT_KEY.items():
        assert prof.solvers[solver][key] == prof.time_limit_s, solver


def test_default_profile_keeps_solver_defaults_but_limits_time():
    prof = load_profile("default")
    for solver, key in TIME_LIMIT_KEY.items():
        assert prof.solvers[solver] == {key: prof.time_limit_s}


def test_twins_inherit_sections():
    prof = load_profile("high-accuracy")
    assert prof.settings_for("osqp-native") == prof.solvers["osqp"]
    assert prof.settings_for("proxqp-native") == prof.solvers["proxqp"]
    assert prof.settings_for("clarabel-native") == prof.solvers["clarabel"]
    assert prof.settings_for("cvxpy:scs") == prof.solvers["scs"]
    assert prof.settings_for("cvxpy") == prof.solvers["clarabel"]
    assert prof.settings_for("quadprog") == {}
    assert prof.settings_for("exact") == {}


def test_every_bundled_setting_is_accepted_by_its_solver():
    """Each profile's names really reach the solver: no solve fails on a bad keyword."""
    qp = random_instances("panda", 1, seed=3)[0]
    names = [n for n, (ok, _) in available_solvers().items() if ok and not n.startswith("test-")]
    for pname in BUNDLED_PROFILES:
        prof = load_profile(pname)
        for name in names:
            if "highs" in name:
                prof_used = prof.with_overrides(name, time_limit=0.05)
            else:
                prof_used = prof
            sol = make_solver(name, prof_used).solve(qp)
            if name != "quadprog":
                assert sol.status != "exception", (pname, name, sol.reason)


def test_unknown_solver_in_profile():
    with pytest.raises(ToknetError) as exc:
        parse_profile('tolerance = 1e-6\n[solvers.gurobi-fast]\neps = 1e-6\n', "mine")
    msg = str(exc.value)
    assert "mine" in msg and "gurobi-fast" in msg and "\n" not in msg


@pytest.mark.parametrize("solver,key", [
    ("osqp", "polish"),            # OSQP ≥ 1.0 calls it "polishing"
    ("clarabel", "eps_abs"),
    ("daqp", "eps_abs"),
    ("highs", "feasibility_tol"),
    ("proxqp-native", "tolerance"),
    ("scs", "eps"),
    ("quadprog", "tol"),
    ("exact", "solver"),
])
def test_unknown_parameter_in_profile(solver, key):
    text = f'tolerance = 1e-6\n[solvers."{solver}"]\n{key} = 1e-6\n'
    with pytest.raises(ToknetError) as exc:
        parse_profile(text, "mine")
    msg = str(exc.value)
    assert solver in msg and key in msg and "\n" not in msg


def test_bad_profiles():
    with pytest.raises(ToknetError, match="tolerance"):
        parse_profile("tolerance = -1\n")
    with pytest.raises(ToknetError, match="tolerance"):
        parse_profile("[solvers.osqp]\neps_abs = 1e-3\n")
    with pytest.raises(ToknetError, match="unknown top-level"):
        parse_profile("tolerance = 1e-3\ntolerence = 1\n")
    with pytest.raises(ToknetError, match="invalid TOML"):
        parse_profile("tolerance = = 1\n")
    with pytest.raises(ToknetError, match="unknown profile"):
        load_profile("ultra-accuracy")
    with pytest.raises(ToknetError, match="not found"):
        load_profile("/nonexistent/x.toml")


def test_profile_from_path_and_object(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('tolerance = 1e-5\n[solvers.osqp]\neps_abs = 1e-5\neps_rel = 0.0\n')
    prof = load_profile(path)
    assert prof.name == "mine" and prof.source == str(path)
    assert make_solver("osqp-native", prof).settings == {"eps_abs": 1e-5, "eps_rel": 0.0}
    assert load_profile(prof) is prof
    assert make_solver("osqp", str(path)).settings["eps_abs"] == 1e-5
    assert isinstance(prof, Profile)
