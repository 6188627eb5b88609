"""A student's fair share in class mode (docs/limits.md, "A student's share"), measured in one process:

    python benchmarks/bench_fair_share.py [--burst 8] [--large 20000] [--idle-runs 256]

- **analysis burst**: one student sends ``--burst`` heavy analyses at once (the demo with 1000-sample windows, 2000
  frequencies): how many are answered 200 and 409, and the wall time of the burst against one analysis alone.
- **small sweep behind a large one**: student A's sweep of ``--large`` demo runs starts, then student B's of 3 runs:
  the time B waits to complete, and how far A had got (every sweep in the server's process, on every core).
- **idle pass**: one pass of the idle watcher over ``--idle-runs`` live runs of students (objects standing for
  them; nothing simulates), the median of 200 passes.

Prints the load average beside. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import statistics
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from types import SimpleNamespace
from typing import Any

with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient

from server.config import Settings
from server.main import create_app
from server.services.runs import RunManager

TOKEN = "bench-teacher"
TEACHER = {"Authorization": f"Bearer {TOKEN}"}
HEAVY = {"preset": "demo", "overrides": {"lanes.mfc.window": 1000, "lanes.pd.window": 1000},
         "omega": [10 ** (k / 700) for k in range(2000)]}  # 1 to 720 rad/s


def students(client: TestClient, n: int) -> list[dict[str, str]]:
    code = client.post("/api/classes", json={"name": "bench"}, headers=TEACHER).json()["code"]
    tokens = [client.post("/api/join", json={"code": code, "name": f"s{i}"}).json()["token"] for i in range(n)]
    return [{"Authorization": f"Bearer {token}"} for token in tokens]


def analysis_burst(client: TestClient, who: dict[str, str], burst: int) -> None:
    client.post("/api/analysis", json=HEAVY, headers=who)  # warm-up (python-control's import, caches)
    t0 = time.perf_counter()
    r = client.post("/api/analysis", json=HEAVY, headers=who)
    assert r.status_code == 200, r.text
    alone = time.perf_counter() - t0
    with ThreadPoolExecutor(burst) as pool:
        t0 = time.perf_counter()
        codes = list(pool.map(lambda _: client.post("/api/analysis", json=HEAVY, headers=who).status_code,
                              range(burst)))
        wall = time.perf_counter() - t0
    print(f"analysis burst of {burst}: {codes.count(200)} x 200, {codes.count(409)} x 409 in {wall:.2f} s "
          f"(one alone: {alone:.2f} s)")


def sweep_wait(client: TestClient, a: dict[str, str], b: dict[str, str], large: int) -> None:
    body: dict[str, Any] = {"preset": "demo", "monte_carlo": ["plant.J=rel:0.2"], "samples": large}
    big = client.post("/api/sweeps", json=body, headers=a).json()["id"]
    while client.get(f"/api/sweeps/{big}", headers=a).json()["done"] == 0:
        time.sleep(0.05)
    t0 = time.perf_counter()
    small = client.post("/api/sweeps", json={**body, "samples": 3}, headers=b).json()["id"]
    while client.get(f"/api/sweeps/{small}", headers=b).json()["status"] != "completed":
        time.sleep(0.02)
    waited = time.perf_counter() - t0
    state = client.get(f"/api/sweeps/{big}", headers=a).json()
    print(f"3-run sweep behind a {large}-run one: completed in {waited:.2f} s; the large one {state['status']} at "
          f"{state['done']}/{state['total']} runs")
    t0 = time.perf_counter()
    while (state := client.get(f"/api/sweeps/{big}", headers=a).json())["status"] == "running":
        time.sleep(0.2)
    print(f"the large one {state['status']} {time.perf_counter() - t0:.1f} s later "
          f"({state['total']} runs, {state.get('elapsed') or 0:.1f} s running)")


def idle_pass(n: int) -> None:
    async def main() -> None:
        manager = RunManager(Settings(data_dir=Path(tempfile.mkdtemp())), store=None)  # type: ignore[arg-type]
        manager.loop = asyncio.get_running_loop()
        for i in range(n):
            run = SimpleNamespace(id=f"{i:016x}", mode="live", finished_state=False, owner=f"student:{i % 32}",
                                  status="paused" if i % 3 == 0 else "running",
                                  publisher=SimpleNamespace(subscribers={1} if i % 2 else set()))
            manager.active[run.id] = run  # type: ignore[assignment]
        times = []
        for _ in range(200):
            t0 = time.perf_counter()
            manager.check_idle()
            times.append(time.perf_counter() - t0)
        print(f"idle pass over {n} live runs: median {statistics.median(times) * 1e6:.0f} us, "
              f"max {max(times) * 1e6:.0f} us")

    asyncio.run(main())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--burst", type=int, default=8)
    ap.add_argument("--large", type=int, default=20_000)
    ap.add_argument("--idle-runs", type=int, default=256)
    args = ap.parse_args()
    print(f"load average at the start: {os.getloadavg()[0]:.1f} ({os.cpu_count()} cores)")
    idle_pass(args.idle_runs)
    settings = Settings(data_dir=Path(tempfile.mkdtemp()), teacher_token=TOKEN, workers=1, warm_workers=False,
                        sweep_inline_samples=10**12, max_student_sweep_runs=max(args.large, 3))
    with TestClient(create_app(settings)) as client:
        a, b = students(client, 2)
        analysis_burst(client, a, args.burst)
        sweep_wait(client, a, b, args.large)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
