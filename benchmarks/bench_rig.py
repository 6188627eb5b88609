"""What a rig sample costs: the plant's step readable and compiled, each lane's controller, and a session.

    python benchmarks/bench_rig.py [--samples 2000] [--seconds 2] [--json out.json]

Per-sample costs (the best of three rounds of ``--samples`` samples, in microseconds): the readable plant step
(``sim_core.stepper.PlantStepper``: ``plant.rhs`` and ``solvers.rk_step``), the compiled one the rig uses
(``CompiledPlant``, the lane kernel's step), and each lane's readable controller (``lane_controller``), beside
the yardstick of the compiled kernel's whole loop per sample and lane (``simulate`` of a 20 s run). Then two
sessions of ``pm1r run --rig`` against a ``pm1r rig`` subprocess on loopback UDP: in lockstep (samples a
second) and in real time at the scenario's 1 kHz (deadline misses, round trips). The machine and its load
average before and after are printed: on a shared machine the real-time figures say as much of the load as
of pm1r.

Not a test: nothing here asserts a time. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import sim_core  # noqa: E402
from sim_core.controllers import CONTROLLERS  # noqa: E402
from sim_core.stepper import CompiledPlant, PlantStepper, lane_controller  # noqa: E402


def per_sample(fn: Any, n: int) -> float:
    """The best of three rounds of ``n`` calls, per call [us]."""
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def step_costs(preset: str, n: int) -> dict[str, float]:
    sc = sim_core.preset(preset)
    out: dict[str, float] = {}
    for name, cls in (("plant readable", PlantStepper), ("plant compiled", CompiledPlant)):
        plant = cls(sc)
        plant.step(0.0)

        def step(plant: PlantStepper = plant) -> None:
            plant.measure()
            plant.step(1.0)

        out[name] = per_sample(step, n)
    for lane in ("adrc", "mfc", "pd"):
        cfg = sc.lanes[lane] if lane in sc.lanes else CONTROLLERS[lane]()
        ctrl = lane_controller(cfg, sc.ts)
        out[f"controller {lane}"] = per_sample(lambda ctrl=ctrl: ctrl.step(0.1, 0.2, 0.0, 0.0, 12.0), n)
    long = sim_core.preset(preset, {"duration": 20.0})
    sim_core.simulate(long)
    t0 = time.perf_counter()
    sim_core.simulate(long)
    out["yardstick: kernel loop per lane"] = (time.perf_counter() - t0) / long.n_samples / len(long.lanes) * 1e6
    return out


def session(preset: str, seconds: float, rig_args: list[str]) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "PM1R_RESIDENT": "0"}
    rig = subprocess.Popen([sys.executable, "-m", "server.cli", "rig", "--udp", "127.0.0.1:0", "--preset", preset,
                            *rig_args], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
    assert rig.stdout is not None
    try:
        address = ""
        while not address:
            line = rig.stdout.readline()
            if not line:
                raise RuntimeError("pm1r rig did not start")
            if line.startswith("listening on "):
                address = line.strip().removeprefix("listening on ")
        from server.rig.drive import drive
        from server.rig.link import parse_address

        sc = sim_core.preset(preset, {"duration": seconds})
        run = drive(sc, "adrc", parse_address(address), timeout=5.0)
        return {"samples": run.done, "wall_s": run.wall, "samples_per_s": run.done / run.wall,
                "misses": run.misses, "lost": run.lost, "rtt_ms": {k: v * 1e3 for k, v in run.rtt_summary().items()}}
    finally:
        rig.terminate()
        rig.wait(10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    load_before = os.getloadavg()
    costs = {p: step_costs(p, args.samples) for p in ("C1", "demo")}
    sessions = {"lockstep": session("C1", args.seconds, ["--lockstep"]),
                "real time": session("C1", args.seconds, [])}
    load_after = os.getloadavg()
    machine = {"python": platform.python_version(), "machine": platform.machine(), "cores": os.cpu_count(),
               "processor": platform.processor() or platform.uname().machine,
               "load_before": load_before, "load_after": load_after}
    print(f"machine: {machine['machine']}, {machine['cores']} cores, Python {machine['python']}, load average "
          f"{load_before[0]:.2f} before, {load_after[0]:.2f} after")
    for preset, rows in costs.items():
        print(f"\nper sample, {preset} (ts = 1 ms: a real-time rig has 1000 us):")
        for name, us in rows.items():
            print(f"  {name:34s} {us:8.1f} us")
    for name, s in sessions.items():
        r = s["rtt_ms"]
        print(f"\nsession, {name}, C1 adrc for {args.seconds:g} s: {s['samples']} samples in {s['wall_s']:.3f} s "
              f"({s['samples_per_s']:.0f}/s), deadline misses {s['misses']}, lost {s['lost']}, round trip median "
              f"{r['median']:.3f} ms, p99 {r['p99']:.3f} ms, max {r['max']:.3f} ms")
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": machine, "per_sample_us": costs, "sessions": sessions},
                                        indent=2) + "\n")


if __name__ == "__main__":
    main()
