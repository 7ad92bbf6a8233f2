"""Wall time of ``toknet-bench run SUITE`` in one or more checkouts, alternating (A B A B ...).

Each run is the command line end to end (start-up, every task, the tables and the report) into
a fresh temporary folder, with the checkout first on ``PYTHONPATH``; the folder is removed
afterwards. Usage (e.g. the old main against the new one, three rounds)::

    python scripts/suite_wall.py paper --repo OLD_CHECKOUT --repo NEW_CHECKOUT --repeat 3

where ``OLD_CHECKOUT`` and ``NEW_CHECKOUT`` are the two checkouts' folders (e.g. two git
worktrees). It prints each run's wall time [s], the runner's own figures (its suite wall
time and the median executor overhead per run) and, per checkout, the median over the rounds.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_DONE = re.compile(r"in ([0-9.]+) s \(executor overhead per run: median (\S+) ms\)")


def run_once(repo: Path, suite: str, jobs: int | None) -> tuple[float, str]:
    """Wall time [s] of one ``run SUITE`` in ``repo`` and the runner's summary line."""
    out = Path(tempfile.mkdtemp(prefix="suite_wall_"))
    cmd = [sys.executable, "-m", "toknet_bench", "run", suite, "--out", str(out / "r"), "--quiet"]
    if jobs is not None:
        cmd += ["--jobs", str(jobs)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(repo), *filter(None, [os.environ.get("PYTHONPATH")])])}
    try:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=repo, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    finally:
        shutil.rmtree(out, ignore_errors=True)
    if proc.returncode != 0:
        raise SystemExit(f"{repo}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    m = _DONE.search(proc.stdout)
    note = f"runner: {m.group(1)} s, overhead median {m.group(2)} ms/run" if m else ""
    return wall, note


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("suite", help="bundled suite name or a TOML file (e.g. quick, paper)")
    p.add_argument("--repo", action="append", type=Path,
                   help="checkout to run (repeatable; default: this script's checkout)")
    p.add_argument("--repeat", type=int, default=1, help="rounds (default 1)")
    p.add_argument("--jobs", type=int, help="--jobs of the run (default: the CLI's)")
    args = p.parse_args(argv)
    repos = [r.resolve() for r in (args.repo or [Path(__file__).resolve().parents[1]])]
    walls: dict[Path, list[float]] = {r: [] for r in repos}
    print(f"load average at start: {os.getloadavg()[0]:.2f}", flush=True)
    for i in range(args.repeat):
        for repo in repos:
            wall, note = run_once(repo, args.suite, args.jobs)
            walls[repo].append(wall)
            print(f"round {i + 1} {repo}: {wall:.1f} s  {note}", flush=True)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    for repo, w in walls.items():
        print(f"median {repo}: {statistics.median(w):.1f} s over {len(w)} run(s)")
    if len(repos) == 2:
        a, b = (statistics.median(walls[r]) for r in repos)
        print(f"ratio second/first: {b / a:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
