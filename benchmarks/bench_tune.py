"""Time ``sim_core.tune``: 2,000 candidates of C1-motor's ADRC lane (10 s runs), beside a yardstick.

    python benchmarks/bench_tune.py [--budget 2000] [--yardstick 300] [--loop 300] [--seed 0]

The tune: ``lanes.adrc.omega=50:1800``, ``lanes.adrc.kp=1:1e4``, ``lanes.adrc.kd=0.5:200``, iae minimised under
``tv_u<40``, the whole ``tune`` call timed (building and validating each candidate, the batch runs, the
optimiser's own work, the analysis of the best). The issue's target: at most 5 s on 2 cores.

The yardstick: SciPy's ``differential_evolution`` (``polish=False``) driving one ``sim_core.simulate`` call per
candidate on the same space (the constraint as a penalty), ``--yardstick`` candidates, its time per candidate
extrapolated to ``--budget``. Also timed: a tune of ``--loop`` candidates with a loop constraint
(``phase_margin_deg>30``), which analyses every candidate. Printed beside: the machine, numba's threads and the
load average (other processes share the machine; the figures move with them). Not a test: nothing here fails on
a figure.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numba
import numpy as np
from scipy.optimize import differential_evolution

from sim_core import preset, simulate, with_overrides
from sim_core.tune import parse_constraint, tune

SPACE = {"lanes.adrc.omega": (50.0, 1800.0), "lanes.adrc.kp": (1.0, 1e4), "lanes.adrc.kd": (0.5, 200.0)}
TV = parse_constraint("tv_u<40")


def machine() -> str:
    model = "?"
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")), "?")
    except OSError:
        pass
    return (f"{platform.platform()}, {model}, {os.cpu_count()} CPUs, {numba.get_num_threads()} numba threads, "
            f"Python {platform.python_version()}")


def timed_tune(base, budget: int, cons, seed: int) -> tuple[float, float, object]:  # type: ignore[no-untyped-def]
    t0, c0 = time.perf_counter(), time.process_time()
    result = tune(base, "adrc", SPACE, "iae", cons, budget=budget, seed=seed)
    return time.perf_counter() - t0, time.process_time() - c0, result


def yardstick(base, n: int, seed: int) -> tuple[float, int, float]:  # type: ignore[no-untyped-def]
    """SciPy's DE on single simulate calls: (seconds, candidates, best penalised iae)."""
    paths = list(SPACE)
    logs = [(np.log(lo), np.log(hi)) for lo, hi in SPACE.values()]
    calls = 0

    def f(x: np.ndarray) -> float:
        nonlocal calls
        calls += 1
        sc = with_overrides(base, {p: float(np.exp(v)) for p, v in zip(paths, x, strict=True)})
        m = simulate(sc).lanes["adrc"].metrics
        return float(m["iae"] + 1e3 * max(0.0, m["tv_u"] - 40.0))

    popsize = 15  # SciPy's default: popsize x dimensions candidates a generation
    maxiter = max(0, n // (popsize * len(paths)) - 1)
    t0 = time.perf_counter()
    res = differential_evolution(f, logs, popsize=popsize, maxiter=maxiter, polish=False, seed=seed, tol=0.0)
    return time.perf_counter() - t0, calls, float(res.fun)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--yardstick", type=int, default=300)
    ap.add_argument("--loop", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"load average before: {os.getloadavg()}")
    base = preset("C1-motor", {"lanes.mfc": None})
    print(f"scenario: C1-motor, ADRC lane, {base.duration:g} s at ts = {base.ts:g} s ({base.n_samples} samples)")
    t0 = time.perf_counter()
    timed_tune(base, 16, [TV, parse_constraint("phase_margin_deg>30")], args.seed)  # compile/load, import control
    print(f"warm-up (kernels, python-control's import): {time.perf_counter() - t0:.2f} s")

    wall, cpu, r = timed_tune(base, args.budget, [TV], args.seed)
    print(f"tune, {args.budget} candidates, tv_u<40: {wall:.2f} s wall ({cpu:.2f} s CPU), "
          f"{1e3 * wall / r.evaluations:.2f} ms per candidate (target: {args.budget} in <= 5 s); "  # type: ignore[attr-defined]
          f"{r.evaluations} runs, best iae {r.value:.5g} at "  # type: ignore[attr-defined]
          + ", ".join(f"{k.rpartition('.')[2]}={v:.4g}" for k, v in r.best.items()))  # type: ignore[attr-defined]

    ys, calls, fun = yardstick(base, args.yardstick, args.seed)
    per = ys / calls
    print(f"yardstick, SciPy DE on single simulate calls: {calls} candidates in {ys:.2f} s, {1e3 * per:.2f} ms per "
          f"candidate, so {per * args.budget:.2f} s for {args.budget} (extrapolated); best penalised iae {fun:.5g}")
    print(f"tune / yardstick per candidate: {wall / r.evaluations / per:.2f}")  # type: ignore[attr-defined]

    lw, lc, lr = timed_tune(base, args.loop, [TV, parse_constraint("phase_margin_deg>30")], args.seed)
    print(f"tune, {args.loop} candidates, tv_u<40 and phase_margin_deg>30 (every candidate analysed): {lw:.2f} s "
          f"wall ({lc:.2f} s CPU), {1e3 * lw / lr.evaluations:.2f} ms per candidate")  # type: ignore[attr-defined]
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
