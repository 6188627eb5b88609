"""Time of ``sim_core.analysis.analyze``: 3 lanes at 400 frequencies (the issue's target: at most 50 ms).

    python benchmarks/bench_analysis.py [--repeat 30] [--frequencies 400] [--cold]

Scenarios: the demo (ADRC, MFC with a 10-sample algebraic window, PD), C3 with a 5-state ESO beside its lanes,
and the demo with 1000-sample algebraic windows (the longest FIR, where the pole list gives way to the argument
principle). Every input and output, the loop gain, its margins and the poles, as the REST route asks for them.
Prints the median and the slowest of ``--repeat`` calls after one warm-up, in wall time and in the process's CPU
time (which a shared machine's other processes disturb less; above the wall time when BLAS uses a second core).
The first call also pays python-control's import (seconds), which the warm-up absorbs and which is printed apart.
``--cold`` forgets the plant's cached ZOH discretisation before every call (a request for a new plant: SciPy's
matrix exponential, whose BLAS threads are the cost on a loaded machine); without it, the calls after the first
reuse it as the dashboard's do while only gains move. The load average is printed beside. Not a test: nothing
here fails on a figure.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

import sim_core.analysis.plant
from sim_core import preset
from sim_core.analysis import analyze

CASES = {
    "demo (adrc, mfc algebraic 10, pd algebraic 10)": ("demo", {}),
    "C3 + adrc n_ext=3 lane": ("C3", {"lanes.adrc5": {"controller": "adrc", "n_ext": 3, "omega": 300.0}}),
    "demo with 1000-sample windows": ("demo", {"lanes.mfc.window": 1000, "lanes.pd.window": 1000}),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--frequencies", type=int, default=400)
    ap.add_argument("--cold", action="store_true", help="discretise the plant anew at every call")
    args = ap.parse_args()
    print(f"load average: {os.getloadavg()}")
    t0 = time.perf_counter()
    import control  # noqa: F401  (sim_core.analysis imports it at its first call)

    print(f"import control: {1e3 * (time.perf_counter() - t0):.0f} ms")
    for label, (name, overrides) in CASES.items():
        sc = preset(name, overrides)
        omega = np.geomspace(0.1, 0.9 * np.pi / sc.ts, args.frequencies)
        analyze(sc, omega)
        wall, cpu = [], []
        for _ in range(args.repeat):
            if args.cold:
                sim_core.analysis.plant._zoh.cache_clear()
            t0, c0 = time.perf_counter(), time.process_time()
            analyze(sc, omega)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        print(f"{label}: {len(sc.lanes)} lanes x {args.frequencies} frequencies: median "
              f"{1e3 * statistics.median(wall):.1f} ms (CPU {1e3 * statistics.median(cpu):.1f} ms), slowest "
              f"{1e3 * max(wall):.1f} ms (target <= 50 ms)")


if __name__ == "__main__":
    main()
