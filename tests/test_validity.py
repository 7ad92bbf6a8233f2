"""Solver-valid runs (the command met (5)'s constraints before noise), real-time figures and the
networks' error identity e(t) − e(0) = −ε(λ(t) − λ(0)) (docs/design.md §6)."""

import math

import numpy as np
import pandas as pd
import pytest

from tests.paper_setup import write_records
from toknet_bench.loop.controllers import StepOutput, make_controller
from toknet_bench.loop.metrics import run_metrics
from toknet_bench.loop.rollout import RolloutSettings, simulate
from toknet_bench.loop.trace import TraceRecorder
from toknet_bench.problem.formulation import KinematicQP
from toknet_bench.problem.paths import Circle
from toknet_bench.problem.robots import load_robot
from toknet_bench.report.claims import claims_table
from toknet_bench.report.data import Results, summary_rows
from toknet_bench.results.stats import error_identity, lambda_error_bound

ROBOT = load_robot("paper-arm")
N, M, DT, TOL = 7, 3, 1e-3, 1e-6


def _hand_trace(command: np.ndarray, k_star: float = 2.0) -> pd.DataFrame:
    """One step of a hand-made J, ṙ_d and command through the trace recorder."""
    rng = np.random.default_rng(3)
    J = rng.normal(size=(M, N))
    rdot = np.array([0.05, -0.02, 0.01])
    upper = np.full(N, 0.3)
    qp = KinematicQP(J, rdot, -upper, upper)
    out = StepOutput(
        dtheta=command[:N] * DT, ds=float(command[N]) * DT, w=command, thetadot_min=command[:N],
        thetadot_max=command[:N], lam=None, ok=True, status="ok", reason="",
        solve_time_s=1e-5, build_time_s=1e-6, iterations=1,
    )
    rec = TraceRecorder(1, N, M, DT, feedback=False)
    rec.record(0.0, np.zeros(N), out.dtheta, np.zeros(3), np.zeros(3), k_star, qp, out,
               command[:N], command[:N])
    return rec.frame(-upper, upper), J, rdot


def _feasible_command(k: float) -> np.ndarray:
    """θ̇ = J⁺ k ṙ_d (the least-norm solution of the equality; inside the box here)."""
    _, J, rdot = _hand_trace(np.zeros(N + 1))
    th = np.linalg.pinv(J) @ (k * rdot)
    assert np.abs(th).max() < 0.3
    return np.append(th, k)


def _metrics(trace: pd.DataFrame, status: str = "completed") -> dict:
    return run_metrics(trace, status, 1.0, 0.0, 0.1, control_dt=DT, tolerance=TOL)


def test_a_command_meeting_the_constraints_is_valid():
    trace, _, _ = _hand_trace(_feasible_command(1.5))
    m = _metrics(trace)
    assert m["cmd_eq_residual_max"] < 1e-12 and m["cmd_bound_violation_max"] == 0.0
    assert m["k_excess_max"] == pytest.approx(1.5 / 2.0 - 1.0)
    assert (m["solver_valid"], m["solver_invalid_reason"]) == (True, "")
    for status in ("t_max_reached", "failed"):  # the same command, the run not completed
        m = _metrics(trace, status)
        want = (False, f"not completed ({status})")
        assert (m["solver_valid"], m["solver_invalid_reason"]) == want


def test_validity_tolerance_is_inclusive():
    """A figure equal to the tolerance passes, the next float above it fails, for each of the
    three criteria; NaN (not measured) passes (docs/design.md §6)."""
    from toknet_bench.loop.metrics import validity

    above = math.nextafter(TOL, 1.0)
    assert validity("completed", TOL, TOL, TOL, TOL) == (True, "")
    assert validity("completed", math.nan, math.nan, math.nan, TOL) == (True, "")
    assert validity("completed", above, 0.0, 0.0, TOL)[1] == "eq residual 1.0e-06 m/s > tol 1e-06"
    assert validity("completed", 0.0, above, 0.0, TOL)[1] == "bound violation 1.0e-06 > tol 1e-06"
    assert validity("completed", 0.0, 0.0, above, TOL)[1] == "k/k* - 1 1.0e-06 > tol 1e-06"
    assert validity("completed", 0.0, 0.0, above, TOL)[0] is False


def test_a_command_breaking_the_equality_is_invalid_with_its_residual():
    cmd = _feasible_command(1.5)
    trace, J, rdot = _hand_trace(cmd + np.append(np.full(N, 0.01), 0.0))
    expected = np.abs(J @ (cmd[:N] + 0.01) - 1.5 * rdot).max()  # ‖Jθ̇ − kṙ_d‖∞ by hand
    m = _metrics(trace)
    assert m["cmd_eq_residual_max"] == pytest.approx(expected, rel=1e-12)
    assert not m["solver_valid"]
    assert m["solver_invalid_reason"] == f"eq residual {expected:.1e} m/s > tol 1e-06"


def test_bounds_and_k_above_k_star_make_a_run_invalid():
    m = _metrics(_hand_trace(_feasible_command(1.5), k_star=1.0)[0])  # on the equality
    assert not m["solver_valid"] and m["solver_invalid_reason"] == "k/k* - 1 5.0e-01 > tol 1e-06"
    big = _feasible_command(1.5) * 100.0  # Jθ̇ = kṙ_d still, θ̇ outside ±0.3 rad/s
    m = _metrics(_hand_trace(big, k_star=1e3)[0])
    assert m["cmd_eq_residual_max"] < 1e-10
    viol = np.abs(big[:N]).max() - 0.3
    assert m["solver_invalid_reason"] == f"bound violation {viol:.1e} > tol 1e-06"
    m = _metrics(_hand_trace(_feasible_command(-1e-3))[0])  # k < 0
    assert m["solver_invalid_reason"] == "bound violation 1.0e-03 > tol 1e-06"


def test_deadline_misses_and_tail_solve_times():
    solve = np.arange(1, 1001) * 1e-6  # 1 µs … 1 ms
    build = np.zeros(1000)
    build[[0, 999]] = [0.2e-3, 0.5e-3]  # step 1000: 1.5 ms > 1 ms; step 1: 0.201 ms
    build[899] = 0.2e-3  # step 900: 0.9 + 0.2 = 1.1 ms > 1 ms
    trace = pd.DataFrame({
        "k": np.ones(1000), "k_star": np.ones(1000), "pos_err": np.zeros(1000),
        "bound_violation": np.zeros(1000), "eq_residual": np.zeros(1000),
        "solve_time_s": solve, "build_time_s": build, "ok": np.ones(1000, bool),
    })
    m = _metrics(trace)
    assert m["deadline_misses"] == 2
    assert m["solve_time_max_s"] == pytest.approx(1e-3)
    # 99th percentile of 1…1000 µs, linear interpolation: position 0.99·999 = 989.01 → 990.01
    assert m["solve_time_p99_s"] == pytest.approx(990.01e-6)
    assert m["solve_time_p99_s"] == pytest.approx(np.percentile(solve, 99))
    assert run_metrics(trace, "completed", 1.0, 0.0, 0.1)["deadline_misses"] == 0  # no dt


@pytest.fixture(scope="module")
def rnn_run():
    path = Circle(ROBOT.position(ROBOT.q0), 0.15, 12.0, "xy")
    st = RolloutSettings(t_max=0.6)
    return simulate(ROBOT, path, make_controller("rnn"), st, velocity_limit=0.3), path, st


def test_error_identity_on_a_real_network_trace(rnn_run):
    """e(t) − e(0) = −ε(λ(t) − λ(0)) for b = 0: exactly per period for the network's own held
    data (J, ṙ_d rebuilt here from θ and s), to second order per period for the true r."""
    res, path, st = rnn_run
    tr, eps = res.trace, st.epsilon
    th = tr[[f"theta_{j}" for j in range(N)]].to_numpy()
    s = tr["s"].to_numpy()
    lam = tr[["lam_0", "lam_1", "lam_2"]].to_numpy()
    # ε(λ_i − λ_0) = Σ_{j=1..i} J(θ_j)Δθ_j − ṙ_d(s_j)Δs_j (held data; Δ over period j)
    inc = np.array([
        ROBOT.kinematics(th[j])[1] @ (th[j + 1] - th[j]) - path.velocity(s[j]) * (s[j + 1] - s[j])
        for j in range(1, len(tr) - 1)
    ])
    held = np.vstack([np.zeros(3), np.cumsum(inc, axis=0)])
    scale = np.abs(eps * (lam[:-1] - lam[0])).max()
    assert scale > 1e-4  # λ moved: the check is not vacuous
    np.testing.assert_allclose(eps * (lam[:-1] - lam[0]), held, rtol=0, atol=1e-9 * scale)
    de, dl = error_identity(tr, eps)
    assert np.abs(de - dl).max() < 0.02 * np.abs(de).max()
    bound, u = lambda_error_bound(tr, eps)
    assert np.linalg.norm(u) == pytest.approx(1.0)
    assert bound <= res.metrics["pos_err_max_m"] * 1.02  # a lower bound (to the hold's error)


def _farthest_pair_numpy(pts: np.ndarray) -> tuple[int, int, float]:
    """The farthest pair as lambda_error_bound first found it: the full pairwise matrix in
    NumPy and its first argmax (the reference for the compiled scan)."""
    dx = [pts[:, c, None] - pts[None, :, c] for c in range(3)]
    d = np.sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2])
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return int(i), int(j), float(d[i, j])


def test_the_farthest_pair_is_numpys_first_argmax_bit_for_bit(rnn_run):
    """The λ diameter's pair and length: the same (i, j) and bits as the full NumPy matrix's
    first argmax, on a network's λ, on random points and on tie-heavy sets (a grid, repeated
    rows, a regular polygon, all equal)."""
    from toknet_bench.results.stats import _farthest_pair

    lam = rnn_run[0].trace[["lam_0", "lam_1", "lam_2"]].to_numpy(float)
    rng = np.random.default_rng(11)
    grid = np.stack(np.meshgrid(*[np.arange(4.0)] * 3), -1).reshape(-1, 3)
    ang = np.linspace(0, 2 * math.pi, 13)[:-1]
    sets = [lam[:: max(1, len(lam) // 700)], rng.normal(size=(300, 3)), grid,
            np.repeat(rng.normal(size=(5, 3)), 4, axis=0), np.ones((7, 3)),
            np.c_[np.cos(ang), np.sin(ang), np.zeros(12)], rng.integers(-2, 3, (60, 3)) * 0.1]
    sets += [rng.normal(size=(8, 3)) * 10.0 ** rng.uniform(-3, 3, 3) for _ in range(300)]
    for pts in sets:
        pts = np.ascontiguousarray(pts, dtype=float)
        assert _farthest_pair(pts) == _farthest_pair_numpy(pts)


def test_exact_runs_are_valid_and_a_network_is_not(rnn_run):
    path = Circle(ROBOT.position(ROBOT.q0), 0.15, 12.0, "xy")
    st = RolloutSettings(t_max=0.3)
    ex = simulate(ROBOT, path, make_controller("exact"), st, velocity_limit=0.3)
    # timed out (t_max < S): valid only when completed, and the command still checks out
    assert ex.metrics["solver_invalid_reason"] == "not completed (t_max_reached)"
    assert ex.metrics["cmd_eq_residual_max"] < 1e-12 and ex.metrics["k_excess_max"] < 1e-9
    net = rnn_run[0].metrics
    assert net["cmd_eq_residual_max"] > 1e-2  # the start-up transient leaves the equality


def _summary_runs() -> pd.DataFrame:
    base = {"suite": "s", "robot": "r", "path": "circle", "noise": "none", "channel": "state",
            "seed": "0", "profile": "default", "status": "completed", "vel_violation_max": 0.0}
    rows = [
        {**base, "run_id": "a", "solver": "exact", "task_time_s": 8.68, "solver_valid": True,
         "solver_invalid_reason": "", "pos_err_max_m": 1e-9},
        {**base, "run_id": "b", "solver": "rnn-nt", "task_time_s": 8.58, "solver_valid": False,
         "solver_invalid_reason": "eq residual 8.6e-01 m/s > tol 1e-06", "pos_err_max_m": 2.55e-3},
        {**base, "run_id": "c", "solver": "daqp", "task_time_s": 8.6805, "solver_valid": True,
         "solver_invalid_reason": "", "pos_err_max_m": 1e-9},
    ]
    return pd.DataFrame(rows)


def test_a_faster_run_failing_the_task_is_not_marked_best():
    res = Results(root=None, runs=_summary_runs(), snaps=pd.DataFrame(), meta={})
    rows = {r["solver"]: r for r in summary_rows(res, "s")}
    assert not rows["rnn-nt"]["cells"]["task_time_s"]["best"]
    assert rows["exact"]["cells"]["task_time_s"]["best"]  # the lowest that meets the task
    assert rows["rnn-nt"]["invalid"]
    assert "eq residual 8.6e-01" in rows["rnn-nt"]["reasons"]["solver_valid"]
    assert rows["rnn-nt"]["faster"] == 1  # 0.10 s below exact's: more than one 1 ms period
    assert rows["daqp"]["faster"] == 0  # 0.5 ms above exact: not faster
    assert rows["rnn-nt"]["cells"]["solver_valid"]["text"] == "0/1"
    assert rows["rnn-nt"]["cells"]["meets_task"]["text"] == "0/1"


def _claims_folder(tmp_path, valid: bool):
    base = {"suite": "paper", "robot": "paper-arm", "channel": "state", "seed": 0,
            "profile": "default", "status": "completed", "pos_err_max_m": 1e-4,
            "vel_violation_max": 0.0}
    rows = [
        {**base, "run_id": "e0", "solver": "exact", "path": "circle", "noise": "none",
         "task_time_s": 8.68, "solver_valid": True, "solver_invalid_reason": math.nan},
        {**base, "run_id": "e1", "solver": "exact", "path": "circle", "noise": "base",
         "task_time_s": 8.68, "solver_valid": True, "solver_invalid_reason": math.nan},
        {**base, "run_id": "n1", "solver": "rnn-nt", "path": "circle", "noise": "base",
         "task_time_s": 8.58 if not valid else 8.70, "solver_valid": valid,
         "solver_invalid_reason": math.nan if valid else "eq residual 8.6e-01 m/s > tol 1e-06"},
    ]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    write_records(tmp_path, rows)  # the paper's set-up: the claims apply
    return tmp_path


def test_claims_judge_a_solver_invalid_run_on_its_figures(tmp_path):
    """The solver flag cannot change a measured position error: it does not qualify that
    verdict; the time gained by leaving the constraints is judged at the exact optimum."""
    table = claims_table(_claims_folder(tmp_path, valid=False))
    row = table[table.claim.str.startswith("circle: done")].iloc[0]
    assert row.verdict == ("holds at the exact optimum's 8.68 s; rnn-nt's 8.58 s includes "
                           "1.2 % gained by leaving the path by up to 0.1 mm")
    assert "faster than the exact optimum: leaves the constraints" in row.measured
    err = table[table.claim.str.startswith("circle: position")].iloc[0]
    assert err.verdict == "holds"  # 0.1 mm of 0.5 mm


def test_a_run_missing_the_claim_refutes_it(tmp_path):
    folder = _claims_folder(tmp_path, valid=False)
    runs = pd.read_csv(folder / "runs.csv")
    runs.loc[runs.solver == "rnn-nt", "pos_err_max_m"] = 2.5e-3  # above the claimed 0.5 mm
    runs.to_csv(folder / "runs.csv", index=False)
    err = claims_table(folder)
    err = err[err.claim.str.startswith("circle: position")].iloc[0]
    assert err.verdict == "does not hold: 2.5 mm is 5.0× the claim"


def test_claims_judge_a_valid_run(tmp_path):
    table = claims_table(_claims_folder(tmp_path, valid=True))
    row = table[table.claim.str.startswith("circle: done")].iloc[0]
    assert row.verdict == "holds" and "faster" not in row.measured
