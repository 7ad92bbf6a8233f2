"""One interface over every solver, discrete or continuous, for the closed loop and the
open-loop snapshots (docs/design.md §5).

A :class:`Controller` is asked, once per control period, for its command over that period:
the joint displacement ∫θ̇ dt, the path progress ∫k dt, the command at the period's end and
the extremes of the applied joint velocity. Discrete QP solvers hold their answer over the
period (zero-order hold), or, under ``state`` noise, reach it through the ε-lag of
docs/design.md §3; the paper's networks integrate their ODE. :meth:`Controller.snapshot`
solves one frozen instance open-loop, cold or warm. The registry here knows both families
and the user's own controllers (:func:`register_controller`).
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import ToknetError
from ..problem.formulation import KinematicQP
from ..problem.noise import NoiseSignal
from ..reference.kstar import closed_form
from ..solvers import QPSolver, Solution, available_solvers, make_solver, verify
from ..solvers.causes import INFEASIBLE, failure_cause
from ..solvers.profiles import Profile, load_profile
from ..solvers.verify import k_gap


@dataclass(slots=True)
class StepOutput:
    """A controller's command over one control period [t, t + dt].

    Attributes:
        dtheta: ∫θ̇ dt over the period, (n,) [rad].
        ds: ∫k dt over the period [s].
        w: command ``[θ̇; k]`` at the period's end (n+1,) (NaN when the solve failed).
        thetadot_min, thetadot_max: extremes of the applied θ̇ in the period, (n,) [rad/s].
        lam: dual state λ (m,) for networks, equality multipliers for QP solvers, else None.
        ok: False when the solve failed (the command is then the safe stop w = 0).
        status: the solver's own status text.
        reason: why it failed ("" when ok).
        solve_time_s, build_time_s: solver-only and problem-building time [s].
        iterations: solver iterations, or fine integration steps for networks.
        cause: ``""``, or the step's failure cause (docs/design.md §6): why it failed, or
            ``inaccurate`` for an applied answer that the per-step check finds outside the
            tolerance (``ok`` stays True: the loop applies it).
        command: the command ``[θ̇; k]`` before noise (n+1,) where it differs from ``w``: a
            QP solver's answer as applied or held (under ``state`` noise ``w`` is the lagged,
            noisy command); None = ``w`` (the networks: noise acts inside their dynamics).
    """

    dtheta: np.ndarray
    ds: float
    w: np.ndarray
    thetadot_min: np.ndarray
    thetadot_max: np.ndarray
    lam: np.ndarray | None
    ok: bool
    status: str
    reason: str
    solve_time_s: float
    build_time_s: float
    iterations: int | None
    cause: str = ""
    command: np.ndarray | None = None


class Controller(ABC):
    """A solver driving the closed loop; state may persist across control periods."""

    name: str = "controller"
    #: Whether the controller copes with an infeasible (5) by itself (the networks: their
    #: projection keeps θ̇ in the box and the equality is met only as well as it can be). The
    #: loop gives the others the box-keeping least-squares fallback on such a step
    #: (:class:`toknet_bench.loop.limits.BoxLeastSquares`, docs/design.md §5).
    tolerates_infeasible: bool = False
    #: Whether each step solves (5) (QP solvers, the networks): its run's ``solver_valid``
    #: judges the command against (5). False for a controller that does not (``toppra-track``
    #: tracks its plan by least squares): ``solver_valid`` is then n/a (docs/design.md §6).
    solves_formulation: bool = True
    #: Whether the controller takes general linear rows G w ≤ h_G in its QP (the QP solvers:
    #: the torque limit's polytope, :class:`toknet_bench.loop.limits.TorqueLimit`); False: it
    #: can only keep a box (the networks, toppra-track, user controllers), and such a limit
    #: reaches it as the largest box inside its rows.
    takes_rows: bool = False

    def prepare(self, robot, path, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                settings) -> None:
        """Called once before a rollout, before :meth:`reset`, with its robot, desired path,
        start θ(0) [rad], joint velocity box [rad/s] and ``RolloutSettings``: a planning
        controller plans here (``toppra-track``), a network takes the acceleration limit; the QP
        solvers need nothing."""
        return None

    @abstractmethod
    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        """Start a new rollout with ``n`` joints and ``m`` task rows."""

    @abstractmethod
    def step(
        self, qp: KinematicQP, t: float, dt: float, state_noise: NoiseSignal | None
    ) -> StepOutput:
        """The command over [t, t + dt] [s] for the held QP data ``qp``."""

    def snapshot(
        self, qp: KinematicQP, k_star: float, tol: float, *, cold: bool, budget_eps: float
    ) -> dict:
        """Solve one frozen instance open-loop (docs/design.md §5) and return the measured
        fields of its snapshot row (docs/design.md §6): ``k``, ``k_star``, ``k_gap``,
        ``primal_residual``, ``dual_residual``, ``duality_gap``, ``success``, ``solve_time_s``,
        ``build_time_s``, ``iterations``, ``status``, ``reason``, ``failure_cause``,
        ``settle_time_eps``, ``settle_time_s``.

        Args:
            qp: the instance.
            k_star: its exact optimum k* [-].
            tol: the profile's tolerance (on residuals and on |k − k*|/k*).
            cold: reset the solver's state first; else warm-start from the previous answer.
            budget_eps: networks: the simulated-time budget in units of ε.
        """
        raise ToknetError(f"solver {self.name!r} has no snapshot mode")


FAILURE_POLICIES = ("hold", "stop")


def accurate_answer(bound: float, eq: float, gap: float, tol: float) -> bool:
    """Whether a solver's answer is within the tolerance ``tol`` [-]: its bound violation
    ``bound`` and equality residual ``eq`` (:meth:`KinematicQP.residuals`), and its
    :func:`~toknet_bench.solvers.verify.k_gap` ``gap`` against the QP's closed-form k* (not
    judged where the gap is NaN). Plain arithmetic: the compiled step compiles this code."""
    return max(bound, eq) <= tol and (math.isnan(gap) or abs(gap) <= tol)


class QPController(Controller):
    """A discrete QP solver in the loop: solve (5) once per period, warm-started from the
    previous answer, and apply it (zero-order hold, or the ε-lag under ``state`` noise).
    ``epsilon`` [s] is the lag's ε.

    A failed solve (the solver's own failure, or a NaN answer) applies, for that period,
    ``failure_policy`` ``"hold"``: the last valid command (the safe stop w = 0 before any), as
    a real controller would; or ``"stop"``: the safe stop ``w = 0`` (θ̇ = 0, k = 0).

    Every step gets a failure cause (docs/design.md §6): a failed solve its classified cause;
    with ``tolerance`` [-] set, an answer the solver calls a success is checked against the
    QP it was given (primal residual, and |k_gap| against that QP's closed-form k*) and is
    ``inaccurate`` above the tolerance: counted, but applied as usual. The check includes the
    QP's rows G w ≤ h_G where it has them (:meth:`KinematicQP.residuals`).
    """

    takes_rows = True

    def __init__(self, solver: QPSolver, epsilon: float = 1e-4, failure_policy: str = "hold",
                 tolerance: float | None = None):
        from ..networks import LagFilter

        if failure_policy not in FAILURE_POLICIES:
            raise ToknetError(
                f"unknown failure_policy {failure_policy!r}; known: {', '.join(FAILURE_POLICIES)}"
            )
        self.failure_policy = failure_policy
        self.tolerance = tolerance
        self.solver = solver
        self.name = solver.name
        self.lag = LagFilter(epsilon=epsilon, start_at_target=True)
        self._prev: np.ndarray | None = None
        #: Whether the solver's answers pass through :meth:`QPSolver.solve`'s sanitizing.
        self._sanitized = type(solver).solve is QPSolver.solve

    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        self.solver.reset()
        self.lag.reset(n, m, rng)
        self._prev = None

    def step(
        self, qp: KinematicQP, t: float, dt: float, state_noise: NoiseSignal | None
    ) -> StepOutput:
        sol: Solution = self.solver.solve(qp, warm_start=self._prev)
        w = sol.w
        # QPSolver.solve already turned a claimed answer that is None, misshapen or not
        # finite into a failure; a solver overriding solve() is checked here.
        ok = bool(sol.found) and w is not None and (self._sanitized or bool(np.isfinite(w).all()))
        n = qp.J.shape[1]
        if ok:
            self._prev = command = w
        elif self.failure_policy == "hold" and self._prev is not None:
            command = self._prev
        else:
            command = np.zeros(n + 1)
        if state_noise is not None and not state_noise.is_zero:
            adv = self.lag.advance(qp, t, dt, state_noise, target=command)
            dtheta, ds, w_end = adv.dtheta, adv.ds, adv.w
            lo, hi = adv.thetadot_min, adv.thetadot_max
        else:
            lo = hi = command[:n]
            dtheta, ds, w_end = lo * dt, float(command[n]) * dt, command
        return StepOutput(
            dtheta, ds, w_end, lo, hi, sol.y, ok, sol.status,
            "" if ok else (sol.reason or f"solver status {sol.status}"),
            sol.solve_time_s, sol.build_time_s, sol.iterations, self._cause(qp, sol, ok), command,
        )

    def hold(self, w: np.ndarray) -> None:
        """Keep ``w`` as the last valid command (what :meth:`step` keeps after a successful
        solve; the loop's compiled step, :mod:`toknet_bench.loop.fast`, solves for it)."""
        self._prev = w

    def _cause(self, qp: KinematicQP, sol: Solution, ok: bool) -> str:
        """The step's failure cause: ``""``, a failed solve's, or ``inaccurate`` (see class)."""
        if ok:
            tol = self.tolerance
            if tol is None:
                return ""
            if qp.least_squares:  # the fallback of an infeasible step: its box only
                return failure_cause("", True, math.nan, qp.residuals(sol.w)[0] <= tol)
            k_star = closed_form(qp)[0]  # cached on qp: no second solve when it is the
            # tracker's (no measurement noise); under it, this is the measured state's k*
            bound, eq = qp.residuals(sol.w)
            gap = k_gap(float(sol.w[-1]), k_star)
            return failure_cause("", True, k_star, accurate_answer(bound, eq, gap, tol))
        if sol.cause != INFEASIBLE:
            return failure_cause(sol.cause, False, math.nan, False)
        return failure_cause(sol.cause, False, closed_form(qp)[0], True)

    def snapshot(
        self, qp: KinematicQP, k_star: float, tol: float, *, cold: bool, budget_eps: float
    ) -> dict:
        """One solve, verified against ``k_star`` (:func:`toknet_bench.solvers.verify`)."""
        if cold:
            self.solver.reset()
            self._prev = None
        sol = self.solver.solve(qp, warm_start=None if cold else self._prev)
        if sol.w is not None and np.isfinite(sol.w).all():
            self._prev = sol.w
        ver = verify(qp, sol, k_star, tol)
        return {
            **ver.as_dict(),
            "solve_time_s": sol.solve_time_s,
            "build_time_s": sol.build_time_s,
            "iterations": sol.iterations,
            "status": sol.status,
            "reason": ver.reason,
            "settle_time_eps": math.nan,
            "settle_time_s": math.nan,
        }


class NetworkController(Controller):
    """A continuous-time network in the loop (its state integrates across periods)."""

    tolerates_infeasible = True

    def __init__(self, network) -> None:  # a toknet_bench.networks.NetworkSolver
        self.network = network
        self.name = network.name

    def prepare(self, robot, path, q0: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                settings) -> None:
        """The run's acceleration limit bounds the network's θ̇ rate inside each period
        (:meth:`~toknet_bench.networks.NetworkSolver.limit_acceleration`)."""
        self.network.limit_acceleration(settings.acceleration_limit)

    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        self.network.reset(n, m, rng)

    def step(
        self, qp: KinematicQP, t: float, dt: float, state_noise: NoiseSignal | None
    ) -> StepOutput:
        t0 = time.perf_counter()
        adv = self.network.advance(qp, t, dt, state_noise)
        elapsed = time.perf_counter() - t0
        ok = bool(np.isfinite(adv.dtheta).all() and np.isfinite(adv.w).all())
        return StepOutput(
            dtheta=adv.dtheta,
            ds=adv.ds,
            w=adv.w,
            thetadot_min=adv.thetadot_min,
            thetadot_max=adv.thetadot_max,
            lam=adv.lam,
            ok=ok,
            status="ok" if ok else "diverged",
            reason="" if ok else "network state not finite",
            solve_time_s=elapsed,
            build_time_s=0.0,
            iterations=adv.fine_steps,
            cause="" if ok else "nan",
        )

    def snapshot(
        self, qp: KinematicQP, k_star: float, tol: float, *, cold: bool, budget_eps: float
    ) -> dict:
        """Integrate the noise-free network on ``qp`` until it settles
        (:meth:`~toknet_bench.networks.NetworkSolver.snapshot`); cold: from the seed-0 start,
        warm: from where the previous instance left it. Success needs settling and, for the
        networks with k, |k − k*| ≤ ``tol``·k*; pdnn networks (k ≡ 1) report k = NaN."""
        net = self.network
        if cold:
            net.reset(qp.n, qp.m, np.random.default_rng(0))
        t0 = time.perf_counter()
        k_ref = k_star if net.has_k else None  # pdnn networks solve their own QP (k ≡ 1)
        snap = net.snapshot(qp, tol, budget_eps=budget_eps, k_star=k_ref)
        wall = time.perf_counter() - t0
        k = float(snap["k"]) if net.has_k else math.nan
        gap = (k_star - k) / k_star if math.isfinite(k) and k_star > 0 else math.nan
        success = bool(snap["settled"]) and (not net.has_k or abs(gap) <= tol)
        # diverged: nan; the simulated-time budget ran out: time_limit; settled off k*: inaccurate
        cause = "" if success else {"diverged": "nan", "budget": "time_limit"}.get(
            snap["status"], "inaccurate")
        return {
            "k": k,
            "k_star": k_star,
            "k_gap": gap,
            "primal_residual": snap["primal_residual"],
            "dual_residual": snap["dual_residual"],
            "duality_gap": math.nan,
            "success": success,
            "failure_cause": cause,
            "solve_time_s": wall,
            "build_time_s": 0.0,
            "iterations": snap["fine_steps"],
            "status": snap["status"],
            "reason": "" if success else snap["status"],
            "settle_time_eps": snap["settle_time_eps"],
            "settle_time_s": snap["settle_time_s"],
        }


class NullController(Controller):
    """The harness's floor (``null``): solves nothing and returns the previous command, which
    is the safe stop ``w = 0`` from the first step on (the robot stands at θ(0), s stays 0,
    the run ends at ``t_max``). Every other part of a step runs as for a solver: the
    kinematics, the QP build, the k* tracker, the trace; so its median step time is what a
    step costs outside the solver, per robot size (docs/design.md §5). Its
    ``solve_time_s`` is 0 (nothing is solved) and ``solver_valid`` is n/a; it has no
    snapshot mode."""

    name = "null"
    #: It never asks for the least-squares fallback of an infeasible step.
    tolerates_infeasible = True
    solves_formulation = False

    def __init__(self) -> None:
        self._w = np.zeros(1)

    def reset(self, n: int, m: int, rng: np.random.Generator) -> None:
        self._w = np.zeros(n + 1)

    def step(
        self, qp: KinematicQP, t: float, dt: float, state_noise: NoiseSignal | None
    ) -> StepOutput:
        w = self._w  # the previous command, held: never changed
        v = w[:-1]
        return StepOutput(v * dt, float(w[-1]) * dt, w, v, v, None, True, "null", "", 0.0,
                          0.0, 0)


# -- registry ---------------------------------------------------------------------------------

ControllerFactory = Callable[..., Controller]
_USER: dict[str, ControllerFactory] = {}


def register_controller(name: str, factory: ControllerFactory) -> None:
    """Register a user controller by name; ``factory(profile=..., epsilon=..., **options)``.

    For a discrete QP solver, :func:`toknet_bench.solvers.register_solver` is the simpler
    route: it is wrapped in a :class:`QPController` automatically.
    """
    if not name or not isinstance(name, str):
        raise ToknetError(f"controller name must be a non-empty string, got {name!r}")
    _USER[name] = factory


def _network_names() -> list[str]:
    from ..networks import NETWORKS

    return list(NETWORKS)


#: The bundled controllers of their own modules (imported when first built): name →
#: (module, class); the class takes the controller's options as keywords.
PLANNERS: dict[str, tuple[str, str]] = {"toppra-track": ("toknet_bench.loop.toppra_track",
                                                         "ToppraTrack")}
#: The bundled baselines that solve nothing: name → class (no options).
BASELINES: dict[str, type[Controller]] = {"null": NullController}


def controller_names() -> list[str]:
    """Every solver name the runner accepts: QP solvers, networks, planners, user
    controllers."""
    return [*available_solvers(), *_network_names(), *PLANNERS, *BASELINES, *_USER]


def controller_availability() -> dict[str, tuple[bool, str, str]]:
    """name → (available, reason if not, family: ``qp`` | ``network`` | ``planner`` |
    ``baseline`` | ``user``)."""
    out = {name: (ok, why, "qp") for name, (ok, why) in available_solvers().items()}
    out.update({name: (True, "", "network") for name in _network_names()})
    out.update({name: (True, "", "planner") for name in PLANNERS})
    out.update({name: (True, "", "baseline") for name in BASELINES})
    out.update({name: (True, "", "user") for name in _USER})
    return out


def solves_formulation(name: str) -> bool:
    """Whether controller ``name`` solves (5) each step (:attr:`Controller.solves_formulation`
    of its class, without building it; True for the QP solvers and the networks)."""
    if name in PLANNERS:
        import importlib

        module, cls = PLANNERS[name]
        return bool(getattr(importlib.import_module(module), cls).solves_formulation)
    if name in BASELINES:
        return BASELINES[name].solves_formulation
    return bool(getattr(_USER.get(name), "solves_formulation", True))


def make_controller(
    name: str,
    profile: Profile | str = "default",
    epsilon: float = 1e-4,
    design_frequencies: tuple[float, ...] | None = None,
    **options: float,
) -> Controller:
    """Build the controller ``name`` (unknown → :class:`ToknetError` listing the known ones).

    Args:
        profile: solver settings profile (discrete solvers).
        epsilon: ε [s] of the networks and of the state-noise lag.
        design_frequencies: the -nt compensators' frequencies [Hz] (None = the noise's own).
        options: ``failure_policy`` (QP solvers: ``hold`` | ``stop``) and the networks'
            options (c0, c1, h, kp, ...).
    """
    from ..networks import NETWORKS

    policy = str(options.pop("failure_policy", "hold"))
    if name in _USER:
        return _USER[name](profile=profile, epsilon=epsilon, **options)
    if name in PLANNERS:
        import importlib

        module, cls = PLANNERS[name]
        return getattr(importlib.import_module(module), cls)(**options)
    if name in BASELINES:
        if options:
            raise ToknetError(f"solver {name!r} takes no options {sorted(options)}")
        return BASELINES[name]()
    if name in NETWORKS:
        return NetworkController(
            NETWORKS[name](epsilon=epsilon, design_frequencies=design_frequencies, **options)
        )
    if name not in available_solvers():
        raise ToknetError(
            f"unknown solver {name!r}; known solvers: {', '.join(controller_names())}"
        )
    if options:
        raise ToknetError(f"solver {name!r} takes no options {sorted(options)}")
    tol = load_profile(profile).tolerance
    return QPController(make_solver(name, profile), epsilon=epsilon, failure_policy=policy,
                        tolerance=tol)
