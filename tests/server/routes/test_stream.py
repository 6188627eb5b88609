"""WS /api/runs/{id}/stream with ``format=binary`` beside the default JSON: the same samples, whole and in order,
equal to the engine's run (to float32 for the signals), for a live run and for a finished run's history."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from starlette.testclient import WebSocketTestSession
from starlette.websockets import WebSocketDisconnect

import sim_core
from server.services import frame_codec

OVERRIDES = {"duration": 0.8}
FULL = "?history=true"
THIN = "?history=true&every=10&lanes=mfc&signals=u,y"


def receive(ws: WebSocketTestSession) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """hello, chunks (binary ones decoded) and end of one stream."""
    hello = ws.receive_json()
    chunks: list[dict[str, Any]] = []
    while True:
        msg = ws.receive()
        if msg.get("bytes") is not None:
            assert hello["format"] == "binary"
            chunks.append(frame_codec.decode(msg["bytes"]))
            continue
        frame = json.loads(msg["text"])
        if frame["type"] == "end":
            return hello, chunks, frame
        assert frame["type"] == "chunk" and hello["format"] == "json"
        chunks.append(frame)


def stitched(chunks: list[dict[str, Any]], lane: str, name: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([np.array(c["t"], dtype=float) for c in chunks])
    v = np.concatenate([np.array([np.nan if x is None else x for x in c["lanes"][lane][name]], dtype=float)
                        for c in chunks])
    return t, v


def whole(chunks: list[dict[str, Any]], n: int) -> None:
    assert chunks[0]["k0"] == 0 and chunks[-1]["k1"] == n
    assert all(a["k1"] == b["k0"] for a, b in zip(chunks, chunks[1:], strict=False))  # no gap, no overlap
    assert [c["seq"] for c in chunks] == list(range(len(chunks)))


@pytest.fixture(scope="module")
def streams(client: Any, until_status: Any) -> dict[str, Any]:
    """A live run watched by JSON and binary clients, full and thin, and its stored history read back both ways."""
    run = client.post("/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 4.0,
                                         "overrides": OVERRIDES}).json()
    url = f"/api/runs/{run['id']}/stream"
    got: dict[str, Any] = {}
    with client.websocket_connect(url + FULL) as a, client.websocket_connect(url + FULL + "&format=binary") as b, \
            client.websocket_connect(url + THIN + "&format=binary") as c, \
            client.websocket_connect(url + THIN + "&format=json") as d:
        for key, ws in (("json", a), ("binary", b), ("thin binary", c), ("thin json", d)):
            got[key] = receive(ws)
    until_status(client, run["id"], ("completed",))
    for fmt in frame_codec.FORMATS:
        with client.websocket_connect(f"{url}{FULL}&format={fmt}") as ws:
            got[f"stored {fmt}"] = receive(ws)
    got["expected"] = sim_core.simulate(sim_core.preset("demo", overrides=OVERRIDES))
    return got


def test_binary_frames_of_a_live_run_carry_the_engines_samples(streams: dict[str, Any]) -> None:
    expected = streams["expected"]
    n = len(expected.lanes["adrc"].signals["t"])
    for key in ("json", "binary", "stored json", "stored binary"):
        hello, chunks, end = streams[key]
        assert end["status"] == "completed" and hello["signals"][0] == "t"
        whole(chunks, n)
        for lane, result in expected.lanes.items():
            for name in ("u", "y", "d_hat", "q"):
                t, v = stitched(chunks, lane, name)
                np.testing.assert_array_equal(t, result.signals["t"])  # float64 in both formats
                want = result.signals[name] if "json" in key else result.signals[name].astype(np.float32)
                np.testing.assert_array_equal(v, want)
            assert end["metrics"][lane] == result.metrics


def test_thin_binary_frames_equal_thin_json_ones(streams: dict[str, Any]) -> None:
    expected = streams["expected"].lanes["mfc"].signals
    for key in ("thin json", "thin binary"):
        hello, chunks, _ = streams[key]
        assert hello["lanes"] == ["mfc"] and hello["signals"] == ["t", "u", "y"] and hello["every"] == 10
        whole(chunks, len(expected["t"]))
        assert all(set(c["lanes"]) == {"mfc"} and set(c["lanes"]["mfc"]) == {"u", "y"} for c in chunks)
        t, u = stitched(chunks, "mfc", "u")
        np.testing.assert_array_equal(t, expected["t"][::10])
        want = expected["u"][::10] if key == "thin json" else expected["u"][::10].astype(np.float32)
        np.testing.assert_array_equal(u, want)


def test_a_binary_history_equals_the_json_one_frame_by_frame(streams: dict[str, Any]) -> None:
    _, as_json, end_json = streams["stored json"]
    _, as_binary, end_binary = streams["stored binary"]
    assert end_json == end_binary and len(as_json) == len(as_binary)
    for j, b in zip(as_json, as_binary, strict=True):
        assert {k: v for k, v in j.items() if k != "lanes"} == {k: v for k, v in b.items() if k != "lanes"}
        for lane, signals in j["lanes"].items():
            for name, values in signals.items():
                assert b["lanes"][lane][name] == [None if x is None else float(np.float32(x)) for x in values]


def test_an_unknown_format_is_refused_naming_it(client: Any) -> None:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.1}}).json()
    with pytest.raises(WebSocketDisconnect) as info, \
            client.websocket_connect(f"/api/runs/{run['id']}/stream?format=xml"):
        pass
    assert info.value.code == 1008 and "format" in info.value.reason and "xml" in info.value.reason
