"""The scaling study's pieces (issue 34): the ``null`` controller (the harness's floor) and the
``scaling`` suite, on the local pool and on Dask."""

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from toknet_bench import Circle, ToknetError, load_robot
from toknet_bench.loop.controllers import controller_availability, make_controller
from toknet_bench.loop.rollout import RolloutSettings, simulate


def _lp_k(J, rdot, limit):
    """max k s.t. Jθ̇ = kṙ_d, |θ̇| ≤ limit, k ≥ 0, by HiGHS, built here directly."""
    n = J.shape[1]
    res = linprog(np.r_[np.zeros(n), -1.0], A_eq=np.hstack([J, -rdot[:, None]]),
                  b_eq=np.zeros(len(rdot)), bounds=[(-v, v) for v in limit] + [(0, None)],
                  method="highs")
    assert res.status == 0
    return res.x[-1]


@pytest.mark.parametrize("name", ["paper-arm", "chain-40"])
def test_null_controller_solves_nothing_and_holds_the_start(name):
    """Every step: θ stays θ(0) exactly, s and k stay 0, no solve time; the rest of the step
    runs as for a solver: the trace's k* is the LP's at θ(0) for the path's start velocity."""
    robot = load_robot(name)
    path = Circle(robot.position(robot.q0), 0.05, 1.0, "xy")
    res = simulate(robot, path, make_controller("null"), RolloutSettings(t_max=0.2))
    m, tr = res.metrics, res.trace
    assert m["status"] == "t_max_reached" and m["steps"] == 200 == len(tr)
    theta = tr[[f"theta_{j}" for j in range(robot.nq)]].to_numpy()
    assert (theta == robot.q0).all()
    assert (tr["s"] == 0).all() and (tr["k"] == 0).all() and (tr["solve_time_s"] == 0).all()
    expected = _lp_k(robot.jacobian(robot.q0), path.velocity(0.0), robot.velocity_limit)
    np.testing.assert_allclose(tr["k_star"], expected, rtol=1e-9)
    assert math.isfinite(m["harness_overhead_us_median"])


def test_null_is_listed_and_takes_no_options():
    assert controller_availability()["null"] == (True, "", "baseline")
    with pytest.raises(ToknetError, match="solver 'null' takes no options"):
        make_controller("null", c0=1.0)
    ctrl = make_controller("null", failure_policy="stop")  # the suite's policy: ignored
    assert not ctrl.solves_formulation
    with pytest.raises(ToknetError, match="solver 'null' has no snapshot mode"):
        ctrl.snapshot(None, 1.0, 1e-6, cold=True, budget_eps=1.0)
