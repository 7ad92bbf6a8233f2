"""The ``toknet-bench`` command line: run, tune, report, list, export, claims, compare, perf, schema
(docs/design.md §7).

Bad input exits non-zero with one line naming what is wrong (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from .errors import ToknetError

DEFAULT_SUITE = "paper"
DEFAULT_TRIALS = 30  # toknet_bench.tune.DEFAULT_TRIALS (not imported: keeps --help fast)


def _out_dir(args: argparse.Namespace, suite_name: str) -> Path:
    return Path(args.out) if args.out else Path("reports") / suite_name


def _cmd_run(args: argparse.Namespace) -> int:
    from .runner import check_results_folder, check_timeout, run_suite, select
    from .suite import load_suite

    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()] if args.solvers else None
    if args.solvers is not None and not solvers:
        raise ToknetError("--solvers needs at least one solver name")
    suite = load_suite(args.suite or DEFAULT_SUITE, profile=args.profile)
    out = _out_dir(args, suite.name)
    if args.jobs < 1:
        raise ToknetError(f"--jobs must be >= 1, got {args.jobs}")
    if args.executor == "dask" and not args.scheduler:
        raise ToknetError("--executor dask needs --scheduler ADDRESS (e.g. tcp://host:8786)")
    check_timeout(args.timeout)
    check_results_folder(out)
    runs, snap_solvers = select(suite, solvers)
    print(
        f"toknet-bench: suite {suite.name!r}: {len(runs)} runs, {len(snap_solvers)} snapshot"
        f" tasks -> {out}",
        file=sys.stderr,
    )
    # with --solvers, the suite's other runs (and snapshot tables) already in --out are kept
    summary = run_suite(
        suite,
        out,
        solvers=solvers,
        jobs=args.jobs,
        executor=args.executor,
        scheduler=args.scheduler,
        resume=args.resume,
        overwrite=args.overwrite,
        timeout_s=args.timeout,
        progress=None if not args.quiet else False,
    )
    overhead = summary.overhead_median_s
    print(
        f"done: {summary.done} tasks run, {summary.skipped} skipped (resume), "
        f"{summary.failed} failed, in {summary.wall_s:.1f} s"
        + (f" (executor overhead per run: median {overhead * 1e3:.0f} ms)"
           if math.isfinite(overhead) else "")
    )
    for line in summary.failures[:20]:
        print(f"  failed: {line}")
    print(f"results: {summary.out / 'runs.csv'}, {summary.out / 'snapshots.csv'}")
    if summary.report:
        print(f"report:  {summary.report}")
    return 0


def _cmd_tune(args: argparse.Namespace) -> int:
    from .suite import load_suite
    from .tune import check_trials, paths_for, summary_text, tune

    check_trials(args.trials)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()] if args.solvers else None
    if args.solvers is not None and not solvers:
        raise ToknetError("--solvers needs at least one solver name")
    if args.jobs < 1:
        raise ToknetError(f"--jobs must be >= 1, got {args.jobs}")
    suite = load_suite(args.suite)
    out = Path(args.out) if args.out else Path("reports") / f"{suite.name}-tuned.toml"
    paths_for(out)
    result = tune(suite, solvers, args.trials, out, resume=args.resume, seed=args.seed,
                  progress=None if not args.quiet else False, jobs=args.jobs,
                  results=args.results)
    print(summary_text(result))
    files = paths_for(out)
    print(f"tuned profile: {out} (use: toknet-bench run {args.suite} --profile {out})")
    print(f"side by side:  {files['json']}, {files['csv']}; studies: {files['db']}")
    print(f"took {result.wall_s:.0f} s")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import build_report
    from .results import ResultsStore

    if args.jobs < 1:
        raise ToknetError(f"--jobs must be >= 1, got {args.jobs}")
    store = ResultsStore.open_existing(args.dir)
    if store.run_dir.is_dir():
        store.rebuild_tables()
    print(f"report: {build_report(store.root, jobs=args.jobs)}")
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    what = args.what
    if what == "robots":
        from .robots import load_robot, robot_names

        print(f"{'robot':<10} {'joints':>6}  {'frame':<16} velocity limits [rad/s]")
        for name in robot_names():
            r = load_robot(name)
            lim = ", ".join(f"{v:g}" for v in r.velocity_limit)
            print(f"{name:<10} {r.nq:>6}  {r.frame:<16} ±[{lim}]")
    elif what == "solvers":
        from .controllers import controller_availability

        print(f"{'solver':<20} {'family':<8} available")
        for name, (ok, why, family) in controller_availability().items():
            print(f"{name:<20} {family:<8} {'yes' if ok else 'no: ' + why}")
    elif what == "paths":
        from .paths import PATH_KINDS

        for kind in PATH_KINDS:
            print(kind)
    elif what == "suites":
        from .suite import load_suite, suite_names

        for name in suite_names():
            s = load_suite(name)
            print(f"{name:<16} {len(s.runs):>4} runs  {s.description}")
    elif what == "profiles":
        from .profiles import load_profile, profile_names

        for name in profile_names():
            p = load_profile(name)
            print(f"{name:<16} tolerance {p.tolerance:g}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .snapshots import export_instances, make_instances
    from .suite import load_suite

    suite = load_suite(args.suite)
    path = export_instances(make_instances(suite), args.format, Path(args.out))
    print(f"exported to {path}")
    return 0


def _cmd_claims(args: argparse.Namespace) -> int:
    from .claims import claims_markdown, results_page, update_block

    md = claims_markdown(args.dir, args.suite)
    print(md)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(results_page(args.dir, args.suite))
        print(f"wrote {args.markdown}", file=sys.stderr)
    if args.update:
        update_block(args.update, md)
        print(f"updated the claims block of {args.update}", file=sys.stderr)
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from .suite_schema import json_schema

    text = json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
    if args.out:
        Path(args.out).write_text(text)
        print(f"wrote the JSON Schema of suite files to {args.out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from .compare import compare, render_text, write_outputs

    cmp = compare(args.a, args.b)
    print(render_text(cmp))
    csv_path, html_path = write_outputs(cmp, args.out)
    print(f"\nwrote {csv_path} and {html_path}", file=sys.stderr)
    return cmp.exit_code(fail_on_timing=args.fail_on_timing)


def _cmd_perf(args: argparse.Namespace) -> int:
    from .perf import collect_perf

    figures = collect_perf(quick=args.quick)
    if not args.json:
        for key, value in figures.items():
            print(f"{key:<40} {value:.6g}" if isinstance(value, float) else f"{key:<40} {value}")
    else:
        for key, value in figures.items():
            print(f"# {key} = {value}", file=sys.stderr)
        print(json.dumps(figures, sort_keys=True))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="toknet-bench",
        description="Benchmark solvers for time-optimal kinematic control of manipulators: "
        "QP solvers and the recurrent networks of Kuang, Li & Li (2025) on formulation (5).",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run a suite (default: the bundled 'paper' suite)")
    p.add_argument("suite", nargs="?", help="bundled suite name or a TOML file (default: paper)")
    p.add_argument("--out", help="results folder (default: reports/<suite>)")
    p.add_argument(
        "--solvers",
        help="comma-separated solver names: run only these solvers' tasks of the suite",
    )
    p.add_argument("--profile", help="solver settings profile (default, high-accuracy, ...)")
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="tasks at a time on this machine (default: the CPU count, "
        f"{os.cpu_count()} here; use 1 for the least timing interference)",
    )
    p.add_argument("--executor", choices=["local", "dask"], default="local")
    p.add_argument("--scheduler", help="Dask scheduler address for --executor dask")
    p.add_argument("--resume", action="store_true", help="skip runs already in --out")
    p.add_argument("--overwrite", action="store_true",
                   help="delete results of another version of the suite in --out")
    p.add_argument(
        "--timeout", type=float, default=900.0, help="per-run wall-time limit [s] (default 900)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("tune", help="tune solver settings on a suite's snapshot instances")
    p.add_argument("suite", help="bundled suite name or a TOML file")
    p.add_argument("--solvers", help="comma-separated QP solvers (default: the suite's)")
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                   help=f"trials per solver, the current settings included "
                   f"(default {DEFAULT_TRIALS})")
    p.add_argument("--out", help="tuned profile FILE.toml (default: reports/<suite>-tuned.toml)")
    p.add_argument("--resume", action="store_true",
                   help="continue the studies in FILE.optuna.db (without: start again)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--results", metavar="DIR", help="copy tuning.json into this results folder")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="closed-loop validation runs at a time (default: the CPU count)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser("report", help="(re)build the HTML report of a results folder")
    p.add_argument("dir", help="results folder")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="processes writing the run pages (default: one per CPU)")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("list", help="list what is available")
    p.add_argument(
        "what",
        nargs="?",
        default="solvers",
        choices=["solvers", "robots", "paths", "suites", "profiles"],
    )
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("export", help="export a suite's snapshot instances")
    p.add_argument("suite", help="bundled suite name or a TOML file")
    p.add_argument("--format", choices=["qpbenchmark", "npz"], required=True)
    p.add_argument("--out", required=True, help="output file (.parquet) or folder (npz)")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("claims", help="the paper's claims beside the measured figures")
    p.add_argument("dir", help="results folder of a paper-suite run")
    p.add_argument("--suite", default="paper", help="suite name in the folder (default paper)")
    p.add_argument("--update", metavar="FILE", help="rewrite the claims block of FILE")
    p.add_argument("--markdown", metavar="FILE",
                   help="write the claims page (provenance + table) to FILE, e.g. "
                        "docs/paper-results.md")
    p.set_defaults(func=_cmd_claims)

    p = sub.add_parser("compare", help="what changed between two results folders of a suite "
                       "(exit 1 when a result changed)")
    p.add_argument("a", help="results folder A (the reference)")
    p.add_argument("b", help="results folder B")
    p.add_argument("--out", default=str(Path("reports") / "compare"),
                   help="folder of compare.csv and compare.html (default: reports/compare)")
    p.add_argument("--fail-on-timing", action="store_true",
                   help="exit 1 also when a timing is outside its scatter band")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("perf", help="this library's own speed figures on this machine")
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (noisier)")
    p.set_defaults(func=_cmd_perf)

    p = sub.add_parser("schema", help="the JSON Schema of suite files (for editors)")
    p.add_argument("-o", "--out", metavar="FILE", help="write it to FILE (default: stdout)")
    p.set_defaults(func=_cmd_schema)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ToknetError as exc:
        if args.debug:
            raise
        print(f"toknet-bench: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "toknet-bench: interrupted; results written so far are kept (use --resume)",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    sys.exit(main())
