"""Robots: kinematics against finite differences and an independent DH product; bad input."""

import math
import os
import textwrap
import tomllib

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toknet_bench import ToknetError, load_robot, robot_from_dh, robot_from_urdf, robot_names
from toknet_bench.problem.robots import (
    PAPER_ARM_DH,
    URDF_ROBOTS,
    RobotError,
    example_robot_data_dir,
)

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


# -- robots of your own: a URDF, a DH table, a tool offset, position limits ------------------

#: A 3-joint arm written by hand: j1 about z at 0.1 m, j2 (continuous) about y 0.2 m above,
#: j3 about y 0.3 m along x, the tip 0.25 m further; a mesh by package:// URI that does not
#: exist (the kinematic model must not need it).
THREE_JOINT_URDF = """<?xml version="1.0"?>
<robot name="three">
  <link name="base"><visual><geometry>
    <mesh filename="package://nowhere/meshes/base.stl"/></geometry></visual></link>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="tip"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/>{j2_limit}</joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  <joint name="fix" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.25 0 0"/></joint>
</robot>
"""


def _write_urdf(folder, j2_limit='<limit velocity="1.0" effort="1"/>', name="three.urdf"):
    path = folder / name
    path.write_text(THREE_JOINT_URDF.format(j2_limit=j2_limit))
    return path


def _three_joint_fk(q):
    """Hand-derived r(q) [m] and ∂r/∂q of THREE_JOINT_URDF (R_y(φ)·x = (cos φ, 0, −sin φ))."""
    q1, q2, q3 = q
    c1, s1 = math.cos(q1), math.sin(q1)
    rho = 0.3 * math.cos(q2) + 0.25 * math.cos(q2 + q3)  # horizontal reach
    drho2 = -0.3 * math.sin(q2) - 0.25 * math.sin(q2 + q3)
    drho3 = -0.25 * math.sin(q2 + q3)
    r = np.array([c1 * rho, s1 * rho, 0.3 - 0.3 * math.sin(q2) - 0.25 * math.sin(q2 + q3)])
    J = np.array(
        [
            [-s1 * rho, c1 * drho2, c1 * drho3],
            [c1 * rho, s1 * drho2, s1 * drho3],
            [0.0, -0.3 * math.cos(q2) - 0.25 * math.cos(q2 + q3), -0.25 * math.cos(q2 + q3)],
        ]
    )
    return r, J


def test_hand_written_urdf_matches_hand_kinematics(tmp_path):
    robot = robot_from_urdf(_write_urdf(tmp_path), "tip")
    assert robot.name == "three" and robot.nq == 3  # the continuous joint is one angle
    np.testing.assert_array_equal(robot.velocity_limit, [1.5, 1.0, 2.0])
    np.testing.assert_array_equal(robot.lower_position, [-2.0, -np.inf, -1.0])
    np.testing.assert_array_equal(robot.upper_position, [2.0, np.inf, 1.0])
    rng = np.random.default_rng(3)
    for q in [np.zeros(3), *rng.uniform(-3, 3, (20, 3)), np.array([0.5, 4.0, -0.7])]:
        r, J = _three_joint_fk(q)
        np.testing.assert_allclose(robot.position(q), r, atol=1e-12)
        np.testing.assert_allclose(robot.jacobian(q), J, atol=1e-12)


def test_hand_written_urdf_tool_offset_and_locked_joint(tmp_path):
    path = _write_urdf(tmp_path)
    robot = robot_from_urdf(path, "tip").with_tool_offset([0.1, 0.0, 0.0])
    q = np.array([0.3, -0.4, 0.9])
    r, _ = _three_joint_fk(q)  # the tool extends the last link by 0.1 m along its x axis
    c1, s1, c23, s23 = math.cos(0.3), math.sin(0.3), math.cos(0.5), math.sin(0.5)
    np.testing.assert_allclose(robot.position(q), r + 0.1 * np.array([c1 * c23, s1 * c23, -s23]))
    locked = robot_from_urdf(path, "tip", lock=["j3"])  # j3 fixed at 0
    assert locked.nq == 2
    np.testing.assert_allclose(locked.position(q[:2]), _three_joint_fk([*q[:2], 0.0])[0])


def test_urdf_errors_name_the_problem(tmp_path):
    with pytest.raises(RobotError, match=r"joint 'j2' has no velocity limit") as info:
        robot_from_urdf(_write_urdf(tmp_path, j2_limit=""), "tip")
    assert info.value.key == "velocity_limit"
    given = robot_from_urdf(_write_urdf(tmp_path, j2_limit=""), "tip", velocity_limit=0.5)
    np.testing.assert_array_equal(given.velocity_limit, [0.5] * 3)
    with pytest.raises(RobotError, match=r"frame 'nope' not found \(links: base, l1") as info:
        robot_from_urdf(_write_urdf(tmp_path), "nope")
    assert info.value.key == "frame"
    with pytest.raises(RobotError, match=r"joints to lock not found: jx \(joints: j1, j2, j3\)"):
        robot_from_urdf(_write_urdf(tmp_path), "tip", lock=["jx"])
    floating = tmp_path / "float.urdf"
    floating.write_text(
        THREE_JOINT_URDF.format(j2_limit="").replace('name="j1" type="revolute"',
                                                     'name="j1" type="floating"')
    )
    with pytest.raises(RobotError, match=r"joint 'j1' \(JointModelFreeFlyer\) has nq=7, nv=6"):
        robot_from_urdf(floating, "tip", velocity_limit=1.0)
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotError, match="cannot parse URDF"):
        robot_from_urdf(broken, "a")


def test_dh_table_matches_hand_kinematics():
    """Two joints: Rz(q1)·Tz(0.1), then Rx(π/2)·Tx(0.2)·Rz(q2), the tool 0.3 m along x₂:
    r = ((0.2 + 0.3 cos q2) cos q1, (0.2 + 0.3 cos q2) sin q1, 0.1 + 0.3 sin q2)."""
    dh = [[0.0, 0.0, 0.1, 0.0], [math.pi / 2, 0.2, 0.0, 0.0]]
    bare = robot_from_dh("two", dh, 1.0)
    tool = robot_from_dh("two", dh, [1.0, 2.0], tool_offset=[0.3, 0.0, 0.0])
    assert np.isinf(tool.lower_position).all() and np.isinf(tool.upper_position).all()
    rng = np.random.default_rng(5)
    for q1, q2 in rng.uniform(-math.pi, math.pi, (20, 2)):
        q = np.array([q1, q2])
        np.testing.assert_allclose(bare.position(q), [0.2 * math.cos(q1), 0.2 * math.sin(q1), 0.1],
                                   atol=1e-12)
        reach = 0.2 + 0.3 * math.cos(q2)
        r = [reach * math.cos(q1), reach * math.sin(q1), 0.1 + 0.3 * math.sin(q2)]
        J = [
            [-reach * math.sin(q1), -0.3 * math.sin(q2) * math.cos(q1)],
            [reach * math.cos(q1), -0.3 * math.sin(q2) * math.sin(q1)],
            [0.0, 0.3 * math.cos(q2)],
        ]
        np.testing.assert_allclose(tool.position(q), r, atol=1e-12)
        np.testing.assert_allclose(tool.jacobian(q), J, atol=1e-12)
    limited = robot_from_dh("two", dh, 1.0, lower_position=[-1, -2], upper_position=[1, 2])
    np.testing.assert_array_equal(limited.upper_position, [1.0, 2.0])
    with pytest.raises(RobotError, match="joint 2: lower position limit 2 is not below"):
        robot_from_dh("two", dh, 1.0, lower_position=[-1, 2], upper_position=[1, 2])


def test_paper_arm_joints_6_and_7_do_not_move_the_end_effector():
    """d₇ = 0, a₅ = a₆ = 0: the point ee is on the axes of joints 6 and 7. Their position
    columns are exactly zero, the others are not; a tool offset along z₇ brings joint 6 in,
    one with an x₇ component joint 7 too, and moves r by R₇·offset (the DH product's R)."""
    arm = load_robot("paper-arm")
    along_z = arm.with_tool_offset([0.0, 0.0, 0.1])
    flange = arm.with_tool_offset([0.05, 0.0, 0.1])
    rng = np.random.default_rng(11)
    for q in rng.uniform(-math.pi, math.pi, (50, 7)):
        col = np.linalg.norm(arm.jacobian(q), axis=0)
        assert (col[5:] == 0).all() and (col[:5] > 1e-6).all()
        col = np.linalg.norm(along_z.jacobian(q), axis=0)
        assert col[5] > 1e-6 and col[6] < 1e-15
        assert (np.linalg.norm(flange.jacobian(q), axis=0) > 1e-6).all()
        T = np.eye(4)
        for (alpha, a, d, offset), qi in zip(PAPER_ARM_DH, q, strict=True):
            T = T @ _mdh(alpha, a, d, qi + offset)
        want = T[:3, 3] + T[:3, :3] @ np.array([0.05, 0.0, 0.1])
        np.testing.assert_allclose(flange.position(q), want, atol=1e-12)


def test_ur5_urdf_by_absolute_path_is_the_named_robot():
    ur5 = load_robot("ur5")
    mine = robot_from_urdf(str(example_robot_data_dir() / URDF_ROBOTS["ur5"].urdf), "tool0")
    np.testing.assert_array_equal(mine.velocity_limit, ur5.velocity_limit)
    np.testing.assert_array_equal(mine.lower_position, ur5.lower_position)
    np.testing.assert_array_equal(mine.upper_position, ur5.upper_position)
    q = np.random.default_rng(2).uniform(-3, 3, 6)
    np.testing.assert_array_equal(mine.position(q), ur5.position(q))
    np.testing.assert_array_equal(mine.jacobian(q), ur5.jacobian(q))


def test_every_robot_has_position_limits(robot):
    assert robot.lower_position.shape == robot.upper_position.shape == (robot.nq,)
    assert (robot.lower_position < robot.upper_position).all()
    assert ((robot.lower_position <= robot.q0) & (robot.q0 <= robot.upper_position)).all()


def _suite_text(robots: str, extra: str = "") -> str:
    return textwrap.dedent(f"""
        name = "mine"
        robots = {robots}
        solvers = ["exact", "daqp"]
        t_max = 2.0
        {extra}
        [[paths]]
        name = "c"
        kind = "circle"
        size = 0.02
        duration = 1.0
        [[noise]]
        name = "none"
    """)


def test_urdf_in_a_suite_runs_through_the_pipeline(tmp_path):
    """A UR5 by a path relative to the suite file and the hand-written arm (continuous joint)
    run, snapshot and report; the report is rebuilt from the results folder alone."""
    from toknet_bench.report import build_report
    from toknet_bench.run.runner import run_suite
    from toknet_bench.suite.load import load_suite

    folder = tmp_path / "suite"
    (folder / "urdf").mkdir(parents=True)
    _write_urdf(folder / "urdf")
    ur5 = os.path.relpath(example_robot_data_dir() / URDF_ROBOTS["ur5"].urdf, folder)
    f = folder / "mine.toml"
    f.write_text(_suite_text(
        f'[{{ urdf = "{ur5}", frame = "tool0", name = "my-ur5", '
        "q0 = [0, -1.571, 1.571, -1.571, -1.571, 0] }, "
        '{ urdf = "urdf/three.urdf", frame = "tip", q0 = [0.2, -0.5, 1.0] }]',
        "[snapshots]\nrollout_instances = 2\nrandom_instances = 2",
    ))
    suite = load_suite(f)
    assert [r.name for r in suite.robots] == ["my-ur5", "three"]
    assert suite.robots[1].urdf == str((folder / "urdf" / "three.urdf").resolve())
    mine = suite.robots[0].load()
    np.testing.assert_array_equal(mine.position(mine.q0), load_robot("ur5").position(mine.q0))
    summary = run_suite(suite, tmp_path / "out", jobs=1, progress=False, report=False)
    assert summary.failed == 0 and summary.done == summary.total == 6  # 4 runs, 2 snapshot tasks
    (folder / "urdf" / "three.urdf").unlink()  # the report needs nothing but the results
    build_report(tmp_path / "out")
    runs = pd.read_csv(tmp_path / "out" / "runs.csv")
    assert sorted(runs["robot"]) == ["my-ur5", "my-ur5", "three", "three"]
    assert (runs["status"] == "completed").all()
    snaps = pd.read_csv(tmp_path / "out" / "snapshots.csv")
    assert set(snaps["robot"]) == {"my-ur5", "three"}
    assert (tmp_path / "out" / "index.html").is_file()


def test_robot_table_run_ids(tmp_path):
    """A URDF's run ids follow its content, not its folder; a tool offset or position limits
    change the paper arm's ids; the plain entry keeps the id it had (no new keys hashed)."""
    from toknet_bench.suite.load import load_suite, parse_suite

    ids = []
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        _write_urdf(tmp_path / sub)
        f = tmp_path / sub / "s.toml"
        f.write_text(_suite_text('[{ urdf = "three.urdf", frame = "tip", q0 = [0.2, -0.5, 1] }]'))
        ids.append([r.run_id for r in load_suite(f).runs])
    assert ids[0] == ids[1]
    _write_urdf(tmp_path / "b", j2_limit='<limit velocity="0.9" effort="1"/>')
    assert [r.run_id for r in load_suite(tmp_path / "b" / "s.toml").runs] != ids[0]

    def first_id(entry):
        data = tomllib.loads(_suite_text("[]"))
        return parse_suite({**data, "robots": [entry]}).runs[0].run_id

    plain = first_id("paper-arm")
    assert plain == first_id({"name": "paper-arm"})
    assert len({plain, first_id({"name": "paper-arm", "tool_offset": [0.0, 0.0, 0.1]}),
                first_id({"name": "paper-arm", "position_limits": [-3.0, 3.0]})}) == 3


def test_suite_robot_tables_set_the_model(tmp_path):
    from toknet_bench.suite.load import parse_suite

    data = tomllib.loads(_suite_text("[]"))
    dh = [list(row) for row in PAPER_ARM_DH]
    suite = parse_suite({**data, "robots": [
        {"name": "paper-arm", "tool_offset": [0.05, 0, 0.1],
         "position_limits": [[-3, 3]] * 6 + [[-math.inf, math.inf]]},
        {"name": "my-arm", "dh": dh, "velocity_limit": [0.3] * 7, "q0": list(load_robot(
            "paper-arm").q0), "tool_offset": [0.05, 0, 0.1]},
        {"urdf": str(example_robot_data_dir() / URDF_ROBOTS["ur5"].urdf), "frame": "tool0",
         "name": "my-ur5", "q0": list(URDF_ROBOTS["ur5"].q0)},
    ]})
    a, b, c = (r.load() for r in suite.robots)
    ur5 = load_robot("ur5")
    np.testing.assert_array_equal(c.position(c.q0), ur5.position(ur5.q0))
    np.testing.assert_array_equal(c.velocity_limit, ur5.velocity_limit)
    np.testing.assert_array_equal(a.lower_position, [-3] * 6 + [-np.inf])
    np.testing.assert_array_equal(b.lower_position, [-np.inf] * 7)  # DH default: unlimited
    q = a.q0
    np.testing.assert_allclose(a.position(q), b.position(q), atol=1e-15)
    np.testing.assert_allclose(a.position(q), load_robot("paper-arm").with_tool_offset(
        [0.05, 0, 0.1]).position(q), atol=1e-15)
    assert suite.runs[2].velocity_limit == (0.3,) * 7
    np.testing.assert_array_equal(suite.runs[2].velocity_limits(b), [0.3] * 7)
    assert a is not suite.robots[0].load()  # a copy per call, its own pinocchio data


def test_suite_urdf_errors(tmp_path):
    from toknet_bench.suite.load import load_suite

    _write_urdf(tmp_path, j2_limit="")
    f = tmp_path / "s.toml"
    f.write_text(_suite_text('[{ urdf = "three.urdf", frame = "tip" }]'))
    with pytest.raises(ToknetError, match=r"s.toml: robots\[0\].velocity_limit: URDF three.urdf: "
                       "joint 'j2' has no velocity limit"):
        load_suite(f)
    f.write_text(_suite_text('[{ urdf = "three.urdf", frame = "tip", velocity_limit = 1.0, '
                             'q0 = [0.2, -0.5, 1.0] }]'))
    assert load_suite(f).robots[0].load().nq == 3
    (tmp_path / "float.urdf").write_text(
        THREE_JOINT_URDF.format(j2_limit="").replace('name="j1" type="revolute"',
                                                     'name="j1" type="floating"'))
    f.write_text(_suite_text('[{ urdf = "float.urdf", frame = "tip", velocity_limit = 1.0 }]'))
    with pytest.raises(ToknetError, match=r"robots\[0\].urdf: .*joint 'j1' .*nq=7, nv=6"):
        load_suite(f)
    f.write_text(_suite_text('[{ urdf = "missing.urdf", frame = "tip" }]'))
    with pytest.raises(ToknetError, match=r"robots\[0\].urdf: URDF file not found: .*missing"):
        load_suite(f)
    _write_urdf(tmp_path)
    f.write_text(_suite_text('[{ urdf = "three.urdf", frame = "tip", q0 = [0, 0, 1.5] }]'))
    with pytest.raises(ToknetError, match=r"robots\[0\].q0: three: joint 3 starts at 1.5, "
                       r"outside its position limits \[-1, 1\]"):
        load_suite(f)


def test_a_robot_pickles_with_its_kinematics():
    """A pickled robot (its loop's bound kinematics function dropped) gives the original's
    position and Jacobian bit for bit, with its own pinocchio data."""
    import pickle

    robot = load_robot("paper-arm")
    q = robot.random_configuration(np.random.default_rng(2))
    want = robot.kinematics(q, True)
    robot.kinematics_function(False)(q)
    copy = pickle.loads(pickle.dumps(robot))
    assert copy.data is not robot.data
    got = copy.kinematics(q, True)
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
    r, J = copy.kinematics_function(False)(q)
    assert r.tobytes() == want[0].tobytes() and J.tobytes() == want[1][:3].tobytes()
