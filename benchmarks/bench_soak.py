"""Soak: a real ``pm1r serve`` on loopback, a live run PATCHed 100 times a second and streams opened and closed
over and over, for an hour by default; every minute it prints the server's resident memory, open file
descriptors, event-loop tasks and open streams, the run's events and the size of its GET answer, and the p99 and
the maximum of ``GET /api/health`` over that minute.

    python benchmarks/bench_soak.py                 # an hour
    python benchmarks/bench_soak.py --minutes 2     # a short look

The p99 and the maximum are seen from this process, whose threads share one GIL: upper bounds on the server's
(the suite's ``tests/server/test_loop_lag.py`` probes from a process of its own, and takes the machine's load
out). Nothing should grow: memory and descriptors level off, tasks and streams come back to their idle counts,
and PATCHes past ``max_events`` are refused with 409 (the run's GET answer stops growing there).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

# the project first: tests/sim_core (a folder of tests) would otherwise be imported as a namespace package sim_core
sys.path[:0] = [str(Path(__file__).resolve().parent.parent)]
sys.path.append(str(Path(__file__).resolve().parent.parent / "tests"))
from support import Served  # noqa: E402
from websockets.sync.client import connect  # noqa: E402

PATCHERS = 4


def status_kib(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return -1


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=60.0)
    parser.add_argument("--patch-rate", type=float, default=100.0, help="PATCHes per second")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="pm1r-soak-"))
    srv = Served(root / "data", root / "server.log", env={"PM1R_RECORD": "false"}).start()
    assert srv.proc is not None
    pid = srv.proc.pid
    run = srv.create(preset="C1", mode="live", overrides={"duration": args.minutes * 60 + 120})
    srv.until(run["id"], ("running",))
    end = time.monotonic() + args.minutes * 60
    halt = threading.Event()
    counts = {"patch_ok": 0, "patch_409": 0, "streams": 0}
    lags: list[float] = []

    def patcher() -> None:  # one of PATCHERS, each at patch_rate / PATCHERS (a change takes ~10 ms to answer)
        period, k = PATCHERS / args.patch_rate, 0
        start = time.monotonic()
        while not halt.is_set():
            k += 1
            r = srv.http.patch(f"/api/runs/{run['id']}", json={"overrides": {"lanes.adrc.omega": 200 + k % 100}})
            counts["patch_ok" if r.status_code == 200 else "patch_409"] += 1
            halt.wait(max(0.0, start + k * period - time.monotonic()))

    def streamer() -> None:
        url = f"ws://127.0.0.1:{srv.port}/api/runs/{run['id']}/stream"
        while not halt.is_set():
            with connect(url, open_timeout=30, max_size=None) as ws:
                ws.recv(timeout=30)
            counts["streams"] += 1

    def prober() -> None:
        while not halt.is_set():
            t0 = time.perf_counter()
            srv.http.get("/api/health")
            lags.append(time.perf_counter() - t0)
            halt.wait(0.05)

    threads = [threading.Thread(target=f, daemon=True) for f in (*[patcher] * PATCHERS, streamer, prober)]
    for t in threads:
        t.start()
    print("min  rss_MB  fds  tasks  streams  events  get_kB  patches_ok  409s  streams_done  health_p99_ms"
          "  health_max_ms")
    minute = 0
    while time.monotonic() < end:
        time.sleep(min(60.0, max(0.0, end - time.monotonic())))
        minute += 1
        health = srv.http.get("/api/health").json()["workers"]
        got = srv.http.get(f"/api/runs/{run['id']}")
        window, lags[:] = list(lags), []
        p99 = float(np.quantile(window, 0.99)) * 1e3 if window else float("nan")
        worst = max(window) * 1e3 if window else float("nan")
        print(f"{minute:3d}  {status_kib(pid, 'VmRSS') / 1024:6.0f}  {len(list(Path(f'/proc/{pid}/fd').iterdir())):3d}"
              f"  {health['tasks']:5d}  {health['streams']:7d}  {len(got.json()['events']):6d}"
              f"  {len(got.content) / 1024:6.0f}  {counts['patch_ok']:10d}  {counts['patch_409']:4d}"
              f"  {counts['streams']:12d}  {p99:13.1f}  {worst:13.1f}", flush=True)
    halt.set()
    for t in threads:
        t.join(30)
    srv.http.post(f"/api/runs/{run['id']}/stop")
    srv.stop()


if __name__ == "__main__":
    main()
