"""The rollout's trace recorder (docs/design.md §5, §6): preallocated per-step buffers → the
trace DataFrame.

One table, :data:`LAYOUT`, gives the float buffer's columns (name, width, trace column names):
the recorder's views, the compiled row writer's offsets (:func:`_put_row`, given
:func:`offsets`), numpy's fallback assignments and :meth:`TraceRecorder.frame` all read it.
"""

from __future__ import annotations

import itertools
import math

import numba
import numpy as np
import pandas as pd

from ..problem.formulation import KinematicQP
from .metrics import row_max

#: The trace buffer's columns, in order: (name, width, trace columns, what it holds). The
#: width (c, c_n, c_m, c_mn) is c + c_n·n + c_m·m + c_mn·m·n for n joints and m task rows.
#: The trace columns: the frame's name of a one-wide buffer, or a ``{}`` template filled
#: with the component (j, or x/y/z for a 3-wide position), "" where :meth:`frame` derives
#: its columns itself.
LAYOUT: tuple[tuple[str, tuple[int, int, int, int], str, str], ...] = (
    ("S", (1, 0, 0, 0), "s", "path progress s at the step's start [s]"),
    ("DS", (1, 0, 0, 0), "", "the step's progress ds = k·dt [s]"),
    ("KSTAR", (1, 0, 0, 0), "k_star", "k* at the true state [-]"),
    ("SOLVE", (1, 0, 0, 0), "solve_time_s", "the controller's solve time [s]"),
    ("BUILD", (1, 0, 0, 0), "build_time_s", "its problem build time [s]"),
    ("OKF", (1, 0, 0, 0), "", "ok as 1.0/0.0"),
    ("ITERS", (1, 0, 0, 0), "iterations", "iterations (NaN where none given)"),
    ("TH", (0, 1, 0, 0), "theta_{}", "θ at the step's start [rad] (row steps: the final θ)"),
    ("R", (3, 0, 0, 0), "r_{}", "r at the true state [m]"),
    ("RD", (3, 0, 0, 0), "rd_{}", "r_d(s) [m]"),
    ("V", (0, 0, 1, 0), "", "ṙ_d(s) [m/s]"),
    ("E", (0, 0, 1, 0), "", "e = r_d − r [m]"),
    ("B", (0, 0, 1, 0), "", "b [m/s] (0 without feedback)"),
    ("J", (0, 0, 0, 1), "", "J of the controller's view (m, n) [m/rad]"),
    ("LAM", (0, 0, 1, 0), "lam_{}", "λ (NaN where none given)"),
    ("W", (1, 1, 0, 0), "thetadot_{}", "the command [θ̇; k] at the period's end [rad/s; -]"),
    ("CMD", (1, 1, 0, 0), "", "the command before noise [rad/s; -]"),
    ("LO", (0, 1, 0, 0), "", "the applied θ̇'s minimum over the period [rad/s]"),
    ("HI", (0, 1, 0, 0), "", "the applied θ̇'s maximum over the period [rad/s]"),
)
_AT = {name: i for i, (name, _, _, _) in enumerate(LAYOUT)}
(_S, _DS, _KSTAR, _SOLVE, _BUILD, _OKF, _ITERS, _TH, _R, _J, _LAM, _W, _CMD, _LO, _HI) = (
    _AT[x] for x in ("S", "DS", "KSTAR", "SOLVE", "BUILD", "OKF", "ITERS", "TH", "R", "J",
                     "LAM", "W", "CMD", "LO", "HI"))
_END = len(LAYOUT)
_NAMES = tuple(_AT)


def columns(n: int, m: int) -> tuple[tuple[str, int], ...]:
    """The trace buffer's columns (name, width) in order, for n joints and m task rows."""
    return tuple((name, c + cn * n + cm * m + cmn * m * n)
                 for name, (c, cn, cm, cmn), _, _ in LAYOUT)


def offsets(n: int, m: int) -> np.ndarray:
    """Each :data:`LAYOUT` entry's first buffer column, then the buffer's width (int64,
    len(LAYOUT) + 1): the compiled writer's offsets."""
    return np.cumsum([0] + [w for _, w in columns(n, m)]).astype(np.int64)


@numba.njit(cache=True)
def _put_row(F, off, i, s, ds, k_star, solve, build, ok, iters, q, dtheta, r, J, w, cmd, lo,
             hi, lam):  # pragma: no cover - compiled
    """Write row ``i`` of :class:`TraceRecorder`'s float buffer ``F`` (:data:`LAYOUT`, at the
    columns ``off`` = :func:`offsets`; the step's vectors r_d, ṙ_d, e, b are not written
    here) and the next θ = ``q`` + ``dtheta`` [rad] into row i + 1's, in one call; ``cmd``
    None: the command is ``w``, ``hi`` None: the θ̇ maximum is ``lo`` (one array argument
    fewer to dispatch). False (nothing written) when a shape does not fit that layout."""
    n, m = q.shape[0], J.shape[0]
    if (not 0 <= i < F.shape[0] - 1 or dtheta.shape[0] != n or r.shape[0] != 3
            or J.shape[1] != n or w.shape[0] != n + 1 or lo.shape[0] != n
            or lam.shape[0] != m or off.shape[0] != _END + 1
            or F.shape[1] != off[_END] or off[_HI] + n != off[_END]
            or off[_J + 1] - off[_J] != m * n):
        return False
    if cmd is not None:
        if cmd.shape[0] != n + 1:
            return False
    if hi is not None:
        if hi.shape[0] != n:
            return False
    row = F[i]
    row[off[_S]], row[off[_DS]] = s, ds
    row[off[_KSTAR]], row[off[_SOLVE]] = k_star, solve
    row[off[_BUILD]], row[off[_OKF]] = build, ok
    row[off[_ITERS]] = iters
    o = off[_TH]
    for j in range(n):
        row[o + j] = q[j]
        F[i + 1, o + j] = q[j] + dtheta[j]
    o = off[_R]
    for j in range(3):
        row[o + j] = r[j]
    o = off[_J]
    for a in range(m):
        for j in range(n):
            row[o + a * n + j] = J[a, j]
    o = off[_LAM]
    for a in range(m):
        row[o + a] = lam[a]
    o = off[_W]
    for j in range(n + 1):
        row[o + j] = w[j]
    o = off[_CMD]
    if cmd is None:
        for j in range(n + 1):
            row[o + j] = w[j]
    else:
        for j in range(n + 1):
            row[o + j] = cmd[j]
    o, o2 = off[_LO], off[_HI]
    for j in range(n):
        row[o + j] = lo[j]
    if hi is None:
        for j in range(n):
            row[o2 + j] = lo[j]
    else:
        for j in range(n):
            row[o2 + j] = hi[j]
    return True


class TraceRecorder:
    """Preallocated per-step buffers; one row per control step: the state at its start, the
    command over it (docs/design.md §6 defines the columns). Step i starts at t = i·dt [s];
    ``feedback``: record the QP's b (else b = 0).

    The float columns (:data:`LAYOUT`) are views into one (steps + 1, K) buffer (the last row
    holds only the final θ). A step's row is written in two parts, each by one compiled call:
    its QP's vectors r_d, ṙ_d, e, b by the problem builder (into :attr:`VEC`'s row, m = 3) or
    by :meth:`record` (given ``rd``), the rest and the next step's θ by :meth:`record`
    (:func:`_put_row`; numpy's assignments where an argument does not fit it): the same values
    as one assignment per column (docs/design.md §5, "Step budget")."""

    # The float buffer's columns (:data:`LAYOUT`, in its order; rows: steps + 1).
    S: np.ndarray  #: path progress s at the step's start [s]
    DS: np.ndarray  #: the step's progress ds = k·dt [s]
    KSTAR: np.ndarray  #: k* at the true state [-]
    SOLVE: np.ndarray  #: the controller's solve time [s]
    BUILD: np.ndarray  #: its problem build time [s]
    OKF: np.ndarray  #: ok as 1.0/0.0
    ITERS: np.ndarray  #: iterations (NaN where none given)
    TH: np.ndarray  #: (·, n) θ at the step's start [rad]
    R: np.ndarray  #: (·, 3) r at the true state [m]
    RD: np.ndarray  #: (·, 3) r_d(s) [m]
    V: np.ndarray  #: (·, m) ṙ_d(s) [m/s]
    E: np.ndarray  #: (·, m) e = r_d − r [m]
    B: np.ndarray  #: (·, m) b [m/s]
    J: np.ndarray  #: (·, m, n) J of the controller's view [m/rad]
    LAM: np.ndarray  #: (·, m) λ
    W: np.ndarray  #: (·, n + 1) the command [θ̇; k] at the period's end [rad/s; -]
    CMD: np.ndarray  #: (·, n + 1) the command before noise [rad/s; -]
    LO: np.ndarray  #: (·, n) the applied θ̇'s minimum over the period [rad/s]
    HI: np.ndarray  #: (·, n) the applied θ̇'s maximum over the period [rad/s]

    def __init__(self, steps: int, n: int, m: int, dt: float, feedback: bool) -> None:
        self.n, self.m, self.dt, self.feedback, self.count = n, m, dt, feedback, 0
        self._off = offsets(n, m)  # the compiled writer's column offsets
        self.F = np.empty((steps + 1, int(self._off[-1])))  # rows past ``count``: unset
        (self.S, self.DS, self.KSTAR, self.SOLVE, self.BUILD, self.OKF, self.ITERS, self.TH,
         self.R, self.RD, self.V, self.E, self.B, self.J, self.LAM, self.W, self.CMD, self.LO,
         self.HI) = (self._column(name) for name in _NAMES)
        #: Row i's (4, 3) view of r_d [m], ṙ_d [m/s], e [m], b [m/s] (m = 3; None for m = 6):
        #: what the problem builder fills for step i (else :meth:`record` takes them).
        vec = self._off[_AT["RD"]]
        self.VEC = self.F[:, vec:vec + 12].reshape(steps + 1, 4, 3) if m == 3 else None
        self.HARD = np.zeros(steps, dtype=bool)  # the step needed a hard stop (StepBounds)
        self.STATUS: list[str] = []
        #: Failure cause per step ("" when none; a failure without one counts as "error").
        self.CAUSE: list[str] = []
        #: The loop's clock readings [s] a step: its start, k*'s start and end, the
        #: controller call's end and the harness's end (:meth:`time_steps`).
        self.stamps: list[tuple[float, float, float, float, float]] = []
        #: Wall time per step [s] (:meth:`time_steps`): the whole step (``step``, from one
        #: step's start to the next's), the k* tracker's (``kstar``), the controller's
        #: ``step`` call (``controller``: its solve, problem build and answer check) and the
        #: harness (``harness``: the step minus the controller's call; k* included).
        self.timings: dict[str, np.ndarray] = {}
        self._zero_b, self._no_lam = np.zeros(m), np.full(m, np.nan)
        self._compiled = True  # False after an argument the compiled writer cannot type

    @property
    def off(self) -> np.ndarray:
        """The float buffer's column offsets (:func:`offsets`), for the compiled writers."""
        return self._off

    def _column(self, name: str) -> np.ndarray:
        """The view of :data:`LAYOUT`'s column ``name`` in the float buffer: (steps + 1,) for
        a one-wide column, (steps + 1, m, n) for J, else (steps + 1, width)."""
        i = _AT[name]
        o, width = int(self._off[i]), int(self._off[i + 1] - self._off[i])
        if LAYOUT[i][1] == (1, 0, 0, 0):
            return self.F[:, o]
        view = self.F[:, o:o + width]
        return view.reshape(len(self.F), self.m, self.n) if name == "J" else view

    def record(
        self, s: float, q: np.ndarray, dtheta: np.ndarray, r: np.ndarray, rd: np.ndarray | None,
        k_star: float, qp: KinematicQP, out, lo: np.ndarray, hi: np.ndarray,
    ) -> np.ndarray:
        """One step: progress s [s], true θ [rad] and r [m], r_d [m] (None: the row's vectors
        were filled through :attr:`VEC`), k*, the controller's QP, its output
        (:class:`~toknet_bench.loop.controllers.StepOutput`) and the applied θ̇'s extremes
        [rad/s]; returns the next θ = q + ``dtheta`` [rad] (a view of the next row)."""
        i = self.count
        w, ok, lam, iters, cmd = out.w, out.ok, out.lam, out.iterations, out.command
        its = math.nan if iters is None else float(iters)
        if lam is None or len(lam) != self.m:
            lam = self._no_lam
        if rd is not None:
            e = qp.pos_error if qp.pos_error is not None else self._zero_b
            self.RD[i], self.V[i], self.E[i] = rd, qp.rdot_d, e
            self.B[i] = qp.b if self.feedback else self._zero_b
        done = False
        if self._compiled:
            try:
                done = _put_row(self.F, self._off, i, s, out.ds, k_star, out.solve_time_s,
                                out.build_time_s, bool(ok), its, q, dtheta, r, qp.J, w,
                                None if cmd is w else cmd, lo, None if hi is lo else hi, lam)
            except numba.core.errors.TypingError:  # an argument numba cannot type (a
                # list, ...): numpy's assignments from now on
                self._compiled = False
        if not done:
            self._assign(i, {
                "S": s, "DS": out.ds, "KSTAR": k_star, "SOLVE": out.solve_time_s,
                "BUILD": out.build_time_s, "OKF": bool(ok), "ITERS": its, "TH": q, "R": r,
                "J": qp.J, "LAM": lam, "W": w, "CMD": w if cmd is None else cmd, "LO": lo,
                "HI": hi})
            self.TH[i + 1] = q + dtheta
        self.STATUS.append(out.status)
        self.CAUSE.append(out.cause or ("" if ok else "error"))
        self.count = i + 1
        return self.TH[i + 1]

    def _assign(self, i: int, values: dict) -> None:
        """numpy's assignments of row ``i`` (the compiled writer's columns, by name)."""
        for name, _, _, _ in LAYOUT:
            if name in values:
                getattr(self, name)[i] = values[name]

    def time_steps(self, loop_end: float) -> None:
        """:attr:`timings` from :attr:`stamps`; ``loop_end`` [s]: the clock when the loop
        ended (the last step's end)."""
        c = np.fromiter(itertools.chain.from_iterable(self.stamps), float,
                        5 * len(self.stamps)).reshape(-1, 5)
        h0, h1, h2, h3, h4 = c.T
        self.timings = {"step": np.diff(h0, append=loop_end) if len(h0) else h0,
                        "kstar": h2 - h1, "controller": h3 - h2,
                        "harness": (h2 - h0) + (h4 - h3)}

    def harness_median_us(self) -> float:
        """Median harness time per step [µs] (NaN before any step)."""
        h = self.timings["harness"]
        return float(np.median(h) * 1e6) if len(h) else math.nan

    def step_median_s(self) -> float:
        """Median wall time of one loop step [s] (NaN before any step)."""
        s = self.timings["step"]
        return float(np.median(s)) if len(s) else math.nan

    def step_timings(self) -> dict[str, np.ndarray]:
        """The recorded steps' wall times [s] (:attr:`timings`)."""
        return {name: v.copy() for name, v in self.timings.items()}

    def _eq_residual(self, W: np.ndarray, JVB: tuple) -> np.ndarray:
        """‖Jθ̇ − kṙ_d − b‖∞ [m/s] per step of the commands ``W`` (steps, n+1); ``JVB``: the
        recorded steps' J, ṙ_d and b, contiguous."""
        J, V, B = JVB
        JW = np.einsum("tij,tj->ti", J, W[:, :self.n])  # on the layout of one buffer a column
        return row_max(np.abs(JW - W[:, self.n:] * V - B))

    @staticmethod
    def _named(name: str, values: np.ndarray) -> dict[str, np.ndarray]:
        """The trace columns of buffer ``name`` (its :data:`LAYOUT` names) from ``values``
        (steps,) or (steps, width)."""
        label = LAYOUT[_AT[name]][2]
        if values.ndim == 1:
            return {label: values}
        parts = "xyz" if values.shape[1] == 3 and name in ("R", "RD") else range(values.shape[1])
        return {label.format(p): values[:, j] for j, p in enumerate(parts)}

    def frame(
        self, lower: np.ndarray, upper: np.ndarray, k_max: float = math.inf,
        extra: dict[str, np.ndarray] | None = None,
    ) -> pd.DataFrame:
        """The trace; ``eq_residual`` ‖Jθ̇ − kṙ_d − b‖∞ and ``bound_violation`` of the applied
        θ̇ against ``lower``/``upper`` [rad/s] are computed here, vectorized, and so are the
        pre-noise command's ``cmd_eq_residual`` and ``cmd_bound_violation`` (box, 0 ≤ k ≤
        ``k_max``) (docs/design.md §6). ``extra``: more columns, one value per step (the
        torques ``tau_<j>``, the plant's), appended after these."""
        count, sl, n = self.count, slice(0, self.count), self.n
        W, R, RD, CMD = (np.ascontiguousarray(x[sl]) for x in (self.W, self.R, self.RD, self.CMD))
        JVB = tuple(np.ascontiguousarray(x[sl]) for x in (self.J, self.V, self.B))
        viol = np.maximum(
            0.0, np.maximum(row_max(lower - self.LO[sl]), row_max(self.HI[sl] - upper))
        )
        kc = CMD[:, n]
        cmd_viol = np.maximum.reduce([
            np.zeros(count), row_max(lower - CMD[:, :n], initial=0.0),
            row_max(CMD[:, :n] - upper, initial=0.0), -kc,
            kc - k_max if math.isfinite(k_max) else np.zeros(count),
        ])
        named = self._named
        cols: dict[str, np.ndarray | list] = {
            "t": np.arange(count) * self.dt, **named("S", self.S[sl]),
            "k": self.DS[sl] / self.dt, "k_cmd": W[:, n], **named("KSTAR", self.KSTAR[sl]),
            **named("TH", self.TH[sl]), **named("W", W[:, :n]), **named("R", R),
            **named("RD", RD),
        }
        cols.update(
            pos_err=np.linalg.norm(RD - R, axis=1), bound_violation=viol,
            eq_residual=self._eq_residual(W, JVB), **named("SOLVE", self.SOLVE[sl]),
            **named("BUILD", self.BUILD[sl]), **named("ITERS", self.ITERS[sl]),
            ok=self.OKF[sl] != 0.0, status=self.STATUS, failure_cause=self.CAUSE, cmd_k=kc,
            cmd_eq_residual=self._eq_residual(CMD, JVB), cmd_bound_violation=cmd_viol,
            hard_stop=self.HARD[sl],
        )
        cols.update(named("LAM", self.LAM[sl]))
        cols.update(extra or {})
        return pd.DataFrame(cols)
