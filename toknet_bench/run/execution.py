"""Executing runs: in-process, isolated in a forked worker, on a local pool, or on Dask.

Every task (a closed-loop run or one solver's snapshots) runs in a worker process forked from
the runner (the local pool's workers run several tasks one after another), so a solver that
segfaults, aborts, raises or hangs past the time limit becomes a failed result with its
reason, and the other tasks go on. The worker sends back a small record plus the Parquet
bytes of its table (a run's trace first: the parent writes it while the worker computes the
TOPP-RA reference); the parent (or the Dask client) writes them to the store. Imports,
robots and compiled kernels are inherited by the fork (and cached on disk by numba), so
workers do not load or compile them again (docs/design.md §7).
"""

from __future__ import annotations

import faulthandler
import fcntl
import functools
import gc
import math
import os
import pickle
import select
import signal
import struct
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from ..columns import COUNT_COLUMNS, RUN_COLUMNS, SNAPSHOT_COLUMNS, TraceColumns
from ..errors import ToknetError
from ..results.breakdown import NOT_APPLICABLE
from ..results.provenance import git_dirty
from ..results.store import StagedFile, parquet_bytes
from ..suite.load import Suite
from ..suite.runs import RunConfig
from .stamp import run_versions

#: Default per-task wall-time limit [s].
DEFAULT_TIMEOUT_S = 900.0


@dataclass(frozen=True)
class RunTask:
    """One closed-loop run."""

    config: RunConfig

    @property
    def key(self) -> str:
        return self.config.run_id

    @property
    def label(self) -> str:
        c = self.config  # a pose task says so (its position twin has the same names)
        pose = "/pose" if c.settings.orientation else ""
        return f"{c.robot.name}/{c.path.name}/{c.noise.name}{pose}/{c.solver}"


@dataclass(frozen=True)
class SnapshotTask:
    """Every snapshot instance of a suite with one solver, cold and warm."""

    suite: Suite
    solver: str
    instances: tuple

    @property
    def key(self) -> str:
        return f"snapshots:{self.suite.name}:{self.solver}"

    @property
    def label(self) -> str:
        return f"snapshots/{self.solver}"


Task = RunTask | SnapshotTask
#: What a task yields: (record dict, Parquet bytes of its trace or table, or None). From a
#: worker, a run's trace may instead be the :class:`~toknet_bench.results.store.StagedFile` the
#: parent wrote it to (``run_local``'s ``stage``).
Outcome = tuple[dict, bytes | StagedFile | None]
#: The payload of a run's outcome whose trace went out before its record (``on_trace``).
TRACE_SENT = "trace sent before the record"


def execute(task: Task, on_trace: Callable[[bytes], None] | None = None) -> Outcome:
    """Run ``task`` in this process. Exceptions become a failed outcome with the reason.
    ``on_trace`` gets a run's trace bytes as soon as they are made, before the TOPP-RA
    reference (its outcome's payload is then :data:`TRACE_SENT`)."""
    try:
        if isinstance(task, RunTask):
            return _execute_run(task.config, on_trace)
        return _execute_snapshots(task)
    except Exception as exc:  # a solver or model raising is a result, not a crash of the run
        reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        return failure_outcome(task, reason, traceback.format_exc(limit=3)), None


def _execute_run(cfg: RunConfig, on_trace: Callable[[bytes], None] | None = None) -> Outcome:
    from ..loop.controllers import make_controller
    from ..loop.rollout import simulate

    robot = cfg.robot.load()
    q0 = cfg.start_pose(robot)
    path = cfg.path.build(robot.position(q0))
    ctrl = make_controller(cfg.solver, cfg.profile, cfg.settings.epsilon,
                           cfg.noise.design_frequencies, failure_policy=cfg.failure_policy)
    limits = cfg.velocity_limits(robot)
    res = simulate(robot, path, ctrl, cfg.settings, cfg.noise.spec, q0, cfg.seed, limits,
                   tolerance=cfg.profile.tolerance)
    cols = TraceColumns(res.trace)  # read once, for the Parquet bytes and the reference
    payload: bytes | str = parquet_bytes(res.trace, cols)
    if on_trace is not None:  # the parent writes it while the reference is computed
        on_trace(payload)
        payload = TRACE_SENT
    record = {
        **cfg.keys,
        **res.metrics,
        **_toppra_columns(res.metrics, cols, limits, cfg.settings.acceleration_limit,
                          cfg.settings.k_max),
        **_toppra_torque_columns(res.metrics, cols, robot, limits,
                                 cfg.settings.acceleration_limit, cfg.settings.k_max),
        "velocity_limit": float(limits.max()),
        **_run_size(cfg, robot.nq),
        "velocity_limits": [float(v) for v in limits],  # per joint [rad/s]
        "acceleration_limits": _per_joint(cfg.settings.acceleration_limit, len(limits)),
        # per joint [N·m] (None: none); for the report's torque panel (record only)
        "effort_limits": [float(v) if math.isfinite(v) else None for v in robot.effort_limit],
        # for the report's checks (record only): the period [s], ε [s], K_p [1/s]
        "control_dt": float(cfg.settings.control_dt),
        "epsilon": float(cfg.settings.epsilon),
        "feedback_gain": float(cfg.settings.feedback_gain),
        "config": cfg.canonical(),  # record only: the set-up the claims compare (§4)
        **run_versions(cfg.solver),
    }
    if not ctrl.solves_formulation:
        record.update(_not_applicable_columns(cfg.solver))
    return record, payload


def _run_size(cfg: RunConfig, n_joints: int | None = None) -> dict:
    """``n_joints`` (the robot's nq; loaded from ``cfg`` when not given, NaN when it cannot
    be) and ``task_dim`` (m: 6 with orientation rows, else 3, as the rollout poses (5))."""
    if n_joints is None:
        try:
            n_joints = cfg.robot.load().nq
        except Exception:  # the robot itself may be what failed; its size is then unknown
            n_joints = math.nan
    return {"n_joints": n_joints, "task_dim": 6 if cfg.settings.orientation else 3}


def _per_joint(a: float | tuple[float, ...] | None, n: int) -> list[float] | None:
    """A scalar or per-joint limit as one float per joint (record only); None stays None."""
    if a is None:
        return None
    return [float(v) for v in np.broadcast_to(np.asarray(a, float), (n,))]


def _not_applicable_columns(solver: str) -> dict:
    """``solver_valid`` NA (empty in runs.csv) and its reason, for a controller that does not
    solve (5): the check judges a command against (5), which such a command never claims to
    meet (docs/design.md §6)."""
    return {"solver_valid": None,
            "solver_invalid_reason": f"{NOT_APPLICABLE}: {solver} does not solve (5)"}


def _toppra_columns(metrics: dict, trace, limits, accel, k_max: float = math.inf) -> dict:
    """``toppra_time_s``, ``time_ratio_toppra`` (the task time over TOPP-RA's) and
    ``toppra_reason`` of a run (docs/design.md §6): NaN with the reason for a run that did not
    complete or whose reference failed (``trace``: the run's trace, or its
    :class:`TraceColumns`; ``k_max``: the suite's path speed bound, which the reference
    honours too)."""
    from ..reference.toppra import toppra_reference  # toppra itself is imported before the fork

    if metrics.get("status") != "completed":
        return {"toppra_time_s": math.nan, "time_ratio_toppra": math.nan,
                "toppra_reason": f"not completed ({metrics.get('status')})"}
    t, why = toppra_reference(trace, limits, accel, task_time=metrics["task_time_s"],
                              k_max=k_max)
    ratio = metrics["task_time_s"] / t if t > 0 else math.nan
    return {"toppra_time_s": t, "time_ratio_toppra": ratio, "toppra_reason": why}


def _toppra_torque_columns(metrics: dict, trace, robot, limits, accel,
                           k_max: float = math.inf) -> dict:
    """``toppra_time_torque_s``, ``time_ratio_toppra_torque`` and ``toppra_torque_reason`` of
    a run (docs/design.md §6): NaN with the reason for a run that did not complete, a robot
    without dynamics or effort limits, or a reference that failed."""
    from ..problem.dynamics import dynamics_missing, effort_missing
    from ..reference.toppra import toppra_torque_reference

    why = "" if metrics.get("status") == "completed" else f"not completed ({metrics.get('status')})"
    why = why or dynamics_missing(robot) or effort_missing(robot)
    t = math.nan
    if not why:
        t, why = toppra_torque_reference(trace, robot, limits, accel,
                                         task_time=metrics["task_time_s"], k_max=k_max)
    ratio = metrics["task_time_s"] / t if t > 0 else math.nan
    return {"toppra_time_torque_s": t, "time_ratio_toppra_torque": ratio,
            "toppra_torque_reason": why}


def _execute_snapshots(task: SnapshotTask) -> Outcome:
    from .snapshots import run_snapshots

    table = run_snapshots(task.suite, task.solver, list(task.instances))
    table = table.assign(**run_versions(task.solver)).reindex(columns=list(SNAPSHOT_COLUMNS))
    return {"key": task.key, "rows": len(table), "status": "completed"}, parquet_bytes(table)


def failure_outcome(task: Task, reason: str, detail: str = "") -> dict:
    """The record of a task that produced no result (crash, hang, exception)."""
    if isinstance(task, RunTask):
        record = {c: math.nan for c in RUN_COLUMNS}
        record.update(task.config.keys, config=task.config.canonical())
        record.update(_run_size(task.config))
        record.update(run_versions(task.config.solver))
        # no step ran: every cause count is 0 (the crash is in reason)
        record.update(status="failed", reason=reason, failures=0, steps=0, solver_valid=False,
                      solver_invalid_reason="not completed (failed)",
                      toppra_reason="not completed (failed)",
                      toppra_torque_reason="not completed (failed)",
                      **dict.fromkeys(COUNT_COLUMNS, 0))
        from ..loop.controllers import solves_formulation

        if not solves_formulation(task.config.solver):
            record.update(_not_applicable_columns(task.config.solver))
        return record
    return {"key": task.key, "rows": 0, "status": "failed", "reason": reason, "detail": detail}


def preload(tasks: Iterable[Task] = ()) -> None:
    """Pay once in the parent what every forked child would pay again: the imports of a run
    (pinocchio, the solvers, pandas' Parquet writer, toppra: ~1.3 s), the first Parquet write
    of float and text columns (pandas' text arrays load pyarrow's compute functions on first
    use, ~3 ms) and the robots of ``tasks`` (built once per spec and process)."""
    import pandas as pd

    from ..reference import toppra as toppra_ref

    toppra_ref.preload()
    git_dirty()  # git subprocesses: once here, not in every worker
    parquet_bytes(pd.DataFrame({"x": [0.0], "s": ["a"]}))  # a trace's kinds of column
    for spec in {t.config.robot for t in tasks if isinstance(t, RunTask)}:
        spec.load()


def _signal_name(sig: int) -> str:
    try:
        return signal.Signals(sig).name
    except ValueError:
        return f"signal {sig}"


# -- isolated workers -------------------------------------------------------------------------

#: Tasks a local worker runs before it is replaced by a fresh fork (bounds what a leaking
#: native solver can accumulate).
TASKS_PER_WORKER = 32


def _send(fd: int, obj: object) -> None:
    """Write ``obj`` to the pipe ``fd`` as a length-prefixed pickle."""
    blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(struct.pack("<Q", len(blob)) + blob)
    while view:
        view = view[os.write(fd, view) :]


def _recv(fd: int) -> object | None:
    """Read one length-prefixed pickle from the pipe ``fd`` (blocking); None at end of file."""
    data = bytearray()
    need = 8
    while len(data) < need:
        chunk = os.read(fd, min(need - len(data), 1 << 20))
        if not chunk:
            return None
        data += chunk
        if need == 8 and len(data) == 8:
            need += struct.unpack("<Q", data)[0]
    return pickle.loads(bytes(data[8:]))


#: Bytes a worker's pipes hold [B] (Linux's default most; the default 64 KiB would make a
#: worker wait for the parent to read each 64 KiB of a trace).
PIPE_SIZE = 1 << 20


def _pipe() -> tuple[int, int]:
    """A pipe of up to :data:`PIPE_SIZE` bytes where the system allows it."""
    r, w = os.pipe()
    try:
        fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, PIPE_SIZE)
    except (AttributeError, OSError):  # not Linux, or above /proc/sys/fs/pipe-max-size
        pass
    return r, w


class _Worker:
    """A forked process that runs the tasks it is sent, one at a time: a task goes down one
    pipe and its outcome comes back up another (length-prefixed pickles; a run's trace bytes
    first, then its outcome, so that the parent writes the trace while the worker computes
    the rest of the record). A task that raises gives a failed outcome and the worker goes
    on; one that kills the worker (a segfault, an abort) or hangs past its limit (then
    SIGKILL) loses only that task's result, and the worker is replaced.

    ``stage(task, trace)``: what the parent does with a trace that arrives before its outcome
    (e.g. :meth:`~toknet_bench.results.store.ResultsStore.stage_trace`); the outcome then carries
    what it returned, and a :class:`~toknet_bench.results.store.StagedFile` whose outcome does not
    arrive (or carries no trace) is discarded. Without it the outcome carries the bytes."""

    #: The pipe ends this process holds for its workers (a new worker closes its copies).
    _held: set[int] = set()

    def __init__(self, stage: Callable[[Task, bytes], object] | None = None) -> None:
        task_r, task_w = _pipe()
        out_r, out_w = _pipe()
        # the worker's collector skips the objects inherited (frozen), so its collections do
        # not copy the memory pages it shares with the parent; the parent's heap is unfrozen
        gc.freeze()
        pid = os.fork()
        if pid != 0:
            gc.unfreeze()
        if pid == 0:  # the worker
            code = 0
            try:
                for fd in (task_w, out_r, *_Worker._held):
                    os.close(fd)
                _Worker._held.clear()  # the worker's own (a worker it forks closes none)
                signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
                faulthandler.disable()  # a crash is reported by the parent, in one line
                send_trace = functools.partial(_send, out_w)
                while (task := _recv(task_r)) is not None:
                    _send(out_w, execute(task, send_trace))
            except BaseException:  # noqa: BLE001 - the worker must never return into the parent
                code = 1
            finally:
                os._exit(code)
        os.close(task_r)
        os.close(out_w)
        self.pid, self.fd, self._task_fd = pid, out_r, task_w
        _Worker._held.update((out_r, task_w))
        self.task: Task | None = None
        self.start = 0.0
        self.runs = 0
        self.alive = True  # False once closed, crashed or killed
        self.buf = bytearray()
        self.stage = stage
        self.early: object = None  # the current task's trace, arrived before its outcome

    def submit(self, task: Task) -> None:
        """Start ``task`` (raises OSError when the worker is gone)."""
        self.task, self.start, self.buf, self.early = task, time.monotonic(), bytearray(), None
        self.runs += 1
        _send(self._task_fd, task)

    def poll(self) -> Outcome | None:
        """Read what is available: the task's outcome once complete, a failed outcome when the
        worker died without it (the worker is then closed), else None. A trace that comes
        first is staged (``stage``) and goes into its outcome."""
        chunk = os.read(self.fd, PIPE_SIZE)
        self.buf += chunk
        while len(self.buf) >= 8:
            (size,) = struct.unpack("<Q", self.buf[:8])
            if len(self.buf) - 8 < size:
                break
            message = pickle.loads(bytes(self.buf[8 : 8 + size]))
            del self.buf[: 8 + size]
            if isinstance(message, bytes):  # the trace, ahead of its outcome
                self.early = message if self.stage is None else self.stage(self.task, message)
                continue
            record, payload = message
            early, self.early, self.task = self.early, None, None
            if payload == TRACE_SENT:  # the trace came first: it is ``early``
                payload = early
            else:
                _discard(early)
            return record, payload
        if chunk:
            return None
        task, self.task = self.task, None
        _discard(self.early)
        self.early = None
        status = self._close(wait=True)
        if os.WIFSIGNALED(status):
            reason = f"worker crashed: killed by {_signal_name(os.WTERMSIG(status))}"
        else:
            reason = f"worker crashed: exit code {os.WEXITSTATUS(status)} without a result"
        return failure_outcome(task, reason), None

    def kill(self, reason: str) -> Outcome:
        """SIGKILL the worker; the failed outcome of its task."""
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        task, self.task = self.task, None
        _discard(self.early)
        self.early = None
        self._close(wait=True)
        return failure_outcome(task, reason), None

    def exited(self) -> bool:
        """Whether this idle worker has exited (killed between tasks); it is then closed."""
        if os.waitpid(self.pid, os.WNOHANG)[0] == 0:
            return False
        self._close(wait=False)
        return True

    def close(self, late: list[int] | None = None) -> None:
        """Let an idle worker exit (end of its task pipe); its pid goes to ``late`` to be
        reaped by :func:`_reap`, or it is waited for."""
        self._close(wait=late is None)
        if late is not None:
            late.append(self.pid)

    def _close(self, wait: bool) -> int:
        self.alive = False
        for fd in (self.fd, self._task_fd):
            _Worker._held.discard(fd)
            os.close(fd)
        return os.waitpid(self.pid, 0)[1] if wait else 0


def _discard(early: object) -> None:
    """Remove a staged trace whose run gave no result with it."""
    if isinstance(early, StagedFile):
        early.discard()


class _Resident(threading.local):
    """The worker a thread keeps between :func:`run_isolated` calls with ``reuse``."""

    worker: _Worker | None = None


_RESIDENT = _Resident()


def run_isolated(task: Task, timeout_s: float = DEFAULT_TIMEOUT_S, reuse: bool = False
                 ) -> Outcome:
    """Run ``task`` in a forked worker and wait; crashes and hangs become failed outcomes.

    ``reuse``: keep the worker for this thread's next call (up to :data:`TASKS_PER_WORKER`
    tasks, as the local pool's workers), so that what a task loads (numba's compiled kernels,
    robots) is loaded once per worker, not once per task; a worker that crashed or was killed
    is replaced. Uses ``os.fork`` directly (not ``multiprocessing``), so it also works inside
    daemonic Dask worker processes.
    """
    preload((task,))
    worker = _RESIDENT.worker if reuse else None
    _RESIDENT.worker = None
    if worker is None or not worker.alive or worker.exited():
        worker = _Worker()
    try:
        worker.submit(task)
    except OSError:  # the kept worker is gone: a fresh one
        worker.kill("worker lost")
        worker = _Worker()
        worker.submit(task)
    deadline = worker.start + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return worker.kill(f"timed out after {timeout_s:g} s (hung or too slow)")
        ready, _, _ = select.select([worker.fd], [], [], min(left, 1.0))
        if ready and (outcome := worker.poll()) is not None:
            if worker.alive and reuse and worker.runs < TASKS_PER_WORKER:
                _RESIDENT.worker = worker
            elif worker.alive:
                worker.close()
            return outcome


def run_dask_task(task: Task, timeout_s: float) -> tuple[Outcome, float]:
    """What a Dask worker runs: ``task`` isolated in the worker's kept child
    (:func:`run_isolated` with ``reuse``), and the wall-clock time it started there [s since
    the epoch], so that the client measures the executor overhead without the queue wait."""
    started = time.time()
    return run_isolated(task, timeout_s, reuse=True), started


def _reap(pids: list[int], block: bool = False) -> None:
    """Collect the exit of workers that were closed (all of them: ``block``)."""
    for pid in list(pids):
        if os.waitpid(pid, 0 if block else os.WNOHANG)[0] != 0:
            pids.remove(pid)


# -- executors ---------------------------------------------------------------------------------

OnDone = Callable[[Task, Outcome, float], None]


def run_local(
    tasks: Iterable[Task], jobs: int, on_done: OnDone, timeout_s: float = DEFAULT_TIMEOUT_S,
    stage: Callable[[Task, bytes], object] | None = None,
) -> None:
    """Run tasks on up to ``jobs`` isolated workers at a time (:class:`_Worker`, each forked
    from this process and running up to :data:`TASKS_PER_WORKER` tasks one after another);
    ``on_done`` gets each outcome as soon as it is known (in completion order); ``stage``
    takes a run's trace bytes as they arrive, before the outcome (:class:`_Worker`). Ctrl-C
    kills the workers in flight.

    Not ``pebble.ProcessPool``: it starts its workers with ``multiprocessing``, which refuses
    children inside daemonic Dask workers, so :func:`run_isolated`'s ``os.fork`` child would
    stay and the module would hold two pools instead of one."""
    if jobs < 1:
        raise ToknetError(f"--jobs must be >= 1, got {jobs}")
    pending = list(tasks)[::-1]
    preload(pending)
    idle: list[_Worker] = []
    busy: dict[int, _Worker] = {}
    late: list[int] = []  # closed workers, exiting

    def fill() -> None:
        """Start pending tasks while fewer than ``jobs`` run."""
        while pending and len(busy) < jobs:
            worker = idle.pop() if idle else _Worker(stage)
            try:
                worker.submit(pending[-1])
            except OSError:  # the worker is gone: start the task on a fresh one
                worker.kill("worker lost")
                continue
            pending.pop()
            busy[worker.fd] = worker

    try:
        while pending or busy:
            _reap(late)
            fill()
            now = time.monotonic()
            for fd, worker in list(busy.items()):
                if now - worker.start > timeout_s:
                    del busy[fd]
                    task = worker.task
                    outcome = worker.kill(f"timed out after {timeout_s:g} s (hung or too slow)")
                    fill()
                    on_done(task, outcome, now - worker.start)
            if not busy:
                continue
            ready, _, _ = select.select(list(busy), [], [], 0.5)
            for fd in ready:
                worker = busy[fd]
                task = worker.task
                outcome = worker.poll()
                if outcome is None:
                    continue
                del busy[fd]
                seconds = time.monotonic() - worker.start
                if worker.alive:  # not crashed
                    if worker.runs < TASKS_PER_WORKER:
                        idle.append(worker)
                    else:
                        worker.close(late)
                fill()  # the next task runs while ``on_done`` writes this one's result
                on_done(task, outcome, seconds)
    finally:
        for worker in busy.values():
            worker.kill("interrupted")
        for worker in idle:
            worker.close(late)
        _reap(late, block=True)


def run_dask(
    tasks: Iterable[Task],
    scheduler: str | None,
    on_done: OnDone,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    client=None,
    jobs: int = 1,
) -> None:
    """Run tasks on a Dask distributed cluster: at the ``scheduler`` address, through a given
    ``client``, or (neither given) on a local Dask cluster of ``jobs`` worker processes with
    one thread each, started for these tasks and closed after them.

    Each task runs isolated in a child of its Dask worker, kept for the worker's next tasks
    as the local pool's workers are (:func:`run_dask_task`); a worker plugin pays the imports
    once in each Dask worker before its first child is forked
    (:class:`~toknet_bench.run.dask_plugin.Preload`). Results come back to this process, which
    writes them; a task's time runs from its start on the worker (the queue wait is not an
    overhead; across hosts it relies on their clocks agreeing). Workers need only this
    package installed.
    """
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ToknetError(
            "the dask executor needs dask[distributed]: pip install 'toknet-bench[dist]'"
        ) from None
    own, cluster = client is None, None
    if own and not scheduler:
        if jobs < 1:
            raise ToknetError(f"--jobs must be >= 1, got {jobs}")
        from dask.distributed import LocalCluster

        cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    elif own:
        try:
            client = Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ToknetError(f"cannot connect to Dask scheduler {scheduler}: {exc}") from None
    try:
        from .dask_plugin import Preload

        client.register_plugin(Preload(preload))
        futures = {}
        for task in tasks:
            fut = client.submit(run_dask_task, task, timeout_s, pure=False,
                                key=f"tb-{task.key}")
            futures[fut] = task
        for fut in as_completed(futures):
            task = futures[fut]
            submitted = time.time()
            try:
                outcome, submitted = fut.result()
            except Exception as exc:  # a worker lost while running the task, etc.
                outcome = failure_outcome(task, f"dask: {type(exc).__name__}: {exc}"), None
            on_done(task, outcome, max(time.time() - submitted, 0.0))
    finally:
        if own:
            client.close()
        if cluster is not None:
            cluster.close()


__all__ = [
    "DEFAULT_TIMEOUT_S",
    "RunTask",
    "SnapshotTask",
    "execute",
    "run_dask",
    "run_dask_task",
    "run_isolated",
    "run_local",
]
