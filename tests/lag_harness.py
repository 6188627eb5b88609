"""The loop-lag harness: a real ``pm1r serve`` with the limits a shared server would have, a probe that asks
``GET /api/health`` over and over from a process of its own, and the hostile traffic sent meanwhile (careless
requests a shared server gets: a huge sweep, a deeply nested or oversized body, ...; extreme values chosen by
hand; every operation of the schema through schemathesis). The suite's ``tests/server/test_loop_lag.py`` asserts
its bounds; ``benchmarks/bench_loop_lag.py`` runs it for a set time and
prints its figures.

Each answer's time is split into what the machine's load cost it and the rest: the probe reads, before and after
each answer, how long the server's threads and its own thread have waited for a core
(``/proc/<pid>/task/<tid>/schedstat``: time runnable but not running). On an idle machine that wait is nil and the
answer's time is the server's own; on a loaded one it is most of the answer's time, and it is not the server's
doing.
"""

from __future__ import annotations

import bisect
import contextlib
import json
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from support import FINISHED, Served, wait_for
from websockets.sync.client import connect

LIMITS = {  # the sizes a hostile client may ask for: what the memory bound is held against (docs/limits.md)
    "PM1R_MAX_LIVE_RUNS": "2", "PM1R_MAX_QUEUED_BATCH": "4", "PM1R_MAX_DURATION": "30",
    "PM1R_MAX_SAMPLES": "100000", "PM1R_MAX_LANES": "3", "PM1R_MAX_REALTIME_FACTOR": "100",
    "PM1R_RECORD": "false", "PM1R_MAX_SWEEP_RUNS": "5000", "PM1R_MAX_QUEUED_SWEEPS": "2",
    "PM1R_SWEEP_WORKERS": "1",
}


def memory_kib(pid: int, field: str) -> int:
    """``VmRSS`` (resident now) or ``VmHWM`` (the peak so far) of a process, in KiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {field} in /proc/{pid}/status")


PROBE = """
import http.client, os, sys, time
host, port, out, pid = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]

def threads():
    # per thread of the server, and this one: ns on a core, and ns runnable without one (schedstat)
    got = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            with open(f"/proc/{pid}/task/{tid}/schedstat") as fh:
                got[tid] = [int(x) for x in fh.read().split()[:2]]
        except OSError:  # the thread ended
            pass
    with open("/proc/thread-self/schedstat") as fh:
        got["probe"] = [int(x) for x in fh.read().split()[:2]]
    return got

conn = http.client.HTTPConnection(host, port, timeout=30)
with open(out, "w", buffering=1) as f:
    while True:
        before = threads()
        t0 = time.monotonic()
        try:
            conn.request("GET", "/api/health")
            answer = conn.getresponse()
            answer.read()
            status = answer.status
        except OSError:
            status = -1
            conn.close()
            conn = http.client.HTTPConnection(host, port, timeout=30)
        dt = time.monotonic() - t0
        after = threads()
        waited = sum(w - before.get(tid, [0, 0])[1] for tid, (_, w) in after.items()) * 1e-9
        loop_cpu = (after[pid][0] - before[pid][0]) * 1e-9 if pid in before and pid in after else 0.0
        cpu = sum(c - before.get(tid, [0, 0])[0] for tid, (c, _) in after.items() if tid != "probe") * 1e-9
        f.write(f"{t0} {dt} {status} {waited} {loop_cpu} {cpu}\\n")
        time.sleep(0.01)
"""


@dataclass
class Answers:
    """The probe's answers: when each was asked [s, monotonic], how long it took [s], the part of that which is
    the server's own (less the waits for a core) [s], the phase it was asked in, and the statuses not 200."""

    asked: np.ndarray
    took: np.ndarray
    own: np.ndarray
    phases: np.ndarray
    bad: list[int]


class Probe:
    """Asks GET /api/health every 10 ms from a process of its own (this one's GIL, busy with hypothesis and with
    reading large answers, would delay it) and writes when it asked, how long the answer took and how long the
    server's threads and the probe waited for a core meanwhile; ``phase`` names what the hostile client was sending
    from then on."""

    def __init__(self, srv: Served, out: Path) -> None:
        self.srv = srv
        self.out = out
        self.proc: subprocess.Popen[bytes] | None = None
        self.marks: list[tuple[float, str]] = [(0.0, "idle")]

    @property
    def phase(self) -> str:
        return self.marks[-1][1]

    @phase.setter
    def phase(self, label: str) -> None:
        self.marks.append((time.monotonic(), label))

    def start(self) -> None:
        assert self.srv.proc is not None
        self.proc = subprocess.Popen([sys.executable, "-c", PROBE, "127.0.0.1", str(self.srv.port), str(self.out),
                                      str(self.srv.proc.pid)])

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(10)

    def answers(self) -> Answers:
        rows = [line.split() for line in self.out.read_text().splitlines() if line.count(" ") == 5]
        # beside the probe's answers, for a look after a failure: when each phase began
        self.out.with_name("phases.txt").write_text("".join(f"{t} {label}\n" for t, label in self.marks))
        starts = [t for t, _ in self.marks]
        labels = [self.marks[bisect.bisect_right(starts, float(row[0])) - 1][1] for row in rows]
        took = np.array([float(row[1]) for row in rows])
        own = np.maximum(took - np.array([float(row[3]) for row in rows]), 0.0)
        return Answers(np.array([float(row[0]) for row in rows]), took, own, np.array(labels),
                       [int(row[2]) for row in rows if row[2] != "200"])


class Hostile:
    """The server, its probe, and what the hostile client knows of it (runs and sweeps to aim at)."""

    def __init__(self, srv: Served) -> None:
        assert srv.proc is not None
        self.srv = srv
        self.pid = srv.proc.pid
        self.sent = 0
        self.known_runs: list[str] = []
        self.known_sweeps: list[str] = []
        self.probe = Probe(srv, srv.data_dir.parent / "probe.txt")
        self.idle_kib = 0
        self.loads: list[float] = []  # the machine's 1-minute load average as the probe started

    def post(self, path: str, **kw: Any) -> httpx.Response:
        return self._send("POST", path, **kw)

    def get(self, path: str, **kw: Any) -> httpx.Response:
        return self._send("GET", path, **kw)

    def _send(self, method: str, path: str, **kw: Any) -> httpx.Response:
        self.sent += 1
        what = kw.get("params") or kw.get("json") or kw.get("content") or ""
        self.probe.phase = f"{method} {path} {str(what)[:60]}"
        return self.srv.http.request(method, path, **kw)


def _targets(srv: Served, duration: float, need: tuple[str, ...] = ("done", "live", "sweep")) -> dict[str, str]:
    """A finished run of ``duration`` seconds, a live run and a completed sweep, those of ``need``."""
    made: dict[str, str] = {}
    if "done" in need:
        made["done"] = srv.create(preset="C1", overrides={"duration": duration})["id"]
    if "live" in need:
        made["live"] = srv.create(preset="C1", mode="live", overrides={"duration": 30}, realtime_factor=100)["id"]
    if "sweep" in need:
        made["sweep"] = srv.http.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.05},
                                                           "axes": ["lanes.adrc.omega=100:300:3"]}).json()["id"]
    if "done" in made:
        srv.until(made["done"], FINISHED)
        srv.saved(made["done"])
    if "sweep" in made:
        wait_for(lambda: srv.http.get(f"/api/sweeps/{made['sweep']}").json()["status"] == "completed", "the sweep")
    return made


def restore(h: Hostile, duration: float) -> None:
    """Make again the targets that the fuzzed operations deleted (a case may DELETE a known run or sweep)."""
    (done, live), sweep = h.known_runs, h.known_sweeps[0]
    gone = tuple(name for name, path in (("done", f"/api/runs/{done}"), ("live", f"/api/runs/{live}"),
                                         ("sweep", f"/api/sweeps/{sweep}")) if h.srv.http.get(path).status_code == 404)
    made = _targets(h.srv, duration, gone)
    h.known_runs[:] = [made.get("done", done), made.get("live", live)]
    h.known_sweeps[:] = [made.get("sweep", sweep)]


def start(root: Path, duration: float = 30.0) -> Hostile:
    """The server with what the hostile client aims at (a finished run of ``duration`` seconds, 30 being the
    longest allowed: 30000 samples of three lanes; a live run; a sweep), its idle size taken once every route has
    been used once, and the probe started."""
    srv = Served(root / "data", root / "server.log", env=LIMITS).start()
    h = Hostile(srv)
    made = _targets(srv, duration)
    h.known_runs[:] = [made["done"], made["live"]]
    h.known_sweeps[:] = [made["sweep"]]
    for path in ("/api/health", "/api/runs", "/api/sweeps", f"/api/runs/{made['done']}/signals",
                 f"/api/sweeps/{made['sweep']}/results"):
        srv.http.get(path)  # every route's first use (imports, caches) before the idle size is taken
    h.idle_kib = memory_kib(h.pid, "VmRSS")
    h.loads.append(os.getloadavg()[0])
    h.probe.start()
    return h


def stop(h: Hostile) -> None:
    h.probe.stop()
    h.srv.stop()


def the_careless_requests(h: Hostile, repeat: int = 3) -> None:
    h.probe.phase = "the_careless_requests"
    for _ in range(repeat):
        r = h.post("/api/sweeps", json={"preset": "C1", "axes": ["lanes.adrc.omega=1:2:100000000"]})
        assert r.status_code == 422 and "max_sweep_runs" in r.json()["detail"], r.text
    r = h.post("/api/runs", content=b"[" * 1000 + b"]" * 1000, headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and "nested too deeply" in r.json()["detail"], r.text
    big = b'{"overrides": {"description": "' + b"x" * (3 << 20) + b'"}}'
    for _ in range(repeat):
        request = urllib.request.Request(f"{h.srv.base}/api/runs", data=big, method="POST",
                                         headers={"Content-Type": "application/json"})
        try:
            urllib.request.urlopen(request, timeout=30)
            raise AssertionError("a body of 3 MB was taken")
        except urllib.error.HTTPError as info:
            assert info.code == 413, info.code
            info.close()
        h.sent += 1


EXTREME_BODIES: list[dict[str, Any]] = [  # runs refused from their numbers, before anything is built
    {"preset": "C1", "overrides": {"duration": 1e6, "ts": 1e-9}},
    {"preset": "C1", "overrides": {"ts": 1e-300}},
    {"preset": "C1", "overrides": {f"lanes.l{i}": {"controller": "pd"} for i in range(5000)}},
    {"preset": "C1", "overrides": {"reference.extra": [{"kind": "step"}] * 10_000}},
    {"preset": "C1", "mode": "live", "realtime_factor": 1e308},
    {"preset": "C1", "overrides": {"description": "x" * 900_000}},
    {"preset": "C1", "overrides": {"duration": [0.5] * 100_000}},
]


def extreme_values(h: Hostile) -> None:
    """The largest sweep the server builds, runs refused from absurd numbers, every export of the longest run
    and of the live one, the longest pages, whole histories on several streams at once."""
    h.probe.phase = "extreme_values"
    done, live = h.known_runs
    sweep = h.known_sweeps[0]
    r = h.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.01},
                                    "axes": ["lanes.adrc.omega=100:1000:4000", "lanes.adrc.kp=1:10:96"]})
    assert r.status_code == 422 and "max_sweep_runs" in r.json()["detail"], r.text  # 384000 runs: counted
    # 4096 axis values, each validated on its own (in a thread); cancelled once it runs, its partial table read
    r = h.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.01},
                                    "axes": [{"path": "lanes.adrc.omega", "start": 100, "stop": 1000,
                                              "num": 4096}]})
    assert r.status_code in (201, 429), r.text
    if r.status_code == 201:
        big = r.json()["id"]
        wait_for(lambda: h.srv.http.get(f"/api/sweeps/{big}").json()["done"] > 0, "the largest sweep to start")
        assert h.post(f"/api/sweeps/{big}/cancel").status_code in (200, 409)
        assert h.get(f"/api/sweeps/{big}/results").status_code in (200, 409)
    for body in EXTREME_BODIES:
        r = h.post("/api/runs", json=body)
        assert r.status_code == 422, (str(body)[:80], r.status_code, r.text[:200])
    r = h.srv.http.request("PATCH", f"/api/runs/{live}", json={"realtime_factor": 1e-3})
    assert r.status_code in (200, 409), r.text
    for run, query in ((done, {"every": 1}), (done, {"format": "csv"}), (done, {"format": "parquet"}),
                       (live, {"every": 1}), (live, {"format": "parquet"}), (done, {"every": 1_000_000}),
                       (done, {"t0": -1e308, "t1": 1e308}), (live, {"lanes": "," * 10_000})):
        assert h.get(f"/api/runs/{run}/signals", params=query).status_code in (200, 422)
    for query in ({"limit": 500, "offset": 2**63 - 1}, {"limit": 500}, {"status": "completed", "limit": 500}):
        assert h.get("/api/runs", params=query).status_code == 200
        assert h.get("/api/sweeps", params=query).status_code == 200
    for query in ({"limit": 1_000_000}, {"offset": 2**63 - 1}, {"format": "csv"}, {"format": "parquet"}):
        assert h.get(f"/api/sweeps/{sweep}/results", params=query).status_code == 200
    # whole histories, every sample, several streams at once
    with contextlib.ExitStack() as stack:
        url = f"ws://127.0.0.1:{h.srv.port}/api/runs/{{}}/stream?history=true&every=1"
        streams = [stack.enter_context(connect(url.format(run), open_timeout=30, max_size=None))
                   for run in (done, done, live)]
        for ws in streams:
            assert json.loads(ws.recv(timeout=30))["type"] == "hello"
            assert json.loads(ws.recv(timeout=30))["type"] in ("chunk", "end")  # the history's first piece
            h.sent += 1


def _fuzz(h: Hostile, operation: Any, mode: Any, examples: int) -> None:
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis.errors import Unsatisfiable

    count = [0]

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=examples, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate])
    def send(case: Any) -> None:
        count[0] += 1
        params = case.path_parameters or {}
        if "run_id" in params and count[0] % 2:
            params["run_id"] = h.known_runs[count[0] % len(h.known_runs)]
        if "sweep_id" in params and count[0] % 2:
            params["sweep_id"] = h.known_sweeps[0]
        response = case.call(base_url=h.srv.base, timeout=30)
        h.sent += 1
        assert response.status_code < 500, (case.method, case.formatted_path, response.text[:300])

    try:
        send()
    except Unsatisfiable:  # an operation without invalid inputs (GET /api/health)
        pass


def fuzz_every_operation(h: Hostile, schema: Any, examples: int, budget_s: float) -> None:
    """Every operation of the schema, ``examples`` valid and as many invalid cases each (schemathesis), half of
    them aimed at the known runs and sweeps; an operation not reached within ``budget_s`` is sent one case of each
    (generating a case takes tens of milliseconds: on a loaded machine the budget is what bounds the time)."""
    from schemathesis import GenerationMode

    h.probe.phase = "every_operation_fuzzed"
    deadline = time.monotonic() + budget_s
    for result in schema.get_all_operations():
        operation = result.ok()
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            _fuzz(h, operation, mode, examples if time.monotonic() < deadline else 1)


def wait_for_sweeps(h: Hostile) -> None:
    wait_for(lambda: h.srv.http.get("/api/sweeps", params={"status": "running"}).json()["total"] == 0,
             "the sweeps the hostile client started to end")
