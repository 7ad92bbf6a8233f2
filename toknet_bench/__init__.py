"""toknet-bench: benchmark solvers for time-optimal kinematic control of manipulators.

The public API (README, "Library API"), one name per concept, by the wing that defines it:

- the problem: robots, desired paths, noise, formulation (5) (:mod:`.problem`);
- the references: the exact k* and TOPP-RA's minimum time (:mod:`.reference`);
- solvers: QP solvers behind one interface, your own registered by name (:mod:`.solvers`);
- the closed loop: controllers, limits, ``simulate`` (:mod:`.loop`);
- suites, their runs and results folders, the report (:mod:`.suite`, :mod:`.run`,
  :mod:`.results`, :mod:`.report`).

Everything else is internal; ``__all__`` lists what is public.
"""

from .errors import ToknetError, UnreachablePathError
from .loop.controllers import (
    Controller,
    StepOutput,
    controller_names,
    make_controller,
    register_controller,
)
from .loop.limits import Box, Limit
from .loop.rollout import RolloutResult, RolloutSettings, simulate
from .problem.formulation import KinematicQP
from .problem.noise import HarmonicNoise, NoiseSpec, noise_preset
from .problem.paths import CallablePath, Circle, Path, Polyline, Square, make_path
from .problem.robots import (
    Robot,
    example_robot_data_dir,
    load_robot,
    robot_from_dh,
    robot_from_urdf,
    robot_names,
)
from .reference.kstar import ReferenceSolution, check_reference, optimal_k, solve_reference
from .reference.toppra import toppra_time
from .report.build import build_report
from .report.compare import compare
from .results.store import ResultsStore
from .run.runner import RunSummary, run_suite
from .run.tune import tune
from .solvers import (
    QPSolver,
    Solution,
    Verification,
    available_solvers,
    make_solver,
    register_solver,
    solver_names,
    verify,
)
from .solvers.profiles import Profile, load_profile
from .suite.load import Suite, load_suite, parse_suite, suite_names

__version__ = "0.1.0"

__all__ = [
    "Box",
    "CallablePath",
    "Circle",
    "Controller",
    "HarmonicNoise",
    "KinematicQP",
    "Limit",
    "NoiseSpec",
    "Path",
    "Polyline",
    "Profile",
    "QPSolver",
    "ReferenceSolution",
    "ResultsStore",
    "Robot",
    "RolloutResult",
    "RolloutSettings",
    "RunSummary",
    "Solution",
    "Square",
    "StepOutput",
    "Suite",
    "ToknetError",
    "UnreachablePathError",
    "Verification",
    "available_solvers",
    "build_report",
    "check_reference",
    "compare",
    "controller_names",
    "example_robot_data_dir",
    "load_profile",
    "load_robot",
    "load_suite",
    "make_controller",
    "make_path",
    "make_solver",
    "noise_preset",
    "optimal_k",
    "parse_suite",
    "register_controller",
    "register_solver",
    "robot_from_dh",
    "robot_from_urdf",
    "robot_names",
    "run_suite",
    "simulate",
    "solve_reference",
    "solver_names",
    "suite_names",
    "toppra_time",
    "tune",
    "verify",
]
