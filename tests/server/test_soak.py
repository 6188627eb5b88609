"""Bounded growth over time, at a scale that runs in well under a minute (``benchmarks/bench_soak.py`` is the
hour-long version): a live run PATCHed 100 times a second keeps at most ``max_events`` changes and refuses the
next with a 409 that says so, its GET answer stops growing there; a client that opens and closes 600
streams (politely or by dropping the connection) leaves no stream, task or file descriptor behind."""

from __future__ import annotations

import base64
import os
import socket
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest
from support import Served, wait_for
from websockets.sync.client import connect

MAX_EVENTS = 150
STREAMS = 600
WARM_UP = 100  # streams before the counts are taken
LEAK_KIB = 16  # per stream, the most resident memory may grow by (a stream that leaked its buffers: more)


def fds(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/fd").iterdir()))


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    root = tmp_path_factory.mktemp("soak")
    srv = Served(root / "data", root / "server.log",
                 env={"PM1R_RECORD": "false", "PM1R_MAX_EVENTS": str(MAX_EVENTS)}).start()
    yield srv
    srv.stop()


def test_a_run_patched_100_times_a_second_stays_bounded(server: Served) -> None:
    run = server.create(preset="C1", mode="live", overrides={"duration": 120})
    server.until(run["id"], ("running",))
    url = f"{server.base}/api/runs/{run['id']}"
    n = 2 * MAX_EVENTS

    def patch(k: int) -> tuple[int, int, str]:
        r = client.patch(url, json={"overrides": {"lanes.adrc.omega": 200 + k}})
        return k, r.status_code, r.json().get("detail", "")

    # 100 a second whatever each takes to answer (a change waits for the worker): up to 16 in flight
    with httpx.Client(timeout=30, limits=httpx.Limits(max_connections=16)) as client, ThreadPoolExecutor(16) as pool:
        futures = []
        start = time.monotonic()
        for k in range(n):
            time.sleep(max(0.0, start + k / 100 - time.monotonic()))
            futures.append(pool.submit(patch, k))
        answers = [f.result() for f in futures]
    accepted = {k for k, status, _ in answers if status == 200}
    refused = [detail for _, status, detail in answers if status == 409]
    assert len(accepted) == MAX_EVENTS and len(refused) == n - MAX_EVENTS, sorted({s for _, s, _ in answers})
    assert set(refused) == {
        f"run {run['id']} has had {MAX_EVENTS} changes: allowed <= {MAX_EVENTS} per run (server limit max_events, "
        "PM1R_MAX_EVENTS); start a new run to change it further"}
    got = server.http.get(url)
    events = got.json()["events"]
    assert sorted(e["overrides"]["lanes.adrc.omega"] - 200 for e in events) == sorted(accepted)
    size = len(got.content)
    for k in range(20):  # refused ones change nothing: the answer does not grow
        assert server.http.patch(url, json={"overrides": {"lanes.adrc.omega": 900 + k}}).status_code == 409
    assert len(server.http.get(url).content) <= size + 100  # (t and the metrics move on)
    server.http.post(f"{url}/stop")


def _drop_after_handshake(port: int, path: str) -> None:
    """Open a stream by hand and drop the TCP connection once the server has accepted it: no close frame."""
    key = base64.b64encode(os.urandom(16)).decode()
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.sendall(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                     f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
        got = b""
        while b"\r\n\r\n" not in got:
            got += sock.recv(4096)
        assert got.startswith(b"HTTP/1.1 101"), got[:100]


def test_opening_and_closing_streams_leaves_nothing_behind(server: Served) -> None:
    assert server.proc is not None
    pid = server.proc.pid
    run = server.create(preset="C1", mode="live", overrides={"duration": 300})
    server.until(run["id"], ("running",))
    wait_for(lambda: server.run(run["id"])["t"] > 1.0, "a second of the run")
    # paused, its history stays the same size: what each stream costs is then the same from the first to the last
    assert server.http.post(f"/api/runs/{run['id']}/pause").json()["status"] == "paused"
    path = f"/api/runs/{run['id']}/stream"

    def health() -> dict[str, int]:
        workers: dict[str, int] = server.http.get("/api/health").json()["workers"]
        return workers

    def streams(n: int) -> None:
        for k in range(n):
            if k % 2:
                _drop_after_handshake(server.port, path)
            else:
                with connect(f"ws://127.0.0.1:{server.port}{path}?history=true", open_timeout=30) as ws:
                    ws.recv(timeout=30)  # the hello; then a normal close

    streams(WARM_UP)  # what is allocated once (buffers the allocator keeps) is out of the way of the count
    wait_for(lambda: health()["streams"] == 0, "the warm-up streams to close")
    tasks, files = health()["tasks"], fds(pid)
    # a leak grows the memory in each half of the streams alike; what the allocator takes once (a new arena for
    # a thread when the machine is loaded) shows in one half only: the smaller growth is the one counted
    grown = []
    for _ in range(2):
        memory = rss_kib(pid)
        streams(STREAMS // 2)
        wait_for(lambda: health()["streams"] == 0, "every stream to be closed on the server's side", timeout=30)
        wait_for(lambda: health()["tasks"] <= tasks, f"the loop's tasks to come back to {tasks}", timeout=30)
        wait_for(lambda: fds(pid) <= files, f"the server's file descriptors to come back to {files}", timeout=30)
        grown.append(rss_kib(pid) - memory)
    assert min(grown) < LEAK_KIB * STREAMS // 2, f"resident memory grew {grown} KiB over {STREAMS // 2} streams each"
    server.http.post(f"/api/runs/{run['id']}/stop")
