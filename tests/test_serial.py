"""The compiled serial-chain kinematics (toknet_bench.problem.serial) against pinocchio's
(computeFrameJacobian, LOCAL_WORLD_ALIGNED, and the frame placement) and against finite
differences of pinocchio's forward kinematics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from toknet_bench.problem.robots import load_robot
from toknet_bench.problem.serial import serial_chain

ROBOTS = ["paper-arm", "chain-28", "panda", "ur5", "mobile-panda"]


def _pinocchio(robot, q):
    """r, R and the 6-row world-aligned J by pinocchio itself."""
    model, data = robot.model, robot.model.createData()
    J = pin.computeFrameJacobian(model, data, q, robot.frame_id,
                                 pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    M = pin.updateFramePlacement(model, data, robot.frame_id)
    return M.translation.copy(), M.rotation.copy(), J.copy()


@pytest.mark.parametrize("name", ROBOTS)
def test_compiled_kinematics_equal_pinocchio_on_random_states(name):
    robot = load_robot(name)
    if name == "paper-arm":  # a flange off joints 6 and 7's axes: their columns non-zero
        robot = robot.with_tool_offset([0.01, -0.02, 0.05])
    chain = robot.serial
    assert chain is not None
    rng = np.random.default_rng(7)
    for _ in range(25):
        q = rng.uniform(-3.0, 3.0, robot.nq)
        r_pin, R_pin, J_pin = _pinocchio(robot, q)
        r, J = robot.kinematics(q, orientation=True)
        assert np.abs(r - r_pin).max() <= 1e-12
        assert np.abs(J - J_pin).max() <= 1e-12
        # the position task's J is the first three rows, C-contiguous
        r3, J3 = robot.kinematics(q)
        assert J3.shape == (3, robot.nq) and J3.flags.c_contiguous
        np.testing.assert_array_equal(J3, J[:3])
        np.testing.assert_array_equal(r3, r)
    assert np.abs(R_pin - robot.rotation(q)).max() <= 1e-12


@pytest.mark.parametrize("name", ["paper-arm", "chain-14", "mobile-panda"])
def test_compiled_jacobian_against_finite_differences_of_pinocchio(name):
    """Each column of J: the central difference of pinocchio's position (rows 0-2) and of its
    orientation, log₃(R(θ + h eⱼ) R(θ − h eⱼ)ᵀ)/(2h) (rows 3-5), to O(h²)."""
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, robot.nq)
        _, J = robot.kinematics(q, orientation=True)
        for j in range(robot.nq):
            e = np.zeros(robot.nq)
            e[j] = h
            rp, Rp, _ = _pinocchio(robot, q + e)
            rm, Rm, _ = _pinocchio(robot, q - e)
            np.testing.assert_allclose(J[:3, j], (rp - rm) / (2 * h), atol=1e-8)
            np.testing.assert_allclose(J[3:, j], pin.log3(Rp @ Rm.T) / (2 * h), atol=1e-8)


def test_a_model_with_another_joint_keeps_pinocchio():
    """A free-flyer base is no one-dof joint: no serial chain."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    j = model.addJoint(j, pin.JointModelRZ(), pin.SE3.Identity(), "joint1")
    fid = model.addFrame(pin.Frame("ee", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    assert serial_chain(model, fid) is None
