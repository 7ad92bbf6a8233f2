"""toknet-bench: benchmark solvers for time-optimal kinematic control of manipulators.

The library API (see README): robots, paths, formulation (5), the exact reference k*,
discrete QP solvers, the paper's recurrent networks, and the benchmark runner.
"""

from .errors import ToknetError, UnreachablePathError
from .problem.formulation import KinematicQP
from .problem.paths import CallablePath, Circle, Path, Polyline, Square, make_path
from .problem.robots import Robot, load_robot, robot_from_dh, robot_from_urdf, robot_names
from .reference.kstar import ReferenceSolution, check_reference, optimal_k, solve_reference
from .run.tune import tune

__version__ = "0.1.0"

__all__ = [
    "CallablePath",
    "Circle",
    "KinematicQP",
    "Path",
    "Polyline",
    "ReferenceSolution",
    "Robot",
    "Square",
    "ToknetError",
    "UnreachablePathError",
    "check_reference",
    "load_robot",
    "make_path",
    "optimal_k",
    "robot_from_dh",
    "robot_from_urdf",
    "robot_names",
    "solve_reference",
    "tune",
]
