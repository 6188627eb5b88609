"""What a class opening the Rerun viewer at once costs the server, at each bulk pace: 32 browsers fetch the
viewer's WebAssembly (gzip, uncached) from ``/rerun/`` together, while a probe asks ``/api/health`` every 50 ms
(how long a small request waits behind them: the event loop's time left for the live streams and the REST calls).

    python benchmarks/bench_bulk.py [--clients 32] [--rates inf,32,16,8] [--json out.json]

Each pace is a server of its own (``pm1r serve --rerun``, ``PM1R_BULK_MB_PER_S``), in the same run; the
yardstick is no pace at all (``inf``: every piece sent as soon as it is read). Not a test: nothing here fails on
a figure.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):  # noqa: SIM115
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


async def one_pace(rate: str, clients: int, data: Path) -> dict[str, Any]:
    port = free_port()
    env = {**os.environ, "PM1R_BULK_MB_PER_S": "100000" if rate == "inf" else rate, "PM1R_RERUN": "true",
           "PM1R_RERUN_PORT": str(free_port()), "PM1R_RERUN_WEB_PORT": str(free_port()),
           "PM1R_PRELOAD_ANALYSIS": "false", "PM1R_RESIDENT": "0"}
    proc = subprocess.Popen([sys.executable, "-m", "server.cli", "serve", "--port", str(port), "--data-dir",
                             str(data)], env=env, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    base = f"http://127.0.0.1:{port}"
    try:
        async with httpx.AsyncClient(base_url=base, timeout=120) as http:
            for _ in range(600):
                try:
                    if (await http.get("/api/health")).status_code == 200:
                        break
                except httpx.HTTPError:
                    pass
                await asyncio.sleep(0.1)
            await http.get("/rerun/re_viewer_bg.wasm")  # the copy on disk and its gzip made, once
            probe: list[float] = []
            done = asyncio.Event()

            async def prober() -> None:
                while not done.is_set():
                    t0 = time.perf_counter()
                    await http.get("/api/health")
                    probe.append((time.perf_counter() - t0) * 1000)
                    await asyncio.sleep(0.05)

            async def browser() -> tuple[float, int]:
                t0 = time.perf_counter()
                size = 0
                async with httpx.AsyncClient(base_url=base, timeout=300) as own:  # a connection of its own
                    async with own.stream("GET", "/rerun/re_viewer_bg.wasm") as r:
                        async for piece in r.aiter_raw():
                            size += len(piece)
                return time.perf_counter() - t0, size

            quiet: list[float] = []
            for _ in range(20):  # the probe alone first
                t0 = time.perf_counter()
                await http.get("/api/health")
                quiet.append((time.perf_counter() - t0) * 1000)
            c0, t0 = cpu_s(proc.pid), time.perf_counter()
            probing = asyncio.create_task(prober())
            got = await asyncio.gather(*(browser() for _ in range(clients)))
            wall = time.perf_counter() - t0
            cpu = cpu_s(proc.pid) - c0
            done.set()
            await probing
    finally:
        proc.terminate()
        proc.wait(30)
    sent = sum(size for _, size in got)
    return {"rate_mb_s": rate, "clients": clients, "mb_sent": sent / 1e6, "wall_s": wall,
            "each_s_p50": statistics.median(t for t, _ in got), "server_cpu_pct": 100 * cpu / wall,
            "server_cpu_ms_per_mb": 1000 * cpu / (sent / 1e6), "probe_quiet_p50_ms": statistics.median(quiet),
            "probe_p50_ms": statistics.median(probe), "probe_p99_ms": pct(probe, 0.99), "probes": len(probe)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=32)
    ap.add_argument("--rates", default="inf,32,16,8", help="paces [MB/s] to measure, comma-separated; inf: none")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    print(f"machine {cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
          f"load average {os.getloadavg()[0]:.2f} at start")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for rate in args.rates.split(","):
            rows.append(asyncio.run(one_pace(rate.strip(), args.clients, Path(tmp) / "data")))
            r = rows[-1]
            print(f"pace {r['rate_mb_s']:>4} MB/s: {r['clients']} browsers, {r['mb_sent']:.0f} MB in "
                  f"{r['wall_s']:.1f} s "
                  f"(each {r['each_s_p50']:.1f} s, p50); server CPU {r['server_cpu_pct']:.0f}% of a core, "
                  f"{r['server_cpu_ms_per_mb']:.1f} ms/MB; a small request meanwhile p50 {r['probe_p50_ms']:.1f} / "
                  f"p99 {r['probe_p99_ms']:.1f} ms (alone {r['probe_quiet_p50_ms']:.1f})", flush=True)
    print(f"load average {os.getloadavg()[0]:.2f} at the end")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
