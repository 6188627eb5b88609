"""Load test of ``pm1r serve`` on loopback: the configured maximum of live runs at real time, several WebSocket
clients on each, a steady stream of REST calls, and one deliberately stalled client; in solo mode and in class
mode, each student with their own token.

    python benchmarks/bench_load.py [--mode both|class|solo] [--runs N] [--window 20] [--clients 3]
                                    [--rest-rate 20] [--json out.json]

``--mode class``: the server starts with a teacher's token (``PM1R_TEACHER_TOKEN``), the teacher creates a class
(``POST /api/classes``) and one student per run joins it with its code (``POST /api/join``), each given a token
of their own. Each student has an HTTP client of their own (a browser's connections) and uses their own Bearer
token for everything: their run's creation, its REST calls, the stream-ticket of their dashboard client (``POST
/api/stream-tickets``, then ``?ticket=``, as the browser does) and the ``Authorization`` header of their other
clients (as a script does); the stalled client is a student's too. Before the windows it checks that the
server does refuse: an anonymous ``GET /api/runs`` (401) and a student's PATCH of a classmate's run (403).
``--mode solo``: the same with no token and no class (today's laptop: anonymous, no quotas), the students'
clients the same without credentials. ``--mode both`` (the default): solo, then class, each on a server of its
own, and the figures side by side: what authentication, ownership and the quotas cost.

A real ``pm1r serve`` starts on a free loopback port in a temporary data directory (its defaults otherwise:
``PM1R_MAX_LIVE_RUNS`` live runs, ``PM1R_FRAME_RATE`` frames per second, ``PM1R_CLIENT_QUEUE`` frames per
client). It runs ``max_live_runs`` live runs of the demo (``--runs N``: N of them) at realtime_factor 1, each
watched by ``--clients`` clients that read every frame: one what the dashboard asks for (its nine drawn signals,
its decimation, the history first), one every signal at full rate, one two signals at full rate, and so on in
turn; all in binary frames as the dashboard asks (``--format json``: JSON text).
A REST task sends ``--rest-rate`` requests per second in turn: GET a run, GET the list of runs, PATCH a gain
of a run (``--rest-mix patch``: only the PATCHes, the runs in turn, as a class of students retuning makes them).
After ``--window`` seconds of that, one more client connects to the first run and never reads (a raw socket with
a small receive buffer, after the WebSocket handshake), and the same figures are taken over another window.
``--second console`` (class mode): instead, the teacher's console watches the class (``WS
/api/classes/{id}/watch``) in the second window: what it receives, and what it adds to the CPU of the server and
its workers, beside the classroom figures without it. ``--second viewers``: every student opens their live run in
the Rerun viewer the server serves (``--rerun``, ``/rerun/``): the page, its script and its 43 MB WebAssembly
uncached, then the run's recording followed as it is written.

Figures, for each window:

- sample-to-client latency: for every sample a client receives, its wall-clock receipt time minus the wall time
  that sample stands for, ``started + t / realtime_factor`` (``started`` as the server reports it, ms
  resolution). A worker computes each chunk (one frame period of samples) when the chunk's first sample is due,
  so a sample can arrive up to one frame period before its time: latencies from about ``-1000 / frame_rate`` ms.
- frames dropped for the clients that read (the stream's ``dropped`` notices) and samples missing between
  consecutive frames (``k0`` of a frame not the ``k1`` of the previous one); targets 0;
- REST latency (p50, p99) and requests that did not answer 2xx; a PATCH's time split by its answer's
  ``Server-Timing``: the live worker's turn (the command sent to the reply), the rest of the server's own time,
  and what is outside the app (the connection, the event loop's queue before the request is read);
- the pace of each run: delivered, the slope of its simulated time ``t_reached`` in the frames against their wall
  time of receipt over the window; and kept, the simulated time it reached over the wall time from its start to
  its stop (the server's ``started`` and ``finished``); target within 1% of the realtime factor;
- CPU time of the server and its worker processes over the window, as a share of one core, and per 1000 samples
  the clients received (the CPU for the work done, which a busy machine changes less than the share); of this
  script; and the time they waited, runnable, for a CPU (``/proc/<pid>/task/*/schedstat``): on a machine shared
  with other work, what they would have used had they had the cores.

The load average is printed: the machine may be shared. Bounded: at most ``max_live_runs`` runs, about
``2 * window + 30`` s plus the start-up of the workers for each mode. Not a test: nothing here fails on a figure;
the targets are printed beside the figures.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import platform
import resource
import secrets
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

import httpx
import numpy as np
import psutil
from websockets.asyncio.client import connect

DRAWN = ["q_ref", "y", "q", "u", "e", "e_true", "d_hat", "d_true", "q_link"]  # web/frames.js
DASHBOARD_POINTS = 10_000  # web/main.js: samples per signal over a whole run
PACE_TOLERANCE = 0.01
MODES = ("solo", "class")
Credential = Literal["none", "ticket", "header"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def pm1r() -> list[str]:
    script = Path(sys.executable).with_name("pm1r")
    return [str(script)] if script.exists() else [sys.executable, "-m", "server.cli"]


def machine() -> dict[str, Any]:
    model = platform.processor() or platform.machine()
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8") as fh:
        for line in fh:
            if line.lower().startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def wall(iso: str) -> float:
    return datetime.fromisoformat(iso).timestamp()


# -------------------------------------------------------------------------------------------- students


@dataclass
class Student:
    """One student's browser: their name, their token's header (none in solo mode) and an HTTP client of their
    own that sends it."""

    name: str
    headers: dict[str, str]
    http: httpx.AsyncClient


class Refused(Exception):
    """A request of the set-up that the server did not answer as it should: the benchmark cannot go on."""


def refused(r: httpx.Response, expected: int, what: str) -> None:
    """Refused, saying what the server answered, when ``what`` did not answer ``expected``."""
    if r.status_code != expected:
        raise Refused(f"{what}: HTTP {r.status_code}, expected {expected}: {r.text[:300]}")


async def enrol(teacher: httpx.AsyncClient, base_url: str, n: int) -> tuple[list[tuple[str, str]], dict[str, Any]]:
    """A class made by the teacher and ``n`` students joined with its code, as a browser joins (no token yet):
    [(name, token)], and the figures of the joining (its time per student, the answers 429 waited out)."""
    r = await teacher.post("/api/classes", json={"name": "make load"})
    refused(r, 201, "POST /api/classes as the teacher")
    code = r.json()["code"]
    joined: list[tuple[str, str]] = []
    seconds: list[float] = []
    waited = 0
    for i in range(n):
        name = f"Student {i + 1:02d}"
        t0 = time.perf_counter()
        while True:
            async with httpx.AsyncClient(base_url=base_url, timeout=30) as browser:
                r = await browser.post("/api/join", json={"code": code, "name": name})
            if r.status_code == 429 and "retry-after" in r.headers:  # a bound on joining: wait as told
                waited += 1
                await asyncio.sleep(float(r.headers["retry-after"]))
                continue
            break
        refused(r, 201, f"POST /api/join as {name}")
        seconds.append(time.perf_counter() - t0)
        joined.append((name, r.json()["token"]))
    ms = np.asarray(seconds) * 1e3
    return joined, {"students": n, "join_ms_p50": pct(ms, 50), "join_ms_max": float(ms.max()) if n else 0.0,
                    "join_429_waited": waited, "class_id": r.json()["student"]["class_id"] if n else None}


# --------------------------------------------------------------------------------------------- clients


@dataclass
class Client:
    """One reading client of one run: what it received, frame by frame."""

    run: str
    kind: str
    query: str
    start: float  # wall time of the run's t = 0
    rate: float
    student: Student
    credential: Credential = "none"  # how it shows the student's token: a stream ticket, the header, not at all
    recv: list[float] = field(default_factory=list)  # wall time of each live chunk
    t_reached: list[float] = field(default_factory=list)
    latency: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (receipt, latency of each sample)
    dropped: list[tuple[float, int, int]] = field(default_factory=list)  # (receipt, frames, samples)
    gaps: list[tuple[float, int]] = field(default_factory=list)  # (receipt, samples missing)
    ahead: float = 0.0  # the earliest a sample arrived before its time [s]
    bytes: list[tuple[float, int]] = field(default_factory=list)  # (receipt, size) of every message
    frame_rate: float | None = None
    end: str | None = None
    error: str | None = None


def chunk_of(data: bytes) -> dict[str, Any]:
    """A binary chunk (``server.services.frame_codec``): its header and ``t``, as a browser decodes them (the
    values stay bytes: a chart reads them as a Float32Array without a copy)."""
    (size,) = struct.unpack_from("<I", data)
    frame: dict[str, Any] = json.loads(data[4:4 + size])
    layout = frame.pop("layout")
    frame["type"] = frame.get("type", "chunk")
    frame["t"] = np.frombuffer(data, dtype=layout["t"], count=layout["n"], offset=4 + size)
    return frame


async def watch(base: str, client: Client) -> None:
    url = f"ws://{base}/api/runs/{client.run}/stream{client.query}"
    headers: dict[str, str] = {}
    last_k1: int | None = None
    try:
        if client.credential == "ticket":  # the browser's way: a one-time ticket, never the token, in the URL
            r = await client.student.http.post("/api/stream-tickets")
            refused(r, 201, f"POST /api/stream-tickets as {client.student.name}")
            url += f"&ticket={r.json()['ticket']}"
        elif client.credential == "header":  # a script's way: the token on the handshake
            headers = client.student.headers
        async with connect(url, max_size=None, open_timeout=60, additional_headers=headers or None) as ws:
            async for message in ws:
                now = time.time()
                client.bytes.append((now, len(message)))
                frame = json.loads(message) if isinstance(message, str) else chunk_of(message)
                if frame["type"] == "hello":
                    client.frame_rate = float(frame["frame_rate"])
                if frame["type"] == "end":
                    client.end = frame["status"]
                    break
                if frame["type"] != "chunk":
                    continue
                if last_k1 is not None and frame["k0"] != last_k1:
                    client.gaps.append((now, frame["k0"] - last_k1))
                last_k1 = frame["k1"]
                if "dropped" in frame:
                    client.dropped.append((now, frame["dropped"]["frames"], frame["dropped"]["samples"]))
                if frame["history"] or not len(frame["t"]):
                    continue
                lat = now - (client.start + np.asarray(frame["t"], dtype=float) / client.rate)
                client.latency.append((now, lat))
                client.ahead = min(client.ahead, float(lat.min()))
                client.recv.append(now)
                client.t_reached.append(float(frame["t_reached"]))
    except Exception as exc:  # reported, not raised: the other clients go on
        client.error = f"{type(exc).__name__}: {exc}"


async def console_watch(base: str, headers: dict[str, str], class_id: str, until: float,
                        got: list[tuple[float, int, int]]) -> None:
    """The teacher's console watching the class (``WS /api/classes/{id}/watch``): (receipt, bytes, sparkline
    points) of every message, until ``until``."""
    async with connect(f"ws://{base}/api/classes/{class_id}/watch", max_size=None, open_timeout=60,
                       additional_headers=headers) as ws:
        while time.time() < until:
            try:
                message = await asyncio.wait_for(ws.recv(), timeout=max(0.1, until - time.time()))
            except TimeoutError:
                break
            data = json.loads(message)
            points = sum(len(lane["t"]) for run in data.get("runs", {}).values() for lane in run["lanes"].values())
            got.append((time.time(), len(message), points))


async def viewer_client(student: Student, run_id: str, until: float, got: dict[str, Any]) -> None:
    """A student opening their live run in the Rerun viewer served by pm1r (/rerun/): the page, its script and
    its WebAssembly (a first visit: nothing cached), then the run's recording followed as it is written, until
    ``until``; what it took, in ``got``."""
    t0 = time.time()
    size = 0
    for name in ("", "re_viewer.js", "re_viewer_bg.wasm"):
        async with student.http.stream("GET", f"/rerun/{name}") as r:
            refused(r, 200, f"GET /rerun/{name} as {student.name}")
            async for piece in r.aiter_raw():
                size += len(piece)
    got["viewer_s"] = time.time() - t0
    got["viewer_bytes"] = size
    followed = 0
    with contextlib.suppress(httpx.ReadTimeout, TimeoutError):
        async with student.http.stream("GET", f"/api/runs/{run_id}/recording.rrd", params={"follow": "true"},
                                       timeout=max(1.0, until - time.time())) as r:
            refused(r, 200, f"GET recording.rrd?follow=true as {student.name}")
            async for piece in r.aiter_raw():
                followed += len(piece)
                if time.time() >= until:
                    break
    got["followed_bytes"] = followed


async def viewers_elsewhere(base_url: str, students: list[Student], run_ids: list[str], until: float,
                            got: list[dict[str, Any]], nice: int) -> None:
    """``viewer_client`` for each student, in a process of its own (``--viewers-child``), as the students'
    browsers are on machines of their own: the bytes they receive do not take this process's time from the
    dashboards' clients that measure the latency. At niceness ``nice`` (19: it takes only the CPU that the
    server leaves, as machines of their own would; 0: it competes with the server). What each took, in
    ``got``."""
    spec = {"base": base_url, "until": until, "nice": nice,
            "viewers": [{"name": s.name, "headers": s.headers, "run": r}
                        for s, r in zip(students, run_ids, strict=True)]}
    child = await asyncio.create_subprocess_exec(sys.executable, __file__, "--viewers-child",
                                                 stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE)
    t0 = time.time()
    out, _ = await child.communicate(json.dumps(spec).encode())
    if child.returncode != 0:
        raise RuntimeError(f"the viewers' process ended with {child.returncode}")
    answer = json.loads(out)
    for one in answer["viewers"]:  # (what the students' own machines would spend, here on the server's cores)
        one["process_cpu_pct"] = 100 * answer["cpu_s"] / max(1e-9, time.time() - t0)
    got.extend(answer["viewers"])


async def viewers_child() -> None:
    """The other end of ``viewers_elsewhere``: the spec on stdin, what each viewer took on stdout, as JSON."""
    spec = json.loads(sys.stdin.read())
    os.nice(spec["nice"])
    async with contextlib.AsyncExitStack() as stack:
        tasks, got = [], []
        for v in spec["viewers"]:
            http = await stack.enter_async_context(httpx.AsyncClient(base_url=spec["base"], timeout=30,
                                                                     headers=v["headers"]))
            got.append({})
            tasks.append(viewer_client(Student(v["name"], v["headers"], http), v["run"], spec["until"], got[-1]))
        outcome = await asyncio.gather(*tasks, return_exceptions=True)
    for one, error in zip(got, outcome, strict=True):
        if isinstance(error, BaseException):
            one["error"] = f"{type(error).__name__}: {error}"
    used = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({"viewers": got, "cpu_s": used.ru_utime + used.ru_stime}))


class StalledClient:
    """A WebSocket client that completes the handshake and then never reads (a tiny receive buffer)."""

    def __init__(self, host: str, port: int, path: str, headers: dict[str, str] | None = None) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(60)
        self.sock.connect((host, port))
        key = "dGhlIHNhbXBsZSBub25jZQ=="
        extra = "".join(f"{name}: {value}\r\n" for name, value in (headers or {}).items())
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"{extra}\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:  # the 101 and nothing more: read byte by byte up to the headers' end
            head += self.sock.recv(1)
        if not head.startswith(b"HTTP/1.1 101"):
            raise RuntimeError(f"the stalled client's handshake failed: {head[:80]!r}")

    def buffered(self) -> int:
        """Bytes waiting for it (read now, at the end): what the server could push before it had to drop."""
        self.sock.setblocking(False)
        n = 0
        with contextlib.suppress(BlockingIOError, ConnectionError):
            while chunk := self.sock.recv(1 << 16):
                n += len(chunk)
        return n

    def close(self) -> None:
        self.sock.close()


# ------------------------------------------------------------------------------------------------ REST


@dataclass
class Call:
    at: float
    kind: str
    seconds: float
    status: int
    timing: dict[str, float] = field(default_factory=dict)  # its answer's Server-Timing [ms]: app, worker


def server_timing(header: str | None) -> dict[str, float]:
    """``app;dur=3.1;desc="...", worker;dur=2.0`` -> {"app": 3.1, "worker": 2.0}."""
    out: dict[str, float] = {}
    for metric in (header or "").split(","):
        name, _, params = metric.strip().partition(";")
        for param in params.split(";"):
            if param.startswith("dur="):
                out[name] = float(param[4:])
    return out


REST_KINDS = ("get run", "list runs", "patch gain")
REST_MIXES = {"mixed": REST_KINDS, "patch": ("patch gain",)}


async def rest_load(runs: list[tuple[str, Student]], gain: tuple[str, float], rate: float,
                    until: float, calls: list[Call], kinds: tuple[str, ...] = REST_KINDS) -> None:
    """``rate`` calls a second, each by the student whose run it is, with their own client and token."""
    path, value = gain
    period = 1.0 / rate
    i = 0
    next_at = time.monotonic()
    while time.time() < until:
        run, student = runs[i % len(runs)]
        http = student.http
        kind = kinds[i % len(kinds)]
        t0 = time.perf_counter()
        try:
            if kind == "get run":
                r = await http.get(f"/api/runs/{run}")
            elif kind == "list runs":
                r = await http.get("/api/runs", params={"limit": 20})
            else:
                changed = value * (1.1 if (i // len(kinds)) % 2 == 0 else 1.0)
                r = await http.patch(f"/api/runs/{run}", json={"overrides": {path: changed}})
            status, timing = r.status_code, server_timing(r.headers.get("server-timing"))
        except httpx.HTTPError:
            status, timing = 0, {}
        calls.append(Call(time.time(), kind, time.perf_counter() - t0, status, timing))
        i += 1
        next_at += period
        await asyncio.sleep(max(0.0, next_at - time.monotonic()))


# -------------------------------------------------------------------------------------------- CPU time


def process_tree(pid: int) -> list[psutil.Process]:
    """The process ``pid`` and every process under it (none if it is gone)."""
    try:
        root = psutil.Process(pid)
        return [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def cpu_times(pid: int) -> dict[int, float]:
    """User + system CPU seconds of the server and every process under it."""
    out: dict[int, float] = {}
    for p in process_tree(pid):
        with contextlib.suppress(psutil.NoSuchProcess):
            t = p.cpu_times()
            out[p.pid] = t.user + t.system
    return out


def memory(pid: int) -> dict[str, float]:
    """Resident memory [MB] of the server's own process and of its worker processes (summed), and how many."""
    out = {"server_mb": 0.0, "workers_mb": 0.0, "workers": 0.0}
    for p in process_tree(pid):
        with contextlib.suppress(psutil.NoSuchProcess):
            rss = p.memory_info().rss / 1e6
            if p.pid == pid:
                out["server_mb"] = rss
            else:
                out["workers_mb"] += rss
                out["workers"] += 1
    return out


def run_delay(pid: int) -> dict[int, float]:
    """Seconds each process (all its threads) of the server has waited, runnable, for a CPU (/proc schedstat)."""
    out: dict[int, float] = {}
    for p in process_tree(pid):
        total = 0.0
        with contextlib.suppress(OSError):
            for task in os.listdir(f"/proc/{p.pid}/task"):
                with open(f"/proc/{p.pid}/task/{task}/schedstat") as fh:
                    total += int(fh.read().split()[1]) / 1e9
        out[p.pid] = total
    return out


def cpu_share(before: dict[int, float], after: dict[int, float], server: int, seconds: float
              ) -> dict[str, float]:
    """Share of one core used between two snapshots: the server's own process, and its workers."""
    main = (after.get(server, 0.0) - before.get(server, 0.0)) / seconds
    workers = sum(after[p] - before.get(p, 0.0) for p in after if p != server) / seconds
    return {"server": main, "workers": workers, "total": main + workers}


# ---------------------------------------------------------------------------------------------- figures


def pct(values: np.ndarray, q: float) -> float:
    return float(np.percentile(values, q)) if values.size else float("nan")


def window_figures(clients: list[Client], calls: list[Call], t0: float, t1: float, rate: float
                   ) -> dict[str, Any]:
    lat = [x for c in clients for at, x in c.latency if t0 <= at <= t1]
    lat_all = np.concatenate(lat) if lat else np.array([])
    paces: dict[str, float] = {}
    for run in sorted({c.run for c in clients}):
        slopes = []
        for c in clients:
            if c.run != run:
                continue
            recv, tr = np.asarray(c.recv), np.asarray(c.t_reached)
            inside = (recv >= t0) & (recv <= t1)
            if inside.sum() > 10:
                slopes.append(np.polyfit(recv[inside], tr[inside], 1)[0] / rate)
        paces[run] = float(np.median(slopes)) if slopes else float("nan")
    in_window = [c for c in calls if t0 <= c.at <= t1]
    rest = np.asarray([c.seconds for c in in_window]) * 1e3
    by_kind = {kind: pct(np.asarray([c.seconds for c in in_window if c.kind == kind]) * 1e3, 99)
               for kind in REST_KINDS}
    # a PATCH's time, as its answer's Server-Timing splits it: the live worker's turn, the rest of the server's
    # own time, and what is left (the HTTP connection, the event loop's queue before the request was read)
    patches = [c for c in in_window if c.kind == "patch gain" and "worker" in c.timing]
    split = {name: np.asarray([f(c) for c in patches]) for name, f in (
        ("worker", lambda c: c.timing["worker"]), ("server", lambda c: c.timing["app"] - c.timing["worker"]),
        ("outside", lambda c: c.seconds * 1e3 - c.timing["app"]))}
    return {
        "seconds": t1 - t0,
        "samples": int(lat_all.size),
        "latency_ms": {"p50": pct(lat_all, 50) * 1e3, "p99": pct(lat_all, 99) * 1e3,
                       "max": float(lat_all.max() * 1e3) if lat_all.size else float("nan")},
        "dropped_frames": sum(f for c in clients for at, f, _s in c.dropped if t0 <= at <= t1),
        "dropped_samples": sum(s for c in clients for at, _f, s in c.dropped if t0 <= at <= t1),
        "missing_samples": sum(n for c in clients for at, n in c.gaps if t0 <= at <= t1),
        "rest": {"calls": len(in_window), "p50_ms": pct(rest, 50), "p99_ms": pct(rest, 99),
                 "p99_ms_by_kind": by_kind,
                 "patch_split_ms": {name: {"p50": pct(v, 50), "p99": pct(v, 99)} for name, v in split.items()},
                 "not_2xx": sum(not 200 <= c.status < 300 for c in in_window),
                 # status -> calls, for those not 2xx (0: no answer, an httpx error)
                 "not_2xx_by_status": dict(Counter(c.status for c in in_window if not 200 <= c.status < 300))},
        "pace": paces,
        "pace_min": min(paces.values()), "pace_max": max(paces.values()),
    }


Row = tuple[str, Any, str]  # (label, the figure of a window and the report, target)


def per_run(w: dict[str, Any], r: dict[str, Any]) -> str:
    return f"{100 * w['cpu']['server'] / r['runs']:.2f} / {100 * w['cpu']['workers'] / r['runs']:.2f}"


def per_samples(w: dict[str, Any], r: dict[str, Any]) -> str:
    """CPU seconds over the window per 1000 samples the clients received, in ms (the server's, the workers')."""
    n = max(w["samples"], 1) / 1e3
    return f"{1e3 * w['cpu']['server'] * w['seconds'] / n:.2f} / {1e3 * w['cpu']['workers'] * w['seconds'] / n:.2f}"


ROWS: list[Row] = [
    ("samples received", lambda w, r: f"{w['samples']:,}", ""),
    ("latency p50 [ms]", lambda w, r: f"{w['latency_ms']['p50']:.1f}", ""),
    ("latency p99 [ms]", lambda w, r: f"{w['latency_ms']['p99']:.1f}", ""),
    ("latency max [ms]", lambda w, r: f"{w['latency_ms']['max']:.1f}", ""),
    ("frames dropped (reading clients)", lambda w, r: str(w["dropped_frames"]), "0"),
    ("samples missing between frames", lambda w, r: str(w["missing_samples"]), "0"),
    ("REST calls", lambda w, r: str(w["rest"]["calls"]), ""),
    ("REST p50 [ms]", lambda w, r: f"{w['rest']['p50_ms']:.1f}", ""),
    ("REST p99 [ms]", lambda w, r: f"{w['rest']['p99_ms']:.1f}", ""),
    *[(f"  p99 {kind} [ms]", lambda w, r, kind=kind: f"{w['rest']['p99_ms_by_kind'][kind]:.1f}", "")
      for kind in REST_KINDS],
    *[(f"  PATCH {label} p50 / p99 [ms]", lambda w, r, name=name: "{p50:.1f} / {p99:.1f}".format(
        **w["rest"]["patch_split_ms"][name]), "") for name, label in (
        ("worker", "worker's turn"), ("server", "server's own"), ("outside", "outside the app"))],
    ("REST not 2xx", lambda w, r: str(w["rest"]["not_2xx"]) + "".join(
        f" ({status}: {n})" for status, n in sorted(w["rest"].get("not_2xx_by_status", {}).items())), "0"),
    ("pace delivered min (sim s / wall s)", lambda w, r: f"{w['pace_min']:.4f}", f"{1 - PACE_TOLERANCE:g}"),
    ("pace delivered max", lambda w, r: f"{w['pace_max']:.4f}", f"{1 + PACE_TOLERANCE:g}"),
    ("CPU server process [% of a core]", lambda w, r: f"{100 * w['cpu']['server']:.0f}", ""),
    ("CPU workers [% of a core]", lambda w, r: f"{100 * w['cpu']['workers']:.0f}", ""),
    ("CPU per live run: server / workers [% of a core]", per_run, "1 / 1.5"),
    # the CPU for the work done: on a busy machine the runs fall behind and the CPU per run with them, not this
    ("CPU per 1000 samples delivered: server / workers [ms]", per_samples, ""),
    ("RSS server / workers (processes) [MB]", lambda w, r: f"{w['memory']['server_mb']:.0f} / "
     f"{w['memory']['workers_mb']:.0f} ({w['memory']['workers']:.0f})", ""),
    ("CPU this script [% of a core]", lambda w, r: f"{100 * w['cpu_bench']:.0f}", ""),
    ("server waited for a CPU [% of the time]", lambda w, r: f"{100 * w['waited']['server']:.0f}", ""),
    ("workers waited for a CPU [% of the time, summed]", lambda w, r: f"{100 * w['waited']['workers']:.0f}", ""),
    ("load average (1 min) at the end", lambda w, r: f"{w['load_average']:.2f}", ""),
]


def table(columns: list[tuple[str, dict[str, Any], dict[str, Any]]]) -> str:
    """The figures of each (heading, window, its report) side by side, and their targets."""
    head = ("", *(c[0] for c in columns), "target")
    rows = [(label, *(figure(w, r) for _, w, r in columns), target) for label, figure, target in ROWS]
    widths = [max(len(row[i]) for row in (head, *rows)) for i in range(len(head))]
    lines = ["  ".join([row[0].ljust(widths[0]), *(row[i].rjust(widths[i]) for i in range(1, len(head)))]).rstrip()
             for row in (head, *rows)]
    return "\n".join(lines)


# -------------------------------------------------------------------------------------------------- main


async def refusals(students: list[Student], runs: list[dict[str, Any]], base_url: str) -> dict[str, int]:
    """That class mode is on while it is measured: what an anonymous list and a classmate's PATCH get."""
    async with httpx.AsyncClient(base_url=base_url, timeout=30) as anonymous:
        listed = (await anonymous.get("/api/runs")).status_code
    out = {"anonymous GET /api/runs": listed}
    if len(runs) > 1:
        r = await students[0].http.patch(f"/api/runs/{runs[1]['id']}", json={"overrides": {"lanes.pd.kp": 1.0}})
        out["a classmate's PATCH"] = r.status_code
    return out


async def load(args: argparse.Namespace, port: int, server_pid: int, mode: str, teacher_token: str | None
               ) -> dict[str, Any]:
    base = f"127.0.0.1:{port}"
    base_url = f"http://{base}"
    teacher = {"Authorization": f"Bearer {teacher_token}"} if teacher_token else {}
    async with contextlib.AsyncExitStack() as stack:
        http = await stack.enter_async_context(httpx.AsyncClient(base_url=base_url, timeout=30, headers=teacher))
        health = (await http.get("/api/health")).json()
        n_runs = args.runs or int(health["limits"]["max_live_runs"])
        enrolment: dict[str, Any] = {}
        if mode == "class":
            joined, enrolment = await enrol(http, base_url, n_runs)
        else:  # solo: as many browsers, with no credentials
            joined = [(f"Browser {i + 1:02d}", "") for i in range(n_runs)]
        students = []
        for name, token in joined:
            headers = {"Authorization": f"Bearer {token}"} if token else {}
            client = await stack.enter_async_context(httpx.AsyncClient(base_url=base_url, timeout=30,
                                                                       headers=headers))
            students.append(Student(name, headers, client))
        run_duration = args.window * 2 + 120.0  # stopped at the end; long enough for a slow start
        runs = []
        owner: dict[str, Student] = {}
        for student in students:  # one live run each, created with the student's own token
            r = await student.http.post("/api/runs", json={"preset": "demo", "mode": "live",
                                                           "realtime_factor": args.rate,
                                                           "overrides": {"duration": run_duration}})
            refused(r, 201, f"POST /api/runs as {student.name}")
            runs.append(r.json())
            owner[r.json()["id"]] = student
        over = await students[0].http.post("/api/runs", json={"preset": "demo", "mode": "live"})
        beyond_limit = over.status_code
        beyond_message = over.text[:200]
        if over.status_code == 201:  # not refused: do not let it add to the load
            await students[0].http.post(f"/api/runs/{over.json()['id']}/stop")
        checks = await refusals(students, runs, base_url) if mode == "class" else {}
        deadline = time.time() + 180
        while True:  # every run running (a worker process each)
            views = [(await owner[r["id"]].http.get(f"/api/runs/{r['id']}")).json() for r in runs]
            if all(v["status"] == "running" and v["started"] for v in views):
                break
            if time.time() > deadline:
                raise SystemExit(f"runs did not all start within 180 s: {[v['status'] for v in views]}")
            await asyncio.sleep(0.2)
        starts = {v["id"]: wall(v["started"]) for v in views}
        print(f"{mode}: {n_runs} runs running; attaching {n_runs * args.clients} clients", file=sys.stderr)
        problems: list[str] = []
        scenario = views[0]["scenario"]
        ts, duration = float(scenario["ts"]), float(scenario["duration"])
        every = max(1, int(np.ceil(duration / ts / DASHBOARD_POINTS)))
        fmt = f"format={args.format}"
        # (kind, query, how a client of that kind shows the student's token in class mode)
        kinds: list[tuple[str, str, Credential]] = [
            ("dashboard", f"?history=true&every={every}&signals={','.join(DRAWN)}&{fmt}", "ticket"),
            ("full", f"?{fmt}", "header"), ("two signals", f"?signals=q,u&{fmt}", "header")]
        clients = [Client(r["id"], kind, query, starts[r["id"]], args.rate, owner[r["id"]],
                          credential if mode == "class" else "none")
                   for r in runs for kind, query, credential in (kinds[j % len(kinds)] for j in range(args.clients))]
        tasks = [asyncio.create_task(watch(base, c)) for c in clients]
        gain_path = "lanes.pd.kp"
        gain = (gain_path, float(scenario["lanes"]["pd"]["kp"]))

        settle = 3.0
        a0 = time.time() + settle
        a1 = a0 + args.window
        b0 = a1 + settle
        b1 = b0 + args.window
        calls: list[Call] = []
        rest = asyncio.create_task(rest_load([(r["id"], owner[r["id"]]) for r in runs], gain, args.rest_rate, b1,
                                             calls, REST_MIXES[args.rest_mix]))
        me = psutil.Process()

        async def at(when: float) -> tuple[dict[int, float], float]:
            await asyncio.sleep(max(0.0, when - time.time()))
            t = me.cpu_times()
            waits.append(run_delay(server_pid))
            return cpu_times(server_pid), t.user + t.system

        waits: list[dict[int, float]] = []
        cpu_a0, me_a0 = await at(a0)
        cpu_a1, me_a1 = await at(a1)
        mem_a = memory(server_pid)
        load_a = os.getloadavg()[0]
        joining = {"console": "the console", "viewers": "the students' viewers"}.get(args.second, "the stalled client")
        print(f"{mode}: window 1 done: {sum(len(c.recv) for c in clients)} frames so far; connecting {joining}",
              file=sys.stderr)
        stalled: StalledClient | None = None
        console: list[tuple[float, int, int]] = []
        console_task = None
        viewers: list[dict[str, Any]] = []
        viewer_tasks: list[asyncio.Task[None]] = []
        if args.second == "console":  # the teacher's console watching the class, from the second window on
            console_task = asyncio.create_task(console_watch(base, teacher, enrolment["class_id"], b1, console))
        elif args.second == "viewers":  # every student opens their live run in the viewer served from here
            viewer_tasks.append(asyncio.create_task(viewers_elsewhere(
                base_url, [owner[r["id"]] for r in runs], [r["id"] for r in runs], b1, viewers,
                args.viewers_nice)))
        else:
            try:
                stalled = await asyncio.to_thread(StalledClient, "127.0.0.1", port,
                                                  f"/api/runs/{runs[0]['id']}/stream", students[0].headers)
            except (OSError, RuntimeError) as exc:
                problems.append(f"the stalled client could not connect: {exc!r}")
        cpu_b0, me_b0 = await at(b0)
        cpu_b1, me_b1 = await at(b1)
        mem_b = memory(server_pid)
        load_b = os.getloadavg()[0]
        await rest
        for task in viewer_tasks:
            try:
                await task
            except Exception as exc:
                problems.append(f"a viewer: {type(exc).__name__}: {exc}")
        problems.extend(f"a viewer: {v['error']}" for v in viewers if "error" in v)
        if console_task is not None:
            try:
                await console_task
            except Exception as exc:  # reported, as the clients' errors are
                problems.append(f"the console: {type(exc).__name__}: {exc}")
        try:
            streams = (await http.get("/api/health")).json()["workers"]["streams"]
        except (httpx.HTTPError, KeyError) as exc:
            streams = f"GET /api/health: {exc!r}"
        for r in runs:
            with contextlib.suppress(httpx.HTTPError):
                await owner[r["id"]].http.post(f"/api/runs/{r['id']}/stop")
        kept: dict[str, float] = {}
        for r in runs:  # the pace of the whole run: simulated time reached over wall time from start to stop
            with contextlib.suppress(httpx.HTTPError, KeyError, TypeError):
                v = (await owner[r["id"]].http.get(f"/api/runs/{r['id']}")).json()
                kept[r["id"]] = v["t"] / (wall(v["finished"]) - wall(v["started"])) / args.rate
        done, pending = await asyncio.wait(tasks, timeout=60)
        for task in pending:
            task.cancel()
        stalled_bytes = stalled.buffered() if stalled is not None else 0
        if stalled is not None:
            stalled.close()

    without = window_figures(clients, calls, a0, a1, args.rate)
    without["cpu"] = cpu_share(cpu_a0, cpu_a1, server_pid, a1 - a0)
    without["cpu_bench"] = (me_a1 - me_a0) / (a1 - a0)
    without["load_average"] = load_a
    without["memory"] = mem_a
    without["waited"] = cpu_share(waits[0], waits[1], server_pid, a1 - a0)
    with_stall = window_figures(clients, calls, b0, b1, args.rate)
    with_stall["cpu"] = cpu_share(cpu_b0, cpu_b1, server_pid, b1 - b0)
    with_stall["cpu_bench"] = (me_b1 - me_b0) / (b1 - b0)
    with_stall["load_average"] = load_b
    with_stall["memory"] = mem_b
    with_stall["waited"] = cpu_share(waits[2], waits[3], server_pid, b1 - b0)
    first = next(c for c in clients if c.run == runs[0]["id"])  # a reading client of the stalled one's run
    fast_bytes = sum(n for at, n in first.bytes if b0 - settle <= at <= b1)
    frame_rate = next((c.frame_rate for c in clients if c.frame_rate), None)
    return {
        "mode": mode, "enrolment": enrolment, "refusals": checks,
        "runs": n_runs, "clients_per_run": args.clients, "client_kinds": [k for k, _, _ in kinds][: args.clients],
        "credentials": sorted({c.credential for c in clients}),
        "realtime_factor": args.rate, "rest_rate": args.rest_rate, "rest_mix": args.rest_mix, "window_s": args.window,
        "frame_rate": frame_rate, "beyond_max_live_runs": beyond_limit, "beyond_max_live_runs_message": beyond_message,
        "ahead_ms": min(c.ahead for c in clients) * 1e3,
        "client_errors": [c.error for c in clients if c.error] + problems,
        "ended": sorted({str(c.end) for c in clients}),
        "stalled_client_bytes": stalled_bytes, "fast_bytes": fast_bytes, "second": args.second,
        "viewers_nice": args.viewers_nice,
        "viewers": viewers or None,
        "console": {"bytes_per_s": sum(n for at, n, _ in console if b0 <= at <= b1) / (b1 - b0),
                    "messages": sum(1 for at, _, _ in console if b0 <= at <= b1),
                    "points": sum(p for at, _, p in console if b0 <= at <= b1)} if console_task else None,
        "streams_at_end": streams,
        "pace_kept": kept, "pace_kept_min": min(kept.values(), default=float("nan")),
        "pace_kept_max": max(kept.values(), default=float("nan")),
        "without_stall": without, "with_stall": with_stall,
    }


def serve_and_load(args: argparse.Namespace, mode: str) -> dict[str, Any]:
    """A ``pm1r serve`` of its own in ``mode`` (class: with a teacher's token), the load, and the server stopped."""
    port = free_port()
    # solo: no token of this shell's environment; class: a random teacher's token, given as the teacher would
    env = {k: v for k, v in os.environ.items() if k not in ("PM1R_TEACHER_TOKEN", "PM1R_API_TOKEN")}
    teacher_token = secrets.token_urlsafe(32) if mode == "class" else None
    if teacher_token is not None:
        env["PM1R_TEACHER_TOKEN"] = teacher_token
    with tempfile.TemporaryDirectory(prefix=f"pm1r-load-{mode}-") as tmp:
        log_path = Path(tmp) / "server.log"
        profile = f"{args.profile}.{mode}" if args.profile and args.mode == "both" else args.profile
        with log_path.open("wb") as log:
            command = [sys.executable, "-m", "cProfile", "-o", profile, "-m", "server.cli"] if profile else pm1r()
            rerun = ["--rerun", "--rerun-port", str(free_port()), "--rerun-web-port", str(free_port())] \
                if args.second == "viewers" else []
            server = subprocess.Popen([*command, "serve", "--port", str(port), "--data-dir", str(Path(tmp) / "data"),
                                       *rerun],
                                      stdout=log, stderr=subprocess.STDOUT, env=env)
        try:
            deadline = time.time() + 120
            while True:
                if server.poll() is not None:
                    raise SystemExit(f"pm1r serve exited:\n{log_path.read_text()}")
                with contextlib.suppress(httpx.TransportError):
                    if httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=5).status_code == 200:
                        break
                if time.time() > deadline:
                    raise SystemExit("pm1r serve did not answer within 120 s")
                time.sleep(0.2)
            t0 = time.time()
            try:
                report = asyncio.run(load(args, port, server.pid, mode, teacher_token))
            except Refused as exc:
                raise SystemExit(f"{mode} mode: {exc}\nthe server's log:\n{log_path.read_text()[-3000:]}") from exc
            report["wall_s"] = time.time() - t0
        finally:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(60)
            except subprocess.TimeoutExpired:
                server.kill()
        text = log_path.read_text(errors="replace")
        report["server_log_errors"] = [ln for ln in text.splitlines() if "Traceback" in ln or "ERROR" in ln]
    report["load_average_at_end"] = os.getloadavg()[0]
    return report


def summary(report: dict[str, Any], args: argparse.Namespace) -> bool:
    """The figures of one mode beyond the table; whether its targets were met."""
    a, b = report["without_stall"], report["with_stall"]
    mode = report["mode"]
    second = {"console": "the console", "viewers": "the students' viewers"}.get(report["second"],
                                                                               "the stalled client")
    print(f"{mode}: {report['runs']} live runs of the demo at realtime_factor {args.rate:g} (a run more: HTTP "
          f"{report['beyond_max_live_runs']}), {args.clients} reading clients each ({', '.join(report['client_kinds'])}"
          f"; credentials: {', '.join(report['credentials'])}), {args.rest_rate:g} REST calls/s ({args.rest_mix}); "
          f"windows of {args.window:g} s; {second} in the second")
    if report["enrolment"]:
        e = report["enrolment"]
        print(f"{mode}: {e['students']} students joined, {e['join_ms_p50']:.1f} ms each (p50), at most "
              f"{e['join_ms_max']:.1f} ms; {e['join_429_waited']} answers 429 waited out")
    if report["refusals"]:
        print(f"{mode}: refused as class mode must: " + ", ".join(f"{k} {v}" for k, v in report["refusals"].items()))
    print(f"{mode}: pace delivered to the clients of each run, without / with {second}: " + ", ".join(
        f"{a['pace'][r]:.4f}/{b['pace'][r]:.4f}" for r in a["pace"]))
    print(f"{mode}: pace each run kept from start to stop: {report['pace_kept_min']:.4f} .. "
          f"{report['pace_kept_max']:.4f}")
    print(f"{mode}: earliest sample before its time: {-report['ahead_ms']:.1f} ms (frame period "
          f"{1e3 / (report['frame_rate'] or 30):.1f} ms); the stalled client could be sent "
          f"{report['stalled_client_bytes']:,} bytes in all (it read none until the end), a reading client "
          f"of the same run {report['fast_bytes']:,} over the same time")
    if report["viewers"]:
        v = [x for x in report["viewers"] if "viewer_s" in x]
        secs = np.asarray([x["viewer_s"] for x in v])
        print(f"{mode}: {len(v)} of {len(report['viewers'])} students loaded the viewer from /rerun/ "
              f"({v[0]['viewer_bytes'] / 1e6:.1f} MB each, uncached) in {pct(secs, 50):.1f} s (p50), "
              f"{secs.max():.1f} s at most; then followed their run's recording: "
              f"{sum(x.get('followed_bytes', 0) for x in v) / 1e6:.1f} MB in all; their process (on this machine's "
              f"cores, as the server, at nice {report['viewers_nice']}) used {v[0]['process_cpu_pct']:.0f}% of a "
              "core" if v else
              f"{mode}: no student loaded the viewer")
    if report["console"] is not None:
        c = report["console"]
        cpu_a, cpu_b = a["cpu"]["server"] + a["cpu"]["workers"], b["cpu"]["server"] + b["cpu"]["workers"]
        print(f"{mode}: the console received {c['bytes_per_s'] / 1e3:.1f} kB/s ({c['messages']} messages, "
              f"{c['points']:,} sparkline points) over the second window (target <= 100 kB/s); the server and its "
              f"workers used {100 * cpu_a:.0f} % of a core without it, {100 * cpu_b:.0f} % with it "
              f"({100 * (cpu_b - cpu_a) / cpu_a:+.1f} %, target <= +10 %)")
    problems = [*report["client_errors"], *report["server_log_errors"]]
    if report["refusals"] and report["refusals"] != {"anonymous GET /api/runs": 401, "a classmate's PATCH": 403}:
        problems.append(f"class mode did not refuse as it must: {report['refusals']}")
    if problems:
        print(f"{mode}: problems:\n  " + "\n  ".join(problems[:20]))
    paces = [*report["pace_kept"].values(), *(p for w in (a, b) for p in w["pace"].values())]
    ok = (a["dropped_frames"] == b["dropped_frames"] == 0 and a["missing_samples"] == b["missing_samples"] == 0
          and len(report["pace_kept"]) == report["runs"] and all(abs(p - 1) <= PACE_TOLERANCE for p in paces)
          and not problems)
    print(f"{mode}: " + ("targets met: pace within 1%, no frame dropped for a reading client" if ok else
                         "TARGETS MISSED: see the figures above"))
    return ok


def main() -> int:
    if sys.argv[1:] == ["--viewers-child"]:  # (the students' viewers, started by viewers_elsewhere)
        asyncio.run(viewers_child())
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("both", *MODES), default="both",
                    help="solo (no token), class (a teacher, a class, a token per student), or both in turn, "
                         "side by side (the default)")
    ap.add_argument("--window", type=float, default=20.0, help="seconds of each measured window (default 20)")
    ap.add_argument("--clients", type=int, default=3, help="reading WebSocket clients per run (default 3)")
    ap.add_argument("--runs", type=int, default=0, help="live runs (default: the server's max_live_runs)")
    ap.add_argument("--rate", type=float, default=1.0, help="realtime_factor of the runs (default 1)")
    ap.add_argument("--rest-rate", type=float, default=20.0, help="REST requests per second (default 20)")
    ap.add_argument("--rest-mix", choices=tuple(REST_MIXES), default="mixed",
                    help="the REST calls: GET a run, GET the list, PATCH a gain in turn (mixed, the default), or "
                         "only the PATCHes (patch: a class whose students retune, --rest-rate runs / 2 for one "
                         "PATCH per run every 2 s)")
    ap.add_argument("--format", choices=("binary", "json"), default="binary",
                    help="the clients' stream frames (default binary, as the dashboard asks)")
    ap.add_argument("--second", choices=("stall", "console", "viewers"), default="stall",
                    help="what joins in the second window: a client that never reads (stall, the default), the "
                         "teacher's console watching the class (console: class mode only), or every student "
                         "opening their live run in the Rerun viewer served from /rerun/ (viewers: the server "
                         "runs with --rerun)")
    ap.add_argument("--viewers-nice", type=int, default=19, choices=range(20), metavar="N",
                    help="--second viewers: the niceness of the viewers' process (default 19: the students' "
                         "machines are not the server's, so their downloads take only the CPU it leaves; 0: "
                         "they compete with it for the server's cores)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--profile", metavar="FILE", help="run the server's event loop under cProfile, stats to FILE "
                                                      "(FILE.solo and FILE.class with --mode both)")
    args = ap.parse_args()
    if not (1 <= args.window <= 120 and 1 <= args.clients <= 16 and 0 <= args.runs <= 64):
        ap.error("bounded: --window 1..120, --clients 1..16, --runs 0..64")

    if args.second == "console" and args.mode != "class":
        ap.error("--second console needs --mode class (a console watches a class)")
    info = machine()
    info["load_average_at_start"] = os.getloadavg()[0]
    print(f"machine {info['cpu']}, {info['cores']} cores, Python {info['python']}; load average "
          f"{info['load_average_at_start']:.2f} at start", file=sys.stderr)
    t0 = time.time()
    modes = MODES if args.mode == "both" else (args.mode,)
    reports = {mode: serve_and_load(args, mode) for mode in modes}
    # one mode: without and with the stalled client; both: each window's solo and class side by side
    second = args.second
    columns = [(f"{mode}{', stall' if window == 'with_stall' else ''}" if len(modes) > 1 else
                window.replace("_", " ").replace("stall", second), r[window], r)
               for window in ("without_stall", "with_stall") for mode, r in reports.items()]
    print(table(columns))
    for report in reports.values():
        summary(report, args)
    print(f"load average {info['load_average_at_start']:.2f} at start, {os.getloadavg()[0]:.2f} at the end; "
          f"{time.time() - t0:.0f} s in all")
    if args.json:
        Path(args.json).write_text(json.dumps({"machine": info, **reports}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
