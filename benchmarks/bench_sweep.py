"""Benchmark ``run_sweep``: C3 runs of 20 s (ADRC and MFC lanes), a grid times Monte Carlo samples.

    python benchmarks/bench_sweep.py [--runs 10000] [--chunk 1000] [--json out.json]

The sweep is ``--axis lanes.adrc.omega=50:600:50 --axis lanes.adrc.n_ext=1,2`` (100 configurations) with
``plant.J=rel:0.3,plant.f_c=rel:0.5`` Monte Carlo and ``runs / 100`` samples each. Reported: wall time of the
whole ``run_sweep`` (after a warm-up that loads or compiles the kernel), runs/s, plant-steps/s (lanes x samples
per second), the process CPU time (its wall time on idle cores is about CPU time / threads, whatever the load),
and the part of it spent building and validating the scenarios (timed apart on the first chunk and
scaled). The issue's target is 10,000 such runs "well under a minute" on 2 cores. The load average is printed:
on a shared machine the rate moves with it. Not a test: nothing here asserts a speed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numba

import sim_core
from sim_core.axes import parse_axis
from sim_core.monte_carlo import parse_monte_carlo
from sim_core.sweep import Sweep, run_sweep

DURATION = 20.0


def make_sweep(runs: int) -> Sweep:
    base = sim_core.preset("C3", {"duration": DURATION})
    axes = (parse_axis("lanes.adrc.omega=50:600:50"), parse_axis("lanes.adrc.n_ext=1,2"))
    configs = len(axes[0]) * len(axes[1])
    samples = max(1, runs // configs)
    return Sweep(base, axes, parse_monte_carlo("plant.J=rel:0.3,plant.f_c=rel:0.5"), samples=samples, seed=1)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()

    sweep = make_sweep(args.runs)
    n = sweep.n_runs
    lanes = len(sweep.base.lanes)
    steps = n * lanes * sweep.base.n_samples
    load0 = os.getloadavg()
    print(f"C3, {DURATION:g} s, {lanes} lanes: {sweep.n_configs} configurations x {sweep.samples} samples = {n} runs; "
          f"{numba.get_num_threads()} numba threads, {os.cpu_count()} CPUs, load average {load0[0]:.2f}",
          file=sys.stderr)

    t = time.perf_counter()
    run_sweep(make_sweep(2))
    warm = time.perf_counter() - t

    k = min(args.chunk, n)
    t = time.perf_counter()
    sweep.scenarios(0, k)
    build_per_run = (time.perf_counter() - t) / k

    def progress(done: int, total: int) -> None:
        el = time.perf_counter() - t0
        print(f"  {done}/{total} runs, {done / el:.0f} runs/s", file=sys.stderr, flush=True)

    t0, c0 = time.perf_counter(), time.process_time()
    result = run_sweep(sweep, chunk=args.chunk, progress=progress)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    threads = numba.get_num_threads()
    failed = sum(result.failed_configs(lane) for lane in result.lanes)

    report = {
        "runs": n, "lanes_per_run": lanes, "duration_s": DURATION, "chunk": args.chunk,
        "warmup_s": warm, "wall_s": wall, "runs_per_s": n / wall, "plant_steps_per_s": steps / wall,
        "cpu_s": cpu, "idle_estimate_s": cpu / threads,
        "build_us_per_run": build_per_run * 1e6, "build_share": build_per_run * n / wall,
        "failed_configs": failed, "load_average_before": load0[0], "load_average_after": os.getloadavg()[0],
        "numba_threads": threads,
    }
    print(f"warm-up (kernel load/compile): {warm:.2f} s")
    print(f"{n} runs in {wall:.1f} s: {n / wall:.0f} runs/s, {steps / wall:.3g} plant-steps/s")
    print(f"CPU time {cpu:.1f} s: on {threads} idle cores about {cpu / threads:.1f} s "
          f"({n * threads / cpu:.0f} runs/s)")
    print(f"building + validating scenarios: {build_per_run * 1e6:.0f} us/run, "
          f"{100 * report['build_share']:.1f}% of the wall time")
    print(f"load average {load0[0]:.2f} before, {report['load_average_after']:.2f} after")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(report, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
