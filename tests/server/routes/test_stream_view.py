"""WS /api/runs/{id}/stream with ``px`` and ``window``: every column's min and max, gathered over the chunks of a
live run and of a finished run's history, are the min and max of the engine's own samples in that column; the
last samples are the run's; bad values are refused naming the field, the value and the range."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from starlette.testclient import WebSocketDenialResponse, WebSocketTestSession

import sim_core
from server.services import frame_codec
from server.services.stream_view import LADDER

OVERRIDES = {"duration": 0.8}
PX, WINDOW = 200, 2.0  # columns of 2 / 200 s, at T_s = 1 ms about 10 samples
QUERY = f"?history=true&format=binary&px={PX}&window={WINDOW}&signals=y,u,d_hat,q_ref"


def receive(ws: WebSocketTestSession) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    hello = ws.receive_json()
    chunks: list[dict[str, Any]] = []
    while True:
        msg = ws.receive()
        if msg.get("bytes") is not None:
            chunks.append(frame_codec.decode(msg["bytes"], hello))
            continue
        frame = json.loads(msg["text"])
        assert frame["type"] == "end"
        return hello, chunks, frame


def gathered(chunks: list[dict[str, Any]], lane: str, name: str) -> dict[int, tuple[float, float]]:
    """Each column's (min, max) over every chunk that has a part of it."""
    out: dict[int, tuple[float, float]] = {}
    for c in chunks:
        values = np.array([np.nan if v is None else v for v in c["lanes"][lane][name]], dtype=float)
        for i in range(c["view"]["n"]):
            pair = values[2 * i:2 * i + 2]
            if np.isnan(pair).all():
                continue
            j = c["view"]["j0"] + i
            lo, hi = out.get(j, (np.inf, -np.inf))
            out[j] = (min(lo, np.nanmin(pair)), max(hi, np.nanmax(pair)))
    return out


@pytest.fixture(scope="module")
def streams(client: Any, until_status: Any) -> dict[str, Any]:
    run = client.post("/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 4.0,
                                         "overrides": OVERRIDES}).json()
    url = f"/api/runs/{run['id']}/stream{QUERY}"
    got: dict[str, Any] = {}
    with client.websocket_connect(url) as a:
        got["live"] = receive(a)
    until_status(client, run["id"], ("completed",))
    with client.websocket_connect(url) as b:
        got["stored"] = receive(b)
    got["expected"] = sim_core.simulate(sim_core.preset("demo", overrides=OVERRIDES))
    got["run"] = run
    return got


@pytest.mark.parametrize("key", ["live", "stored"])
def test_every_column_is_the_min_and_max_of_the_engines_samples(streams: dict[str, Any], key: str) -> None:
    hello, chunks, end = streams[key]
    assert end["status"] == "completed" and hello["lanes"] == ["adrc", "mfc", "pd"]
    c = hello["view"]["samples"]
    assert c in LADDER and 3 <= c <= WINDOW / PX / streams["expected"].scenario.ts + 1e-9
    assert all(ch["view"]["samples"] == c for ch in chunks)
    for lane, result in streams["expected"].lanes.items():
        for name in ("y", "u", "d_hat", "q_ref"):
            full = result.signals[name].astype(np.float32).astype(float)
            columns = gathered(chunks, lane, name)
            want = {j: (np.nanmin(full[j * c:(j + 1) * c]), np.nanmax(full[j * c:(j + 1) * c]))
                    for j in range(-(-len(full) // c))}
            assert columns == want, (lane, name)
        assert end["metrics"][lane] == result.metrics


def test_the_extremes_come_in_the_order_they_occurred(streams: dict[str, Any]) -> None:
    hello, chunks, _ = streams["stored"]
    c = hello["view"]["samples"]
    full = streams["expected"].lanes["adrc"].signals["y"].astype(np.float32)
    seen = k0 = 0
    for ch in chunks:  # (a history: each chunk's samples follow the last one's)
        values = ch["lanes"]["adrc"]["y"]
        for i in range(ch["view"]["n"]):
            j = ch["view"]["j0"] + i
            part = full[max(j * c, k0):min((j + 1) * c, ch["k1"])]
            first_is_min = int(np.argmin(part)) <= int(np.argmax(part))
            assert values[2 * i] == (part.min() if first_is_min else part.max())
            seen += 1
        k0 = ch["k1"]
    assert seen >= len(full) // c


def test_live_chunks_carry_the_last_samples_and_the_metrics_now_and_then(streams: dict[str, Any]) -> None:
    _, chunks, _ = streams["live"]
    expected = streams["expected"].lanes
    live = [ch for ch in chunks if not ch["history"] and ch["k1"] > 0]
    assert live, "the run streamed no live chunk"
    with_state = [ch for ch in live if "metrics" in ch]
    assert with_state and len(with_state) < len(live)  # every few frames, not with each
    assert all(set(ch["lane_status"]) == set(expected) for ch in with_state)
    assert [ch for ch in live if "last" in ch] == with_state  # the latest samples with the state, no more
    for ch in with_state:
        for lane in expected:
            want = float(np.float32(expected[lane].signals["u"][ch["k1"] - 1]))
            assert ch["last"][lane]["u"] == want


@pytest.mark.parametrize(("query", "words"), [
    ("format=binary&px=5&window=10", ["px = 5", "100 to 4096"]),
    ("format=binary&px=700&window=0", ["window = 0.0", "0.1 to 86400"]),
    ("format=binary&px=700&window=nan", ["window = nan", "0.1 to 86400"]),
    ("format=binary&px=700", ["px needs window"]),
    ("px=700&window=10", ["px = 700", "format=binary"]),
    ("format=binary&px=700&window=10&every=2", ["every = 2", "1 only"]),
])
def test_a_bad_view_is_a_422_naming_the_field_value_and_range(client: Any, query: str, words: list[str]) -> None:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.1}}).json()
    with pytest.raises(WebSocketDenialResponse) as info, \
            client.websocket_connect(f"/api/runs/{run['id']}/stream?{query}"):
        pass
    assert info.value.status_code == 422
    detail = info.value.json()["detail"]
    assert all(w in detail for w in words), detail


def test_a_chart_too_narrow_for_two_samples_a_column_gets_every_sample(client: Any) -> None:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.2}}).json()
    with client.websocket_connect(f"/api/runs/{run['id']}/stream?history=true&format=binary&px=1000&window=1"
                                  "&signals=u") as ws:
        hello, _, _ = receive(ws)
    assert hello["view"] == {"px": 1000, "window": 1.0, "samples": None}
