"""The server's memory with a class's live runs: ``--runs`` live runs of the demo (one per student) of ``--duration``
simulated seconds each at ``--rate`` times real time, on a real ``pm1r serve``; its peak resident memory.

    python benchmarks/bench_class_memory.py [--mode class|solo] [--runs 32] [--duration 1800] [--rate 30]
                                            [--window-mb 32] [--export]

``--mode class`` (the default): the server has a teacher token; the teacher makes a class, ``--runs`` students
join it with its code, and each creates their own run with their own token and watches it on a WebSocket of its
own (the token on the handshake, as a script does; a student's unwatched run would be ended by the idle rule), as
a class of browsers does. ``--mode solo``: anonymous runs, no streams.

The server is started on a fresh data directory (recordings off: they cost the workers' CPU, not the server's
memory), warmed up with one short run saved and exported (pyarrow's modules and allocator arenas are paid once, not
per run), and its resident memory (VmRSS, ``/proc``) is sampled every 50 ms from then until every run is saved.
The runs' files are deleted once all are saved, but the first (exported with ``--export``); a run's
checkpoint parts and its file take 0.45 MB per simulated second on the disk while it runs (26 GB for 32 runs of
30 minutes). Printed: the idle and peak RSS, the peak's growth per run, the simulated seconds reached, the wall
time, and the growth the unbounded buffer would have had (0.45 MB per simulated second per run, as measured with
``--window-mb 100000``: every sample kept, as before ``live_window_mb``). ``--export``: then one run's signals are
exported as CSV, JSON and Parquet in turn, and each export's peak growth printed. The load average is printed:
the machine may be shared. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import secrets
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
from websockets.asyncio.client import connect

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from support import Served  # noqa: E402  (the suite's own ``pm1r serve`` in a subprocess)

PER_SECOND_MB = 0.45  # what an unbounded buffer held per simulated second of the demo's three lanes


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


class Peak:
    """A process's highest resident memory, sampled every 50 ms in a thread."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.start = self.peak = rss_mib(pid)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(0.05):
            self.peak = max(self.peak, rss_mib(self.pid))

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.peak


class Watchers:
    """One WebSocket per run, each with its student's token on the handshake, read to the run's end (frames
    counted, not kept), in an event loop of their own thread."""

    def __init__(self, base: str, runs: list[tuple[str, dict[str, str]]]) -> None:
        self.frames = 0
        self.ended: list[str] = []
        self.errors: list[str] = []
        self._thread = threading.Thread(target=asyncio.run, args=(self._all(base, runs),), daemon=True)
        self._thread.start()

    async def _all(self, base: str, runs: list[tuple[str, dict[str, str]]]) -> None:
        await asyncio.gather(*(self._one(base, run_id, headers) for run_id, headers in runs))

    async def _one(self, base: str, run_id: str, headers: dict[str, str]) -> None:
        url = f"ws://{base.removeprefix('http://')}/api/runs/{run_id}/stream"
        try:
            async with connect(url, max_size=None, open_timeout=60, additional_headers=headers) as ws:
                async for message in ws:
                    self.frames += 1
                    if isinstance(message, str) and '"type":"end"' in message.replace(" ", ""):
                        self.ended.append(run_id)
                        return
        except Exception as exc:  # (counted: the others go on)
            self.errors.append(f"{run_id}: {type(exc).__name__}: {exc}")

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


def enrol(srv: Served, teacher: dict[str, str], n: int) -> list[dict[str, str]]:
    """A class made by the teacher and ``n`` students joined with its code: each student's headers."""
    r = srv.http.post("/api/classes", json={"name": "class memory"}, headers=teacher)
    assert r.status_code == 201, r.text
    code = r.json()["code"]
    out = []
    for i in range(n):
        while True:
            r = srv.http.post("/api/join", json={"code": code, "name": f"Student {i + 1:02d}"})
            if r.status_code == 429 and "retry-after" in r.headers:  # (the bound on joining: wait as told)
                time.sleep(float(r.headers["retry-after"]))
                continue
            break
        assert r.status_code == 201, r.text
        out.append({"Authorization": f"Bearer {r.json()['token']}"})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("class", "solo"), default="class")
    ap.add_argument("--runs", type=int, default=32)
    ap.add_argument("--duration", type=float, default=1800.0, help="simulated seconds per run")
    ap.add_argument("--rate", type=float, default=30.0, help="realtime_factor of every run")
    ap.add_argument("--window-mb", type=float, default=32.0, help="PM1R_LIVE_WINDOW_MB (100000: keep every sample)")
    ap.add_argument("--export", action="store_true", help="then export one run as CSV, JSON and Parquet")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="pm1r-class-memory-"))
    samples = int(args.duration * 1000) + 1
    teacher_token = secrets.token_urlsafe(24)
    env = {
        "PM1R_RECORD": "false", "PM1R_LIVE_WINDOW_MB": str(args.window_mb), "PM1R_MAX_LIVE_RUNS": str(args.runs),
        "PM1R_MAX_SAMPLES": str(max(samples, 1_000_000)), "PM1R_MAX_DURATION": str(max(args.duration, 3600)),
        "PM1R_LIVE_RUNS_PER_WORKER": str(max(16, args.runs)),
    }
    if args.mode == "class":  # (the class's other bounds are the defaults: 30 min of wall time a live run, ...)
        env["PM1R_TEACHER_TOKEN"] = teacher_token
    srv = Served(root / "data", root / "server.log", env=env)
    teacher = {"Authorization": f"Bearer {teacher_token}"} if args.mode == "class" else {}
    try:
        srv.start()
        assert srv.proc is not None
        pid = srv.proc.pid
        print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}; {args.mode} mode, "
              f"{args.runs} live runs of the demo, {args.duration:g} s each at {args.rate:g}x real time, "
              f"live_window_mb = {args.window_mb:g}")
        srv.auth = teacher
        warm = srv.create(preset="demo", mode="live", realtime_factor=args.rate, overrides={"duration": 5.0})
        srv.saved(warm["id"])
        assert srv.http.get(f"/api/runs/{warm['id']}/signals", params={"format": "parquet"},
                            headers=teacher).status_code == 200
        students = enrol(srv, teacher, args.runs) if args.mode == "class" else [{}] * args.runs
        time.sleep(1.0)
        idle = rss_mib(pid)
        peak = Peak(pid)
        start = time.monotonic()
        ids = []
        for i, headers in enumerate(students):
            r = srv.http.post("/api/runs", headers=headers, json={
                "preset": "demo", "mode": "live", "realtime_factor": args.rate,
                "overrides": {"duration": args.duration, "lanes.adrc.omega": 20.0 + i}})
            assert r.status_code in (201, 202), r.text
            ids.append(r.json()["id"])
        watchers = Watchers(srv.base, list(zip(ids, students, strict=True))) if args.mode == "class" else None
        last = 0.0
        while True:
            runs = srv.http.get("/api/runs", params={"limit": args.runs + 2}, headers=teacher).json()["items"]
            mine = [r for r in runs if r["id"] in ids]
            if all(r["status"] not in ("queued", "running", "paused") for r in mine):
                break
            if time.monotonic() - last > 15:
                last = time.monotonic()
                reached = min(r["t"] for r in mine)
                print(f"  {last - start:5.0f} s: every run at t >= {reached:6.0f} s, RSS {rss_mib(pid):6.0f} MiB "
                      f"(peak {peak.peak:6.0f})", flush=True)
            time.sleep(1.0)
        for run_id in ids:
            srv.saved(run_id, 600)
        wall = time.monotonic() - start
        top = peak.stop()
        statuses = {srv.run(run_id)["status"] for run_id in ids}
        for run_id in ids[1:]:  # (their files: 0.45 MB per simulated second each, on the disk)
            srv.http.delete(f"/api/runs/{run_id}", headers=teacher)
        print(f"all saved after {wall:.0f} s ({statuses}); RSS idle {idle:.0f} MiB, peak {top:.0f} MiB, "
              f"now {rss_mib(pid):.0f} MiB")
        if watchers is not None:
            watchers.join(60)
            print(f"streams: {len(ids)} watched, {len(watchers.ended)} to their end, {watchers.frames} frames, "
                  f"errors {watchers.errors[:3]}")
        print(f"peak growth {top - idle:.0f} MiB: {(top - idle) / args.runs:.1f} MiB per run; an unbounded buffer: "
              f"{PER_SECOND_MB * args.duration:.0f} MB per run, {PER_SECOND_MB * args.duration * args.runs / 1000:.1f}"
              " GB in all")
        if args.export:
            for fmt in ("csv", "json", "parquet"):
                before = rss_mib(pid)
                watch = Peak(pid)
                t0 = time.monotonic()
                sent = 0
                with httpx.Client(base_url=srv.base, timeout=600) as http, \
                        http.stream("GET", f"/api/runs/{ids[0]}/signals", params={"format": fmt},
                                    headers=teacher) as r:
                    for piece in r.iter_raw():
                        sent += len(piece)
                print(f"export {fmt}: {sent / 1e6:.0f} MB in {time.monotonic() - t0:.0f} s, peak growth "
                      f"{watch.stop() - before:.0f} MiB")
    finally:
        srv.stop()
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
