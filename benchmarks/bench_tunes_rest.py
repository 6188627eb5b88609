"""Time a tune over REST (``POST /api/tunes``) beside the same tune in-process, and the server's answers meanwhile.

    python benchmarks/bench_tunes_rest.py [--budget 2000] [--seed 0]

The tune: 2,000 candidates of C1-motor's ADRC lane (10 s runs), ``lanes.adrc.omega=50:1800``,
``lanes.adrc.kp=1:1e4``, ``lanes.adrc.kd=0.5:200``, iae minimised under ``tv_u<40`` (``bench_tune.py``'s).
Timed: ``tune(..., parallel=True)`` (what ``pm1r tune`` runs, every core), ``tune(..., parallel=False)`` (what a
server's tune thread runs, one core), and the REST tune from the POST to its ``completed`` seen by polling
(every 50 ms), with ``GET /api/health`` answered meanwhile (its median and worst time: the loop stays free). Printed
beside: the machine and the load average. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_tune import SPACE, TV, machine  # noqa: E402
from fastapi.testclient import TestClient  # noqa: E402

from server.config import Settings  # noqa: E402
from server.main import create_app  # noqa: E402
from sim_core import preset  # noqa: E402
from sim_core.tune import tune  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    print(machine())
    print(f"load average before: {os.getloadavg()}")
    base = preset("C1-motor", {"duration": 10.0})
    tune(base, "adrc", SPACE, "iae", [TV], budget=16, seed=0)  # compiled once, outside the timings
    times = {}
    for parallel in (True, False):
        t0 = time.perf_counter()
        lib = tune(base, "adrc", SPACE, "iae", [TV], budget=args.budget, seed=args.seed, parallel=parallel)
        times[parallel] = time.perf_counter() - t0
    print(f"tune in-process, parallel=True (pm1r tune):       {times[True]:.2f} s, {lib.evaluations} runs")
    print(f"tune in-process, parallel=False (a server thread): {times[False]:.2f} s")
    body = {"preset": "C1-motor", "overrides": {"duration": 10.0}, "lane": "adrc",
            "params": {k: list(v) for k, v in SPACE.items()}, "objective": "iae", "constraints": ["tv_u<40"],
            "budget": args.budget, "seed": args.seed}
    with tempfile.TemporaryDirectory() as data, \
            TestClient(create_app(Settings(data_dir=Path(data), workers=1, warm_workers=False,
                                           preload_analysis=False))) as client:
        t0 = time.perf_counter()
        r = client.post("/api/tunes", json=body)
        answered = time.perf_counter() - t0
        tune_id = r.json()["id"]
        health: list[float] = []
        while True:
            h0 = time.perf_counter()
            client.get("/api/health")
            health.append(time.perf_counter() - h0)
            data_ = client.get(f"/api/tunes/{tune_id}").json()
            if data_["status"] not in ("queued", "running"):
                break
            time.sleep(0.05)
        rest = time.perf_counter() - t0
    same = data_["result"]["best"] == lib.best
    print(f"REST tune: POST answered in {answered * 1e3:.1f} ms, {data_['status']} after {rest:.2f} s "
          f"(polled every 50 ms); best as in-process: {same}")
    print(f"GET /api/health meanwhile: median {statistics.median(health) * 1e3:.1f} ms, worst "
          f"{max(health) * 1e3:.1f} ms over {len(health)}")
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
