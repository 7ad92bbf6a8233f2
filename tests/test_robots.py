"""Robots: kinematics against finite differences and an independent DH product; bad input."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toknet_bench import ToknetError, load_robot, robot_from_dh, robot_from_urdf, robot_names
from toknet_bench.robots import PAPER_ARM_DH, example_robot_data_dir

ROBOTS = robot_names()


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def test_named_robots_include_the_required_ones():
    assert {"paper-arm", "panda", "ur5", "xarm7"} <= set(ROBOTS)


def test_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        J = robot.jacobian(q)
        fd = np.column_stack(
            [
                (robot.position(q + h * e) - robot.position(q - h * e)) / (2 * h)
                for e in np.eye(robot.nq)
            ]
        )
        np.testing.assert_allclose(J, fd, atol=1e-7)
        J6 = robot.jacobian(q, orientation=True)
        assert J6.shape == (6, robot.nq)
        np.testing.assert_array_equal(J6[:3], J)


def _mdh(alpha, a, d, theta):
    ca, sa, ct, st_ = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array(
        [
            [ct, -st_, 0, a],
            [st_ * ca, ct * ca, -sa, -sa * d],
            [st_ * sa, ct * sa, ca, ca * d],
            [0, 0, 0, 1],
        ]
    )


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-math.pi, math.pi), min_size=7, max_size=7))
def test_paper_arm_matches_independent_dh_product(q):
    robot = load_robot("paper-arm")
    T = np.eye(4)
    for (alpha, a, d, offset), qi in zip(PAPER_ARM_DH, q, strict=True):
        T = T @ _mdh(alpha, a, d, qi + offset)
    np.testing.assert_allclose(robot.position(np.array(q)), T[:3, 3], atol=1e-12)


def test_urdf_robot_locks_gripper_and_reads_limits():
    panda = load_robot("panda")
    assert panda.nq == 7
    np.testing.assert_allclose(panda.velocity_limit, [2.175] * 4 + [2.61] * 3)
    assert np.isfinite(panda.lower_position).all()


def test_unknown_robot_names_the_known_ones():
    with pytest.raises(ToknetError, match="unknown robot 'nope'.*panda"):
        load_robot("nope")


def test_urdf_without_frame_is_a_clear_error():
    urdf = example_robot_data_dir() / "ur_description/urdf/ur5_robot.urdf"
    with pytest.raises(ToknetError, match="frame 'no_such_frame' not found"):
        robot_from_urdf(urdf, "no_such_frame")
    with pytest.raises(ToknetError, match="URDF file not found"):
        robot_from_urdf("/nonexistent.urdf", "tool0")


@pytest.mark.parametrize("q", [np.zeros(6), np.full(7, np.nan)])
def test_bad_configuration(q):
    with pytest.raises(ToknetError, match="q "):
        load_robot("paper-arm").position(q)


def test_bad_dh_table():
    with pytest.raises(ToknetError, match="DH table"):
        robot_from_dh("bad", [[0, 0, 0]], 1.0)
    with pytest.raises(ToknetError, match="velocity_limit"):
        robot_from_dh("bad", PAPER_ARM_DH, [1.0, 2.0])
