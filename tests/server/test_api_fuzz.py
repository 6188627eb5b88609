"""Property-based fuzzing of every operation of the API: schemathesis generates requests from the app's own
OpenAPI schema (valid ones and invalid ones) and sends them to a real ``pm1r serve``. With a fixed seed and a
bounded number of examples per operation: no answer is a 5xx, every answer's status, content type and body
match the schema, and what the schema says is invalid is refused with a 4xx.

Path parameters that name a run are drawn from random ids and from runs that exist (finished and live), so the
operations on a run are exercised beyond their 404s. The same server shows that an oversized body is refused
before it has arrived.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import hypothesis.strategies as st
import pytest
import schemathesis
from hypothesis import HealthCheck, Phase, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)
from support import FINISHED, Served, wait_for

from server.config import Settings
from server.main import create_app

EXAMPLES = 12  # per operation: the whole fuzz stays well under a minute
LIMITS = {  # runs the fuzz can start stay small and few
    "PM1R_MAX_LIVE_RUNS": "2", "PM1R_MAX_QUEUED_BATCH": "4", "PM1R_MAX_DURATION": "30",
    "PM1R_MAX_SAMPLES": "100000", "PM1R_MAX_REALTIME_FACTOR": "100", "PM1R_RECORD": "false",
}
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance,
          response_headers_conformance, negative_data_rejection]

# the schema the app serves at /openapi.json (the test below checks that it is that very document)
OPENAPI = create_app(Settings(data_dir=Path("unused"))).openapi()
schema = schemathesis.openapi.from_dict(OPENAPI)
KNOWN_RUNS: list[str] = []


@schema.hook
def flatmap_path_parameters(context: Any, path_parameters: dict[str, Any]) -> st.SearchStrategy[dict[str, Any]]:
    if not path_parameters or "run_id" not in path_parameters or not KNOWN_RUNS:
        return st.just(path_parameters)
    return st.sampled_from([path_parameters, *({**path_parameters, "run_id": r} for r in KNOWN_RUNS)])


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    root = tmp_path_factory.mktemp("fuzz")
    srv = Served(root / "data", root / "server.log", env=LIMITS).start()
    done = srv.create(preset="C1", overrides={"duration": 0.2})
    srv.until(done["id"], FINISHED)
    live = srv.create(preset="C1", mode="live", overrides={"duration": 30})
    KNOWN_RUNS[:] = [done["id"], live["id"]]
    yield srv
    for item in srv.http.get("/api/runs", params={"limit": 500}).json()["items"]:
        if item["status"] not in FINISHED:
            srv.http.post(f"/api/runs/{item['id']}/stop")
    srv.stop()


def test_the_fuzzed_schema_is_the_one_the_server_serves(served: Served) -> None:
    assert served.http.get("/openapi.json").json() == OPENAPI
    paths = set(OPENAPI["paths"])
    assert {"/api/runs", "/api/runs/{run_id}", "/api/runs/{run_id}/stop", "/api/health"} <= paths


@schema.parametrize()
@settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
          phases=[Phase.explicit, Phase.generate], suppress_health_check=list(HealthCheck))
def test_no_operation_answers_5xx_or_off_its_schema(case: schemathesis.Case, served: Served) -> None:
    case.call_and_validate(base_url=served.base, checks=CHECKS, timeout=30)
    wait_for(lambda: served.http.get("/api/health").status_code == 200, "the server to stay up", timeout=5)


def _answer(sock: socket.socket) -> bytes:
    got = b""
    while b"\r\n\r\n" not in got:
        more = sock.recv(65536)
        if not more:
            break
        got += more
    return got


def test_an_oversized_body_is_refused_before_it_has_arrived(served: Served) -> None:
    limit = int(served.http.get("/api/health").json()["limits"]["max_body_bytes"])
    head = "POST /api/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
    with socket.create_connection(("127.0.0.1", served.port), timeout=30) as sock:  # a gigabyte announced, none sent
        sock.sendall(f"{head}Content-Length: {1 << 30}\r\n\r\n".encode())
        answer = _answer(sock)
    assert answer.startswith(b"HTTP/1.1 413"), answer
    with socket.create_connection(("127.0.0.1", served.port), timeout=30) as sock:  # chunked: no length at all
        sock.sendall(f"{head}Transfer-Encoding: chunked\r\n\r\n".encode())
        piece = b"%x\r\n%s\r\n" % (65536, b" " * 65536)
        sent = 0
        sock.settimeout(0.05)
        answer = b""
        # the body never ends (no last chunk): the answer comes once the limit is passed (plus what the loopback
        # buffers hold), or never
        while not answer and sent <= 32 * limit:
            sock.sendall(piece)
            sent += 65536
            try:
                answer = _answer(sock)
            except TimeoutError:
                pass
    assert answer.startswith(b"HTTP/1.1 413"), answer
    assert sent > limit
