"""Time of ``sim_core.identify.identify`` on 20 s of data at 1 kHz (the issue's target: under 5 s), beside two
yardsticks in the same run.

    python benchmarks/bench_identify.py [--repeat 5] [--duration 20]

The record: pm1r's demo link under its ADRC lane on a plant of J x1.3 and changed friction, tracking a
multisine, with sensor noise (what the tests identify, longer). Printed:

- identify: the whole call (checks, the start, the fit with the exact sparse Jacobian, the intervals, the
  held-out prediction), median and slowest of ``--repeat`` after a first call that loads the compiled kernel
  (its time printed apart: numba's cache, or a compile when the cache is cold);
- the fit alone from one start, with the exact Jacobian and with least_squares' finite-difference one
  ('2-point', on the same compiled trajectories), both at least_squares' default tolerances: what the exact
  Jacobian saves;
- a segment simulated by SciPy's solve_ivp (RK45, rtol 1e-9, the voltage held by max_step = ts; on two
  segments, it takes seconds each), beside the compiled kernel with its sensitivities (all segments at once,
  per segment): what compiling the trajectory saves (a fit makes tens of them, and a finite-difference
  Jacobian 1 + the parameters' count each iteration).

The machine and its load average are printed: the machine is shared, so the CPU time is printed beside the wall
time. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
T = TypeVar("T")
IVP_SEGMENTS = 2  # solve_ivp takes seconds a segment: the yardstick runs on two

import sim_core  # noqa: E402
from sim_core.identify import identify  # noqa: E402
from sim_core.identify.excitation import excitation, peak_acceleration  # noqa: E402
from sim_core.identify.fit import _Problem  # noqa: E402
from sim_core.identify.groups import groups_of, structure  # noqa: E402


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    return (f"{platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}; load average "
            f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")


def record(duration: float) -> tuple[sim_core.Scenario, dict[str, np.ndarray]]:
    base = sim_core.preset("demo", {"lanes.mfc": None, "lanes.pd": None, "disturbance.enabled": False})
    ex = excitation("multisine", duration, 0.001, 0.5, 0.05, 2.0)
    assert base.plant.u_max is not None
    scale = min(1.0, 0.3 * base.plant.u_max * base.plant.gain / peak_acceleration(ex.sines, ex.t))
    terms = [{"kind": "sine", "amplitude": a * scale, "frequency": w, "phase": p} for a, w, p in ex.sines]
    sc = sim_core.with_overrides(base, {
        "duration": duration, "measurement.noise_std": 1e-4, "plant.J": 0.083 * 1.3, "plant.f_v": 0.003,
        "plant.f_c": 0.006, "reference": {**terms[0], "extra": terms[1:]}})
    lane = sim_core.simulate(sc).lanes["adrc"]
    assert lane.signals is not None
    return sc, dict(lane.signals)


def timed(fn: Callable[..., T], *args: Any, **kw: Any) -> tuple[T, float, float]:
    """fn's result, its wall time and its CPU time [s]."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn(*args, **kw)
    return out, time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args()
    print(machine())
    sc, s = record(args.duration)
    model = sim_core.preset("demo", {"lanes.mfc": None, "lanes.pd": None})
    n = s["t"].shape[0]
    print(f"record: {args.duration:g} s at 1 kHz, {n} samples (the last 30 % held out)")

    ident, first, _ = timed(identify, s["t"], s["u"], s["y"], model)
    print(f"identify, first call (loads or compiles the kernel): {first:.2f} s")
    wall, cpu = [], []
    for _ in range(args.repeat):
        ident, w, c = timed(identify, s["t"], s["u"], s["y"], model)
        wall.append(w)
        cpu.append(c)
    truth = groups_of(sc.plant)
    errors = ", ".join(f"{k} {100 * (e.value - truth[k]) / truth[k]:+.2f} %" for k, e in ident.groups.items())
    print(f"identify: median {statistics.median(wall):.3f} s (CPU {statistics.median(cpu):.3f} s), slowest "
          f"{max(wall):.3f} s over {args.repeat} (target < 5 s); {ident.fit.evaluations} evaluations, "
          f"{ident.fit.segments} segments; errors {errors}")

    # the same problem, solved with a finite-difference Jacobian
    n_est = n - int(round(0.3 * n))
    st = structure(model.plant, {})
    prob = _Problem(st, model, s["u"][:n_est], s["y"][:n_est], 0.001, 1000)
    # the start: the model's Table I groups (1.2 to 3 times off the record's), the true initial states
    start = np.concatenate([list(groups_of(model.plant).values()),
                            (np.column_stack([s["qm"][:n_est:1000], s["dqm"][:n_est:1000]])).reshape(-1)])
    # least_squares' own tolerances for both: a finite-difference gradient never gets to identify's gtol
    exact, w_exact, c_exact = timed(least_squares, prob.residuals, start, jac=prob.jacobian, method="trf",
                                    x_scale="jac", tr_solver="lsmr")
    fd, w_fd, c_fd = timed(least_squares, prob.residuals, start, jac="2-point", method="trf", x_scale="jac",
                           tr_solver="lsmr")
    print(f"the fit alone from the same start: exact sparse Jacobian {w_exact:.2f} s (CPU {c_exact:.2f} s, "
          f"{exact.nfev} trajectories), finite differences {w_fd:.2f} s (CPU {c_fd:.2f} s, {fd.nfev} residual "
          f"calls + {fd.njev} Jacobians of {start.size + 1} trajectories each); cost {exact.cost:.4g} vs "
          f"{fd.cost:.4g}")

    # one simulation of the segments: compiled with sensitivities vs solve_ivp without
    p = sc.plant
    x = exact.x
    q_kernel = prob.simulate(x)[0]
    _, w_kernel, _ = timed(prob.simulate, x)
    groups, x0 = prob.split(x)
    theta = prob.theta(groups)
    seg = prob.seg

    def ivp() -> float:
        worst = 0.0
        for k in range(IVP_SEGMENTS):
            u = prob.u[k]

            def f(t: float, z: np.ndarray, u: np.ndarray = u) -> list[float]:
                v = u[min(int(t / 0.001 + 1e-9), seg - 1)]
                return [z[1], theta[0] * v - theta[1] * z[1] - theta[2] * np.sign(z[1])
                        - theta[3] * np.sin(p.eta * z[0])]

            t_eval = np.arange(seg) * 0.001
            sol = solve_ivp(f, (0.0, t_eval[-1]), x0[k], method="RK45", t_eval=t_eval, rtol=1e-9, atol=1e-12,
                            max_step=0.001)
            worst = max(worst, float(np.max(np.abs(sol.y[0] - q_kernel[k]))))
        return worst

    worst, w_ivp, _ = timed(ivp)
    per_kernel, per_ivp = w_kernel / prob.nseg, w_ivp / IVP_SEGMENTS
    print(f"one segment of {seg} samples: compiled with sensitivities {1e3 * per_kernel:.2f} ms (all "
          f"{prob.nseg} at once), solve_ivp RK45 without {1e3 * per_ivp:.0f} ms (on {IVP_SEGMENTS} of them), "
          f"{per_ivp / per_kernel:.0f}x; largest difference {worst:.1e} rad (motor)")


if __name__ == "__main__":
    main()
