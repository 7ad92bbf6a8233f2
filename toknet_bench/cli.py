"""The ``toknet-bench`` command line: run, tune, report, list, export, claims, compare, perf,
schema, reference (docs/design.md §7; every command and flag: docs/reference.md).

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
from typing import NoReturn

from .errors import ToknetError
from .run.tune import DEFAULT_TRIALS

DEFAULT_SUITE = "paper"
#: What a SUITE argument is (``--help`` and README): the one rule of ``suite.load_suite``.
SUITE_HELP = ("a bundled suite (toknet-bench list suites) or a TOML file: an argument with a "
              "suffix or a path separator, or naming an existing file, is a file; any other "
              "is a bundled name (a folder of that name does not shadow it)")


# -- the arguments several commands share: each declared and checked once (as asv's
# commands/common_args.py); a new flag of one command is one add_argument line ---------------


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's one-line errors (exit 2), usage errors included."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"toknet-bench: error: {message} (see {self.prog} --help)\n")


def positive_int(text: str) -> int:
    """An integer >= 1 (``--jobs``, ``--trials``)."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def solver_list(text: str) -> list[str]:
    """A comma-separated list of solver names, at least one (``--solvers``)."""
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError("needs at least one solver name")
    return names


def add_suite(p: argparse.ArgumentParser, default: str | None = None) -> None:
    """The SUITE positional (optional when it has a default)."""
    if default is None:
        p.add_argument("suite", help=SUITE_HELP)
    else:
        p.add_argument("suite", nargs="?", default=default,
                       help=f"{SUITE_HELP} (default: {default})")


def add_solvers(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--solvers a,b``: a list, never empty (None: the suite's own)."""
    p.add_argument("--solvers", type=solver_list, metavar="A,B", help=help_text)


def add_jobs(p: argparse.ArgumentParser, what: str, note: str = "") -> None:
    """``--jobs N``: ``what`` at a time, default the CPU count (``default_text``: the default
    in words, for the reference, which must not depend on the machine)."""
    action = p.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1,
                            metavar="N", help=f"{what} at a time (default: the CPU count"
                                              + (f"; {note})" if note else ")"))
    action.default_text = "the CPU count"


def add_resume(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("--resume", action="store_true", help=help_text)


def add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true",
                   help="no progress output (default: a progress bar on a terminal, "
                        "one line per task elsewhere)")


def add_debug(p: argparse.ArgumentParser, top: bool = False) -> None:
    """``--debug``, accepted before and after the command (the command's copy does not
    overwrite the top one's value when absent)."""
    p.add_argument("--debug", action="store_true", default=False if top else argparse.SUPPRESS,
                   help="show tracebacks on errors")


def _progress(args: argparse.Namespace) -> bool | None:
    """``--quiet``: silent; else a progress bar on a terminal, per-task lines elsewhere."""
    return False if args.quiet else None


def _out_dir(args: argparse.Namespace, suite_name: str) -> Path:
    return Path(args.out) if args.out else Path("reports") / suite_name


def _cmd_run(args: argparse.Namespace) -> int:
    from .run.runner import check_results_folder, check_timeout, run_suite, select
    from .suite.load import load_suite

    suite = load_suite(args.suite, profile=args.profile)
    out = _out_dir(args, suite.name)
    check_timeout(args.timeout)
    check_results_folder(out)
    runs, snap_solvers = select(suite, args.solvers)
    print(
        f"toknet-bench: suite {suite.name!r}: {len(runs)} runs, {len(snap_solvers)} snapshot"
        f" tasks -> {out}",
        file=sys.stderr,
    )
    # with --solvers, the suite's other runs (and snapshot tables) already in --out are kept
    summary = run_suite(
        suite,
        out,
        solvers=args.solvers,
        jobs=args.jobs,
        executor=args.executor,
        scheduler=args.scheduler,
        resume=args.resume,
        overwrite=args.overwrite,
        timeout_s=args.timeout,
        progress=_progress(args),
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
    from .run.tune import paths_for, summary_text, tune
    from .suite.load import load_suite

    suite = load_suite(args.suite)
    out = Path(args.out) if args.out else Path("reports") / f"{suite.name}-tuned.toml"
    paths_for(out)
    result = tune(suite, args.solvers, args.trials, out, resume=args.resume, seed=args.seed,
                  progress=_progress(args), jobs=args.jobs,
                  results=args.results)
    print(summary_text(result))
    files = paths_for(out)
    print(f"tuned profile: {out} (use: toknet-bench run {args.suite} --profile {out})")
    print(f"side by side:  {files['json']}, {files['csv']}; studies: {files['db']}")
    print(f"took {result.wall_s:.0f} s")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .report import build_report
    from .results.store import ResultsStore

    store = ResultsStore.open_existing(args.dir)
    if store.run_dir.is_dir():
        store.rebuild_tables()
    print(f"report: {build_report(store.root, jobs=args.jobs)}")
    return 0


def _list_robots() -> None:
    from .problem.chains import CHAIN_MAX, CHAIN_MIN, CHAIN_SPEED_BUDGET
    from .problem.robots import load_robot, robot_names

    print(f"{'robot':<12} {'joints':>7}  {'frame':<16} velocity limits [rad/s; base m/s]")
    for name in robot_names():
        r = load_robot(name)
        lim = ", ".join(f"{v:g}" for v in r.velocity_limit)
        print(f"{name:<12} {r.nq:>7}  {r.frame:<16} ±[{lim}]")
    print(f"{'chain-N':<12} {f'{CHAIN_MIN}-{CHAIN_MAX}':>7}  {'ee_tool':<16} "
          f"±{CHAIN_SPEED_BUDGET:g}/N each (generated: N joints, 1 m reach)")


def _list_solvers() -> None:
    from .loop.controllers import controller_availability

    print(f"{'solver':<20} {'family':<8} available")
    for name, (ok, why, family) in controller_availability().items():
        print(f"{name:<20} {family:<8} {'yes' if ok else 'no: ' + why}")


def _list_paths() -> None:
    from .problem.paths import PATH_KINDS

    for kind in PATH_KINDS:
        print(kind)


def _list_suites() -> None:
    from .suite.load import load_suite, suite_names

    for name in suite_names():
        s = load_suite(name)
        print(f"{name:<16} {len(s.runs):>4} runs  {s.description}")


def _list_profiles() -> None:
    from .solvers.profiles import load_profile, profile_names

    for name in profile_names():
        p = load_profile(name)
        print(f"{name:<16} tolerance {p.tolerance:g}")


#: ``toknet-bench list KIND``: what each kind prints (all of them, in this order, without KIND).
LISTS = {"solvers": _list_solvers, "robots": _list_robots, "paths": _list_paths,
         "suites": _list_suites, "profiles": _list_profiles}


def _cmd_list(args: argparse.Namespace) -> int:
    if args.what is not None:
        LISTS[args.what]()
        return 0
    for i, (kind, lister) in enumerate(LISTS.items()):
        print(("\n" if i else "") + f"{kind}:")
        lister()
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from .run.snapshots import export_instances, make_instances
    from .suite.load import load_suite

    suite = load_suite(args.suite)
    path = export_instances(make_instances(suite), args.format, Path(args.out))
    print(f"exported to {path}")
    return 0


def _cmd_claims(args: argparse.Namespace) -> int:
    from .report.claims import claims_markdown, results_page, update_block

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


def _write_text(text: str, out: str | None, what: str) -> int:
    """Write ``text`` to the file ``out`` (saying so on stderr) or to stdout; exit code 0."""
    if out:
        Path(out).write_text(text)
        print(f"wrote {what} to {out}", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _cmd_schema(args: argparse.Namespace) -> int:
    from .suite.schema import json_schema

    text = json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"
    return _write_text(text, args.out, "the JSON Schema of suite files")


def _cmd_compare(args: argparse.Namespace) -> int:
    from .report.compare import compare, render_text, write_outputs

    cmp = compare(args.a, args.b)
    print(render_text(cmp))
    csv_path, html_path = write_outputs(cmp, args.out)
    print(f"\nwrote {csv_path} and {html_path}", file=sys.stderr)
    return cmp.exit_code(fail_on_timing=args.fail_on_timing)


def _cmd_perf(args: argparse.Namespace) -> int:
    from .run.perf import collect_perf

    figures = collect_perf(quick=args.quick)
    if not args.json:
        for key, value in figures.items():
            print(f"{key:<40} {value:.6g}" if isinstance(value, float) else f"{key:<40} {value}")
    else:
        for key, value in figures.items():
            print(f"# {key} = {value}", file=sys.stderr)
        print(json.dumps(figures, sort_keys=True))
    return 0


# -- toknet-bench reference: docs/reference.md, generated from the code ------------------------
# It lives here because the CLI is the one layer that may read all three sources (the columns,
# the suite schema and this parser) and the package's top holds no room for another module.

#: The command that regenerates docs/reference.md (tests/test_reference_doc.py names it).
REFERENCE_COMMAND = "python -m toknet_bench reference -o docs/reference.md"


def _cell(text: object) -> str:
    """``text`` as one Markdown table cell: pipes escaped, RST ````code```` as `code`."""
    return " ".join(str(text).replace("``", "`").replace("|", "\\|").split())


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]


def _columns_reference() -> list[str]:
    """The result columns (toknet_bench/columns.py), one table per file, in file order."""
    from .columns import BREAKDOWN_COLUMNS, BY_NAME, PROFILE_COLUMNS, RUN_COLUMNS, SNAPSHOT_COLUMNS

    def kind(name: str) -> str:
        c = BY_NAME[name]
        return next((k for k in ("key", "config", "provenance", "timing") if getattr(c, k)),
                    "result")

    lines = ["## Result columns", "",
             "From `toknet_bench/columns.py` (one table, from which every column list and "
             "each folder's `columns.csv` derive). Unit: empty for names, counts and flags, "
             "`-` for a dimensionless ratio. Kind: `key` identifies the row, `config` is a "
             "swept value of the run's configuration, `provenance` names what produced it, "
             "`timing` is a measured time (it differs between otherwise identical runs); "
             "`toknet-bench compare` judges the `result` columns exactly (ProxQP's to a "
             "tolerance), timings as ratios, and lists provenance.", ""]
    for title, names in (("runs.csv", RUN_COLUMNS), ("snapshots.csv", SNAPSHOT_COLUMNS)):
        rows = [(f"`{n}`", BY_NAME[n].unit, BY_NAME[n].dtype, kind(n), BY_NAME[n].meaning)
                for n in names]
        lines += [f"### {title}", "", f"{len(rows)} columns, in file order.", "",
                  *_table(("column", "unit", "type", "kind", "meaning"), rows), ""]
    for title, note, cols in (
            ("breakdown.csv", "Written beside runs.csv for a suite with sweeps.",
             BREAKDOWN_COLUMNS),
            ("performance_profiles.csv", "The Dolan–Moré performance profiles of the snapshot "
             "instances and the closed-loop cases (docs/design.md §6).", PROFILE_COLUMNS)):
        rows = [(f"`{n}`", u, m) for n, u, m in cols]
        lines += [f"### {title}", "", note, "", *_table(("column", "unit", "meaning"), rows), ""]
    return lines


#: JSON Schema types in words, one and many.
_TYPE_WORDS = {"number": "numbers", "integer": "integers", "string": "strings",
               "boolean": "booleans", "array": "lists"}


def _schema_type(node: dict, titles: dict[str, str], many: bool = False) -> str:
    """A JSON Schema node's type in words (`number > 0`, `list of 3 numbers`); ``titles``
    names each table ($defs entry), ``many``: the items of a list."""
    if "$ref" in node:
        return f"{titles[node['$ref'].rsplit('/', 1)[-1]]} table" + ("s" if many else "")
    if "oneOf" in node or "anyOf" in node:
        alts = [_schema_type(n, titles, many) for n in node.get("oneOf") or node["anyOf"]]
        return ("(" if many else "") + " or ".join(alts) + (")" if many else "")
    if "enum" in node:
        return " | ".join(json.dumps(v) for v in node["enum"])
    if "const" in node:
        return json.dumps(node["const"])
    kind = node.get("type", "any")
    if kind == "array":
        lo, hi = node.get("minItems"), node.get("maxItems")
        count = f"{lo} " if lo is not None and lo == hi else ""
        items = _schema_type(node.get("items", {}), titles, many=True)
        text = ("non-empty " if lo == 1 and hi is None else "") + f"list of {count}{items}"
        return ("lists" + text[4:] if text.startswith("list") else text) if many else text
    if many:
        kind = _TYPE_WORDS.get(kind, kind)
    if node.get("minLength") == 1:
        kind = f"non-empty {kind}"
    bounds = (("exclusiveMinimum", ">"), ("minimum", "≥"), ("exclusiveMaximum", "<"),
              ("maximum", "≤"))
    kind += "".join(f" {op} {node[k]:g}" for k, op in bounds if k in node)
    return kind + (f" matching `{node['pattern']}`" if "pattern" in node else "")


def _toml(value: object) -> str:
    """A default as TOML writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"
    return json.dumps(value, ensure_ascii=False)


def _key_rows(table: dict, prefix: str, titles: dict[str, str]) -> list[tuple[str, ...]]:
    required = set(table.get("required", ()))
    return [(f"`{prefix}{key}`", _schema_type(node, titles),
             "required" if key in required else _toml(node["default"]) if "default" in node
             else "", node.get("description", "")) for key, node in table["properties"].items()]


def _list_refs(node: dict) -> list[dict]:
    """The table refs a list key's items take: one kind (a DH robot's ``links``) or one of
    several (a noise sum's ``terms``), the list optional or not (anyOf with null)."""
    refs = []
    for alt in node.get("anyOf", [node]):
        items = alt.get("items", {})
        refs += [items] if "$ref" in items else [n for n in items.get("oneOf", ()) if "$ref" in n]
    return refs


def _nested_tables(defs: dict, tables: list[tuple[str, str, str]]) -> list[tuple[str, str, str]]:
    """The tables a list key of ``tables`` holds (a noise sum's ``terms``, a DH robot's
    ``links``), not listed yet: (title, key prefix, $defs name)."""
    seen, out = {name for _, _, name in tables}, []
    for _, prefix, parent in [*tables]:
        for key, node in defs[parent].get("properties", {}).items():
            for ref in _list_refs(node):
                name = ref["$ref"].rsplit("/", 1)[-1]
                if name not in seen:
                    seen.add(name)
                    out.append((f"{prefix}{key} entry: {defs[name]['title']}",
                                f"{prefix}{key}[].", name))
    return out


def _suite_reference() -> list[str]:
    """Every key of a suite file, from its JSON Schema (``toknet-bench schema``)."""
    from .suite.schema import json_schema

    schema = json_schema()
    defs = schema["$defs"]
    tables = []  # (title, key prefix, $defs name), in the order of the top level's keys
    for key, node in schema["properties"].items():
        items = node.get("items", {})
        for ref in [node] if "$ref" in node else [items] if "$ref" in items else [
                n for n in items.get("oneOf", ()) if "$ref" in n]:
            name = ref["$ref"].rsplit("/", 1)[-1]
            title = (f"[{key}]" if ref is node else f"[[{key}]]" if ref is items
                     else f"{key} entry: {defs[name]['title']}")
            tables.append((title, f"{key}." if ref is node else f"{key}[].", name))
    tables += _nested_tables(defs, tables)
    titles = {name: f"`{title}`" if title.startswith("[") else defs[name]["title"]
              for title, _, name in tables}
    lines = ["## Suite files", "",
             "From the JSON Schema of suite files (`toknet-bench schema`, from the pydantic "
             "models of `toknet_bench/suite/schema.py`): each key with its type, its default "
             "(empty: not set, the description says what that means) and its description "
             "with its unit in brackets. What needs more than the file (a URDF's bytes, the "
             "names, reachability) is checked when the suite loads (docs/design.md §7).", "",
             "### Top level", "", *_table(("key", "type", "default", "description"),
                                          _key_rows(schema, "", titles)), ""]
    for title, prefix, name in tables:
        lines += [f"### {title}", "", _cell(defs[name].get("description", "")), "",
                  *_table(("key", "type", "default", "description"),
                          _key_rows(defs[name], prefix, titles)), ""]
    return lines


def _usage(p: argparse.ArgumentParser, actions: Sequence[argparse.Action]) -> str:
    """``prog [--flag VALUE] positional …`` (argparse's own usage wraps at the terminal's
    width)."""
    parts = [p.prog]
    for a in actions:
        if not a.option_strings:
            parts.append(f"[{a.dest}]" if a.nargs == "?" else a.dest)
            continue
        flag = a.option_strings[-1]
        text = flag if a.nargs == 0 else f"{flag} {_metavar(a)}"
        parts.append(text if a.required else f"[{text}]")
    return " ".join(parts)


def _metavar(a: argparse.Action) -> str:
    if a.nargs == 0:
        return ""
    if a.choices is not None and a.metavar is None:
        return "{" + ",".join(map(str, a.choices)) + "}"
    return a.metavar or a.dest.upper()


def _arg_rows(actions: Sequence[argparse.Action]) -> list[tuple[str, ...]]:
    rows = []
    for a in actions:
        if getattr(a, "default_text", None):
            default = a.default_text
        elif a.default is None or a.default is False or a.default == argparse.SUPPRESS \
                or a.required:
            default = ""
        else:
            default = _toml(a.default) if not isinstance(a.default, str) else a.default
        name = ", ".join(f"`{o}`" for o in a.option_strings) or f"`{a.dest}`"
        text = (a.help or "") % {**vars(a), "default": default}
        rows.append((name, _metavar(a) if a.option_strings else "", default, text))
    return rows


def _cli_reference(parser: argparse.ArgumentParser) -> list[str]:
    """Every command and flag, from the argparse parser (``toknet-bench COMMAND --help``)."""
    def shown(p: argparse.ArgumentParser) -> list[argparse.Action]:
        # argparse keeps a parser's arguments in _actions (no public accessor); a command's
        # copy of a top-level flag (--debug) is the top one's row
        return [a for a in p._actions if not isinstance(
            a, (argparse._HelpAction, argparse._SubParsersAction))
            and (p is parser or not set(a.option_strings) & top)]

    top = {o for a in parser._actions for o in a.option_strings}
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = ["## Command line", "",
             f"`{parser.prog}` or `python -m toknet_bench`: {parser.description} Every "
             "command takes `-h`/`--help`. Exit codes: 0 when the command finished, whatever "
             "the solvers did; 1 from `compare` when a result changed; 2 on bad input, with "
             "one line naming the problem; 130 on Ctrl-C (docs/design.md §7).", "",
             f"Before or after the command: `{_usage(parser, shown(parser))} COMMAND …`.",
             "",
             *_table(("argument", "value", "default", "meaning"), _arg_rows(shown(parser))),
             ""]
    for name, p in sub.choices.items():
        lines += [f"### {name}", "", _cell(p.description) + ".", "", "```text",
                  _usage(p, shown(p)), "```", "",
                  *_table(("argument", "value", "default", "meaning"), _arg_rows(shown(p))),
                  ""]
    return lines


def reference_markdown() -> str:
    """docs/reference.md: the result columns, the suite keys and the CLI, generated from the
    code (the same text on every machine)."""
    head = ["# toknet-bench: reference", "",
            f"<!-- generated by `{REFERENCE_COMMAND}`: do not edit by hand -->", "",
            "Every result column, every key of a suite file and every command and flag, "
            "generated from the code that defines them (`toknet_bench/columns.py`, the suite "
            "files' JSON Schema, the argparse parser of `toknet_bench/cli.py`); "
            "`tests/test_reference_doc.py` fails when this page is stale. What the figures "
            "mean in depth, and why: [design.md](design.md).", "",
            "- [Result columns](#result-columns): [runs.csv](#runscsv), "
            "[snapshots.csv](#snapshotscsv), [breakdown.csv](#breakdowncsv)",
            "- [Suite files](#suite-files)", "- [Command line](#command-line)", ""]
    body = [*_columns_reference(), *_suite_reference(), *_cli_reference(build_parser())]
    return "\n".join(head + body).rstrip("\n") + "\n"


def _cmd_reference(args: argparse.Namespace) -> int:
    return _write_text(reference_markdown(), args.out, "the reference")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="toknet-bench",
        description="Benchmark solvers for time-optimal kinematic control of manipulators: "
        "QP solvers and the recurrent networks of Kuang, Li & Li (2025) on formulation (5).",
    )
    add_debug(parser, top=True)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help_text: str, func) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(func=func)
        add_debug(p)
        return p

    p = command("run", "run a suite (default: the bundled 'paper' suite)", _cmd_run)
    add_suite(p, DEFAULT_SUITE)
    p.add_argument("--out", help="results folder (default: reports/<suite>)")
    add_solvers(p, "run only these solvers' tasks of the suite")
    p.add_argument("--profile", help="solver settings profile (default, high-accuracy, ...)")
    add_jobs(p, "tasks", "1 for the least timing interference")
    p.add_argument("--executor", choices=["local", "dask"], default="local",
                   help="where the tasks run: local worker processes, or a Dask cluster "
                        "(--scheduler; without it, a local one of --jobs worker processes)")
    p.add_argument("--scheduler", help="Dask scheduler address for --executor dask (default: "
                   "a local Dask cluster of --jobs worker processes)")
    add_resume(p, "skip runs already in --out")
    p.add_argument("--overwrite", action="store_true",
                   help="delete results of another version of the suite in --out")
    p.add_argument(
        "--timeout", type=float, default=900.0, help="per-run wall-time limit [s] (default 900)"
    )
    add_quiet(p)

    p = command("tune", "tune solver settings on a suite's snapshot instances", _cmd_tune)
    add_suite(p)
    add_solvers(p, "the QP solvers to tune (default: the suite's)")
    p.add_argument("--trials", type=positive_int, default=DEFAULT_TRIALS, metavar="N",
                   help=f"trials per solver, the current settings included "
                   f"(default {DEFAULT_TRIALS})")
    p.add_argument("--out", help="tuned profile FILE.toml (default: reports/<suite>-tuned.toml)")
    add_resume(p, "continue the studies in FILE.optuna.db (without: start again)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--results", metavar="DIR", help="copy tuning.json into this results folder")
    add_jobs(p, "closed-loop validation runs")
    add_quiet(p)

    p = command("report", "(re)build the HTML report of a results folder", _cmd_report)
    p.add_argument("dir", help="results folder")
    add_jobs(p, "processes writing the run pages")

    p = command("list", "list what is available (every kind without KIND)", _cmd_list)
    p.add_argument("what", nargs="?", default=None, choices=list(LISTS), metavar="KIND",
                   help=f"one of {', '.join(LISTS)} (default: all)")

    p = command("export", "export a suite's snapshot instances", _cmd_export)
    add_suite(p)
    p.add_argument("--format", choices=["qpbenchmark", "npz"], required=True,
                   help="qpbenchmark: one Parquet problem list (columns P, q, G, h, A, b, "
                        "lb, ub, name; matrices row-major, G and h empty); npz: one qpsolvers "
                        ".npz file per instance (plain float arrays that np.load(f, "
                        "allow_pickle=False) and Problem.load read)")
    p.add_argument("--out", required=True, help="output file (.parquet) or folder (npz)")

    p = command("claims", "the paper's claims beside the measured figures", _cmd_claims)
    p.add_argument("dir", help="results folder of a paper-suite run")
    p.add_argument("--suite", default="paper", help="suite name in the folder (default paper)")
    p.add_argument("--update", metavar="FILE", help="rewrite the claims block of FILE")
    p.add_argument("--markdown", metavar="FILE",
                   help="write the claims page (provenance + table) to FILE, e.g. "
                        "docs/paper-results.md")

    p = command("compare", "what changed between two results folders of a suite "
                "(exit 1 when a result changed)", _cmd_compare)
    p.add_argument("a", help="results folder A (the reference)")
    p.add_argument("b", help="results folder B")
    p.add_argument("--out", default=str(Path("reports") / "compare"),
                   help="folder of compare.csv and compare.html (default: reports/compare)")
    p.add_argument("--fail-on-timing", action="store_true",
                   help="exit 1 also when a timing is outside its scatter band")

    p = command("perf", "this library's own speed figures on this machine", _cmd_perf)
    p.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (noisier)")

    p = command("schema", "the JSON Schema of suite files (for editors)", _cmd_schema)
    p.add_argument("-o", "--out", metavar="FILE", help="write it to FILE (default: stdout)")

    p = command("reference", "the reference of result columns, suite keys and commands "
                "(docs/reference.md), in Markdown", _cmd_reference)
    p.add_argument("-o", "--out", metavar="FILE", help="write it to FILE (default: stdout)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (a usage error too: 2, one line)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error (2), already printed
        return exc.code if isinstance(exc.code, int) else 2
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
