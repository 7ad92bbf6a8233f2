"""The networks keep an acceleration limit in the joints' own motion (docs/design.md §2
"Acceleration limit"), not only in their period-end commands.

Under ``acceleration_limit`` a, a network's θ̇ is its ODE's output, so the joints move inside
the control period: the step's box [θ̇_prev ± a·dt] bounds only the period-end command. The
joints' mean velocity per period, Δθ/dt, must change by at most a·dt from one period to the
next (and from rest), which |θ̈| ≤ a over the motion guarantees. The expected bound is the limit
itself; the measured quantity is read from the trace's θ (not from the kernel's own
bookkeeping). Under ``state`` noise the bound holds too (the noise acts inside the network);
``actuation`` noise moves the joints after the controller and is exempt.
"""

from __future__ import annotations

import numpy as np
import pytest

from toknet_bench.errors import ToknetError
from toknet_bench.loop.controllers import make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.networks import NETWORKS
from toknet_bench.problem.noise import NoiseSpec, noise_preset
from toknet_bench.problem.paths import make_path
from toknet_bench.problem.robots import load_robot
from toknet_bench.reference.toppra import toppra_time

A = 2.0  # [rad/s²]
V = 0.4  # [rad/s]
DT = 1e-3  # [s]
#: The bound's slack: RK4's stage quadrature of ∫θ̇ against the exact integral of a motion
#: with |θ̈| ≤ a (≪ 1e-3 at 200+ fine steps per period).
SLACK = 1e-3


def _robot_and_circle(name: str):
    robot = load_robot(name)
    return robot, make_path("circle", robot.position(robot.q0), size=0.05, S=2.0)


@pytest.fixture(scope="module")
def ur5():
    return _robot_and_circle("ur5")


@pytest.fixture(scope="module")
def paper_arm():
    return _robot_and_circle("paper-arm")


def mean_velocity_jumps(trace, n: int) -> np.ndarray:
    """|Δv| [rad/s] per period and joint, v = Δθ/dt the joints' mean velocity over each period
    (from the trace's θ at the periods' starts), from rest (v = 0 before the first period)."""
    theta = trace[[f"theta_{j}" for j in range(n)]].to_numpy(float)
    v = np.vstack([np.zeros(n), np.diff(theta, axis=0) / DT])
    return np.abs(np.diff(v, axis=0))


def _run(robot, path, name: str, channel: str, t_max: float, accel=A, **settings):
    noise = None if channel == "none" else NoiseSpec(noise_preset("base"), channel)
    st = RolloutSettings(t_max=t_max, acceleration_limit=accel, **settings)
    return simulate(robot, path, make_controller(name), st, noise=noise, velocity_limit=V)


#: Every network on the UR5 (n = 6: the fused m = 3 loop); rnn and rnn-nt also on the paper
#: arm (n = 7: the SIMD lanes loop).
CASES = [(name, "ur5") for name in NETWORKS] + [("rnn", "paper-arm"), ("rnn-nt", "paper-arm")]


@pytest.mark.parametrize("channel", ["none", "state"])
@pytest.mark.parametrize(("name", "robot"), CASES)
def test_joints_mean_velocity_changes_by_at_most_a_dt(name, robot, channel, ur5, paper_arm):
    """UR5 (URDF), 5 cm circle, a = 2 rad/s², ±0.4 rad/s: over the first 0.15 s (from rest,
    the box's saturation and the first infeasible steps), every period's mean velocity is
    within a·dt·(1 + 1e-3) of the previous one. Before the bound (the box alone) the networks
    reached 2.3·a·dt noise-free and up to 4.1·a·dt under base state noise."""
    robot_, path = ur5 if robot == "ur5" else paper_arm
    res = _run(robot_, path, name, channel, t_max=0.15)
    assert res.metrics["steps"] == 150
    jumps = mean_velocity_jumps(res.trace, robot_.nq)
    assert np.isfinite(jumps).all()
    assert jumps.max() <= A * DT * (1 + SLACK), jumps.max() / (A * DT)
    assert jumps.max() >= 0.5 * A * DT  # the limit binds: the test sees it


def test_per_joint_limits_and_the_general_loop(ur5):
    """One acceleration per joint, with the orientation kept (m = 6: the general loop), under
    state noise: each joint's mean velocity changes by at most its own a_j·dt."""
    robot, path = ur5
    a = np.array([1.0, 2.0, 3.0, 1.5, 2.5, 4.0])
    res = _run(robot, path, "rnn-nt", "state", t_max=0.1, accel=tuple(a), orientation=True)
    jumps = mean_velocity_jumps(res.trace, robot.nq)
    assert (jumps.max(axis=0) <= a * DT * (1 + SLACK)).all(), jumps.max(axis=0) / (a * DT)
    assert (jumps.max(axis=0) >= 0.5 * a * DT).any()


def test_rnn_nt_does_not_beat_the_toppra_bound_of_its_own_path(ur5):
    """The case of issue 30: rnn-nt on the UR5 circle ran 1.915 s against 2.02 s, the TOPP-RA
    minimum time of its own joint path under the same limits (ratio 0.946): its joints broke
    a inside the periods. Bounded, the run respects the limits over its whole motion, so it
    cannot be faster than that minimum time (ratio ≥ 1 up to TOPP-RA's grid, 1e-3)."""
    robot, path = ur5
    res = _run(robot, path, "rnn-nt", "none", t_max=4.0)
    assert res.metrics["status"] == "completed"
    jumps = mean_velocity_jumps(res.trace, robot.nq)
    assert jumps.max() <= A * DT * (1 + SLACK)
    t_task = res.metrics["task_time_s"]
    bound = toppra_time(res.trace, np.full(robot.nq, V), A, task_time=t_task)
    assert t_task / bound >= 1 - 1e-3, (t_task, bound)


def test_limit_acceleration_rejects_bad_values():
    net = NETWORKS["rnn"]()
    for bad in (0.0, -1.0, float("nan"), float("inf"), [[1.0]]):
        with pytest.raises(ToknetError, match="acceleration"):
            net.limit_acceleration(bad)
    net.limit_acceleration([1.0, 2.0])
    net.reset(3, 3, np.random.default_rng(0))
    with pytest.raises(ToknetError, match="2 entries for 3 joints"):
        net._rates()
