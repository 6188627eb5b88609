"""A hostile or careless client against a real ``pm1r serve`` on loopback: requests whose cost would grow with a
number in them are refused from that number, before anything of that size is built (the server's peak resident
memory, ``VmHWM``, shows that nothing was); a body it cannot parse says why; a body over the limit gets its 413
even from a client that sends the whole body before it reads the answer (Python's urllib)."""

from __future__ import annotations

import json
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support import Served

MB = 1 << 20
LIMITS = {"PM1R_RECORD": "false", "PM1R_WARM_WORKERS": "false"}


def memory_kib(pid: int, field: str) -> int:
    """``VmRSS`` (resident now) or ``VmHWM`` (the peak resident so far) of a process, in KiB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {field} in /proc/{pid}/status")


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    root = tmp_path_factory.mktemp("hostile")
    srv = Served(root / "data", root / "server.log", env=LIMITS).start()
    yield srv
    srv.stop()


# what a sweep's size is counted from, for each form a size can take; each would take from gigabytes to more
# memory than exists if it were built first
HUGE_SWEEPS: list[tuple[dict[str, Any], str]] = [
    ({"axes": ["lanes.adrc.omega=1:2:100000000"]},
     "runs = 100000000 (100000000 configuration(s) x 1 sample(s)): allowed <= 1000000 (server limit "
     "max_sweep_runs, PM1R_MAX_SWEEP_RUNS)"),
    ({"axes": ["lanes.adrc.omega=1:2:" + "9" * 40]}, "the count has 40 digits"),
    ({"axes": [{"path": "lanes.adrc.omega", "start": 1, "stop": 2, "num": 10**12, "scale": "log"}]},
     "runs = 1000000000000 (1000000000000 configuration(s)"),
    ({"axes": ["lanes.adrc.omega=1:2:1000", "plant.J=0.01:0.1:1000", "lanes.adrc.kp=1:2:1000"]},
     "runs = 1000000000 (1000 x 1000 x 1000 configuration(s)"),
    ({"monte_carlo": ["plant.J=rel:0.1"], "samples": 10**15}, "runs = 1000000000000000 (1 configuration(s) x "
     "1000000000000000 sample(s))"),
    ({"axes": ["lanes.adrc.omega=" + ",".join(["300"] * 200_000)]},
     "axes: 200000 values (lanes.adrc.omega 200000): allowed <= 4096 over all the axes of a sweep (server limit "
     "max_axis_values, PM1R_MAX_AXIS_VALUES)"),
    ({"axes": [{"path": "lanes.adrc.omega", "values": [300.0] * 100_000}]}, "axes: 100000 values"),
    ({"monte_carlo": [",".join(f"plant.J{i}=rel:0.1" for i in range(5000))]},
     "axes, monte_carlo: 5000 fields (0 axes, 5000 Monte Carlo); allowed <= 16 (server limit max_sweep_fields, "
     "PM1R_MAX_SWEEP_FIELDS)"),
]


def test_huge_sweeps_are_refused_from_their_specification(server: Served) -> None:
    assert server.proc is not None
    pid = server.proc.pid
    server.http.get("/api/sweeps")  # the route's first use out of the way
    peak = memory_kib(pid, "VmHWM")
    took: dict[str, float] = {}
    for change, needle in HUGE_SWEEPS:
        t0 = time.monotonic()
        r = server.http.post("/api/sweeps", json={"preset": "C1", **change})
        took[needle] = time.monotonic() - t0
        assert r.status_code == 422, r.text[:300]
        assert needle in r.json()["detail"], r.json()["detail"][:300]
    grown = memory_kib(pid, "VmHWM") - peak
    # the 10^8-point axis alone was 4 GB; the bodies themselves (up to a megabyte, parsed) are what remains
    assert grown < 64 * 1024, f"the server's peak resident memory grew by {grown} KiB"
    # before the fix the first one took 19 s (10^8 points built); 2 s is a margin for a loaded machine, not a
    # measurement: what was built shows in the peak memory above
    assert max(took.values()) < 2.0, took
    assert server.http.get("/api/sweeps").json()["total"] == 0  # none of them was queued


def test_an_analysis_names_each_input_and_output_at_most_once_each(server: Served) -> None:
    """An analysis computes each input and output it is given at every frequency, a name given again again: a
    megabyte of ``"reference"`` (some 80,000 of them) would be gigabytes of responses. The lists hold at most the
    names there are (5 inputs, 4 outputs), counted before anything is computed."""
    assert server.proc is not None
    peak = memory_kib(server.proc.pid, "VmHWM")
    for field, name, most in (("inputs", "reference", 5), ("outputs", "y", 4)):
        r = server.http.post("/api/analysis", json={"preset": "C1", field: [name] * 80_000})
        assert r.status_code == 422, r.text[:300]
        assert f"{field} = ['{name}', '{name}'" in r.json()["detail"] and f"at most {most} items" in \
            r.json()["detail"], r.json()["detail"][:300]
    assert memory_kib(server.proc.pid, "VmHWM") - peak < 64 * 1024
    r = server.http.post("/api/analysis", json={"preset": "C1", "inputs": ["reference"], "outputs": ["y", "u"],
                                                "omega": [1.0, 10.0]})
    assert r.status_code == 200, r.text[:300]


@pytest.mark.parametrize(
    ("body", "needle"),
    [
        (b"[" * 1000 + b"]" * 1000, "body: nested too deeply to parse"),
        (b'{"overrides": {"name": ' + b"[" * 5000 + b"]" * 5000 + b"}}", "body: nested too deeply to parse"),
        (b'{"preset": "C1", "mode": "b\xffatch"}', "body: not UTF-8 text: byte 27 (0xff)"),
        (b'{"preset": "C1",', "body: not valid JSON at character 16"),
    ],
)
def test_a_body_that_cannot_be_parsed_says_why(server: Served, body: bytes, needle: str) -> None:
    r = server.http.post("/api/runs", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code in (400, 422), r.text
    assert needle in r.json()["detail"]


def _urllib_post(url: str, body: bytes) -> tuple[int, dict[str, Any]]:
    request = urllib.request.Request(url, data=body, method="POST", headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=30) as answer:
            return answer.status, json.loads(answer.read())
    except urllib.error.HTTPError as exc:
        with exc:
            return exc.code, json.loads(exc.read())


def test_urllib_sees_the_413_of_a_body_over_the_limit(server: Served) -> None:
    body = b'{"preset": "C1", "overrides": {"description": "' + b"x" * (3 * MB) + b'"}}'
    for _ in range(20):  # it used to fail now and then: the server closed while the body was arriving
        status, data = _urllib_post(f"{server.base}/api/runs", body)
        assert status == 413, data
        assert f"request body of {len(body)} bytes: larger than max_body_bytes = {MB}" in data["detail"]
    assert server.http.get("/api/health").status_code == 200


def _read_until_closed(sock: socket.socket) -> bytes:
    got = b""
    while more := sock.recv(65536):  # a reset raises ConnectionResetError here
        got += more
    return got


def test_a_chunked_body_over_the_limit_is_read_before_its_413(server: Served) -> None:
    head = b"POST /api/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n" \
           b"Transfer-Encoding: chunked\r\n\r\n"
    piece = b"%x\r\n%s\r\n" % (65536, b" " * 65536)
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(head + piece * 48 + b"0\r\n\r\n")  # 3 MB, then the body's end; only then is anything read
        answer = _read_until_closed(sock)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
    assert b"more than max_body_bytes = 1048576 bytes" in answer


def test_a_client_waiting_for_100_continue_gets_the_413_without_sending_its_body(server: Served) -> None:
    head = (b"POST /api/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: %d\r\nExpect: 100-continue\r\n\r\n" % (3 * MB))
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(head)  # as curl does: the body only after "100 Continue", which must not come
        answer = _read_until_closed(sock)
    assert answer.startswith(b"HTTP/1.1 413"), answer[:200]
