"""The generated robots: chain-N's kinematics against finite differences of its forward
kinematics and against the documented DH pattern multiplied out by hand; mobile-panda's base
columns against the planar joint's closed form; the stated reach, rank and bad names."""

import math

import numpy as np
import pinocchio as pin
import pytest

from toknet_bench import ToknetError, load_robot
from toknet_bench.loop.rollout import reach
from toknet_bench.problem.robots import robot_name_problem


def _pose(robot, q):
    """(position [m], rotation) of the end effector by pinocchio's forward kinematics."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    M = robot.data.oMf[robot.frame_id]
    return M.translation.copy(), M.rotation.copy()


def _fd_jacobian(robot, q, h=1e-6):
    """(6, n) central differences of the forward kinematics: position rows, then the angular
    velocity rows from log3(R(q + h e) R(q − h e)ᵀ) / 2h (world-aligned)."""
    cols = []
    for e in np.eye(robot.nq):
        p1, R1 = _pose(robot, q + h * e)
        p0, R0 = _pose(robot, q - h * e)
        cols.append(np.concatenate([(p1 - p0) / (2 * h), pin.log3(R1 @ R0.T) / (2 * h)]))
    return np.column_stack(cols)


@pytest.mark.parametrize("n", [3, 7, 28, 256])
def test_chain_jacobian_matches_finite_differences(n):
    robot = load_robot(f"chain-{n}")
    rng = np.random.default_rng(n)
    for q in (robot.q0, robot.random_configuration(rng)):
        _, J = robot.kinematics(q, orientation=True)
        np.testing.assert_allclose(J, _fd_jacobian(robot, q), atol=1e-8)


def _mdh(alpha, a, d, theta):
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -sa * d],
                     [st * sa, ct * sa, ca, ca * d], [0, 0, 0, 1]])


@pytest.mark.parametrize("n", [3, 4, 9])
def test_chain_follows_the_documented_dh_pattern(n):
    """α₀ = 0, α_{i−1} = (−1)^i π/2, a = 0, d = 1/N, tool (1/N, 0, 0): the product by hand."""
    robot = load_robot(f"chain-{n}")
    q = np.random.default_rng(1).uniform(-math.pi, math.pi, n)
    T = np.eye(4)
    for i in range(1, n + 1):
        T = T @ _mdh(0.0 if i == 1 else (-1) ** i * math.pi / 2, 0.0, 1 / n, q[i - 1])
    tip = T @ np.array([1 / n, 0, 0, 1])
    np.testing.assert_allclose(robot.position(q), tip[:3], atol=1e-14)
    i = np.arange(1, n + 1)
    np.testing.assert_array_equal(robot.q0, np.where(i % 2 == 1, 0.4, 0.5 * np.sin(2.4 * i)))
    np.testing.assert_array_equal(robot.velocity_limit, np.full(n, 7 / n))
    center, radius = reach(robot)
    np.testing.assert_allclose(center, [0, 0, 1 / n], atol=1e-15)
    assert radius == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("n", [3, 5, 6, 7, 9, 14, 28, 40, 56, 112, 224, 256])
def test_chain_start_pose_is_away_from_singularities(n):
    """The stated smallest singular values at the start pose (chains module docstring)."""
    robot = load_robot(f"chain-{n}")
    _, J = robot.kinematics(robot.q0, orientation=True)
    s3 = np.linalg.svd(J[:3], compute_uv=False)[-1]
    assert 0.11 <= s3 <= 0.31
    if n >= 6:
        s6 = np.linalg.svd(J, compute_uv=False)[-1]
        assert 0.023 <= s6 <= 0.25


def test_mobile_base_columns_are_the_planar_joints_closed_form():
    """x, y: the unit translations; yaw: ẑ × (p − base origin) and ẑ; the arm's columns: the
    Panda's own, turned by the yaw (the arm rides on the base)."""
    robot, panda = load_robot("mobile-panda"), load_robot("panda")
    assert robot.nq == 10
    np.testing.assert_array_equal(robot.velocity_limit[:3], [0.5, 0.5, 1.0])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = robot.random_configuration(rng)
        x, y, yaw = q[:3]
        p, J = robot.kinematics(q, orientation=True)
        np.testing.assert_allclose(J[:, 0], [1, 0, 0, 0, 0, 0], atol=1e-15)
        np.testing.assert_allclose(J[:, 1], [0, 1, 0, 0, 0, 0], atol=1e-15)
        np.testing.assert_allclose(J[:, 2], [-(p[1] - y), p[0] - x, 0, 0, 0, 1], atol=1e-14)
        c, s = math.cos(yaw), math.sin(yaw)
        Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        p_arm, J_arm = panda.kinematics(q[3:], orientation=True)
        np.testing.assert_allclose(p, [x, y, 0.3] + Rz @ p_arm, atol=1e-14)
        np.testing.assert_allclose(J[:3, 3:], Rz @ J_arm[:3], atol=1e-14)
        np.testing.assert_allclose(J[3:, 3:], Rz @ J_arm[3:], atol=1e-14)


@pytest.mark.parametrize("name", ["chain-1", "chain-0", "chain-2", "chain-257", "chain-9999"])
def test_chain_sizes_outside_the_range_are_refused(name):
    problem = robot_name_problem(name)
    assert problem == (f"robot {name!r}: a chain has 3 to 256 joints (chain-N with N from 3 "
                       f"to 256), got N = {int(name[6:])}")
    with pytest.raises(ToknetError, match="a chain has 3 to 256 joints"):
        load_robot(name)
    assert robot_name_problem("chain-3") is None and robot_name_problem("chain-256") is None
    assert "chain-N (N from 3 to 256)" in robot_name_problem("chainsaw")


def _rotation(robot, q):
    return _pose(robot, q)[1]


def test_a_pose_task_holds_the_orientation_a_position_task_lets_drift():
    """chain-7 on a 5 cm circle: the pose task (m = 6) keeps the end effector's start
    orientation, the angle recomputed here from the trace's θ by pinocchio's forward
    kinematics (the metric also sees the final θ); the position task (m = 3) turns it by
    half a radian and leaves the metric empty."""
    from toknet_bench import Circle
    from toknet_bench.loop.controllers import make_controller
    from toknet_bench.loop.rollout import RolloutSettings, simulate

    robot = load_robot("chain-7")
    errors = {}
    for pose in (False, True):
        res = simulate(robot, Circle(robot.position(robot.q0), 0.05, 1.0, "xy"),
                       make_controller("exact"), RolloutSettings(t_max=6.0, orientation=pose))
        assert res.metrics["status"] == "completed"
        theta = res.trace[[f"theta_{j}" for j in range(7)]].to_numpy()
        R0 = _rotation(robot, robot.q0)
        errors[pose] = max(np.linalg.norm(pin.log3(_rotation(robot, q) @ R0.T)) for q in theta)
        if pose:
            assert errors[pose] <= res.metrics["orient_err_max_rad"] <= errors[pose] + 1e-5
        else:
            assert math.isnan(res.metrics["orient_err_max_rad"])
    assert errors[True] < 2e-3 and errors[False] > 0.4


def test_the_cli_refuses_a_chain_size_out_of_range_in_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    src = (Path(__file__).parents[1] / "problems" / "quick.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(src.replace('robots = ["paper-arm"]', 'robots = ["chain-1"]'))
    assert bad.read_text() != src
    res = subprocess.run([sys.executable, "-m", "toknet_bench", "run", str(bad), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].endswith("bad.toml: robots[0].name: robot 'chain-1': a chain has 3 to 256 "
                             "joints (chain-N with N from 3 to 256), got N = 1")


def test_mobile_panda_runs_both_tasks_and_uses_its_base():
    """The exact reference on a 20 cm circle in 1 s: both tasks complete within the base's
    own limits, the base moves (y and yaw), and the pose task holds the orientation."""
    from toknet_bench import Circle
    from toknet_bench.loop.controllers import make_controller
    from toknet_bench.loop.rollout import RolloutSettings, simulate

    robot = load_robot("mobile-panda")
    for pose in (False, True):
        res = simulate(robot, Circle(robot.position(robot.q0), 0.2, 1.0, "xy"),
                       make_controller("exact"), RolloutSettings(t_max=2.0, orientation=pose))
        m = res.metrics
        assert m["status"] == "completed" and m["vel_violation_max"] == 0.0
        theta = res.trace[[f"theta_{j}" for j in range(10)]].to_numpy()
        assert (np.abs(theta[-1, 1:3] - theta[0, 1:3]) > 0.05).all()  # base y [m], yaw [rad]
        assert (m["orient_err_max_rad"] < 2e-3) if pose else math.isnan(m["orient_err_max_rad"])
