"""The closed-loop step's perf figures (docs/design.md §5 "Step budget", §7 ``perf``)."""

import pytest

from toknet_bench.run.perf import reference_perf, rollout_perf, scaling_perf


def test_rollout_perf_reports_the_daqp_step():
    out = rollout_perf(0.03)
    steps = out["rollout_steps_daqp"]
    assert steps == 30
    assert out["rollout_us_per_step_daqp"] == pytest.approx(
        out["rollout_wall_s_daqp"] / steps * 1e6)
    assert out["rollout_warm_us_per_step_daqp"] > 0  # the same rollout again, warm
    # the cold figure's parts (design §7 says they add up): the loop's mean step and what lies
    # outside the loop, never nothing (set-up, the k* check of step 0, the trace, the metrics)
    assert out["step_us_mean_daqp"] + out["rollout_outside_loop_us_per_step_daqp"] == (
        pytest.approx(out["rollout_us_per_step_daqp"]))
    assert out["rollout_outside_loop_us_per_step_daqp"] > 0
    assert out["rollout_first_step_ms_daqp"] > 0
    # the median step holds the controller's call and the harness, k* inside the harness
    # (0 on the compiled route, loop/fast.py: k* is computed in the build)
    assert 0 <= out["kstar_us_median"] < out["harness_overhead_us_median_daqp"]
    assert 0 < out["controller_us_median_daqp"] < out["step_us_median_daqp"]
    assert 0 < out["solver_share_daqp"] < 1


def test_reference_perf_keeps_the_closed_form_apart_from_the_loop():
    out = reference_perf(5)
    assert out["kstar_fallbacks"] == 0  # the paper arm's m = 3 states
    assert "kstar_us_median" not in out and out["kstar_closed_form_us_median"] > 0


def test_scaling_perf_measures_the_share_on_the_suites_run():
    """The scaling suite's chain-7 position run: its share (solve median over the loop step's
    median, as results/scaling.py takes it), the median step and the wall per step (set-up and
    the k* check after the loop in it: above the step)."""
    out = scaling_perf(1, (7,))
    assert set(out) == {"solver_share_daqp_chain7", "step_us_daqp_chain7",
                        "wall_us_per_step_daqp_chain7"}
    assert 0 < out["solver_share_daqp_chain7"] < 1
    assert 0 < out["step_us_daqp_chain7"] < out["wall_us_per_step_daqp_chain7"]
