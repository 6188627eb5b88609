"""Class mode's tokens (REST and streams), CORS off unless configured, loopback by default."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from server.cli.serve import startup_message as _startup_message
from server.config import Settings

ClientWith = Callable[..., AbstractContextManager[TestClient]]
TOKEN = "s3cret-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


def test_class_mode_guards_every_run_request_and_stream(client_with: ClientWith,
                                                        until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(teacher_token=TOKEN) as client:
        assert client.get("/api/health").json()["auth"] is True
        body = {"preset": "C1", "overrides": {"duration": 0.05}}
        r = client.post("/api/runs", json=body)
        assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
        assert "class mode" in r.json()["detail"] and "POST /api/join" in r.json()["detail"]
        assert client.post("/api/runs", json=body, headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert client.post("/api/runs", json=body, headers={"Authorization": TOKEN}).status_code == 401
        run = client.post("/api/runs", json=body, headers=AUTH).json()
        assert run["owner"] == "teacher" and run["owner_name"] == "the teacher"
        done = until_status(client, run["id"], ("completed",), headers=AUTH)
        url = f"/api/runs/{run['id']}"
        assert client.get(f"{url}/signals", headers=AUTH).status_code == 200
        for method, path in (("GET", url), ("GET", f"{url}/signals"), ("GET", f"{url}/recording.rrd"),
                             ("GET", "/api/runs"), ("GET", "/api/sweeps"), ("PATCH", url), ("DELETE", url),
                             ("POST", f"{url}/stop"), ("POST", f"{url}/pause"), ("POST", f"{url}/resume")):
            assert client.request(method, path, json={}).status_code == 401, (method, path)
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(f"{url}/stream") as ws:
            ws.receive_text()
        assert info.value.code == 1008
        ticket = client.post("/api/stream-tickets", headers=AUTH).json()["ticket"]
        with client.websocket_connect(f"{url}/stream?ticket={ticket}") as ws:
            assert ws.receive_json()["type"] == "hello"
            assert ws.receive_json() == {"type": "end", "status": "completed", "t_reached": done["t"],
                                         "message": "", "metrics": {n: lane["metrics"] for n, lane in
                                                                    done["lanes"].items()},
                                         "lane_status": {n: {"status": "completed", "diverged_at": None}
                                                         for n in done["lanes"]}, "events": []}
        with client.websocket_connect(f"{url}/stream", headers=dict(AUTH)) as ws:
            assert ws.receive_json()["type"] == "hello"
        assert client.delete(url, headers=AUTH).status_code == 204


def test_without_token_nothing_is_asked(client: TestClient) -> None:
    assert client.get("/api/health").json()["auth"] is False


def test_stream_of_an_unknown_run_or_lane_or_signal_is_refused(client: TestClient,
                                                              until_status: Callable[..., dict[str, Any]]) -> None:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.05}}).json()
    until_status(client, run["id"], ("completed",))
    for path, named in (("0123456789abcdef/stream", "no such run"), ("not-an-id/stream", "not a run id"),
                        (f"{run['id']}/stream?lanes=pd", "lanes pd"), (f"{run['id']}/stream?signals=x", "signals x"),
                        (f"{run['id']}/stream?every=0", "query parameter every = '0'")):
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(f"/api/runs/{path}") as ws:
            ws.receive_text()
        assert info.value.code == 1008 and named in info.value.reason, path


def test_cors_is_off_unless_origins_are_configured(client_with: ClientWith) -> None:
    preflight = {"Origin": "http://example.org", "Access-Control-Request-Method": "POST"}
    with client_with() as client:
        r = client.get("/api/health", headers={"Origin": "http://example.org"})
        assert "access-control-allow-origin" not in r.headers
        assert "access-control-allow-origin" not in client.options("/api/runs", headers=preflight).headers
    with client_with(cors_origins=["http://example.org"]) as client:
        r = client.options("/api/runs", headers=preflight)
        assert r.headers["access-control-allow-origin"] == "http://example.org"
        other = client.get("/api/health", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in other.headers


def test_loopback_by_default_and_class_mode_beyond_it() -> None:
    assert Settings().host == "127.0.0.1" and not Settings().class_mode
    assert "this machine only" in _startup_message("127.0.0.1", 8000, class_mode=False)
    assert "class mode" not in _startup_message("127.0.0.1", 8000, class_mode=False)
    shared = _startup_message("0.0.0.0", 8000, class_mode=True)
    assert "every machine" in shared and "class mode" in shared
    assert Settings(host="0.0.0.0").class_mode and Settings(teacher_token="t").class_mode
    with pytest.raises(ValueError, match="serving beyond loopback needs class mode"):
        Settings(host="0.0.0.0", mode="solo")
