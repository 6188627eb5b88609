"""The event loop never waits on work: while a hostile client sends every operation of the schema (schemathesis,
valid and invalid requests), extreme values chosen by hand (the largest sweep allowed, the longest exports and
histories, absurd numbers) and the requests of issue 20, a probe asks ``GET /api/health`` over and over; every
answer comes within 100 ms and the server's peak resident memory stays within 300 MB of its idle size.

The bound is absolute, on the maximum, and holds on a machine shared with others as follows. Each answer's time
is split into what the machine's load cost it and the rest: the probe reads, before and after each answer, how
long the server's threads and its own thread have waited for a core (``/proc/<pid>/task/<tid>/schedstat``: time
runnable but not running). On an idle machine that wait is nil and the answer's time is the server's own; on a
loaded one (two cores shared by six test runs: the probe saw single answers of the idle server take 300 ms) it is
most of the answer's time, and it is not the server's doing. What is left is the time the loop computed, or
waited for the GIL held by a thread that was computing: what a server that blocks on work shows (the sweep built on
the loop that held it 19 s was 19 s of CPU), and what must stay under 100 ms, some fifty times an idle answer.
The wait of a thread holding the GIL counts as load too: a C call of a few milliseconds (the longest the server
makes in a thread) takes a hundred when the machine gives its thread a core one time slice in ten.

The raw answers are held to a looser bound as well, their p99 within 100 ms of the idle server's p99 in the same
run (a few seconds before and after the hostile traffic): the load raises both.
"""

from __future__ import annotations

import bisect
import contextlib
import json
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode
from support import FINISHED, Served, wait_for
from websockets.sync.client import connect

from server.config import Settings
from server.main import create_app

LAG_S = 0.100  # the longest an answer may take, less the waits for a core (the module's docstring says why)
LAG_P99_S = 0.100  # the raw answers' p99, above the idle p99
IDLE_S = 3.0  # the probe's idle windows, before and after the hostile traffic
MEMORY_BOUND_KIB = 300 * 1024  # above the idle server's resident size
FUZZ_BUDGET_S = 12.0  # schemathesis stops generating after this
EXAMPLES = 8  # per operation and generation mode
LIMITS = {  # the sizes a hostile client may ask for: what the memory bound is held against (docs/limits.md)
    "PM1R_MAX_LIVE_RUNS": "2", "PM1R_MAX_QUEUED_BATCH": "4", "PM1R_MAX_DURATION": "30",
    "PM1R_MAX_SAMPLES": "100000", "PM1R_MAX_LANES": "3", "PM1R_MAX_REALTIME_FACTOR": "100",
    "PM1R_RECORD": "false", "PM1R_MAX_SWEEP_RUNS": "5000", "PM1R_MAX_QUEUED_SWEEPS": "2",
    "PM1R_SWEEP_WORKERS": "1",
}
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(data_dir=Path("unused"))).openapi())


def memory_kib(pid: int, field: str) -> int:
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

    def answers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
        """Each answer's time [s], the part of it that is the server's own (less the waits for a core) [s] and the
        phase it was asked in, and the statuses that were not 200."""
        rows = [line.split() for line in self.out.read_text().splitlines() if line.count(" ") == 5]
        # beside the probe's answers, for a look after a failure: when each phase began
        self.out.with_name("phases.txt").write_text("".join(f"{t} {label}\n" for t, label in self.marks))
        starts = [t for t, _ in self.marks]
        labels = [self.marks[bisect.bisect_right(starts, float(row[0])) - 1][1] for row in rows]
        bad = [int(row[2]) for row in rows if row[2] != "200"]
        took = np.array([float(row[1]) for row in rows])
        own = np.maximum(took - np.array([float(row[3]) for row in rows]), 0.0)
        return took, own, np.array(labels), bad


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

    def post(self, path: str, **kw: Any) -> httpx.Response:
        return self._send("POST", path, **kw)

    def get(self, path: str, **kw: Any) -> httpx.Response:
        return self._send("GET", path, **kw)

    def _send(self, method: str, path: str, **kw: Any) -> httpx.Response:
        self.sent += 1
        what = kw.get("params") or kw.get("json") or kw.get("content") or ""
        self.probe.phase = f"{method} {path} {str(what)[:60]}"
        return self.srv.http.request(method, path, **kw)


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Hostile]:
    root = tmp_path_factory.mktemp("lag")
    srv = Served(root / "data", root / "server.log", env=LIMITS).start()
    h = Hostile(srv)
    done = srv.create(preset="C1", overrides={"duration": 30})  # the longest run allowed: 30000 samples
    srv.until(done["id"], FINISHED)
    srv.saved(done["id"])
    live = srv.create(preset="C1", mode="live", overrides={"duration": 30}, realtime_factor=100)
    sweep = srv.http.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.05},
                                                "axes": ["lanes.adrc.omega=100:300:3"]}).json()
    wait_for(lambda: srv.http.get(f"/api/sweeps/{sweep['id']}").json()["status"] == "completed", "the sweep")
    h.known_runs[:] = [done["id"], live["id"]]
    h.known_sweeps[:] = [sweep["id"]]
    for path in ("/api/health", "/api/runs", "/api/sweeps", f"/api/runs/{done['id']}/signals"):
        srv.http.get(path)  # every route's first use (imports, caches) before the idle size is taken
    h.idle_kib = memory_kib(h.pid, "VmRSS")
    h.probe.start()
    time.sleep(IDLE_S)  # the idle window before: probe.phase is "idle"
    yield h
    h.probe.stop()
    srv.stop()


def test_the_requests_of_issue_20(hostile: Hostile) -> None:
    hostile.probe.phase = "the_requests_of_issue_20"
    for _ in range(3):
        r = hostile.post("/api/sweeps", json={"preset": "C1", "axes": ["lanes.adrc.omega=1:2:100000000"]})
        assert r.status_code == 422 and "max_sweep_runs" in r.json()["detail"]
    r = hostile.post("/api/runs", content=b"[" * 1000 + b"]" * 1000, headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and "nested too deeply" in r.json()["detail"]
    big = b'{"overrides": {"description": "' + b"x" * (3 << 20) + b'"}}'
    for _ in range(3):
        request = urllib.request.Request(f"{hostile.srv.base}/api/runs", data=big, method="POST",
                                         headers={"Content-Type": "application/json"})
        with pytest.raises(urllib.error.HTTPError) as info:
            urllib.request.urlopen(request, timeout=30)
        assert info.value.code == 413
        info.value.close()
        hostile.sent += 1


def test_extreme_values(hostile: Hostile) -> None:
    hostile.probe.phase = "extreme_values"
    done, live = hostile.known_runs
    sweep = hostile.known_sweeps[0]
    # the largest sweep the server builds: 4096 axis values, each validated on its own (in a thread)
    r = hostile.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.01},
                                          "axes": ["lanes.adrc.omega=100:1000:4000", "lanes.adrc.kp=1:10:96"]})
    assert r.status_code == 422 and "max_sweep_runs" in r.json()["detail"]  # 384000 runs: counted, not built
    r = hostile.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.01},
                                          "axes": [{"path": "lanes.adrc.omega", "start": 100, "stop": 1000,
                                                    "num": 4096}]})
    assert r.status_code in (201, 429), r.text  # (it runs on: 4096 runs of 10 ms)
    bodies: list[dict[str, Any]] = [
        {"preset": "C1", "overrides": {"duration": 1e6, "ts": 1e-9}},
        {"preset": "C1", "overrides": {"ts": 1e-300}},
        {"preset": "C1", "overrides": {f"lanes.l{i}": {"controller": "pd"} for i in range(5000)}},
        {"preset": "C1", "overrides": {"reference.extra": [{"kind": "step"}] * 10_000}},
        {"preset": "C1", "mode": "live", "realtime_factor": 1e308},
        {"preset": "C1", "overrides": {"description": "x" * 900_000}},
    ]
    for body in bodies:
        assert hostile.post("/api/runs", json=body).status_code == 422
    r = hostile.srv.http.request("PATCH", f"/api/runs/{live}", json={"realtime_factor": 1e-3})
    assert r.status_code in (200, 409)
    for query in ({"every": 1}, {"every": 1_000_000}, {"t0": -1e308, "t1": 1e308}, {"format": "csv"},
                  {"format": "parquet"}, {"lanes": "," * 10_000}):
        for run in (done, live):
            assert hostile.get(f"/api/runs/{run}/signals", params=query).status_code in (200, 422)
    for query in ({"limit": 500, "offset": 2**63 - 1}, {"limit": 500}, {"status": "completed", "limit": 500}):
        assert hostile.get("/api/runs", params=query).status_code == 200
        assert hostile.get("/api/sweeps", params=query).status_code == 200
    for query in ({"limit": 1_000_000}, {"offset": 2**63 - 1}, {"format": "csv"}, {"format": "parquet"}):
        assert hostile.get(f"/api/sweeps/{sweep}/results", params=query).status_code == 200
    # whole histories, every sample, several streams at once
    with contextlib.ExitStack() as stack:
        url = f"ws://127.0.0.1:{hostile.srv.port}/api/runs/{{}}/stream?history=true&every=1"
        streams = [stack.enter_context(connect(url.format(run), open_timeout=30, max_size=None))
                   for run in (done, done, live, live)]
        for ws in streams:
            assert json.loads(ws.recv(timeout=30))["type"] == "hello"
            assert json.loads(ws.recv(timeout=30))["type"] in ("chunk", "end")  # the history's first piece
            hostile.sent += 1


def _fuzz(hostile: Hostile, operation: Any, mode: GenerationMode, deadline: float) -> None:
    count = [0]

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck), phases=[Phase.generate])
    def send(case: schemathesis.Case) -> None:
        if time.monotonic() > deadline:
            return
        count[0] += 1
        params = case.path_parameters or {}
        if "run_id" in params and count[0] % 2:
            params["run_id"] = hostile.known_runs[count[0] % len(hostile.known_runs)]
        if "sweep_id" in params and count[0] % 2:
            params["sweep_id"] = hostile.known_sweeps[0]
        response = case.call(base_url=hostile.srv.base, timeout=30)
        hostile.sent += 1
        assert response.status_code < 500, (case.method, case.formatted_path, response.text[:300])

    try:
        send()
    except Unsatisfiable:  # an operation without invalid inputs (GET /api/health)
        pass


def test_every_operation_fuzzed(hostile: Hostile) -> None:
    hostile.probe.phase = "every_operation_fuzzed"
    deadline = time.monotonic() + FUZZ_BUDGET_S
    for result in SCHEMA.get_all_operations():
        operation = result.ok()
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            _fuzz(hostile, operation, mode, deadline)


def test_the_loop_kept_answering_and_memory_stayed_bounded(hostile: Hostile) -> None:
    probe = hostile.probe
    assert hostile.sent >= 50, "the hostile tests above did not run (run the whole module)"
    wait_for(lambda: hostile.srv.http.get("/api/sweeps", params={"status": "running"}).json()["total"] == 0,
             "the sweeps the hostile client started to end")
    probe.phase = "idle"
    time.sleep(IDLE_S)  # the idle window after
    probe.stop()
    times, own, phases, bad = probe.answers()
    assert not bad, f"the probe had {len(bad)} answers that were not 200: {bad[:5]}"
    idle, busy = phases == "idle", phases != "idle"
    assert idle.sum() >= 50 and busy.sum() >= 100, f"the probe answered {idle.sum()} idle, {busy.sum()} busy"

    def slowest(values: np.ndarray) -> str:
        worst = sorted(((float(values[phases == p].max()), p) for p in set(phases)), reverse=True)[:6]
        return "; ".join(f"{p}: {t * 1e3:.0f} ms" for t, p in worst)

    worst = int(np.argmax(np.where(busy, own, -1.0)))
    assert own[worst] < LAG_S, (
        f"GET /api/health took {times[worst] * 1e3:.0f} ms, {own[worst] * 1e3:.0f} ms of it not waiting for a "
        f"core, while the hostile client sent {phases[worst]}; the slowest, less the waits: {slowest(own)}")
    p99, p99_idle = float(np.quantile(times[busy], 0.99)), float(np.quantile(times[idle], 0.99))
    assert p99 < p99_idle + LAG_P99_S, (
        f"GET /api/health p99 {p99 * 1e3:.0f} ms (max {times[busy].max() * 1e3:.0f} ms) over {busy.sum()} answers, "
        f"idle {p99_idle * 1e3:.0f} ms; the slowest answer while sending: {slowest(times)}")
    grown = memory_kib(hostile.pid, "VmHWM") - hostile.idle_kib
    probe.out.with_name("memory.txt").write_text(f"idle {hostile.idle_kib} KiB, peak {grown} KiB above it\n")
    assert grown < MEMORY_BOUND_KIB, f"the server's peak resident memory rose {grown / 1024:.0f} MB above idle"
