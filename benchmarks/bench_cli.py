"""Wall clock of ``pm1r`` commands as a user runs them (a new process each time), beside a plain-Python yardstick.

    python benchmarks/bench_cli.py [--repeat 5] [--json out.json]

Each command runs once untimed (so numba's cache is filled and the files are in the page cache: a warm start),
then ``--repeat`` times; the minimum, the median and the CPU time (user + system of the child, from
``getrusage``) are reported, with the load average of the machine before and after. On a shared machine the
minimum is the figure nearest to an idle one, and the CPU time tells what the command costs whatever the load.

The yardstick is ``python -c pass``: the interpreter's own start, which no command can beat.

The commands run as an installed pm1r runs: with its bytecode cached (``PYTHONDONTWRITEBYTECODE`` is dropped
from their environment: pip compiles it at install, and an editable install writes it on the first import;
a shell that sets it makes every start compile pm1r's sources again). ``--no-scipy`` rows run the same command
with SciPy hidden (``sys.modules["scipy"] = None``): where SciPy is installed (a dependency since
python-control came in for ``sim_core.analysis``; before, only in the test and bench extras), numba's first
compiled call imports ``scipy.linalg`` to check for BLAS, and these rows show what that costs.

``--resident`` times, instead, the commands cold (``PM1R_RESIDENT=0``: a process that loads everything) and
warm, handed to a resident warm process (``server/cli/resident.py``) started for the benchmark in a socket
directory of its own and stopped at its end, in interleaved rounds (cold, warm, cold, warm, ...: the load of a
shared machine drifts). The CPU of a warm command is the client's plus what the resident's children (the
keeper and the command it forks) used, read from the resident's ``/proc/PID/stat`` once it has reaped them.

``--phases`` prints, instead, the CPU time of each step of a warm ``pm1r run --duration 1`` in one process
(imports, numba's registries, the kernel's load from the cache, the simulation), with and without SciPy.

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
# pm1r with SciPy hidden (what numba's BLAS check costs): `python -c NO_SCIPY ARGS` runs `pm1r ARGS`
NO_SCIPY = ("import runpy, sys; sys.modules['scipy'] = None; "
            "runpy.run_module('server.cli', run_name='__main__', alter_sys=True)")
SWEEP_120 = ["sweep", "--preset", "C1", "--duration", "10", "--axis", "lanes.adrc.omega=50:600:40",
             "--axis", "lanes.adrc.n_ext=1,2,3"]
COMMANDS: dict[str, list[str]] = {
    "python -c pass (yardstick)": [sys.executable, "-c", "pass"],
    "pm1r --help": [*PM1R, "--help"],
    "pm1r run --duration 1": [*PM1R, "run", "--duration", "1"],
    "pm1r run --duration 1, --no-scipy": [sys.executable, "-c", NO_SCIPY, "run", "--duration", "1"],
    "pm1r sweep, 120 runs of 10 s": [*PM1R, *SWEEP_120],
    "pm1r sweep, 120 runs of 10 s, --no-scipy": [sys.executable, "-c", NO_SCIPY, *SWEEP_120],
    "pm1r sweep, 120 runs of 10 s, --workers 2": [*PM1R, *SWEEP_120, "--workers", "2"],
}


RESIDENT_ROWS: dict[str, list[str]] = {
    "python -c pass (yardstick)": [sys.executable, "-c", "pass"],
    "pm1r --help": [*PM1R, "--help"],  # (never handed over: it loads no simulator)
    "pm1r run --duration 1": [*PM1R, "run", "--duration", "1"],
    "pm1r sweep, 120 runs of 10 s": [*PM1R, *SWEEP_120],
}


HANDED_OVER = ("pm1r run --duration 1", "pm1r sweep, 120 runs of 10 s")


def timed(cmd: list[str], env: dict[str, str] | None = None) -> tuple[float, float]:
    """Wall clock and CPU time (user + system) of one run of ``cmd`` [s]."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


PHASES = """
import sys, time
if sys.argv[1] == "no-scipy":
    sys.modules["scipy"] = None
clock, marks = time.process_time, []
def mark(name):
    marks.append((name, clock()))
mark("interpreter start")
import numpy
mark("import numpy")
import pydantic
mark("import pydantic")
import numba
mark("import numba")
import sim_core
mark("import sim_core (the rest)")
from server.cli import run
mark("import server.cli.run")
from numba.core.registry import cpu_target
cpu_target.target_context.refresh()
mark("numba's registries (first compiled call)")
scenario = sim_core.preset(sim_core.DEFAULT_PRESET, overrides={"duration": 1.0})
sim_core.simulate(scenario)
mark("first simulate: kernels from the cache")
sim_core.simulate(scenario)
mark("second simulate: the simulation alone")
print(repr(marks))
"""


def phases(env: dict[str, str]) -> None:
    """CPU time of each step of a warm ``pm1r run --duration 1``, with and without SciPy, median of 5."""
    import ast

    subprocess.run([sys.executable, "-c", PHASES, "scipy"], check=True, env=env, stdout=subprocess.DEVNULL)
    for variant in ("scipy", "no-scipy"):
        runs = []
        for _ in range(5):
            out = subprocess.run([sys.executable, "-c", PHASES, variant], check=True, env=env,
                                 capture_output=True, text=True).stdout
            marks = ast.literal_eval(out.strip().splitlines()[-1])
            runs.append([(name, t - (marks[i - 1][1] if i else 0.0)) for i, (name, t) in enumerate(marks)])
        print(f"with {'SciPy' if variant == 'scipy' else 'SciPy hidden'}: CPU [s], median of 5")
        for i, (name, _) in enumerate(runs[0]):
            print(f"  {name:44} {statistics.median(r[i][1] for r in runs):6.3f}")
        print(f"  {'total':44} {statistics.median(sum(t for _, t in r) for r in runs):6.3f}")


def _children_cpu(pid: int) -> float:
    """CPU time [s] of the reaped children of process ``pid`` (cutime + cstime of /proc/PID/stat)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[13]) + int(fields[14])) / os.sysconf("SC_CLK_TCK")


def resident_rows(repeat: int) -> list[dict[str, object]]:
    """Each of ``RESIDENT_ROWS`` cold and warm (through a resident of its own), interleaved, ``repeat`` rounds."""
    import re
    import tempfile

    with tempfile.TemporaryDirectory() as where:
        warm_env = {**os.environ, "PM1R_RESIDENT": "1", "PM1R_RESIDENT_DIR": where}
        cold_env = {**os.environ, "PM1R_RESIDENT": "0"}
        subprocess.run([*PM1R, "resident", "start", "--wait", "300"], check=True, env=warm_env,
                       stdout=subprocess.DEVNULL)
        status = subprocess.run([*PM1R, "resident", "status"], check=True, env=warm_env, capture_output=True,
                                text=True).stdout
        match = re.search(r"pid (\d+)", status)
        assert match is not None, status
        pid = int(match.group(1))
        try:
            rows = []
            print(f"{'command':44} {'':5} {'min [s]':>8} {'median':>8} {'CPU [s]':>8}")
            for name, cmd in RESIDENT_ROWS.items():
                timed(cmd, cold_env)  # warm caches
                timed(cmd, warm_env)
                cold, warm = [], []
                for _ in range(repeat):
                    cold.append(timed(cmd, cold_env))
                    before = _children_cpu(pid)
                    wall, cpu = timed(cmd, warm_env)
                    deadline = time.monotonic() + 2.0  # the resident reaps its keeper just after the client ends
                    while _children_cpu(pid) == before and time.monotonic() < deadline and name in HANDED_OVER:
                        time.sleep(0.01)
                    warm.append((wall, cpu + _children_cpu(pid) - before))
                for how, runs in (("cold", cold), ("warm", warm)):
                    walls = [w for w, _ in runs]
                    cpu = statistics.median(c for _, c in runs)
                    rows.append({"command": name, "how": how, "argv": cmd[1:], "min_s": min(walls),
                                 "median_s": statistics.median(walls), "cpu_s": cpu, "walls_s": walls})
                    print(f"{name:44} {how:5} {min(walls):8.2f} {statistics.median(walls):8.2f} {cpu:8.2f}",
                          flush=True)
        finally:
            subprocess.run([*PM1R, "resident", "stop"], env=warm_env, stdout=subprocess.DEVNULL)
        return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--only", action="append", help="substring of the commands to time (repeatable)")
    parser.add_argument("--json", type=Path)
    parser.add_argument("--phases", action="store_true", help="where the time of pm1r run goes, step by step")
    parser.add_argument("--resident", action="store_true",
                        help="the commands cold and warm (handed to a resident process), interleaved")
    args = parser.parse_args()
    repo = Path(__file__).resolve().parents[1]
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(repo), os.environ.get("PYTHONPATH")) if p)
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)  # as installed: bytecode cached (the module's docstring)
    os.environ["PM1R_RESIDENT"] = "0"  # every row a process of its own (--resident sets its own)
    if args.phases:
        phases(dict(os.environ))
        return
    chosen = {k: v for k, v in COMMANDS.items() if not args.only or any(o in k for o in args.only)}
    load_before = os.getloadavg()
    rows: list[dict[str, object]] = []
    if args.resident:
        rows = resident_rows(args.repeat)
        chosen = {}
    else:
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
