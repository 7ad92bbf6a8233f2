"""The ``toknet-bench`` command line: run, report, list, export, perf (DESIGN §7)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import ToknetError


def _list(args: argparse.Namespace) -> int:
    from .robots import load_robot, robot_names

    what = args.what
    if what == "robots":
        print(f"{'robot':<10} {'joints':>6}  velocity limits [rad/s]")
        for name in robot_names():
            r = load_robot(name)
            lim = ", ".join(f"{v:g}" for v in r.velocity_limit)
            print(f"{name:<10} {r.nq:>6}  ±[{lim}]")
        return 0
    raise ToknetError(f"unknown list topic {what!r}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="toknet-bench",
        description="Benchmark solvers for time-optimal kinematic control of manipulators.",
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="list what is available")
    p.add_argument("what", nargs="?", default="robots", choices=["robots"])
    p.set_defaults(func=_list)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ToknetError as exc:
        if args.debug:
            raise
        print(f"toknet-bench: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("toknet-bench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
