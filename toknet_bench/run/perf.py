"""``toknet-bench perf``: this library's own speed figures on this machine.

Collects the integrator figures (:func:`toknet_bench.networks.throughput.network_perf`), the
solver-only times on a 1,000-step circle sequence (:func:`toknet_bench.solvers.timing.solver_perf`)
and the closed-loop figures measured here: the harness overhead per control step (time outside
the solver and the k* reference), the exact reference's cost per method, and the wall time of
12 s rollouts. Figures are medians of one run; the machine's load average is reported beside
them because other load slows every figure.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import replace

import numpy as np


def _median_us(fn, args_list) -> float:
    times = []
    for args in args_list:
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return statistics.median(times) * 1e6


def reference_perf(count: int = 300) -> dict:
    """Median time [µs] to build one QP of (5) and to compute k* by each method on random
    states of the paper arm: the closed form the loop uses, called directly
    (``kstar_closed_form_us_median``; ``kstar_fallbacks`` counts states where it fell back to
    DAQP), DAQP and HiGHS. The loop's own k* cost is :func:`rollout_perf`'s
    ``kstar_us_median``."""
    from ..problem.formulation import KinematicQP
    from ..problem.robots import load_robot
    from ..reference.kstar import fast_optimal_k, solve_reference

    robot = load_robot("paper-arm")
    rng = np.random.default_rng(0)
    data = []
    for _ in range(count):
        q = robot.random_configuration(rng)
        d = rng.normal(size=3)
        data.append((robot.jacobian(q), 0.08 * d / np.linalg.norm(d)))
    lim = robot.velocity_limit

    def build(J, v):
        KinematicQP(J, v, -lim, lim).to_problem()

    qps = [KinematicQP(J, v, -lim, lim) for J, v in data]
    solve_reference(qps[0], "daqp")  # compile / warm caches
    solve_reference(qps[0], "highs")
    fast = [(qp.J, qp.rdot_d, qp.lower, qp.upper, qp.b, qp.k_max) for qp in qps]
    fast_optimal_k(*fast[0])
    return {
        "qp_build_us_median": _median_us(build, data),
        "kstar_closed_form_us_median": _median_us(fast_optimal_k, fast),
        "kstar_fallbacks": sum(bool(fast_optimal_k(*a)[2]) for a in fast),
        "kstar_daqp_us_median": _median_us(
            lambda qp: solve_reference(qp, "daqp"), [(q,) for q in qps]
        ),
        "kstar_highs_us_median": _median_us(
            lambda qp: solve_reference(qp, "highs"), [(q,) for q in qps]
        ),
    }


def _timed_rollout(suite, solver: str, noise: str, seconds: float) -> tuple:
    """(result, wall time [s]) of ``solver``'s rollout with T_max = ``seconds`` [s] on the
    suite's circle under the noise case ``noise`` (state channel)."""
    from ..loop.controllers import make_controller
    from ..loop.rollout import RolloutSettings, simulate
    from ..problem.noise import NoiseSpec, noise_preset

    cfg = next(r for r in suite.runs if r.path.name == "circle" and r.noise.name == noise)
    robot = cfg.robot.load()
    q0 = cfg.start_pose(robot)
    phi = noise_preset(noise)
    ctrl = make_controller(solver, suite.profile, suite.epsilon, phi.frequencies or None)
    settings = RolloutSettings(
        control_dt=suite.settings.control_dt, t_max=seconds, epsilon=suite.epsilon
    )
    t0 = time.perf_counter()
    res = simulate(robot, cfg.path.build(robot.position(q0)), ctrl, settings,
                   NoiseSpec(phi, "state", noise), q0, 0, cfg.velocity_limits(robot))
    return res, time.perf_counter() - t0


def rollout_perf(seconds: float = 12.0) -> dict:
    """Harness overhead per control step and the wall time of rollouts with T_max =
    ``seconds`` [s] on the paper suite's circle (noise-free for daqp and osqp-native, level3
    for rnn-nt); a run stops earlier when it completes the path (``rollout_steps_*``).

    For daqp also the step (docs/design.md §5, "Step budget"): ``rollout_us_per_step_daqp``
    (the rollout's wall time over its steps [µs], setup and trace building included; the
    process's first rollout, so it includes one-time costs: numba's cache loads of the loop's
    compiled code, pandas' and HiGHS's first calls), ``rollout_warm_us_per_step_daqp`` (the
    same rollout run again at once in the same process: the per-step cost a worker's later
    runs see),
    ``step_us_median_daqp`` (median end-to-end step [µs]), ``solver_share_daqp`` (median DAQP
    solve time over the median step [-]), ``kstar_us_median`` (median k* tracker time per step
    in that rollout [µs]: it takes the closed-form k* that the step's QP build computed, in
    the same compiled call as the QP's vectors, and keeps the scheduled checks; 0 on the
    compiled step of :mod:`toknet_bench.loop.fast`, whose build includes k*; the closed
    form's own cost is :func:`reference_perf`'s ``kstar_closed_form_us_median``; the
    DAQP/HiGHS checks of every 100th step run when the loop ends, inside the rollout's wall
    time)
    and ``controller_us_median_daqp`` (median ``Controller.step`` call [µs]; on the compiled
    step: DAQP's call, the answer check and the trace row). The cold figure's
    parts, which add up to it: ``step_us_mean_daqp`` (the loop's steps' mean [µs]: the median
    plus the slow steps, the first one included) and
    ``rollout_outside_loop_us_per_step_daqp`` (the rest of the wall time over the steps [µs]:
    set-up, the scheduled k* checks after the loop, the trace and the metrics);
    ``rollout_first_step_ms_daqp`` is the loop's first step [ms] (numba's cache loads of
    the step's compiled code happen there)."""
    from ..suite.load import load_suite

    suite = load_suite("paper")
    out: dict = {}
    overheads = []
    for solver, noise in (("daqp", "none"), ("osqp-native", "none"), ("rnn-nt", "level3")):
        res, wall = _timed_rollout(suite, solver, noise, seconds)
        out[f"rollout_wall_s_{solver}"] = wall
        out[f"rollout_steps_{solver}"] = res.metrics["steps"]
        if solver == "daqp":
            warm, warm_wall = _timed_rollout(suite, solver, noise, seconds)
            out["rollout_warm_us_per_step_daqp"] = warm_wall / warm.metrics["steps"] * 1e6
            steps = res.timings["step"]
            step = float(np.median(steps))
            out["rollout_us_per_step_daqp"] = wall / res.metrics["steps"] * 1e6
            out["step_us_mean_daqp"] = float(np.mean(steps)) * 1e6
            out["rollout_outside_loop_us_per_step_daqp"] = (
                (wall - float(np.sum(steps))) / res.metrics["steps"] * 1e6)
            out["rollout_first_step_ms_daqp"] = float(steps[0]) * 1e3
            out["step_us_median_daqp"] = step * 1e6
            out["solver_share_daqp"] = float(res.trace["solve_time_s"].median()) / step
            out["kstar_us_median"] = float(np.median(res.timings["kstar"])) * 1e6
            out["controller_us_median_daqp"] = float(np.median(res.timings["controller"])) * 1e6
        overheads.append(res.metrics["harness_overhead_us_median"])
        out[f"harness_overhead_us_median_{solver}"] = res.metrics["harness_overhead_us_median"]
    out["harness_overhead_us_median"] = float(np.median(overheads))
    return out


def scaling_perf(repeats: int = 3, sizes: tuple[int, ...] = (7, 28)) -> dict:
    """DAQP's share of a step as the ``scaling`` suite measures it
    (:func:`~toknet_bench.results.scaling.size_table`: a run's ``solve_time_median_s`` over
    its ``step_time_median_s``, the loop step's median) on the suite's own position-task runs
    of ``chain-<N>`` for N in ``sizes`` (its 2 mm circle: 19-26 steps):
    ``solver_share_daqp_chain<N>``, the median step ``step_us_daqp_chain<N>`` [µs] and the
    run's wall time per step ``wall_us_per_step_daqp_chain<N>`` [µs] (its set-up and its
    scheduled k* check after the loop, one in a run this short, included), medians of
    ``repeats`` runs after one warm-up."""
    from ..loop.controllers import make_controller
    from ..loop.rollout import simulate
    from ..suite.load import load_suite

    suite = load_suite("scaling")
    out: dict = {}
    for n in sizes:
        cfg = next(r for r in suite.runs if r.robot.name == f"chain-{n}" and r.solver == "daqp"
                   and not r.settings.orientation)
        robot = cfg.robot.load()
        q0 = cfg.start_pose(robot)
        path = cfg.path.build(robot.position(q0))
        shares, steps, walls = [], [], []
        for rep in range(repeats + 1):
            ctrl = make_controller(cfg.solver, cfg.profile, cfg.settings.epsilon)
            m = simulate(robot, path, ctrl, cfg.settings, cfg.noise.spec, q0, cfg.seed,
                         cfg.velocity_limits(robot), tolerance=cfg.profile.tolerance).metrics
            if rep:  # the first run warms up
                shares.append(m["solve_time_median_s"] / m["step_time_median_s"])
                steps.append(m["step_time_median_s"] * 1e6)
                walls.append(m["wall_s"] / m["steps"] * 1e6)
        out[f"solver_share_daqp_chain{n}"] = statistics.median(shares)
        out[f"step_us_daqp_chain{n}"] = statistics.median(steps)
        out[f"wall_us_per_step_daqp_chain{n}"] = statistics.median(walls)
    return out


def plant_perf(seconds: float = 3.0, repeats: int = 3) -> dict:
    """A 7-joint control step under each plant, side by side (docs/design.md §5, "Plants"):
    daqp on the Panda on the dynamics suite's slow circle for ``seconds`` [s] of the run,
    under the kinematic plant, the dynamic plant and the kinematic plant with the torque
    limit (as DAQP takes it, its rows, and as the networks take it, its box:
    ``torque_box``), one right after the other, ``repeats`` times (after one warm-up run of
    each: the compiled kernels loaded). ``step_us_median_<case>_panda`` is the median
    end-to-end step [µs] over all repeats (the plant's substeps are in the step), and
    ``dynamic_step_cost_ratio`` / ``torque_limit_step_cost_ratio`` /
    ``torque_box_step_cost_ratio`` the ratios to the kinematic step [-]."""
    from ..loop.controllers import make_controller
    from ..loop.rollout import simulate
    from ..suite.load import load_suite

    suite = load_suite("dynamics")
    cfg = next(r for r in suite.runs if r.robot.name == "panda" and r.path.name == "slow")
    robot = cfg.robot.load()
    q0 = cfg.start_pose(robot)
    path = cfg.path.build(robot.position(q0))
    base = replace(suite.settings, t_max=seconds)
    cases = {"kinematic": base, "dynamic": replace(base, plant="dynamic"),
             "torque_limit": replace(base, torque_limit=True),
             "torque_box": replace(base, torque_limit=True)}
    steps: dict[str, list] = {name: [] for name in cases}
    for rep in range(repeats + 1):
        for name, st in cases.items():
            ctrl = make_controller("daqp", suite.profile, suite.epsilon)
            ctrl.takes_rows = name != "torque_box"  # the box form, as a network gets it
            res = simulate(robot, path, ctrl, st, None, q0, 0, cfg.velocity_limits(robot))
            if rep:  # the first round warms up
                steps[name].append(res.timings["step"])
    med = {name: float(np.median(np.concatenate(v))) * 1e6 for name, v in steps.items()}
    return {"step_us_median_kinematic_panda": med["kinematic"],
            "step_us_median_dynamic_panda": med["dynamic"],
            "step_us_median_torque_limit_panda": med["torque_limit"],
            "dynamic_step_cost_ratio": med["dynamic"] / med["kinematic"],
            "torque_limit_step_cost_ratio": med["torque_limit"] / med["kinematic"],
            "step_us_median_torque_box_panda": med["torque_box"],
            "torque_box_step_cost_ratio": med["torque_box"] / med["kinematic"]}


def executor_perf(seeds: int = 4) -> dict:
    """Executor overhead per run [ms] (docs/design.md §7): the local runner's time from a run's
    start (its child forked) to its result written to the results folder, minus the rollout's
    own ``wall_s``; median over the quick suite's daqp runs (both noise cases) with ``seeds``
    seeds, one task at a time (``--jobs 1``), into a temporary folder, without the report."""
    import tempfile
    import tomllib

    from ..bundled import suites_dir
    from ..suite.load import parse_suite
    from .runner import run_suite

    data = tomllib.loads((suites_dir() / "quick.toml").read_text())
    data.update(name="perf-executor", solvers=["daqp"], seeds=list(range(seeds)))
    data.pop("snapshots", None)
    suite = parse_suite(data, "quick.toml (perf)")
    with tempfile.TemporaryDirectory(prefix="toknet-perf-") as tmp:
        summary = run_suite(suite, tmp, jobs=1, progress=False, report=False)
    ov = summary.overheads_s
    return {
        "executor_overhead_ms_median": statistics.median(ov) * 1e3 if ov else math.nan,
        "executor_runs": len(ov),
    }


def collect_perf(quick: bool = False) -> dict:
    """All figures as one flat dict (``toknet-bench perf --json`` prints it)."""
    from ..networks.throughput import network_perf
    from ..solvers.timing import solver_perf

    t0 = time.perf_counter()
    figures: dict = {}
    figures.update(reference_perf(100 if quick else 300))
    figures.update(rollout_perf(1.2 if quick else 12.0))
    figures.update(plant_perf(0.5 if quick else 3.0, 1 if quick else 3))
    figures.update(scaling_perf(3 if quick else 9))
    figures.update(network_perf(quick=quick))
    figures.update(solver_perf(steps=200 if quick else 1000))
    figures.update(executor_perf(2 if quick else 4))
    figures["load_average_1min"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    figures["cpu_count"] = os.cpu_count()
    figures["perf_total_wall_s"] = time.perf_counter() - t0
    return figures
