"""Dynamics (docs/design.md §5, "Dynamics", "Plants"): independent checks.

* RNEA, the mass matrix and ABA (pinocchio's and the plant's compiled kernels) against a
  hand-derived two-link planar arm in a vertical plane (closed-form M, C, g);
* the compiled kernels against pinocchio's ``rnea``/``aba`` on every bundled robot;
* the plant's integrator on an unforced, undamped pendulum: its energy (pinocchio's) stays
  within O(h) of the start, without drift;
* the servo under a feasible command: its period-end error follows the linear closed loop's
  recursion and stays within its stated bound;
* the torque of a run against the definition, bad input named by robot and key.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pinocchio as pin
import pytest

from toknet_bench import RolloutSettings, load_robot, make_controller, make_path, simulate
from toknet_bench.errors import ToknetError
from toknet_bench.loop.plant import SERVO_GAIN, DynamicPlant, servo_bound, substeps
from toknet_bench.problem.dynamics import (
    Chain,
    aba_kernel,
    check_dynamics,
    dynamics_missing,
    inverse_dynamics,
    joint_torques,
    mass_matrix,
    rnea_kernel,
    workspace,
)
from toknet_bench.problem.noise import NoiseChannel
from toknet_bench.problem.robots import RobotError, robot_from_dh

G = 9.81
#: The two-link arm: link lengths, centres of mass (along each link) [m], masses [kg], Izz
#: about the centres of mass [kg·m²].
L1, LC1, LC2, M1, M2, I1, I2 = 0.5, 0.2, 0.3, 3.0, 2.0, 0.04, 0.03


def two_link():
    """Joint 1 about a horizontal axis (α = π/2: the arm moves in the vertical x-z plane, its
    y₁ axis up), joint 2 at L1 along link 1; q = 0: both links horizontal."""
    links = [(M1, (LC1, 0.0, 0.0), (0.01, I1, I1, 0.0, 0.0, 0.0)),
             (M2, (LC2, 0.0, 0.0), (0.01, I2, I2, 0.0, 0.0, 0.0))]
    return robot_from_dh("two-link", [[math.pi / 2, 0.0, 0.0, 0.0], [0.0, L1, 0.0, 0.0]],
                         1.0, links=links, effort_limit=[100.0, 50.0])


def closed_form(q, v):
    """(M, C(q, q̇)q̇, g) of the planar two-link arm (Spong, Robot Modeling and Control §7.4),
    gravity along −y₁."""
    c1, c2, s2, c12 = math.cos(q[0]), math.cos(q[1]), math.sin(q[1]), math.cos(q[0] + q[1])
    M = np.array([
        [I1 + I2 + M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2),
         I2 + M2 * (LC2**2 + L1 * LC2 * c2)],
        [I2 + M2 * (LC2**2 + L1 * LC2 * c2), I2 + M2 * LC2**2]])
    h = -M2 * L1 * LC2 * s2
    Cv = np.array([h * (2 * v[0] * v[1] + v[1] ** 2), -h * v[0] ** 2])
    g = np.array([(M1 * LC1 + M2 * L1) * G * c1 + M2 * LC2 * G * c12, M2 * LC2 * G * c12])
    return M, Cv, g


def test_rnea_mass_matrix_and_aba_match_the_two_link_arm():
    robot = two_link()
    chain, ws = Chain.of(robot.model).flat(), workspace(2)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, v, a = rng.uniform(-3, 3, 2), rng.normal(size=2), rng.normal(size=2)
        M, Cv, g = closed_form(q, v)
        tau = M @ a + Cv + g
        np.testing.assert_allclose(inverse_dynamics(robot, q, v, a), tau, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(mass_matrix(robot, q), M, rtol=1e-12, atol=1e-14)
        out = np.empty(2)
        rnea_kernel(chain, ws, q, v, a, out)
        np.testing.assert_allclose(out, tau, rtol=1e-12, atol=1e-12)
        aba_kernel(chain, ws, q, v, tau, out)
        np.testing.assert_allclose(out, a, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7", "z1"])
def test_compiled_kernels_are_pinocchios(name):
    """The plant's kernels give pinocchio's rnea and aba (to rounding), and ABA inverts RNEA:
    ABA(q, q̇, RNEA(q, q̇, a)) = a, the identity the servo's stated error rests on."""
    robot = load_robot(name)
    m, d, n = robot.model, robot.model.createData(), robot.nq
    chain, ws = Chain.of(m).flat(), workspace(n)
    rng = np.random.default_rng(5)
    out = np.empty(n)
    for _ in range(10):
        q, v, a = robot.random_configuration(rng), rng.normal(size=n), rng.normal(size=n)
        tau = pin.rnea(m, d, q, v, a).copy()
        rnea_kernel(chain, ws, q, v, a, out)
        np.testing.assert_allclose(out, tau, rtol=1e-12, atol=1e-12 * np.abs(tau).max())
        u = 10 * rng.normal(size=n)
        aba_kernel(chain, ws, q, v, u, out)
        ref = pin.aba(m, d, q, v, u)
        np.testing.assert_allclose(out, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())
        aba_kernel(chain, ws, q, v, tau, out)
        np.testing.assert_allclose(out, a, rtol=1e-9, atol=1e-10)


def pendulum():
    return robot_from_dh("pendulum", [[math.pi / 2, 0.0, 0.0, 0.0]], 1.0,
                         links=[(2.0, (0.4, 0.0, 0.0), (0.01, 0.02, 0.02, 0.0, 0.0, 0.0))],
                         effort_limit=[1.0])


def _energy_deviation(substep: float, seconds: float = 4.0) -> np.ndarray:
    """|E(t) − E(0)| [J] per period of the unforced pendulum from 0.3 rad at rest (the servo's
    torque limit set to 0: its every torque is clipped to none)."""
    robot, dt = pendulum(), 1e-3
    m, d = robot.model, robot.model.createData()
    steps = round(seconds / dt)
    plant = DynamicPlant(robot, dt, steps, substep=substep)
    plant.tmax[:] = 0.0
    q = np.array([0.3])
    e0 = pin.computePotentialEnergy(m, d, q)
    dev = np.empty(steps)
    for i in range(steps):
        q = q + plant.advance(i, q, np.zeros(1), i * dt, NoiseChannel())[0]
        dev[i] = abs(pin.computeKineticEnergy(m, d, q, plant.v)
                     + pin.computePotentialEnergy(m, d, q) - e0)
    assert plant.saturated_share == 1.0 and abs(q[0]) > 1.0  # it swung, under no torque
    return dev


def test_unforced_pendulum_keeps_its_energy_to_the_integrators_order():
    """Semi-implicit Euler is symplectic and first order: the energy error (of a 2.3 J swing)
    halves with the substep and does not grow over the run."""
    coarse, fine = _energy_deviation(1e-4), _energy_deviation(5e-5)
    assert coarse.max() < 5e-3
    assert coarse.max() / fine.max() == pytest.approx(2.0, rel=0.02)
    half = len(coarse) // 2
    assert coarse[half:].max() <= 1.05 * coarse[:half].max()  # bounded, no drift


def test_servo_tracks_a_feasible_command_within_its_stated_error():
    """Panda under a smooth command (0.2 rad/s sines, no joint near its effort limit): the
    period-end error follows the linear closed loop's recursion e_i = c(e_{i−1} + Δv_i),
    c = (1 − K_v h)^N, exactly, and stays within :func:`servo_bound`."""
    robot, dt, steps = load_robot("panda"), 1e-3, 600
    plant = DynamicPlant(robot, dt, steps)
    n_sub = substeps(dt)
    c = (1.0 - SERVO_GAIN * dt / n_sub) ** n_sub
    t = dt * np.arange(steps)
    cmd = 0.2 * np.sin(2 * np.pi * (1.0 + 0.1 * np.arange(7))[None, :] * t[:, None])
    q, v_pred = robot.q0.copy(), np.zeros(7)
    for i in range(steps):
        q = q + plant.advance(i, q, cmd[i], t[i], NoiseChannel())[0]
        v_pred = cmd[i] - c * (cmd[i] - v_pred)
        np.testing.assert_allclose(plant.v, v_pred, rtol=0, atol=1e-12)
    assert plant.saturated == 0
    jump = np.abs(np.diff(cmd, axis=0, prepend=0.0)).max()
    assert plant.err_max <= servo_bound(jump, dt)
    assert plant.err_max == pytest.approx(np.abs(plant.errors).max())


def test_dynamic_plant_run_under_a_slow_command():
    """A slow circle (k ≤ 1, 8 s) on the Panda from rest: the dynamic plant completes it, the
    servo never saturates, its error is within the bound of the command's own jumps, and
    the robot stays within 1 mm of the kinematic plant's path."""
    robot = load_robot("panda")
    path = make_path("circle", robot.position(robot.q0), 0.05, 8.0, "xy")
    st = RolloutSettings(t_max=8.1, k_max=1.0, acceleration_limit=0.5, plant="dynamic")
    res = simulate(robot, path, make_controller("daqp"), st)
    m, tr = res.metrics, res.trace
    assert m["status"] == "completed" and m["plant"] == "dynamic"
    assert m["torque_saturated_share"] == 0.0
    W = tr[[f"thetadot_{j}" for j in range(7)]].to_numpy()
    jump = np.abs(np.diff(W, axis=0, prepend=0.0)).max()
    assert 0 < m["vel_tracking_err_max"] <= servo_bound(jump, 1e-3)
    assert m["pos_err_max_m"] < 1e-3
    assert 0 < m["torque_ratio_max"] < 1 and m["torque_excess_max"] == 0.0


def test_kinematic_run_torque_is_rnea_of_its_applied_motion():
    """τ_i = RNEA(θ_i, W_{i−1}, (W_i − W_{i−1})/dt) with W_i = Δθ_i/dt from rest: the trace's
    tau columns, and torque_ratio_max its max |τ|/τ_max."""
    robot = load_robot("ur5")
    path = make_path("circle", robot.position(robot.q0), 0.05, 2.0, "xy")
    res = simulate(robot, path, make_controller("daqp"),
                   RolloutSettings(t_max=0.05, k_max=1.0))
    tr, dt = res.trace, 1e-3
    th = tr[[f"theta_{j}" for j in range(6)]].to_numpy()
    final = th[-1] + tr[[f"thetadot_{j}" for j in range(6)]].to_numpy()[-1] * dt
    W = np.diff(np.vstack([th, final]), axis=0) / dt
    Wp = np.vstack([np.zeros(6), W[:-1]])
    m, d = robot.model, robot.model.createData()
    for i in (0, 1, 17, len(tr) - 1):
        tau = pin.rnea(m, d, th[i], Wp[i], (W[i] - Wp[i]) / dt)
        np.testing.assert_allclose(tr[[f"tau_{j}" for j in range(6)]].iloc[i], tau, rtol=1e-9)
    taus = tr[[f"tau_{j}" for j in range(6)]].to_numpy()
    assert res.metrics["torque_ratio_max"] == pytest.approx(
        (np.abs(taus) / robot.effort_limit).max(), rel=1e-12)
    np.testing.assert_allclose(joint_torques(robot, np.vstack([th, final]), dt), taus,
                               rtol=1e-12)


def test_no_dynamics_no_torque_with_the_reason():
    robot = load_robot("paper-arm")
    assert "no inertial data" in dynamics_missing(robot)
    path = make_path("circle", robot.position(robot.q0), 0.02, 2.0, "xy")
    res = simulate(robot, path, make_controller("daqp"), RolloutSettings(t_max=0.02),
                   velocity_limit=0.3)
    assert math.isnan(res.metrics["torque_ratio_max"])
    assert "paper-arm has no inertial data" in res.metrics["torque_reason"]
    assert not any(c.startswith("tau_") for c in res.trace.columns)


@pytest.mark.parametrize("make, plant, key, text", [
    (lambda: load_robot("paper-arm"), "dynamic", "plant", "no inertial data"),
    (lambda: load_robot("panda").replace(effort_limit=[87, 3, 87, 87, 12, 12, 12]), "dynamic",
     "effort_limit", "joint 2's effort limit 3 N·m cannot hold the start pose"),
    (lambda: load_robot("panda").replace(effort_limit=[87, 87, 87, 87, 12, 12, math.inf]),
     "torque", "torque_limit",
     "torque_limit = true needs effort limits: panda has no effort limit on joint(s) 7"),
])
def test_bad_dynamics_named_by_robot_and_key(make, plant, key, text):
    robot = make()
    torque = plant == "torque"
    plant = "kinematic" if torque else plant
    with pytest.raises(RobotError) as err:
        check_dynamics(robot, robot.q0, plant, torque)
    assert err.value.key == key and text in str(err.value)
    assert f"robot {robot.name!r}" in str(err.value)
    with pytest.raises(ToknetError, match=re.escape(text)):
        path = make_path("circle", robot.position(robot.q0), 0.02, 2.0, "xy")
        simulate(robot, path, make_controller("daqp"),
                 RolloutSettings(t_max=0.01, plant=plant, torque_limit=torque), velocity_limit=0.3)


def test_toppra_time_torque_is_stock_toppra_under_rnea_torque_limits():
    """UR5 on a fast circle (k* from rest, its torque far above the URDF's limits): TOPP-RA's
    torque-limited time is longer than its velocity-only time, and it is stock toppra's own
    TOPPRA set up here by hand (velocity and torque constraints, pinocchio's RNEA as the
    inverse dynamics, from rest on the run's joint path): at most its time to each fixed end
    speed tried, and equal (to 1e-11) to stock toppra with the free end (its backward pass
    from any end speed the velocity limits allow)."""
    import toppra
    import toppra.algorithm
    import toppra.constraint as constraint

    from toknet_bench.reference import toppra as toppra_ref

    robot = load_robot("ur5")
    path = make_path("circle", robot.position(robot.q0), 0.1, 0.3, "xy")
    res = simulate(robot, path, make_controller("daqp"), RolloutSettings(t_max=2.0))
    m, n, dt = res.metrics, robot.nq, 1e-3
    vmax, tmax = robot.velocity_limit, robot.effort_limit
    plain, _ = toppra_ref.toppra_reference(res.trace, vmax, task_time=m["task_time_s"])
    ours, why = toppra_ref.toppra_torque_reference(res.trace, robot, vmax,
                                                   task_time=m["task_time_s"])
    assert why == "" and ours > 1.1 * plain > 0

    # the run's joint path and grid as the reference takes them (tests/test_toppra_ref.py)
    (jpath, knots, _), _ = toppra_ref._run_grid(res.trace, n, toppra_ref.GRID, m["task_time_s"])
    model, data = robot.model, robot.model.createData()
    cons = [constraint.JointVelocityConstraint(np.column_stack([-vmax, vmax])),
            constraint.JointTorqueConstraint(
                lambda q, v, a: pin.rnea(model, data, q, v, a).copy(),
                np.column_stack([-tmax, tmax]), np.zeros(n))]
    # the free end as toppra's own backward pass takes it: any speed the velocity limits
    # allow at the end, sd_max = min_j v_j / |θ'_j(s_end)|
    sd_max = float(np.min(vmax / np.abs(jpath(np.array([knots[-1]]), 1)[0])))

    class FreeEnd(toppra.algorithm.TOPPRA):
        def compute_controllable_sets(self, sdmin, sdmax):
            return super().compute_controllable_sets(0.0, sd_max)

    def stock(cls, sd_end: float) -> float:
        algo = cls(cons, jpath, gridpoints=knots, parametrizer="ParametrizeConstAccel")
        traj = algo.compute_trajectory(0.0, sd_end)
        return math.nan if traj is None else 0.5 * dt + float(traj.duration)

    free = stock(FreeEnd, 0.0)
    fixed = [stock(toppra.algorithm.TOPPRA, sd_end) for sd_end in (0.0, 0.5, 1.0, 2.0)]
    assert sum(math.isfinite(t) for t in fixed) >= 2
    assert ours <= np.nanmin(fixed) * (1 + 1e-11)  # (the durations summed in other orders)
    assert ours == pytest.approx(free, rel=1e-11)


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_torque_box_keeps_every_command_within_the_effort_limits(name):
    """Every corner of the torque limit's box (and its centre) needs, by pinocchio's RNEA
    over the period, |τ| ≤ τ_max, and some corner uses a limit fully (the box is the
    largest of its shape); at moderate speeds it contains the previous command."""
    from toknet_bench.problem.dynamics import torque_box

    robot, dt = load_robot(name), 1e-3
    m, d, n = robot.model, robot.model.createData(), robot.nq
    rng = np.random.default_rng(11)
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * n)).reshape(n, -1).T
    for scale in (0.0, 0.5, 3.0):
        q, v = robot.random_configuration(rng), scale * rng.normal(size=n)
        centre, half = torque_box(robot, q, v, dt)
        assert (half > 0).all()
        worst = 0.0
        for sign in corners:
            w = centre + sign * half
            tau = pin.rnea(m, d, q, v, (w - v) / dt)
            worst = max(worst, float(np.max(np.abs(tau) / robot.effort_limit)))
        assert worst <= 1 + 1e-9
        h = pin.nonLinearEffects(m, d, q, v)
        if (np.abs(h) < robot.effort_limit).all():
            np.testing.assert_array_equal(centre, v)
            assert worst == pytest.approx(1.0, rel=1e-9)


def test_torque_limit_keeps_the_runs_torque_within_the_effort_limits():
    """The Panda on a fast circle (0.8 s, k ramped at 2 1/s): unlimited, its applied motion
    needs up to ~38× the effort limits; under the torque limit the trace's τ (RNEA of the
    applied motion) stays within them at every step, and the run completes."""
    robot = load_robot("panda")
    path = make_path("circle", robot.position(robot.q0), 0.15, 0.8, "xy")
    ratios = {}
    for limit in (False, True):
        st = RolloutSettings(t_max=2.0, k_max=1.0, k_rate_limit=2.0, feedback_gain=10.0,
                             torque_limit=limit)
        res = simulate(robot, path, make_controller("daqp"), st)
        assert res.metrics["status"] == "completed"
        taus = res.trace[[f"tau_{j}" for j in range(7)]].to_numpy()
        ratios[limit] = float((np.abs(taus) / robot.effort_limit).max())
        assert ratios[limit] == pytest.approx(res.metrics["torque_ratio_max"], rel=1e-12)
    assert ratios[False] > 10 and ratios[True] <= 1 + 1e-9


def test_torque_panel_draws_each_joint_against_its_limit():
    """The run page's torque panel: τ_j / τ_max,j per joint with a limit, ±1 lines; none
    without torque columns or limits. The front outlines the runs over the limits only."""
    import pandas as pd

    from toknet_bench.report.torque import over_limit, torque_figure

    t = np.arange(5) * 1e-3
    tr = pd.DataFrame({"t": t, "tau_0": [0.0, 10, -20, 5, 1], "tau_1": [1.0, 2, 3, 4, 5]})
    fig = torque_figure(tr, 100, np.array([40.0, math.nan]))
    lines = [d for d in fig["data"] if d.get("legendgroup") != "limits"]
    assert len(lines) == 1  # joint 2 has no limit: not drawn
    y = lines[0]["y"]
    y = np.frombuffer(__import__("base64").b64decode(y["bdata"]), dtype=y["dtype"]) \
        if isinstance(y, dict) else np.asarray(y, float)
    np.testing.assert_allclose(y, [0.0, 0.25, -0.5, 0.125, 0.025])
    assert sorted(d["y"][0] for d in fig["data"] if d.get("legendgroup") == "limits") == [-1, 1]
    assert torque_figure(tr.drop(columns=["tau_0", "tau_1"]), 100, np.ones(2)) is None
    assert torque_figure(tr, 100, None) is None
    runs = pd.DataFrame({"torque_excess_max": [0.0, 2.5, math.nan]})
    assert list(over_limit(runs)) == [False, True, False]


def test_meets_task_judges_the_torque_where_it_is_measured():
    """torque_excess_max over the task's torque_excess fails the task; NaN (no dynamics)
    skips the test and a met run says why; a table without the columns is judged as
    before."""
    import pandas as pd

    from toknet_bench.results.judge import TaskTolerances, judge_task

    base = {"status": "completed", "pos_err_max_m": 1e-4, "vel_violation_max": 0.0,
            "accel_excess_max": 0.0}
    runs = pd.DataFrame([
        {**base, "torque_excess_max": 0.0, "torque_reason": ""},
        {**base, "torque_excess_max": 0.5, "torque_reason": ""},
        {**base, "torque_excess_max": math.nan, "torque_reason": "arm has no inertial data"},
    ])
    meets, reasons = judge_task(runs, TaskTolerances())
    assert list(meets) == [True, False, True]
    assert reasons == ["", "torque excess 5.00e-01 N·m > 0 N·m",
                       "met; torque not judged: arm has no inertial data"]
    meets, _ = judge_task(runs, TaskTolerances(torque_excess=1.0))
    assert list(meets) == [True, True, True]
    meets, reasons = judge_task(runs.drop(columns=["torque_excess_max", "torque_reason"]),
                                TaskTolerances())
    assert list(meets) == [True] * 3 and reasons == [""] * 3
