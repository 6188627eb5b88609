"""Wall clock of ``pm1r`` commands as a user runs them (a new process each time), beside a plain-Python yardstick.

    python benchmarks/bench_cli.py [--repeat 5] [--json out.json]

Each command runs once untimed (so numba's cache is filled and the files are in the page cache: a warm start),
then ``--repeat`` times; the minimum, the median and the CPU time (user + system of the child, from
``getrusage``) are reported, with the load average of the machine before and after. On a shared machine the
minimum is the figure nearest to an idle one, and the CPU time tells what the command costs whatever the load.

The yardstick is ``python -c pass``: the interpreter's own start, which no command can beat.

Not a test: nothing here asserts a time. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

PM1R = [sys.executable, "-m", "server.cli"]
SWEEP_120 = ["sweep", "--preset", "C1", "--duration", "10", "--axis", "lanes.adrc.omega=50:600:40",
             "--axis", "lanes.adrc.n_ext=1,2,3"]
COMMANDS: dict[str, list[str]] = {
    "python -c pass (yardstick)": [sys.executable, "-c", "pass"],
    "pm1r --help": [*PM1R, "--help"],
    "pm1r run --duration 1": [*PM1R, "run", "--duration", "1"],
    "pm1r sweep, 120 runs of 10 s": [*PM1R, *SWEEP_120],
    "pm1r sweep, 120 runs of 10 s, --workers 2": [*PM1R, *SWEEP_120, "--workers", "2"],
}


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall clock and CPU time (user + system) of one run of ``cmd`` [s]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--only", action="append", help="substring of the commands to time (repeatable)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    repo = Path(__file__).resolve().parents[1]
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(repo), os.environ.get("PYTHONPATH")) if p)
    chosen = {k: v for k, v in COMMANDS.items() if not args.only or any(o in k for o in args.only)}
    load_before = os.getloadavg()
    rows = []
    print(f"{'command':44} {'min [s]':>8} {'median':>8} {'CPU [s]':>8}")
    for name, cmd in chosen.items():
        timed(cmd)  # warm: numba's cache, the page cache
        runs = [timed(cmd) for _ in range(args.repeat)]
        walls = [w for w, _ in runs]
        cpu = statistics.median(c for _, c in runs)
        rows.append({"command": name, "argv": cmd[1:], "min_s": min(walls), "median_s": statistics.median(walls),
                     "cpu_s": cpu, "walls_s": walls})
        print(f"{name:44} {min(walls):8.2f} {statistics.median(walls):8.2f} {cpu:8.2f}", flush=True)
    load_after = os.getloadavg()
    cores = os.cpu_count()
    print(f"load average (1, 5, 15 min) before {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}, "
          f"after {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}, on {cores} cores")
    if args.json is not None:
        args.json.write_text(json.dumps({
            "python": platform.python_version(), "machine": platform.machine(), "cores": cores,
            "load_before": load_before, "load_after": load_after, "repeat": args.repeat, "commands": rows,
        }, indent=2))


if __name__ == "__main__":
    main()
