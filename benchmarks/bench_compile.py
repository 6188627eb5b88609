"""Cold compile time of pm1r's kernels, per entry point, each in a fresh process with an empty numba cache.

    python benchmarks/bench_compile.py [--only NAME ...] [--json out.json]

Each entry point runs in a subprocess of its own with ``NUMBA_CACHE_DIR`` set to a new, empty folder, so that
nothing is loaded from a cache: what is timed is what a user waits for on the first call after a fresh install.
Then the same entry point runs once more in a second process with that (now filled) cache: the cost of a
warm start, numba loading the compiled code from disk. Beside them, the yardstick of the same run: pm1r's
plain-Python readable model (``simulate_readable``) of the scenario, the way a user without a compiled kernel
would run it.

Entry points:

- ``run``: ``simulate`` of C1 (ADRC and MFC lanes): what one ``pm1r run`` of a preset and a live run need;
- ``live``: ``Run.advance`` in chunks with a retune between them (what the server's workers call);
- ``batch-signals``: ``simulate_many(..., keep_signals=True)`` (the lane kernel over lanes in parallel);
- ``sweep-adrc``: ``simulate_many`` of ADRC runs (the block kernel for one structure, as a sweep of omega);
- ``everything``: every controller, derivative estimator, solver and disturbance entry point through
  ``simulate``, ``Run.advance`` and ``simulate_many`` (blocks serial and parallel), in one process.

Not a test: nothing here asserts a time. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ENTRY_POINTS = ("run", "live", "batch-signals", "sweep-adrc", "everything")

_CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
import sim_core
from sim_core import preset, simulate, simulate_many, Run
t_import = time.perf_counter() - t0
name = sys.argv[1]

def scenarios_everything():
    out = []
    for solver in ("ode1", "ode2", "ode3", "ode4", "ode5"):
        out.append(preset("C1", overrides={"duration": 0.05, "solver": solver}))
    for der in ("exact", "difference", "algebraic"):
        out.append(preset("C1", overrides={"duration": 0.05, "lanes.mfc.derivative": der}))
    out.append(preset("C2", overrides={"duration": 0.05}))
    out.append(preset("C3", overrides={"duration": 0.05}))
    out.append(preset("demo", overrides={"duration": 0.05}))
    out.append(preset("C1", overrides={"duration": 0.05, "lanes.adrc.discretization": "euler"}))
    out.append(preset("C1", overrides={"duration": 0.05, "lanes.mfc": None,
                                       "lanes.pd": {"controller": "pd", "kp": 100.0, "kd": 20.0}}))
    return out

t1 = time.perf_counter()
c1 = time.process_time()
if name == "run":
    sc = preset("C1", overrides={"duration": 0.05})
    simulate(sc)
elif name == "live":
    sc = preset("C1", overrides={"duration": 0.05})
    run = Run(sc)
    run.advance(10)
    run.retune({"lanes.adrc.omega": 80.0})
    run.advance()
elif name == "batch-signals":
    sc = preset("C1", overrides={"duration": 0.05})
    simulate_many([sc, sc], keep_signals=True)
elif name == "sweep-adrc":
    scs = [preset("C1", overrides={"duration": 0.05, "lanes.mfc": None, "lanes.adrc.omega": w})
           for w in (50.0, 100.0, 150.0)]
    simulate_many(scs)
elif name == "everything":
    scs = scenarios_everything()
    for sc in scs:
        simulate(sc)
        run = Run(sc)
        run.advance(10)
        run.advance()
    simulate_many(scs, keep_signals=True)
    simulate_many(scs)
    simulate_many(scs, parallel=False)
else:
    raise SystemExit(f"unknown entry point {name!r}")
t_first = time.perf_counter() - t1
print(json.dumps({"import_s": t_import, "first_call_s": t_first, "first_call_cpu_s": time.process_time() - c1}))
"""

_YARDSTICK = r"""
import sys, time, json
import sim_core
from sim_core import preset, simulate_readable
sc = preset("C1", overrides={"duration": float(sys.argv[1])})
t0 = time.perf_counter()
simulate_readable(sc)
print(json.dumps({"readable_s": time.perf_counter() - t0, "duration": sc.duration}))
"""


def _child(code: str, args: list[str], cache_dir: str) -> dict[str, float]:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"the child process failed:\n{out.stderr}")
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="*", choices=ENTRY_POINTS, default=list(ENTRY_POINTS))
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()
    import numba

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numba {numba.__version__}, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    rows = {}
    for name in args.only:
        with tempfile.TemporaryDirectory(prefix="pm1r-numba-") as cache:
            t0 = time.perf_counter()
            cold = _child(_CHILD, [name], cache)
            cold_wall = time.perf_counter() - t0
            t0 = time.perf_counter()
            warm = _child(_CHILD, [name], cache)
            warm_wall = time.perf_counter() - t0
        rows[name] = {"cold_first_call_s": cold["first_call_s"], "cold_first_call_cpu_s": cold["first_call_cpu_s"],
                      "cold_process_s": cold_wall,
                      "warm_first_call_s": warm["first_call_s"], "warm_process_s": warm_wall,
                      "import_s": warm["import_s"]}
        print(f"{name:>14}: cold {cold['first_call_s']:6.1f} s (CPU {cold['first_call_cpu_s']:5.1f} s, process "
              f"{cold_wall:5.1f} s), "
              f"from cache {warm['first_call_s']:5.2f} s (process {warm_wall:4.1f} s, import {warm['import_s']:.2f} s)",
              flush=True)
    with tempfile.TemporaryDirectory(prefix="pm1r-numba-") as cache:
        ys = _child(_YARDSTICK, ["1.0"], cache)
    per20 = ys["readable_s"] * 20.0 / ys["duration"]
    print(f"{'yardstick':>14}: the plain-Python readable model runs C1 (2 lanes) at {ys['readable_s']:.1f} s per "
          f"simulated {ys['duration']:g} s, so {per20:.0f} s for the 20 s C1 run that the compiled kernel runs in ms")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"entry_points": rows, "readable_s_per_20s_C1": per20}, f, indent=1)


if __name__ == "__main__":
    main()
