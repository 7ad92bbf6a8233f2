"""The public API: ``toknet_bench.__all__`` is what the package offers, and each name in it
imports from the package itself and is defined inside it."""

import importlib

import toknet_bench


def test_every_public_name_imports():
    namespace: dict = {}
    exec("from toknet_bench import *", namespace)
    public = {k for k in namespace if not k.startswith("__")}
    assert public == set(toknet_bench.__all__)
    assert len(toknet_bench.__all__) == len(set(toknet_bench.__all__))
    for name in toknet_bench.__all__:
        obj = getattr(toknet_bench, name)
        module = importlib.import_module(obj.__module__)
        assert obj.__module__.startswith("toknet_bench.") and getattr(module, name) is obj, name


def test_the_readme_names_are_public():
    """The names the README's library example and its text use (issue 31)."""
    for name in ("simulate", "RolloutSettings", "make_controller", "HarmonicNoise", "NoiseSpec",
                 "register_solver", "QPSolver", "Solution", "robot_from_urdf", "Polyline",
                 "solve_reference", "optimal_k", "parse_suite", "load_suite", "run_suite",
                 "build_report", "Limit", "example_robot_data_dir"):
        assert name in toknet_bench.__all__, name
