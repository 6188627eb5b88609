"""WS /api/classes/{id}/watch: the console's view of a class as it goes: the roster when it changes, and each
live run's sparkline of e and u, which are the engine's own samples; the teacher's only, a few consoles a
class."""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession
from starlette.websockets import WebSocketDisconnect
from test_classes import TEACHER, T, a_class, join

import sim_core
from server.services import class_watch

ClientWith = Callable[..., AbstractContextManager[TestClient]]
Until = Callable[..., dict[str, Any]]
RUN = {"preset": "C1", "mode": "live", "realtime_factor": 1.0, "overrides": {"duration": 20}}


def until_message(ws: WebSocketTestSession, wanted: Callable[[dict[str, Any]], bool], most: int = 40
                  ) -> dict[str, Any]:
    for _ in range(most):
        message: dict[str, Any] = ws.receive_json()
        if wanted(message):
            return message
    raise AssertionError(f"no such message in {most}")


def test_the_console_sees_the_roster_change_and_each_live_runs_samples(client_with: ClientWith,
                                                                       until_status: Until) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        with client.websocket_connect(f"/api/classes/{klass['id']}/watch", headers=T) as ws:
            first = ws.receive_json()
            assert first["type"] == "class" and [s["name"] for s in first["class"]["students"]] == ["Ada"]
            assert first["class"]["students"][0]["live"] == []
            run = client.post("/api/runs", json=RUN, headers=ada).json()
            changed = until_message(ws, lambda m: m["type"] == "class")  # her run is on the roster
            assert [r["id"] for r in changed["class"]["students"][0]["live"]] == [run["id"]]
            points: dict[float, tuple[float | None, float | None]] = {}
            while len(points) < 12:
                tick = until_message(ws, lambda m: m["type"] == "tick" and run["id"] in m["runs"])
                spark = tick["runs"][run["id"]]["lanes"]["adrc"]
                assert len(spark["t"]) <= max(class_watch.BACKFILL, class_watch.MAX_POINTS)
                for t, e, u in zip(spark["t"], spark["e"], spark["u"], strict=True):
                    assert t not in points  # each point once
                    points[t] = (e, u)
            client.post(f"/api/runs/{run['id']}/stop", headers=ada)
            ended = until_message(ws, lambda m: m["type"] == "class" and not m["class"]["students"][0]["live"])
            assert ended["class"]["students"][0]["name"] == "Ada"
    # every point is the engine's sample at its time, one every SPARK_DT_S of simulated time from 0
    sc = sim_core.preset("C1", overrides=RUN["overrides"])
    lane = sim_core.simulate(sc).lanes["adrc"].signals
    assert lane is not None
    step = round(class_watch.SPARK_DT_S / sc.ts)
    ts = sorted(points)
    assert np.allclose(np.diff(ts), class_watch.SPARK_DT_S)  # none missing between the first and the last
    for t in ts:
        k = round(t / sc.ts)
        assert k % step == 0 and math.isclose(t, lane["t"][k], rel_tol=1e-3)
        e, u = points[t]
        assert e == float(f"{lane['e'][k]:.4g}") and u == float(f"{lane['u'][k]:.4g}"), t


def test_only_the_teacher_watches_and_a_few_consoles_a_class(client_with: ClientWith) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        url = f"/api/classes/{klass['id']}/watch"
        for headers, says in ((ada, "only the teacher"), ({}, "")):
            with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(url, headers=headers) as ws:
                ws.receive_json()
            assert info.value.code == 1008 and says in info.value.reason
        with pytest.raises(WebSocketDisconnect) as info, \
                client.websocket_connect("/api/classes/00000000/watch", headers=T) as ws:
            ws.receive_json()
        assert "no such class" in info.value.reason
        consoles = [client.websocket_connect(url, headers=T) for _ in range(class_watch.MAX_WATCHERS)]
        for c in consoles:
            assert c.__enter__().receive_json()["type"] == "class"
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(url, headers=T) as ws:
            ws.receive_json()
        assert f"at most {class_watch.MAX_WATCHERS} consoles" in info.value.reason
        consoles[0].__exit__(None, None, None)  # one closes: another may watch
        with client.websocket_connect(url, headers=T) as ws:
            assert ws.receive_json()["type"] == "class"
        for c in consoles[1:]:
            c.__exit__(None, None, None)


def test_a_solo_server_has_no_class_to_watch(client: TestClient) -> None:
    with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect("/api/classes/0123abcd/watch") as ws:
        ws.receive_json()
    assert info.value.code == 1008 and "solo" in info.value.reason
