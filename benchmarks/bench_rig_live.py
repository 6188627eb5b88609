"""What the server's rig worker costs beside ``pm1r run --rig``: the same sessions through both.

    python benchmarks/bench_rig_live.py [--seconds 2] [--json out.json]

Against a ``pm1r rig`` subprocess on loopback UDP, C1's ADRC lane for ``--seconds`` simulated seconds, twice each:
through ``server.rig.drive.drive`` (``pm1r run --rig``: the yardstick) and through the server's rig worker
(``server.workers.rig_job.RigJob``: the same exchange, plus once a frame the simulated run advanced by the same
samples and one ``Samples`` sent down a pipe, and the lane report with its metrics thread). In lockstep: samples
a second (the exchange's cost, the rig's clock aside); in real time at 1 kHz: deadline misses and round trips.
The machine and its load average before and after are printed: on a shared machine the real-time figures say
as much of the load as of pm1r.

Not a test: nothing here asserts a time. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import threading
import time
from multiprocessing import Pipe
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import sim_core  # noqa: E402
from server.rig.drive import drive  # noqa: E402
from server.rig.link import parse_address  # noqa: E402
from server.workers.protocol import Ended, RigSpec, Samples, Start  # noqa: E402
from server.workers.rig_job import RigJob  # noqa: E402


class Rig:
    def __init__(self, args: list[str]) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO), "PM1R_RESIDENT": "0"}
        self.proc = subprocess.Popen([sys.executable, "-m", "server.cli", "rig", "--udp", "127.0.0.1:0", "--preset",
                                      "C1", *args], cwd=REPO, env=env, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.address = ""
        while not self.address:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError("pm1r rig did not start")
            if line.startswith("listening on "):
                self.address = line.strip().removeprefix("listening on ")
        threading.Thread(target=self.proc.stdout.read, daemon=True).start()

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def by_drive(sc: sim_core.Scenario, address: str) -> dict[str, Any]:
    t0 = time.perf_counter()
    run = drive(sc, "adrc", parse_address(address), timeout=5.0)
    wall = time.perf_counter() - t0
    return {"samples": run.done, "wall_s": wall, "samples_per_s": run.done / wall, "misses": run.misses,
            "rtt_ms": {k: v * 1e3 for k, v in run.rtt_summary().items()}}


def by_worker(sc: sim_core.Scenario, address: str) -> dict[str, Any]:
    cmd_r, _cmd_w = Pipe(duplex=False)
    out_r, out_w = Pipe(duplex=False)
    got: list[Any] = []

    def drain() -> None:
        while True:
            msg = out_r.recv()
            got.append(msg)
            if isinstance(msg, Ended):
                return

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    start = Start("0123456789abcdef", sc, sim_core.Limits(), "live", frame_rate=30.0,
                  rig=RigSpec("adrc", address, 5.0))
    t0 = time.perf_counter()
    RigJob(start, cmd_r, out_w).execute()
    wall = time.perf_counter() - t0
    reader.join(10)
    end = next(m for m in got if isinstance(m, Ended))
    rig = next(m.rig for m in reversed(got) if isinstance(m, Samples) and m.rig is not None)
    rtt = {k: (v or float("nan")) * 1e3 for k, v in rig.summary["rtt_s"].items()}
    frames = sum(isinstance(m, Samples) for m in got)
    return {"status": end.status, "samples": rig.summary["samples"], "wall_s": wall,
            "samples_per_s": rig.summary["samples"] / wall, "misses": rig.summary["misses"], "rtt_ms": rtt,
            "frames": frames}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    load_before = os.getloadavg()
    sc = sim_core.preset("C1", {"duration": args.seconds})
    sim_core.simulate(sc)  # (the kernel loaded before anything is timed)
    out: dict[str, dict[str, Any]] = {}
    for mode, rig_args in (("lockstep", ["--lockstep"]), ("real time", [])):
        rig = Rig(rig_args)
        try:
            out[mode] = {"pm1r run --rig (yardstick)": by_drive(sc, rig.address),
                         "server rig worker": by_worker(sc, rig.address)}
        finally:
            rig.close()
    load_after = os.getloadavg()
    machine = {"python": platform.python_version(), "machine": platform.machine(), "cores": os.cpu_count(),
               "load_before": load_before, "load_after": load_after}
    print(f"machine: {machine['machine']}, {machine['cores']} cores, Python {machine['python']}, load average "
          f"{load_before[0]:.2f} before, {load_after[0]:.2f} after")
    for mode, rows in out.items():
        print(f"\n{mode}, C1 adrc for {args.seconds:g} s:")
        for name, s in rows.items():
            r = s["rtt_ms"]
            print(f"  {name:28s} {s['samples']} samples in {s['wall_s']:.3f} s ({s['samples_per_s']:.0f}/s), "
                  f"deadline misses {s['misses']}, round trip median {r['median']:.3f} ms, p99 {r['p99']:.3f} ms, "
                  f"max {r['max']:.3f} ms" + (f", {s['frames']} frames" if "frames" in s else ""))
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": machine, "sessions": out}, indent=2) + "\n")


if __name__ == "__main__":
    main()
