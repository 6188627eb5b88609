"""The token kept as its SHA-256 and the back-off after repeated authentication failures from one address, on
the app and on a real ``pm1r serve``."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from datetime import UTC, datetime
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import SecretStr
from starlette.testclient import WebSocketDenialResponse
from starlette.websockets import WebSocketDisconnect
from support import Served, served
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server.api.credentials import TICKET_TTL_S, BackOff, Tickets, Token

ClientWith = Callable[..., AbstractContextManager[TestClient]]
TOKEN = "s3cret-token"
WRONG = {"Authorization": "Bearer guess"}
BODY = {"preset": "C1", "overrides": {"duration": 0.05}}


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_the_back_off_counts_failures_per_address_over_a_minute() -> None:
    clock = Clock()
    backoff = BackOff(limit=20, clock=clock)
    for i in range(20):
        assert backoff.retry_after("10.0.0.1") is None, i
        backoff.failed("10.0.0.1")
        clock.now += 1.0
    assert backoff.retry_after("10.0.0.1") == 40  # the first failure, at 1000 s, leaves the window at 1060 s
    assert backoff.retry_after("10.0.0.2") is None  # another address is not affected
    clock.now = 1060.0
    assert backoff.retry_after("10.0.0.1") is None  # the oldest has left: one more try
    backoff.failed("10.0.0.1")
    assert backoff.retry_after("10.0.0.1") == 1
    clock.now = 1200.0
    assert backoff.retry_after("10.0.0.1") is None and len(backoff) == 0  # all forgotten once out of the window


def test_the_back_off_holds_a_bounded_table() -> None:
    clock = Clock()
    backoff = BackOff(limit=2, max_addresses=3, clock=clock)
    for i in range(100):
        backoff.failed(f"10.0.0.{i}")
        backoff.failed(f"10.0.0.{i}")
        backoff.failed(f"10.0.0.{i}")
    assert len(backoff) == 3
    assert backoff.retry_after("10.0.0.99") == 60 and backoff.retry_after("10.0.0.0") is None


def test_the_token_is_kept_hashed_and_compared_whole() -> None:
    token = Token(SecretStr(TOKEN))
    assert token.required and token.accepts(TOKEN)
    assert not any(token.accepts(t) for t in (None, "", TOKEN[:-1], TOKEN + "x", TOKEN.upper()))
    assert vars(token) == {"_digest": hashlib.sha256(TOKEN.encode()).digest()}
    assert not Token(None).required and Token(None).accepts(None)


def test_nothing_the_app_holds_keeps_the_plain_token(client_with: ClientWith) -> None:
    with client_with(teacher_token=TOKEN) as client:
        state = client.app.state  # type: ignore[attr-defined]
        assert state.settings.teacher_token is None and state.manager.settings.teacher_token is None
        assert state.sweeps.settings.teacher_token is None
        assert client.get("/api/health").json()["auth"] is True
        assert client.post("/api/runs", json=BODY, headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 201


def test_21_wrong_tokens_are_answered_429_until_the_window_passes(client_with: ClientWith) -> None:
    with client_with(teacher_token=TOKEN) as client:
        clock = Clock()
        client.app.state.backoff.clock = clock  # type: ignore[attr-defined]
        for i in range(20):
            assert client.post("/api/runs", json=BODY, headers=WRONG).status_code == 401, i
            clock.now += 0.5
        r = client.delete("/api/runs/0123456789abcdef", headers=WRONG)  # any route that authenticates
        assert r.status_code == 429 and r.headers["retry-after"] == "50"  # the first, at 1000 s, leaves at 1060 s
        assert "auth_failures_per_minute = 20" in r.json()["detail"] and "testclient" in r.json()["detail"]
        # the right token from that address waits too; a guesser's count is not erased by a success
        right = {"Authorization": f"Bearer {TOKEN}"}
        assert client.post("/api/runs", json=BODY, headers=right).status_code == 429
        assert client.get("/api/runs", headers=right).status_code == 429  # reads need a token: refused too
        with pytest.raises(WebSocketDenialResponse) as info, client.websocket_connect(
                "/api/runs/0123456789abcdef/stream", headers=WRONG):
            pass
        assert info.value.status_code == 429 and int(info.value.headers["retry-after"]) > 0
        other = TestClient(client.app, client=("10.0.0.7", 5000))
        assert other.post("/api/runs", json=BODY, headers=WRONG).status_code == 401
        assert other.post("/api/runs", json=BODY, headers=right).status_code == 201
        clock.now += 60.0
        assert client.post("/api/runs", json=BODY, headers=right).status_code == 201


def test_a_missing_token_is_no_failure(client_with: ClientWith) -> None:
    with client_with(teacher_token=TOKEN, auth_failures_per_minute=2) as client:
        for _ in range(5):  # the dashboard tries without a token before it asks for one
            assert client.post("/api/runs", json=BODY).status_code == 401


def test_solo_mode_never_backs_off(client_with: ClientWith) -> None:
    with client_with(auth_failures_per_minute=1) as client:
        for _ in range(3):
            assert client.post("/api/runs", json=BODY, headers=WRONG).status_code == 201


@pytest.fixture(scope="module")
def guarded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("guarded"), env={"PM1R_API_TOKEN": TOKEN})
    srv.auth = {"Authorization": f"Bearer {TOKEN}"}
    yield srv
    srv.stop()


def test_a_real_server_streams_with_a_ticket_and_refuses_the_token_in_the_url(guarded: Served) -> None:
    right = {"Authorization": f"Bearer {TOKEN}"}
    run = guarded.http.post("/api/runs", json=BODY, headers=right).json()
    guarded.until(run["id"], ("completed",))
    ticket = guarded.http.post("/api/stream-tickets", headers=right).json()["ticket"]
    with guarded.stream(run["id"], f"?ticket={ticket}") as ws:
        assert json.loads(ws.recv(timeout=30))["type"] == "hello"
    for query in (f"?token={TOKEN}", ""):  # the token in the URL, nothing (a used ticket would count as a failure)
        with pytest.raises(InvalidStatus) as info:  # closed before it is accepted: the handshake is refused
            guarded.stream(run["id"], query)
        assert info.value.response.status_code == 403, query
    with connect(f"ws://127.0.0.1:{guarded.port}/api/runs/{run['id']}/stream", additional_headers=right,
                 open_timeout=30) as ws:  # a script's header
        assert json.loads(ws.recv(timeout=30))["type"] == "hello"


def test_a_real_server_backs_off_a_guesser(guarded: Served) -> None:
    answers: list[Any] = [guarded.http.post("/api/runs", json=BODY, headers={"Authorization": f"Bearer guess{i}"})
                          for i in range(21)]
    assert [r.status_code for r in answers] == [401] * 20 + [429]
    assert 1 <= int(answers[-1].headers["retry-after"]) <= 60
    assert "PM1R_AUTH_FAILURES_PER_MINUTE" in answers[-1].json()["detail"]


def refused(client: TestClient, url: str, **kw: Any) -> WebSocketDisconnect:
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(url, **kw) as ws:
        ws.receive_text()
    assert info.value.code == 1008
    return info.value


def test_a_stream_takes_a_one_time_ticket_never_the_token_in_its_url(client_with: ClientWith,
                                                                    until_status: Callable[..., Any]) -> None:
    right = {"Authorization": f"Bearer {TOKEN}"}
    with client_with(teacher_token=TOKEN) as client:
        run = client.post("/api/runs", json=BODY, headers=right).json()
        until_status(client, run["id"], ("completed",), headers=right)
        url = f"/api/runs/{run['id']}/stream"
        assert client.post("/api/stream-tickets").status_code == 401  # a ticket needs the token
        r = client.post("/api/stream-tickets", headers=right)
        assert r.status_code == 201 and set(r.json()) == {"ticket", "expires"}
        ticket = r.json()["ticket"]
        assert len(ticket) >= 22 and ticket != client.post("/api/stream-tickets", headers=right).json()["ticket"]
        left = datetime.fromisoformat(r.json()["expires"]) - datetime.now(UTC)
        assert 0 < left.total_seconds() <= TICKET_TTL_S
        with client.websocket_connect(f"{url}?ticket={ticket}") as ws:
            assert ws.receive_json()["type"] == "hello"
        assert "unknown, used or expired" in refused(client, f"{url}?ticket={ticket}").reason  # used once
        assert "unknown, used or expired" in refused(client, f"{url}?ticket=made-up").reason
        assert "?token= is refused" in refused(client, f"{url}?token={TOKEN}").reason
        assert "needs Authorization: Bearer" in refused(client, url).reason
        with client.websocket_connect(url, headers=right) as ws:  # a script's header
            assert ws.receive_json()["type"] == "hello"
        state = client.app.state  # type: ignore[attr-defined]
        assert ticket not in repr(vars(state.tickets))  # kept hashed


def test_a_ticket_expires_and_the_table_is_bounded() -> None:
    clock = Clock()
    tickets = Tickets(ttl_s=30.0, max_tickets=4, clock=clock)
    old = tickets.issue()
    clock.now += 30.0
    assert not tickets.redeem(old)
    for _ in range(10):
        tickets.issue()
    assert len(tickets) == 4
    fresh = tickets.issue()
    clock.now += 29.0
    assert tickets.redeem(fresh) and not tickets.redeem(fresh)


def test_solo_streams_need_nothing(client: TestClient, until_status: Callable[..., Any]) -> None:
    run = client.post("/api/runs", json=BODY).json()
    until_status(client, run["id"], ("completed",))
    with client.websocket_connect(f"/api/runs/{run['id']}/stream") as ws:
        assert ws.receive_json()["type"] == "hello"
    assert client.post("/api/stream-tickets").status_code == 201  # the page asks the same way in either mode

