"""Solver settings profiles: bundled files, the tolerance mapping, validation errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from toknet_bench.errors import ToknetError
from toknet_bench.solvers import available_solvers, make_solver, validate_profile
from toknet_bench.solvers.base import profile_settings, solver_names
from toknet_bench.solvers.profiles import (
    BUNDLED_PROFILES,
    Profile,
    _bundled_dir,
    load_profile,
    parse_profile,
    profile_names,
)
from toknet_bench.solvers.timing import random_instances

REPO = Path(__file__).resolve().parent.parent
#: Each solver's native per-solve time-limit name [s] (from the solvers' own docs).
#: What every profile gives a solver (``Library.required``): DAQP's proximal weight, as
#: (5)'s Hessian is singular (docs/design.md §7 "Profiles").
REQUIRED = {"daqp": {"eps_prox": 1e-6}, "cvxpy:daqp": {"eps_prox": 1e-6}}
TIME_LIMIT_KEY = {"osqp": "time_limit", "clarabel": "time_limit", "daqp": "time_limit",
                  "highs": "time_limit", "scs": "time_limit_secs"}

#: Effective settings of every registered solver under each bundled profile, as dumped from
#: main before the mapping moved into the adapters (the contract of this change).
EFFECTIVE = {
    "default": {
        "clarabel": {"time_limit": 1.0},
        "clarabel-native": {"time_limit": 1.0},
        "cvxpy": {"time_limit": 1.0},
        "cvxpy:clarabel": {"time_limit": 1.0},
        "cvxpy:daqp": {"eps_prox": 1e-06, "time_limit": 1.0},
        "cvxpy:highs": {"time_limit": 1.0},
        "cvxpy:osqp": {"time_limit": 1.0},
        "cvxpy:piqp": {},
        "cvxpy:proxqp": {},
        "cvxpy:scs": {"time_limit_secs": 1.0},
        "daqp": {"eps_prox": 1e-06, "time_limit": 1.0},
        "exact": {},
        "highs": {"time_limit": 1.0},
        "osqp": {"time_limit": 1.0},
        "osqp-native": {"time_limit": 1.0},
        "piqp": {},
        "proxqp": {},
        "proxqp-native": {},
        "quadprog": {},
        "scs": {"time_limit_secs": 1.0},
    },
    "high-accuracy": {
        "clarabel": {
            "time_limit": 1.0, "tol_feas": 1e-09, "tol_gap_abs": 1e-09, "tol_gap_rel": 1e-09,
        },
        "clarabel-native": {
            "time_limit": 1.0, "tol_feas": 1e-09, "tol_gap_abs": 1e-09, "tol_gap_rel": 1e-09,
        },
        "cvxpy": {"time_limit": 1.0, "tol_feas": 1e-09, "tol_gap_abs": 1e-09, "tol_gap_rel": 1e-09},
        "cvxpy:clarabel": {
            "time_limit": 1.0, "tol_feas": 1e-09, "tol_gap_abs": 1e-09, "tol_gap_rel": 1e-09,
        },
        "cvxpy:daqp": {"eps_prox": 1e-06, "primal_tol": 1e-09, "time_limit": 1.0},
        "cvxpy:highs": {
            "dual_feasibility_tolerance": 1e-09, "primal_feasibility_tolerance": 1e-09,
            "time_limit": 1.0,
        },
        "cvxpy:osqp": {
            "eps_abs": 1e-09, "eps_rel": 0.0, "max_iter": 10000, "polishing": True,
            "time_limit": 1.0,
        },
        "cvxpy:piqp": {
            "eps_abs": 1e-09, "eps_duality_gap_abs": 1e-09, "eps_duality_gap_rel": 0.0,
            "eps_rel": 0.0,
        },
        "cvxpy:proxqp": {
            "check_duality_gap": True, "eps_abs": 1e-09, "eps_duality_gap_abs": 1e-09,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "cvxpy:scs": {"eps_abs": 1e-09, "eps_rel": 0.0, "time_limit_secs": 1.0},
        "daqp": {"eps_prox": 1e-06, "primal_tol": 1e-09, "time_limit": 1.0},
        "exact": {},
        "highs": {
            "dual_feasibility_tolerance": 1e-09, "primal_feasibility_tolerance": 1e-09,
            "time_limit": 1.0,
        },
        "osqp": {
            "eps_abs": 1e-09, "eps_rel": 0.0, "max_iter": 10000, "polishing": True,
            "time_limit": 1.0,
        },
        "osqp-native": {
            "eps_abs": 1e-09, "eps_rel": 0.0, "max_iter": 10000, "polishing": True,
            "time_limit": 1.0,
        },
        "piqp": {
            "eps_abs": 1e-09, "eps_duality_gap_abs": 1e-09, "eps_duality_gap_rel": 0.0,
            "eps_rel": 0.0,
        },
        "proxqp": {
            "check_duality_gap": True, "eps_abs": 1e-09, "eps_duality_gap_abs": 1e-09,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "proxqp-native": {
            "check_duality_gap": True, "eps_abs": 1e-09, "eps_duality_gap_abs": 1e-09,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "quadprog": {},
        "scs": {"eps_abs": 1e-09, "eps_rel": 0.0, "time_limit_secs": 1.0},
    },
    "low-accuracy": {
        "clarabel": {
            "time_limit": 1.0, "tol_feas": 0.001, "tol_gap_abs": 0.001, "tol_gap_rel": 0.001,
        },
        "clarabel-native": {
            "time_limit": 1.0, "tol_feas": 0.001, "tol_gap_abs": 0.001, "tol_gap_rel": 0.001,
        },
        "cvxpy": {"time_limit": 1.0, "tol_feas": 0.001, "tol_gap_abs": 0.001, "tol_gap_rel": 0.001},
        "cvxpy:clarabel": {
            "time_limit": 1.0, "tol_feas": 0.001, "tol_gap_abs": 0.001, "tol_gap_rel": 0.001,
        },
        "cvxpy:daqp": {"eps_prox": 1e-06, "primal_tol": 0.001, "time_limit": 1.0},
        "cvxpy:highs": {
            "dual_feasibility_tolerance": 0.001, "primal_feasibility_tolerance": 0.001,
            "time_limit": 1.0,
        },
        "cvxpy:osqp": {"eps_abs": 0.001, "eps_rel": 0.0, "time_limit": 1.0},
        "cvxpy:piqp": {
            "eps_abs": 0.001, "eps_duality_gap_abs": 0.001, "eps_duality_gap_rel": 0.0,
            "eps_rel": 0.0,
        },
        "cvxpy:proxqp": {
            "check_duality_gap": True, "eps_abs": 0.001, "eps_duality_gap_abs": 0.001,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "cvxpy:scs": {"eps_abs": 0.001, "eps_rel": 0.0, "time_limit_secs": 1.0},
        "daqp": {"eps_prox": 1e-06, "primal_tol": 0.001, "time_limit": 1.0},
        "exact": {},
        "highs": {
            "dual_feasibility_tolerance": 0.001, "primal_feasibility_tolerance": 0.001,
            "time_limit": 1.0,
        },
        "osqp": {"eps_abs": 0.001, "eps_rel": 0.0, "time_limit": 1.0},
        "osqp-native": {"eps_abs": 0.001, "eps_rel": 0.0, "time_limit": 1.0},
        "piqp": {
            "eps_abs": 0.001, "eps_duality_gap_abs": 0.001, "eps_duality_gap_rel": 0.0,
            "eps_rel": 0.0,
        },
        "proxqp": {
            "check_duality_gap": True, "eps_abs": 0.001, "eps_duality_gap_abs": 0.001,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "proxqp-native": {
            "check_duality_gap": True, "eps_abs": 0.001, "eps_duality_gap_abs": 0.001,
            "eps_duality_gap_rel": 0.0, "eps_rel": 0.0,
        },
        "quadprog": {},
        "scs": {"eps_abs": 0.001, "eps_rel": 0.0, "time_limit_secs": 1.0},
    },
}


def test_bundled_profiles_exist_at_repo_root_and_load():
    assert set(BUNDLED_PROFILES) <= set(profile_names())
    for name in BUNDLED_PROFILES:
        assert (REPO / "solvers" / f"{name}.toml").is_file()
    assert _bundled_dir() is not None
    assert load_profile("default").tolerance == 1e-6
    assert load_profile("high-accuracy").tolerance == 1e-9
    assert load_profile("low-accuracy").tolerance == 1e-3


@pytest.mark.parametrize("pname", BUNDLED_PROFILES)
def test_effective_settings_of_bundled_profiles_are_unchanged(pname):
    """Every registered solver receives exactly the settings it received before the move."""
    prof = load_profile(pname)
    assert set(EFFECTIVE[pname]) <= set(solver_names())
    for name, expected in EFFECTIVE[pname].items():
        assert profile_settings(name, prof) == expected, (pname, name)
        if available_solvers()[name][0]:
            assert make_solver(name, prof).settings == expected, (pname, name)


def test_bundled_sections_hold_only_what_is_not_derived():
    assert load_profile("default").solvers == {}
    assert load_profile("low-accuracy").solvers == {}
    assert load_profile("high-accuracy").solvers == {"osqp": {"polishing": True,
                                                              "max_iter": 10000}}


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
            assert profile_settings(solver, prof)[key] == tol, (solver, key)
    # a per-solve time limit wherever the solver has one
    for solver, key in TIME_LIMIT_KEY.items():
        assert profile_settings(solver, prof)[key] == prof.time_limit_s, solver


def test_mapping_follows_the_profile_values():
    prof = parse_profile("tolerance = 1e-7\ntime_limit_s = 0.25\n")
    assert profile_settings("osqp", prof) == {"eps_abs": 1e-7, "eps_rel": 0.0,
                                              "time_limit": 0.25}
    assert profile_settings("scs", prof) == {"eps_abs": 1e-7, "eps_rel": 0.0,
                                             "time_limit_secs": 0.25}
    assert profile_settings("cvxpy", prof) == {"tol_feas": 1e-7, "tol_gap_abs": 1e-7,
                                               "tol_gap_rel": 1e-7, "time_limit": 0.25}
    no_limit = parse_profile("tolerance = 1e-7\nmap_tolerance = false\n")
    assert all(profile_settings(n, no_limit) == REQUIRED.get(n, {}) for n in solver_names())


def test_default_profile_keeps_solver_defaults_but_limits_time():
    prof = load_profile("default")
    for solver, key in TIME_LIMIT_KEY.items():
        assert profile_settings(solver, prof) == {**REQUIRED.get(solver, {}),
                                                  key: prof.time_limit_s}
    for solver in ("proxqp", "piqp", "quadprog", "exact"):
        assert profile_settings(solver, prof) == {}


def test_twins_inherit_sections():
    prof = load_profile("high-accuracy")
    for twin, of in (("osqp-native", "osqp"), ("proxqp-native", "proxqp"),
                     ("clarabel-native", "clarabel"), ("cvxpy:scs", "scs"),
                     ("cvxpy", "clarabel")):
        assert profile_settings(twin, prof) == profile_settings(of, prof), twin
    assert profile_settings("quadprog", prof) == {}
    assert profile_settings("exact", prof) == {}
    # the solver's own section is laid over its twin's, key by key
    mine = parse_profile('tolerance = 1e-6\n[solvers.osqp]\npolishing = true\n'
                         '[solvers."osqp-native"]\nmax_iter = 7\n')
    assert profile_settings("osqp-native", mine) == {"eps_abs": 1e-6, "eps_rel": 0.0,
                                                     "polishing": True, "max_iter": 7}
    assert profile_settings("osqp", mine) == {"eps_abs": 1e-6, "eps_rel": 0.0,
                                              "polishing": True}


def test_profiles_module_is_plain_data():
    """The profiles module is plain data: of this package it imports only ``bundled`` and
    ``errors``, none of the solver adapters that read its profiles (no import cycle)."""
    import ast

    src = (REPO / "toknet_bench" / "solvers" / "profiles.py").read_text()
    ours = [node for node in ast.walk(ast.parse(src))
            if isinstance(node, ast.ImportFrom) and node.level]
    assert ours and {(n.level, n.module) for n in ours} <= {(2, "bundled"), (2, "errors")}


def test_every_bundled_setting_is_accepted_by_its_solver():
    """Each profile's names really reach the solver: no solve fails on a bad keyword."""
    qp = random_instances("panda", 1, seed=3)[0]
    names = [n for n, (ok, _) in available_solvers().items() if ok and not n.startswith("test-")]
    for pname in BUNDLED_PROFILES:
        prof = load_profile(pname)
        validate_profile(prof)
        for name in names:
            if "highs" in name:
                prof_used = prof.with_overrides(name, time_limit=0.05)
            else:
                prof_used = prof
            sol = make_solver(name, prof_used).solve(qp)
            if name != "quadprog":
                assert sol.status != "exception", (pname, name, sol.reason)


def test_unknown_solver_in_profile():
    prof = parse_profile('tolerance = 1e-6\n[solvers.gurobi-fast]\neps = 1e-6\n', "mine")
    with pytest.raises(ToknetError) as exc:
        validate_profile(prof)
    msg = str(exc.value)
    assert "mine" in msg and "gurobi-fast" in msg and "osqp" in msg and "\n" not in msg


@pytest.mark.parametrize("solver,key,listed", [
    ("osqp", "polish", "polishing"),            # OSQP >= 1.0 calls it "polishing"
    ("clarabel", "eps_abs", "tol_feas"),
    ("daqp", "eps_abs", "primal_tol"),
    ("highs", "feasibility_tol", "primal_feasibility_tolerance"),
    ("proxqp", "eps_primal_infeasibility", "eps_primal_inf"),
    ("piqp", "eps", "eps_abs"),
    ("scs", "eps", "eps_abs"),
    ("scs", "use_indirect", "linear_solver"),   # removed in SCS 3.3
    ("quadprog", "tol", "factorized"),
    ("osqp-native", "polish", "polishing"),
    ("proxqp-native", "tolerance", "eps_abs"),
    ("clarabel-native", "eps_abs", "tol_feas"),
    ("cvxpy", "eps_abs", "tol_feas"),
    ("cvxpy:osqp", "polish_refine", "polishing"),
    ("cvxpy:scs", "eps", "eps_abs"),
    ("cvxpy:proxqp", "eps_primal_inf", "eps_abs"),  # cvxpy forwards only some to ProxQP
    ("cvxpy:daqp", "time_limit", "primal_tol"),     # cvxpy forwards only some to DAQP
    ("exact", "solver", "method"),
])
def test_unknown_parameter_in_profile(solver, key, listed):
    text = f'tolerance = 1e-6\n[solvers."{solver}"]\n{key} = 1e-6\n'
    prof = parse_profile(text, "mine")        # the structure is fine
    with pytest.raises(ToknetError) as exc:
        validate_profile(prof)
    msg = str(exc.value)
    assert solver in msg and repr(key) in msg and "\n" not in msg
    assert "valid:" in msg and listed in msg.split("valid:", 1)[1]
    with pytest.raises(ToknetError, match=repr(key)):
        make_solver(solver, prof)


def test_bad_profiles():
    with pytest.raises(ToknetError, match="tolerance"):
        parse_profile("tolerance = -1\n")
    with pytest.raises(ToknetError, match="tolerance"):
        parse_profile("[solvers.osqp]\neps_abs = 1e-3\n")
    with pytest.raises(ToknetError, match="tolerance"):
        validate_profile(Profile("p", float("nan")))
    with pytest.raises(ToknetError, match="unknown top-level"):
        parse_profile("tolerance = 1e-3\ntolerence = 1\n")
    with pytest.raises(ToknetError, match="invalid TOML"):
        parse_profile("tolerance = = 1\n")
    with pytest.raises(ToknetError, match="time_limit_s"):
        parse_profile("tolerance = 1e-3\ntime_limit_s = -1\n")
    with pytest.raises(ToknetError, match="map_tolerance"):
        parse_profile("tolerance = 1e-3\nmap_tolerance = 1\n")
    with pytest.raises(ToknetError, match=r"\[solvers.osqp\] must be a table"):
        parse_profile("tolerance = 1e-3\nsolvers.osqp = 3\n")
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
    # with_overrides is plain data: a new explicit section, the original untouched
    over = prof.with_overrides("osqp", max_iter=3)
    assert over.section("osqp") == {"eps_abs": 1e-5, "eps_rel": 0.0, "max_iter": 3}
    assert prof.section("osqp") == {"eps_abs": 1e-5, "eps_rel": 0.0}
