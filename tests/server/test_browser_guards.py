"""The browser's guards: security headers on every answer, a WebSocket's Origin, the loopback Host (DNS
rebinding), the API's documentation served from this server; against the app and a real ``pm1r serve``."""

from __future__ import annotations

import json
import socket
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketDenialResponse
from support import Served, served
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.middleware import CSP, host_name, is_loopback, origin_of

ClientWith = Callable[..., AbstractContextManager[TestClient]]
HEADERS = {"content-security-policy": CSP, "x-content-type-options": "nosniff", "referrer-policy": "no-referrer"}
LOOPBACK_BASE = "http://127.0.0.1:8000"  # a TestClient answered as a server bound to loopback would be


def assert_hardened(r: httpx.Response) -> None:
    for name, value in HEADERS.items():
        assert r.headers.get(name) == value, (r.request.url, name, r.headers)
    csp = r.headers["content-security-policy"]
    assert "frame-ancestors 'self'" in csp and "'unsafe-inline'" not in csp and "script-src 'self';" in csp
    assert r.headers["server-timing"].startswith("app;dur="), r.headers  # (and how long the server took)


def test_every_answer_carries_the_security_headers(client: TestClient) -> None:
    for path in ("/api/health", "/api/runs", "/", "/sweep.html", "/style.css", "/main.js",
                 "/vendor/uplot/uPlot.esm.js", "/docs", "/api-docs.js", "/vendor/swagger-ui/swagger-ui-bundle.js",
                 "/openapi.json", "/api/runs/0123456789abcdef", "/no-such-file"):
        r = client.get(path)
        assert r.status_code == (404 if "no-such" in path or "0123" in path else 200), (path, r.status_code)
        assert_hardened(r)
    r = client.post("/api/runs", content=b" " * (2 << 20), headers={"Content-Type": "application/json"})
    assert r.status_code == 413  # refused by the body limit, before the app: the headers are there too
    assert_hardened(r)


def test_redoc_alone_may_have_inline_styles_never_inline_scripts(client: TestClient) -> None:
    r = client.get("/redoc")
    assert r.status_code == 200 and "redoc.standalone.js" in r.text
    csp = r.headers["content-security-policy"]
    assert "style-src 'self' 'unsafe-inline'" in csp and "script-src 'self';" in csp
    assert client.get("/vendor/redoc/redoc.standalone.js").status_code == 200


def test_the_pages_carry_no_inline_script_or_style() -> None:
    web = Path(__file__).resolve().parents[2] / "web"
    for page in ("index.html", "sweep.html", "api-docs.html", "api-redoc.html"):
        html = (web / page).read_text()
        scripts = html.split("<script")[1:]
        assert all(" src=" in s.split(">", 1)[0] and s.split(">", 1)[1].startswith("</script>") for s in scripts), page
        assert "<style" not in html and " style=" not in html and " onclick=" not in html, page


def stream_url(client: TestClient, until_status: Callable[..., dict[str, Any]]) -> str:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.05}}).json()
    until_status(client, run["id"], ("completed",))
    return f"/api/runs/{run['id']}/stream"


def test_a_websocket_from_a_foreign_origin_is_refused(client: TestClient,
                                                      until_status: Callable[..., dict[str, Any]]) -> None:
    url = stream_url(client, until_status)
    for origin in ("http://evil.example", "http://testserver.evil.example", "null", "https://testserver"):
        with pytest.raises(WebSocketDenialResponse) as info, client.websocket_connect(url, headers={"Origin": origin}):
            pass
        assert info.value.status_code == 403 and "is not this server's own" in info.value.json()["detail"], origin
    for headers in ({"Origin": "http://testserver"}, {"Origin": "HTTP://TestServer:80"}, {}):
        with client.websocket_connect(url, headers=headers) as ws:
            assert ws.receive_json()["type"] == "hello", headers


def test_cors_origins_are_own_origins_for_streams(client_with: ClientWith,
                                                  until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(cors_origins=["https://class.example"]) as client:
        url = stream_url(client, until_status)
        with client.websocket_connect(url, headers={"Origin": "https://class.example"}) as ws:
            assert ws.receive_json()["type"] == "hello"
        with pytest.raises(WebSocketDenialResponse), client.websocket_connect(url, headers={"Origin": "http://x.y"}):
            pass


def test_a_server_on_loopback_answers_loopback_names_only(client_with: ClientWith) -> None:
    with client_with() as app_client:
        client = TestClient(app_client.app, base_url=LOOPBACK_BASE)
        for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "localhost", "127.0.0.1"):
            assert client.get("/api/health", headers={"Host": host}).status_code == 200, host
        for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example", "localhost.evil.example:8000"):
            r = client.get("/api/health", headers={"Host": host})
            assert r.status_code == 421 and "not a loopback name" in r.json()["detail"] and "--host" in r.json()[
                "detail"], host
            assert_hardened(r)
    with client_with(host="0.0.0.0") as app_client:  # shared: its users reach it by any name
        client = TestClient(app_client.app, base_url=LOOPBACK_BASE)
        assert client.get("/api/health", headers={"Host": "pm1r.school.example"}).status_code == 200


def test_names_and_origins() -> None:
    assert [host_name(h) for h in ("a:80", "[::1]:8000", "[::1]", "::1", "localhost")] == [
        "a", "[::1]", "[::1]", "::1", "localhost"]
    assert all(is_loopback(h) for h in ("localhost", "LOCALHOST", "127.0.0.1", "127.1.2.3", "::1", "[::1]"))
    assert not any(is_loopback(h) for h in ("0.0.0.0", "10.0.0.1", "localhost.example", "evil", ""))
    assert origin_of("HTTP", "Host:80") == "http://host" and origin_of("https", "h:443") == "https://h"
    assert origin_of("http", "h:8000") == "http://h:8000"


@pytest.fixture(scope="module")
def real(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("guards"))
    yield srv
    srv.stop()


def test_a_real_server_hardens_its_answers_and_streams(real: Served) -> None:
    for path in ("/api/health", "/", "/main.js", "/docs", "/vendor/swagger-ui/swagger-ui.css"):
        r = real.http.get(path)
        assert r.status_code == 200, path
        assert_hardened(r)
    foreign = real.http.get("/api/health", headers={"Host": f"rebound.example:{real.port}"})
    assert foreign.status_code == 421 and "not a loopback name" in foreign.json()["detail"]
    run = real.create(preset="C1", overrides={"duration": 0.05})
    real.until(run["id"], ("completed",))
    url = f"ws://127.0.0.1:{real.port}/api/runs/{run['id']}/stream"
    with pytest.raises(InvalidStatus) as info:
        connect(url, origin="http://evil.example", open_timeout=30)  # type: ignore[arg-type]
    assert info.value.response.status_code == 403 and b"is not this server's own" in info.value.response.body
    with pytest.raises(InvalidStatus) as info, socket.create_connection(("127.0.0.1", real.port)) as sock:
        # a page of rebound.example whose name now resolves to 127.0.0.1: its Host header is its own name
        connect(f"ws://rebound.example:{real.port}/api/runs/{run['id']}/stream", sock=sock, open_timeout=30)
    assert info.value.response.status_code == 421 and b"not a loopback name" in info.value.response.body
    for origin in (f"http://127.0.0.1:{real.port}", None):
        with connect(url, origin=origin, open_timeout=30) as ws:  # type: ignore[arg-type]
            assert json.loads(ws.recv(timeout=30))["type"] == "hello", origin
