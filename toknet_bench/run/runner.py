"""Run a suite: expand, execute (local pool or Dask), store incrementally, report.

Run / results / report are kept apart: this module only orchestrates. Every finished task is
written to the results folder before the next result is awaited, so an interruption loses at
most the tasks in flight; ``resume=True`` skips tasks whose result is already on disk.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ToknetError
from ..results.provenance import definition_changes, speed_figure, suite_definition
from ..results.store import ResultsStore
from ..suite.load import Suite
from ..suite.runs import RunConfig
from .execution import (
    DEFAULT_TIMEOUT_S,
    Outcome,
    RunTask,
    SnapshotTask,
    Task,
    run_dask,
    run_local,
)
from .stamp import SPEED_RETRIES, measure_speed, solver_version

EXECUTORS = ("local", "dask")


@dataclass
class RunSummary:
    """What a suite run did."""

    out: Path
    total: int = 0
    skipped: int = 0
    done: int = 0
    failed: int = 0
    wall_s: float = 0.0
    report: Path | None = None
    failures: list[str] = field(default_factory=list)
    #: per run, the executor overhead [s] (docs/design.md §7): from the task's start to its
    #: result written, minus the rollout's own ``wall_s`` (fork, set-up, TOPP-RA reference,
    #: trace serialization, transfer, writing)
    overheads_s: list[float] = field(default_factory=list)

    def add(self, task: Task, record: dict, seconds: float) -> None:
        """Count one finished task (``seconds``: from its start to its result written)."""
        self.done += 1
        wall = record.get("wall_s")
        if isinstance(task, RunTask) and isinstance(wall, float) and wall == wall:
            self.overheads_s.append(seconds - wall)
        if record.get("status") == "failed":
            self.failed += 1
            self.failures.append(f"{task.label}: {record.get('reason', '')}")

    @property
    def overhead_median_s(self) -> float:
        """Median executor overhead per run [s] (NaN when no run finished)."""
        vals = sorted(self.overheads_s)
        return vals[len(vals) // 2] if vals else float("nan")


class _Progress:
    """A tqdm bar on a terminal, plain log lines otherwise."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total, self.count, self.failed = total, 0, 0
        tty = sys.stderr.isatty() if enabled is None else enabled
        self.bar = None
        self.quiet = enabled is False
        if tty and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="task", dynamic_ncols=True, file=sys.stderr)

    def update(self, label: str, status: str, seconds: float) -> None:
        self.count += 1
        self.failed += status == "failed"
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed={self.failed} last={label}", refresh=False)
            self.bar.update(1)
        elif not self.quiet:
            print(
                f"[{self.count}/{self.total}] {label}: {status} ({seconds:.1f} s)",
                file=sys.stderr,
                flush=True,
            )

    def grow(self, n: int) -> None:
        """``n`` more tasks than announced (negative: fewer), e.g. tune's validation runs."""
        self.total += n
        if self.bar is not None:
            self.bar.total = self.total
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def select(
    suite: Suite, solvers: Sequence[str] | None = None
) -> tuple[tuple[RunConfig, ...], tuple[str, ...]]:
    """The runs and the snapshot solvers of ``suite`` that use ``solvers`` (all: None).

    Raises:
        ToknetError: a name that is no solver, or a selection without any task.
    """
    snap = suite.snapshots
    snap_solvers = snap.solvers if snap.enabled else ()
    if solvers is None:
        return suite.runs, snap_solvers
    from ..loop.controllers import controller_names

    known = controller_names()
    for s in solvers:
        if s not in known:
            raise ToknetError(f"unknown solver {s!r}; known solvers: {', '.join(known)}")
    wanted = set(solvers)
    runs = tuple(r for r in suite.runs if r.solver in wanted)
    snaps = tuple(s for s in snap_solvers if s in wanted)
    if not runs and not snaps:
        have = list(dict.fromkeys([*suite.solvers, *snap_solvers]))
        raise ToknetError(
            f"--solvers {','.join(solvers)} selects no task of suite {suite.name!r} "
            f"(its solvers: {', '.join(have)})"
        )
    return runs, snaps


def plan_tasks(
    suite: Suite,
    store: ResultsStore,
    resume: bool,
    solvers: Sequence[str] | None = None,
) -> tuple[list[Task], int]:
    """The tasks of ``suite`` (only those of ``solvers`` when given) still to do (all of them
    unless ``resume``) and how many were skipped.

    Snapshot tasks come first: a network's takes seconds, and the suite's last runs are its
    short ones, so with several workers none idles long at the end (docs/design.md §7)."""
    runs, snap_solvers = select(suite, solvers)
    tasks: list[Task] = []
    todo = [s for s in snap_solvers if not (resume and store.has_snapshots(suite.name, s)
                                            and not _new_snapshot_version(store, suite, s))]
    skipped = len(snap_solvers) - len(todo)
    if todo:
        from .snapshots import make_instances

        instances = tuple(make_instances(suite))
        tasks += [SnapshotTask(suite, s, instances) for s in todo]
    for cfg in runs:
        if resume and store.has_run(cfg.run_id) and not _new_version(store, cfg):
            skipped += 1
        else:
            tasks.append(RunTask(cfg))
    return tasks, skipped


def _new_version(store: ResultsStore, cfg: RunConfig) -> str:
    """``"recorded → installed"`` when run ``cfg``'s record names another ``solver_version``
    than the installed packages' ("" when it is the same, or the record names none: written
    before versions were recorded). ``--resume`` reruns such a run (docs/design.md §7)."""
    recorded = (store.run_record(cfg.run_id) or {}).get("solver_version")
    installed = solver_version(cfg.solver)
    return f"{recorded} → {installed}" if recorded and recorded != installed else ""


def _new_snapshot_version(store: ResultsStore, suite: Suite, solver: str) -> str:
    """:func:`_new_version` of ``solver``'s snapshot table of ``suite`` (its rows' first
    ``solver_version``; "" for a table without one)."""
    recorded = store.snapshot_solver_version(suite.name, solver)
    installed = solver_version(solver)
    return f"{recorded} → {installed}" if recorded and recorded != installed else ""


def _say_version_reruns(store: ResultsStore, tasks: Sequence[Task]) -> None:
    """Print how many tasks ``--resume`` reruns because their solver's version changed."""
    changes = [c for t in tasks if (c := _new_version(store, t.config) if isinstance(t, RunTask)
                                    else _new_snapshot_version(store, t.suite, t.solver))]
    for change, n in sorted({c: changes.count(c) for c in changes}.items()):
        print(f"rerunning {n} task(s): solver version {change}", file=sys.stderr)


def check_timeout(timeout_s: float) -> None:
    if not (timeout_s > 0):
        raise ToknetError(f"timeout must be > 0 s, got {timeout_s}")


def check_results_folder(out: str | Path) -> Path:
    """``out`` as a path, if it is or can become a results folder (one-line error if not)."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ToknetError(f"results folder {path} is an existing file, not a folder")
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ToknetError(f"cannot create the results folder {path}: {parent} is a file")
    return path


def _open_store(out: str | Path) -> ResultsStore:
    """The results folder ``out``, created if needed."""
    path = check_results_folder(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ToknetError(f"cannot create the results folder {path}: {exc.strerror}") from None
    return ResultsStore(path)


#: How many of the changes a stale-results message names.
_CHANGES_SHOWN = 3


def _stale_difference(store: ResultsStore, suite: Suite) -> str:
    """What differs between the version of ``suite`` whose results ``store`` holds (meta.json's
    ``definition``) and ``suite``: its first changes, or the digests when meta.json has no
    definition (a folder written before definitions were recorded)."""
    entry = store.meta()["suites"].get(suite.name, {})
    if "definition" not in entry:
        return (f"the folder records no definition of it; suite file digest "
                f"{entry.get('digest') or 'unknown'} → {suite.digest}")
    changes = definition_changes(entry["definition"], suite_definition(suite))
    if not changes:
        return "the same definition, other run ids: made by another version of toknet-bench"
    more = len(changes) - _CHANGES_SHOWN
    return "; ".join(changes[:_CHANGES_SHOWN]) + (f"; and {more} more" if more > 0 else "")


def _check_stale(store: ResultsStore, suite: Suite, overwrite: bool, quiet: bool) -> None:
    """Results of another version of ``suite`` (same name and profile) in ``store``: run
    records not among its runs, snapshot tables of solvers it no longer has. Without
    ``overwrite`` they stop the run (nothing deleted); with it they are removed, and said so.

    Raises:
        ToknetError: stale results and not ``overwrite`` (one line: the folder, how many, and
            what changed).
    """
    keep = {r.run_id for r in suite.runs}
    n = len(store.stale_runs(suite.name, suite.profile.name, keep))
    snapshots = bool(suite.snapshots.rollout_instances or suite.snapshots.random_instances)
    if snapshots:
        n += len(store.stale_snapshots(suite.name, set(suite.snapshots.solvers)))
    if not n:
        return
    what = (f"{n} results of another version of suite {suite.name!r} "
            f"({_stale_difference(store, suite)})")
    if not overwrite:
        raise ToknetError(
            f"results folder {store.root} holds {what}; nothing was deleted: give --overwrite "
            "to replace them, another --out, or compare the two versions' folders with "
            "`toknet-bench compare`")
    store.prune_suite(suite.name, suite.profile.name, keep)
    if snapshots:
        store.prune_snapshots(suite.name, set(suite.snapshots.solvers))
    if not quiet:
        print(f"removed {what}", file=sys.stderr)


def _measure(at: str, run: int) -> dict:
    """:func:`~.stamp.measure_speed` now, labelled ``at`` (``start``, ``end``) of the
    folder's ``run``-th run."""
    return {**measure_speed(), "at": at, "run": run}


def _end_measurements(speeds: list[dict], run: int) -> list[dict]:
    """``speeds`` and the measurements at the end of run ``run``: one, and up to
    ``SPEED_RETRIES`` more while the run's own measurements do not confirm each other."""
    ours = [m for m in speeds if m.get("run") == run]
    out = [*speeds, _measure("end", run)]
    for _ in range(SPEED_RETRIES):
        if speed_figure([*ours, *out[len(speeds):]])["stable"]:
            break
        out.append(_measure("end", run))
    return out


def _kept_measurements(store: ResultsStore, tasks: Sequence[Task]) -> list[dict]:
    """The machine speed measurements of ``store``'s meta.json under which the results that a
    run of ``tasks`` keeps were timed: none when the tasks rewrite every run record and
    snapshot table the folder holds; a figure without ``measurements`` (written before they
    were kept) as one measurement."""
    rewritten = {f"{t.config.run_id}.json" for t in tasks if isinstance(t, RunTask)}
    rewritten |= {store.snapshot_path(t.suite.name, t.solver).name
                  for t in tasks if isinstance(t, SnapshotTask)}
    held = {p.name for d in (store.run_dir, store.snap_dir) if d.is_dir() for p in d.iterdir()}
    old = store.meta().get("machine_speed")
    if held <= rewritten or not isinstance(old, dict) or "speed_s" not in old:
        return []
    return list(old.get("measurements") or [{**old, "at": "earlier"}])


def _save(store: ResultsStore, task: Task, outcome: Outcome) -> None:
    """Write one task's outcome (a failed snapshot task gets failed rows)."""
    record, payload = outcome
    if isinstance(task, RunTask):
        store.save_run(record, payload)
    elif payload is not None:
        store.save_snapshots(task.suite.name, task.solver, payload)
    else:
        from .snapshots import failed_snapshot_table

        table = failed_snapshot_table(task, record.get("reason", "failed"))
        store.save_snapshots(task.suite.name, task.solver, table)


def run_suite(
    suite: Suite,
    out: str | Path,
    *,
    jobs: int = 1,
    executor: str = "local",
    scheduler: str | None = None,
    resume: bool = False,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    progress: bool | None = None,
    report: bool = True,
    client=None,
    on_result: Callable[[Task, Outcome], None] | None = None,
    solvers: Sequence[str] | None = None,
    overwrite: bool = False,
) -> RunSummary:
    """Run every task of ``suite`` into the results folder ``out`` and build the report.

    Args:
        jobs: worker processes (``executor="local"``; ``dask`` without ``scheduler`` or
            ``client``: those of the local Dask cluster it starts).
        executor: ``local`` or ``dask`` (a ``scheduler`` address, a ``client``, or neither:
            a local Dask cluster).
        resume: skip tasks whose results are already in ``out``.
        timeout_s: per-task wall-time limit [s]; a task past it is killed and recorded failed.
        progress: progress bar (None: on a terminal only; False: silent).
        report: build the HTML report at the end.
        solvers: run only the tasks of these solvers (the CLI's ``--solvers``); the suite's
            other results already in ``out`` are kept.
        overwrite: remove results of another version of the suite in ``out`` (records of
            the same suite name and profile that are not among its runs, its snapshot tables
            of solvers it no longer has); without it such results stop the run before
            anything is deleted or run (:class:`ToknetError`).
    """
    if executor not in EXECUTORS:
        raise ToknetError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")
    check_timeout(timeout_s)
    select(suite, solvers)  # bad --solvers fail before anything is written
    store = _open_store(out)
    _check_stale(store, suite, overwrite, quiet=progress is False)
    t0 = time.monotonic()
    tasks, skipped = plan_tasks(suite, store, resume, solvers)
    entry = {suite.name: {**suite.describe(), "definition": suite_definition(suite)}}
    # the machine speed figure of the runs about to be timed, and of those kept (meta.json)
    speeds = _kept_measurements(store, tasks) if tasks else []
    run = 1 + max([m["run"] for m in speeds if isinstance(m.get("run"), int)], default=0)
    speeds += [_measure("start", run)] if tasks else []
    store.write_meta(entry, speed_figure(speeds) if speeds else None)
    if resume and progress is not False:
        _say_version_reruns(store, tasks)
    summary = RunSummary(store.root, total=len(tasks) + skipped, skipped=skipped)
    bar = _Progress(len(tasks), progress)

    def done(task: Task, outcome: Outcome, seconds: float) -> None:
        t_save = time.monotonic()
        _save(store, task, outcome)
        summary.add(task, outcome[0], seconds + time.monotonic() - t_save)
        bar.update(task.label, outcome[0].get("status", ""), seconds)
        if on_result is not None:
            on_result(task, outcome)

    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum, frame):  # SIGTERM behaves like Ctrl-C: stop, keep what is written
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    try:
        if executor == "local":  # a run's trace is written while its worker ends the run
            run_local(tasks, jobs, done, timeout_s,
                      stage=lambda task, trace: store.stage_trace(task.key, trace))
        else:
            run_dask(tasks, scheduler, done, timeout_s, client=client, jobs=jobs)
        if tasks:  # the figure at the end too: its spread says whether it held
            store.write_meta(entry, speed_figure(_end_measurements(speeds, run)))
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()
        store.record_versions(store.rebuild_tables()[0])
        summary.wall_s = time.monotonic() - t0
    if report:
        from ..report import build_report

        # pages in --jobs forked processes, forked as the local pool's workers are (a Dask
        # client runs threads: one process there)
        summary.report = build_report(store.root, jobs=jobs if executor == "local" else 1)
    return summary
