"""Benchmark pm1r's engine against what a user would otherwise script, on this machine, in one process.

    python benchmarks/bench_engine.py [--quick] [--json out.json]

Measured (wall clock, ``time.perf_counter``, garbage collector off while timing):

1. One C1 run, 20 s, one ADRC lane, T_s = 1 ms, ode5: ``simulate(sc)`` and ``Run(sc, keep=False).advance()``,
   after a warm-up call that is reported on its own (numba compile or cache load). Project target: <= 2 ms.
2. A yardstick: the same loop in C (``c1_loop.c``, compiled with the system's ``cc -O2`` if there is one).
3. The same closed loop through (a) pm1r's plain-Python readable model, (b) a SciPy sampled-data loop
   (``ADRCController`` every T_s, ``solve_ivp`` RK45 over each sample with u held), (c) python-control
   (continuous ``nlsys`` plant, ``input_output_response`` over each sample). Baselines run on a shorter horizon
   where noted and are scaled linearly to 20 s; each is checked against pm1r's q on its horizon.
4. Batch throughput of ``simulate_many`` over C1 runs with varied ``lanes.adrc.omega`` in plant-steps per second
   (runs x 20,000 samples / s); building the scenarios (pydantic validation) is timed apart.
   Project target: >= 5e7 plant-steps/s on 2 cores.

Not a test: nothing here asserts a speed. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

import sim_core
from sim_core import references
from sim_core.controllers.adrc import ADRCController
from sim_core.plant import rhs

DURATION = 20.0  # s, the horizon every result is reported for
PRESET = "C1"
BASE = {"duration": DURATION, "lanes.mfc": None}
TARGET_SINGLE_S = 2e-3
C_LOOP_EXPECTED_S = 1.0e-3  # what the core's issue says a compiled C loop takes on its machine
TARGET_STEPS_PER_S = 5e7


def log(msg: str) -> None:
    print(f"  .. {msg}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------- helpers


def timed(fn: Callable[[], Any], repeats: int, budget_s: float = math.inf) -> list[float]:
    """Wall times of ``repeats`` calls (fewer if ``budget_s`` runs out, but at least one)."""
    times: list[float] = []
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
            if time.perf_counter() - start > budget_s:
                break
    finally:
        if was_enabled:
            gc.enable()
    return times


def stats(times: list[float]) -> dict[str, float]:
    return {"min_s": min(times), "median_s": statistics.median(times), "repeats": len(times)}


@contextmanager
def kernel_clock() -> Iterator[list[float]]:
    """Time every call of the kernels' entry points (``run*`` dispatchers of ``sim_core._kernel`` and
    ``sim_core._block``) made while inside: acc[0] is the kernel time of the busiest thread (batches call the
    kernels from a thread pool, ``sim_core._threads``), acc[1] the number of calls.

    Informational only: it relies on the engine looking them up as module attributes per call; if it sees no
    calls, the share is reported as n/a.
    """
    import threading

    import sim_core._block as bk
    import sim_core._kernel as kn

    acc = [0.0, 0.0]  # seconds, calls
    per_thread: dict[int, float] = {}
    lock = threading.Lock()
    originals = {(mod, name): obj for mod in (kn, bk) for name, obj in vars(mod).items()
                 if name.startswith("run") and hasattr(obj, "stats")}

    def wrap(orig: Callable[..., Any]) -> Callable[..., Any]:
        def wrapped(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return orig(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                with lock:
                    key = threading.get_ident()
                    per_thread[key] = per_thread.get(key, 0.0) + dt
                    acc[1] += 1

        return wrapped

    for (mod, name), orig in originals.items():
        setattr(mod, name, wrap(orig))
    try:
        yield acc
    finally:
        for (mod, name), orig in originals.items():
            setattr(mod, name, orig)
        acc[0] = max(per_thread.values(), default=0.0)


def numba_cache_report() -> str:
    """Cache hits / misses of the kernel's numba dispatchers so far ('miss' = it was compiled in this process)."""
    import sim_core._kernel as kn

    hits = misses = 0
    for obj in vars(kn).values():
        st = getattr(obj, "stats", None)
        if st is not None and hasattr(st, "cache_hits"):
            hits += sum(st.cache_hits.values())
            misses += sum(st.cache_misses.values())
    return f"numba cache: {hits} hit(s), {misses} miss(es); a miss = compiled in this process"


def machine() -> dict[str, Any]:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    import numba

    info: dict[str, Any] = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "numba_threads": numba.get_num_threads(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "pm1r": sim_core.__version__,
        "platform": platform.platform(),
    }
    for mod in ("scipy", "control"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = "not installed"
    try:
        info["loadavg_1min_at_start"] = os.getloadavg()[0]
    except OSError:
        info["loadavg_1min_at_start"] = float("nan")
    return info


def scenario(duration: float = DURATION, **extra: Any) -> sim_core.Scenario:
    return sim_core.preset(PRESET, {**BASE, "duration": duration, **extra})


def check_plain_loop(sc: sim_core.Scenario) -> None:
    """The hand-written baselines below model only what C1 has: no disturbance, no noise, one step per sample."""
    m = sc.measurement
    if sc.disturbance.terms() or m.noise_std or m.quantization or sc.substeps != 1 or sc.plant.output != "link":
        raise SystemExit("the baseline loops assume C1 (no disturbance/noise/quantisation, substeps 1, link output)")


def q_pm1r(duration: float) -> np.ndarray:
    sig = sim_core.simulate(scenario(duration)).lanes["adrc"].signals
    assert sig is not None
    return np.asarray(sig["q"])


# ------------------------------------------------------------------------------------------ 1. one run


def bench_single(quick: bool) -> dict[str, Any]:
    t0 = time.perf_counter()
    sc = scenario()
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = sim_core.simulate(sc)
    first = time.perf_counter() - t0
    cache = numba_cache_report()
    if not res.success:
        raise SystemExit(f"the benchmark run diverged: {res.message}")
    reps = 30 if quick else 60
    sim = stats(timed(lambda: sim_core.simulate(sc), reps, budget_s=10.0))
    adv = stats(timed(lambda: sim_core.Run(sc, keep=False).advance(), reps, budget_s=10.0))
    out: dict[str, Any] = {
        "scenario_build_s": build, "first_call_s": first, "cache": cache, "simulate": sim, "run_advance": adv,
        "samples": sc.n_samples, "metrics": res.lanes["adrc"].metrics,
    }
    for label, fn in (("simulate", lambda: sim_core.simulate(sc)),
                      ("run_advance", lambda: sim_core.Run(sc, keep=False).advance())):
        with kernel_clock() as acc:
            times = timed(fn, 20, budget_s=5.0)
        if acc[1]:
            out[f"{label}_kernel_share"] = acc[0] / sum(times)
            out[f"{label}_kernel_s"] = acc[0] / len(times)
            out[f"{label}_mean_s"] = sum(times) / len(times)
    return out


# --------------------------------------------------------------------------------------- 2. baselines


def bench_readable(horizon: float, repeats: int) -> dict[str, Any]:
    sc = scenario(horizon)
    q = np.zeros(1)

    def run() -> None:
        nonlocal q
        q = sim_core.simulate_readable(sc)["adrc"]["q"]

    times = timed(run, repeats)
    return {"horizon_s": horizon, **stats(times), "max_abs_dq": float(np.max(np.abs(q - q_pm1r(horizon))))}


def bench_c(repeats: int) -> dict[str, Any]:
    """The same loop in C (``benchmarks/c1_loop.c``, compiled here with the system's ``cc -O2``): the yardstick
    the core's issue names. Fed pm1r's packed constants; its q is checked against pm1r's."""
    import ctypes
    import shutil
    import subprocess
    import tempfile

    from sim_core import Run, batch
    from sim_core import _kernel as kn
    from sim_core import _laws as lw

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return {"skipped": "no C compiler (cc) on this machine"}
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "c1_loop.c")
    lib = os.path.join(tempfile.mkdtemp(prefix="pm1r-bench-"), "c1_loop.so")
    done = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", lib, src, "-lm"], capture_output=True, text=True)
    if done.returncode != 0:
        return {"skipped": f"{cc} failed: {done.stderr.strip()[:200]}"}
    fn = ctypes.CDLL(lib).c1_loop
    fn.restype = ctypes.c_double
    sc = scenario()
    run = Run(sc)
    p = run._pack.P[0]
    cst = p[kn.P_CST : kn.P_CST + lw.NC]
    if run._pack.LC[0].any() or p[kn.P_FRIC] != 0.0 or p[kn.P_NOBS] != 3:
        return {"skipped": "the C loop is written for C1's forward-Euler ESO and sign() friction"}
    c = np.array([cst[lw.C_KV], cst[lw.C_BETA], cst[lw.C_GAMMA], cst[lw.C_DELTA], cst[lw.C_ETA]])
    tab = int(p[kn.P_TAB])
    A = np.ascontiguousarray(batch._TA[tab]).ravel()
    B = np.ascontiguousarray(batch._TB[tab])
    n = sc.n_samples
    ref = np.ascontiguousarray(batch.sample_inputs(sc, batch.sample_times(0, n, sc.ts))[0])
    phi = np.ascontiguousarray(run._pack.PHI[0, :3, :3])
    gam = np.ascontiguousarray(run._pack.GAM[0, :3])
    lp = np.ascontiguousarray(run._pack.LP[0, :3])
    q = np.empty(n)
    ise = ctypes.c_double()
    dbl = ctypes.c_double

    def ptr(a: np.ndarray) -> Any:
        return a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

    args = (ctypes.c_int(n), dbl(sc.ts), ptr(c), ptr(A), ptr(B), ptr(ref), ptr(phi), ptr(gam), ptr(lp),
            dbl(p[kn.P_KP]), dbl(p[kn.P_KD]), dbl(p[kn.P_B]), dbl(p[kn.P_UMAX]), dbl(p[kn.P_OUTG]), ptr(q),
            ctypes.byref(ise))
    fn(*args)
    times = timed(lambda: fn(*args), repeats, budget_s=10.0)
    return {**stats(times), "cc": cc, "max_abs_dq": float(np.max(np.abs(q - q_pm1r(DURATION))))}


def bench_scipy(horizon: float, repeats: int) -> dict[str, Any]:
    try:
        import scipy
        from scipy.integrate import solve_ivp
    except ImportError as exc:
        return {"skipped": f"scipy not importable ({exc}); pip install scipy"}
    sc = scenario(horizon)
    check_plain_loop(sc)
    p, lane, ts, n = sc.plant, sc.lanes["adrc"], sc.ts, sc.n_samples
    u_max = math.inf if p.u_max is None else p.u_max
    tk = np.arange(n) * ts
    ref = references.evaluate(sc.reference, tk)
    q = np.zeros(n)
    nfev = 0

    def run() -> None:
        # The loop as a researcher would script it: controller at the samples, the ODE solver in between.
        nonlocal nfev
        nfev = 0
        ctrl = ADRCController(lane, ts)
        x = np.array([p.qm0, p.dqm0, 0.0])
        for k in range(n):
            y = p.out_gain * x[0]
            q[k] = y
            u, _u_cmd, _d_hat = ctrl.step(y, ref[0, k], ref[1, k], ref[2, k], u_max)
            sol = solve_ivp(rhs, (tk[k], tk[k] + ts), x, method="RK45", rtol=1e-8, args=(np.array([u, 0.0]), p))
            x = sol.y[:, -1]
            nfev += sol.nfev

    times = timed(run, repeats)
    return {"horizon_s": horizon, **stats(times), "max_abs_dq": float(np.max(np.abs(q - q_pm1r(horizon)))),
            "rhs_evals_per_sample": nfev / n, "version": scipy.__version__}


def bench_control(horizon: float, repeats: int) -> dict[str, Any]:
    try:
        import control as ct
    except ImportError as exc:
        return {"skipped": f"python-control not importable ({exc}); pip install control"}
    sc = scenario(horizon)
    check_plain_loop(sc)
    p, lane, ts, n = sc.plant, sc.lanes["adrc"], sc.ts, sc.n_samples
    u_max = math.inf if p.u_max is None else p.u_max

    def plant_upd(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return rhs(t, x, np.array([u[0], 0.0]), p)

    def plant_out(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        return np.array([p.out_gain * x[0]])

    plant = ct.nlsys(plant_upd, plant_out, inputs=["v"], outputs=["y"], states=["qm", "dqm", "E"], name="plant")

    # First what a user would try: the ESO + control law as a discrete nlsys (dt = T_s), closed with the plant.
    eso = ADRCController(lane, ts).eso
    o = eso.Phi.shape[0]

    def ctrl_upd(t: float, x: np.ndarray, u: np.ndarray, params: Any) -> np.ndarray:
        y, r, dr, ddr = u
        xc = x[:o] + eso.Lc * (y - x[0])
        u_cmd = (ddr + lane.kp * (r - y) + lane.kd * (dr - xc[1]) - xc[2]) / lane.beta_hat
        v = min(max(u_cmd, -u_max), u_max)
        return np.concatenate([eso.Phi @ xc + eso.Gamma * v + eso.Lp * (y - xc[0]), [v]])

    ctrl_sys = ct.nlsys(ctrl_upd, lambda t, x, u, params: x[o:], inputs=["y", "r", "dr", "ddr"], outputs=["v"],
                        states=o + 1, dt=ts, name="ctrl")
    why = "a mixed continuous/discrete interconnection worked (unexpected; still timed per sample)"
    try:
        ct.interconnect([plant, ctrl_sys], inplist=["ctrl.r", "ctrl.dr", "ctrl.ddr"], outlist=["plant.y"])
    except Exception as exc:  # report whatever python-control says
        why = (f"control.interconnect(continuous plant, discrete controller) -> {type(exc).__name__}: {exc}; "
               "so the sampled loop is a Python loop with one input_output_response per sample")

    tk = np.arange(n) * ts
    ref = references.evaluate(sc.reference, tk)
    q = np.zeros(n)
    kw = {"rtol": 1e-8}

    def run() -> None:
        c = ADRCController(lane, ts)
        x = np.array([p.qm0, p.dqm0, 0.0])
        for k in range(n):
            y = p.out_gain * x[0]
            q[k] = y
            u, _u_cmd, _d_hat = c.step(y, ref[0, k], ref[1, k], ref[2, k], u_max)
            resp = ct.input_output_response(plant, [tk[k], tk[k] + ts], [u, u], x, solve_ivp_method="RK45",
                                            solve_ivp_kwargs=kw)
            x = resp.states[:, -1]

    times = timed(run, repeats)
    return {"horizon_s": horizon, **stats(times), "max_abs_dq": float(np.max(np.abs(q - q_pm1r(horizon)))),
            "how": why, "version": ct.__version__}


# -------------------------------------------------------------------------------------------- 3. batch


def bench_batch(n_runs: int, quick: bool) -> dict[str, Any]:
    omegas = np.linspace(100.0, 600.0, n_runs)
    t0 = time.perf_counter()
    scenarios = [scenario(**{"lanes.adrc.omega": float(w)}) for w in omegas]
    build = time.perf_counter() - t0
    steps = sum(sc.n_samples for sc in scenarios)

    t0 = time.perf_counter()
    sim_core.simulate_many(scenarios[:4])
    first = time.perf_counter() - t0
    cache = numba_cache_report()

    runs: list[float] = []
    kernel: list[float] = []
    results: list[sim_core.Result] = []
    for _ in range(2 if quick else 3):
        with kernel_clock() as acc:
            t0 = time.perf_counter()
            results = sim_core.simulate_many(scenarios)
            runs.append(time.perf_counter() - t0)
        if acc[1]:
            kernel.append(acc[0])
        if sum(runs) > 30.0:  # keep the whole script under 3 minutes on a slow machine
            break
    n_ok = sum(r.success for r in results)

    # serial vs parallel on the same tenth of the runs (best of 2 each): how well the cores are used
    sub = scenarios[: max(n_runs // 10, 2)]
    sub_serial = min(timed(lambda: sim_core.simulate_many(sub, parallel=False), 2))
    sub_parallel = min(timed(lambda: sim_core.simulate_many(sub, parallel=True), 2))
    serial_rate = sum(sc.n_samples for sc in sub) / sub_serial
    # the same tenth through the one-lane-at-a-time kernel alone (what batches ran before the SIMD blocks)
    import sim_core._block as bk

    block_keys = bk.block_keys
    bk.block_keys = lambda P: [None] * len(P)  # type: ignore[assignment]
    try:
        sim_core.simulate_many(sub[:2])
        lane_only = min(timed(lambda: sim_core.simulate_many(sub, parallel=True), 2))
    finally:
        bk.block_keys = block_keys
    lane_rate = sum(sc.n_samples for sc in sub) / lane_only

    best = min(runs)
    out: dict[str, Any] = {
        "runs": n_runs, "plant_steps": steps, "scenario_build_s": build, "first_call_s": first, "cache": cache,
        "times_s": runs, "best_s": best, "median_s": statistics.median(runs), "steps_per_s": steps / best,
        "serial_steps_per_s": serial_rate, "serial_runs": len(sub), "parallel_speedup": sub_serial / sub_parallel,
        "lane_kernel_steps_per_s": lane_rate, "block_speedup": lane_only / sub_parallel,
        "completed": n_ok,
    }
    if len(kernel) == len(runs):
        out["kernel_share"] = kernel[runs.index(best)] / best
    return out


# -------------------------------------------------------------------------------------------- report


def fmt_t(s: float) -> str:
    if s < 1e-6:
        return f"{s * 1e9:8.1f} ns"
    if s < 1e-3:
        return f"{s * 1e6:8.1f} us"
    if s < 1.0:
        return f"{s * 1e3:8.2f} ms"
    return f"{s:8.2f} s "


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter baselines, 1,000 batch runs")
    ap.add_argument("--json", metavar="PATH", help="also write the results as JSON")
    args = ap.parse_args(argv)
    quick: bool = args.quick
    t_script = time.perf_counter()

    info = machine()
    log("single run (first call compiles or loads the numba cache)")
    single = bench_single(quick)
    ref_s = single["simulate"]["median_s"]
    log("the same loop in C")
    c_loop = bench_c(30 if quick else 60)

    log("readable model")
    readable = bench_readable(2.0 if quick else DURATION, 2 if quick else 3)
    log("scipy solve_ivp loop")
    scipy_r = bench_scipy(2.0 if quick else DURATION, 1 if quick else 2)
    log("python-control loop")
    control_r = bench_control(0.5 if quick else 4.0, 1 if quick else 2)
    n_batch = 1_000 if quick else 10_000
    log(f"batch of {n_batch} runs")
    batch = bench_batch(n_batch, quick)

    # ------------------------------------------------------------------ print
    w = 78
    print("=" * w)
    print(f"pm1r engine benchmark{' (--quick)' if quick else ''}")
    print("=" * w)
    print(f"CPU      {info['cpu']}")
    print(f"cores    {info['cores']} (os.cpu_count), numba threads {info['numba_threads']}")
    print(f"python   {info['python']}   numpy {info['numpy']}   numba {info['numba']}   "
          f"scipy {info['scipy']}   control {info['control']}")
    print(f"platform {info['platform']}")
    la = info["loadavg_1min_at_start"]
    note = "  <- other work was running: timings are pessimistic" if la > 0.5 else ""
    print(f"load     {la:.2f} (1-min load average at start){note}")

    print()
    print(f"1. one run: {PRESET}, {DURATION:g} s, 1 ADRC lane, Ts = 1 ms, ode5 ({single['samples']} samples)")
    print("-" * w)
    print(f"   scenario build (preset + validation)        {fmt_t(single['scenario_build_s'])}")
    print(f"   first call incl. compile/cache load          {fmt_t(single['first_call_s'])}   [{single['cache']}]")
    for key, label in (("simulate", "simulate(sc)"), ("run_advance", "Run(sc, keep=False).advance()")):
        s = single[key]
        ok = "meets" if s["median_s"] <= TARGET_SINGLE_S else "MISSES"
        print(f"   {label:<34} min {fmt_t(s['min_s'])}  median {fmt_t(s['median_s'])}  "
              f"(n={s['repeats']}; {ok} the <= 2 ms target)")
        if f"{key}_kernel_share" in single:
            kern, mean = fmt_t(single[key + "_kernel_s"]), fmt_t(single[key + "_mean_s"])
            print(f"   {'':<34} 2nd pass: kernel {kern} of {mean} mean "
                  f"({100 * single[key + '_kernel_share']:.0f} %); the rest is Python around it")
    print(f"   per sample (simulate median)                {fmt_t(ref_s / single['samples'])}")
    if "skipped" in c_loop:
        print(f"   C loop yardstick: skipped ({c_loop['skipped']})")
    else:
        print(f"   C loop yardstick (benchmarks/c1_loop.c, {os.path.basename(c_loop['cc'])} -O2, glibc sin): "
              f"min {fmt_t(c_loop['min_s'])}  median {fmt_t(c_loop['median_s'])}")
        ratio = ref_s / c_loop["median_s"]
        ok = "meets" if ratio <= TARGET_SINGLE_S / C_LOOP_EXPECTED_S else "MISSES"
        print(f"   {'':<34} pm1r simulate takes {ratio:.2f}x its time ({ok} the target's ratio: 2 ms where a "
              f"C loop takes {C_LOOP_EXPECTED_S * 1e3:.1f} ms); max|q_C - q_pm1r| = {c_loop['max_abs_dq']:.1e} rad")

    print()
    print(f"2. the same closed loop, other ways (time per {DURATION:g} s run; speed-up = baseline / pm1r simulate "
          "median)")
    print("-" * w)
    print(f"   {'way':<44}{'per 20 s run':>14}{'speed-up':>11}   max|q - q_pm1r|")
    print(f"   {'pm1r simulate(sc)':<44}{fmt_t(ref_s):>14}{'1x':>11}")
    rows = (
        ("pm1r simulate_readable (plain Python)", readable),
        ("SciPy: ADRCController + solve_ivp RK45/sample", scipy_r),
        ("python-control: input_output_response/sample", control_r),
    )
    for label, r in rows:
        if "skipped" in r:
            print(f"   {label:<44}  skipped: {r['skipped']}")
            continue
        per20 = r["median_s"] * DURATION / r["horizon_s"]
        r["per_20s_s"] = per20
        r["speedup"] = per20 / ref_s
        scaled = "" if r["horizon_s"] >= DURATION else f"  [scaled from {r['horizon_s']:g} s]"
        print(f"   {label:<44}{fmt_t(per20):>14}{r['speedup']:>10.0f}x   {r['max_abs_dq']:.1e} rad{scaled}")
    print("   (median of the repeats; SciPy/control use rtol = 1e-8 and solve_ivp's default atol = 1e-6;")
    if "rhs_evals_per_sample" in scipy_r:
        print(f"    solve_ivp made {scipy_r['rhs_evals_per_sample']:.1f} rhs calls per 1 ms sample, pm1r's ode5 6)")
    else:
        print("    pm1r's ode5 makes 6 rhs calls per sample)")
    if "how" in control_r:
        print(f"   python-control: {control_r['how']}")

    print()
    print(f"3. batch: simulate_many, {batch['runs']} {PRESET} runs x {DURATION:g} s, lanes.adrc.omega = "
          "linspace(100, 600)")
    print("-" * w)
    print(f"   scenario list build (pydantic, excluded)    {fmt_t(batch['scenario_build_s'])}"
          f"   ({batch['scenario_build_s'] / batch['runs'] * 1e6:.0f} us per scenario)")
    print(f"   first call (4 runs) incl. compile/cache load {fmt_t(batch['first_call_s'])}   "
          f"[{batch['cache']}, cumulative]")
    times = ", ".join(f"{t:.2f}" for t in batch["times_s"])
    print(f"   simulate_many wall time                     {fmt_t(batch['best_s'])}   (best of [{times}] s)")
    if "kernel_share" in batch:
        print(f"   {'':<44}of which compiled kernel {100 * batch['kernel_share']:.0f} %")
    ok = "meets" if batch["steps_per_s"] >= TARGET_STEPS_PER_S else "MISSES"
    print(f"   throughput                                  {batch['steps_per_s']:.3g} plant-steps/s on "
          f"{info['cores']} cores, {info['numba_threads']} numba threads ({ok} the >= 5e7 target)")
    print(f"   parallel=False on {batch['serial_runs']} of the runs            "
          f"{batch['serial_steps_per_s']:.3g} plant-steps/s; parallel speed-up on them "
          f"{batch['parallel_speedup']:.2f}x")
    print(f"   lane kernel only, on the same runs          {batch['lane_kernel_steps_per_s']:.3g} plant-steps/s; "
          f"the SIMD blocks are {batch['block_speedup']:.2f}x faster")
    print(f"   runs completed (not diverged)               {batch['completed']} / {batch['runs']}")
    total = time.perf_counter() - t_script
    try:
        info["loadavg_1min_at_end"] = os.getloadavg()[0]
    except OSError:
        info["loadavg_1min_at_end"] = float("nan")
    print()
    print(f"total benchmark time {total:.1f} s; 1-min load average at end {info['loadavg_1min_at_end']:.2f} "
          f"(this script keeps {info['numba_threads']} cores busy in the batch)")

    if args.json:
        payload = {"machine": info, "single": single, "c_loop": c_loop, "readable": readable, "scipy": scipy_r,
                   "control": control_r, "batch": batch, "quick": quick, "total_s": total}
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=2, default=float)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
