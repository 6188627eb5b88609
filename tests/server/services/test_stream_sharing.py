"""Stream frames shared between clients: one encoding per subscription, binary frames equal to JSON ones, and a
lagging client that drops its own frames (with their events) without changing what the others receive."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from support import OneRunManager, SilentClient, run_async

import sim_core
from server.services import frame_codec, websocket_stream
from server.services.frame_publisher import End, Publisher
from server.services.runs import ActiveRun
from server.services.signal_buffer import NAMES, Array, SignalBuffer
from server.services.websocket_stream import StreamOptions

LANES = ("adrc", "mfc")


class Socket(SilentClient):
    """A WebSocket that keeps what is sent; with ``stalled``, every chunk waits for ``release`` first."""

    def __init__(self, stalled: bool = False) -> None:
        self.sent: list[dict[str, Any]] = []
        self.raw: list[str | bytes] = []
        self.release = asyncio.Event()
        if not stalled:
            self.release.set()
        self.blocked = asyncio.Event()

    async def _chunk(self, data: str | bytes, frame: dict[str, Any]) -> None:
        if not self.release.is_set():
            self.blocked.set()
            await self.release.wait()
        self.raw.append(data)
        self.sent.append(frame)

    async def send_text(self, text: str) -> None:
        frame = json.loads(text)
        if frame["type"] == "chunk":
            await self._chunk(text, frame)
        else:
            self.sent.append(frame)

    async def send_bytes(self, data: bytes) -> None:
        await self._chunk(data, frame_codec.decode(data))



async def poll(fn: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not fn():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.005)


def live_run(maxlen: int) -> ActiveRun:
    sc = sim_core.preset("C1", overrides={"duration": 1})
    return ActiveRun(id="00000000000000fe", mode="live", preset="C1", realtime_factor=1.0, scenario=sc,
                     created="", buffer=SignalBuffer(list(LANES)), publisher=Publisher(1e9, maxlen=maxlen),
                     status="running")


def push(run: ActiveRun, k0: int, m: int, event: dict[str, Any] | None = None) -> None:
    """Samples k0 .. k0 + m - 1 of every signal: sample k of signal i of lane j is k + 1000 i + 0.25 j (+ a nan)."""
    ts = run.scenario.ts
    k = k0 + np.arange(m)
    arrays = {lane: np.vstack([k * ts if name == "t" else k + 1000.0 * i + 0.25 * j + 1 / 3
                               for i, name in enumerate(NAMES)]) for j, lane in enumerate(LANES)}
    arrays["mfc"][NAMES.index("u"), 0] = np.nan
    run.buffer.append(k0, np.stack([arrays[lane] for lane in LANES]))
    if event is not None:
        run.publisher.event(event)
    run.publisher.changed(run.buffer.n, run.buffer.n * ts, "running", {})


def chunks(ws: Socket) -> list[dict[str, Any]]:
    return [f for f in ws.sent if f["type"] == "chunk"]


def test_clients_of_one_subscription_share_one_encoding_and_binary_equals_json(
        monkeypatch: pytest.MonkeyPatch) -> None:
    encoded: list[str] = []
    body = frame_codec.body

    def counted(fmt: frame_codec.Format, *args: Any) -> frame_codec.Body:
        encoded.append(fmt)
        return body(fmt, *args)

    monkeypatch.setattr(frame_codec, "body", counted)

    async def main() -> None:
        run = live_run(maxlen=64)
        wanted = {"json": StreamOptions(signals=["u", "q"], every=3),
                  "binary": StreamOptions(signals=["u", "q"], every=3, format="binary"),
                  "other": StreamOptions(signals=["y"], lanes=["mfc"], format="binary")}
        clients = [(name, Socket()) for name in ("json", "json", "binary", "binary", "binary", "other")]
        tasks = [asyncio.ensure_future(websocket_stream.serve(ws, OneRunManager(run), run.id,  # type: ignore[arg-type]
                                                              wanted[name])) for name, ws in clients]
        await poll(lambda: all(ws.sent for _, ws in clients))  # every hello
        for i in range(5):
            push(run, 100 * i, 100, {"t": i, "sample": 100 * i, "overrides": {}} if i == 2 else None)
            await poll(lambda i=i: all(len(chunks(ws)) == i + 1 for _, ws in clients))  # type: ignore[misc]
        run.publisher.end(run.buffer.n, End("completed", 0.5, "", {}, []))
        await asyncio.wait_for(asyncio.gather(*tasks), 10)

        # one encoding per frame and subscription, not one per client: five frames and the end's status frame
        assert sorted(encoded) == sorted(["json"] * 6 + ["binary"] * 12)
        by_name: dict[str, list[list[dict[str, Any]]]] = {}
        for name, ws in clients:
            by_name.setdefault(name, []).append(chunks(ws))
            assert ws.sent[0]["format"] == wanted[name].format and ws.sent[-1]["type"] == "end"
        for name, got in by_name.items():
            assert all(c == got[0] for c in got), f"the {name} clients got different frames"
        as_json, as_binary = by_name["json"][0], by_name["binary"][0]
        assert [(c["k0"], c["k1"]) for c in as_binary] == [(100 * i, 100 * i + 100) for i in range(5)] + [(500, 500)]
        assert [len(c["events"]) for c in as_binary] == [0, 0, 1, 0, 0, 0] and as_binary[-1]["t"] == []
        for j, b in zip(as_json, as_binary, strict=True):
            assert {k: v for k, v in j.items() if k not in ("t", "lanes")} == \
                {k: v for k, v in b.items() if k not in ("t", "lanes")}
            assert b["t"] == j["t"]  # t is float64 in both
            for lane in LANES:
                for name in ("u", "q"):
                    want = [None if v is None else float(np.float32(v)) for v in j["lanes"][lane][name]]
                    assert b["lanes"][lane][name] == want
        first = as_binary[0]
        assert first["t"] == [k * run.scenario.ts for k in range(0, 100, 3)]
        # decimated in phase with t = 0: every frame's times are whole multiples of every * ts, all of them there
        step = wanted["json"].every * run.scenario.ts
        for c in as_json + as_binary:
            multiples = [t / step for t in c["t"]]
            assert multiples == pytest.approx([round(m) for m in multiples], abs=1e-6), (c["k0"], c["t"][:3])
            assert len(c["t"]) == sum(1 for k in range(c["k0"], c["k1"]) if k % wanted["json"].every == 0)
        assert first["lanes"]["mfc"]["u"][0] is None  # nan, as in JSON
        other = by_name["other"][0][0]
        assert set(other["lanes"]) == {"mfc"} and set(other["lanes"]["mfc"]) == {"y"} and len(other["t"]) == 100

    run_async(main())


def test_a_lagging_binary_client_drops_its_own_frames_and_their_events_only() -> None:
    async def main() -> None:
        run = live_run(maxlen=2)
        opts = StreamOptions(signals=["u"], format="binary")
        slow, fast = Socket(stalled=True), Socket()
        tasks = [asyncio.ensure_future(websocket_stream.serve(ws, OneRunManager(run), run.id, opts))  # type: ignore[arg-type]
                 for ws in (slow, fast)]
        await poll(lambda: bool(slow.sent and fast.sent))
        push(run, 0, 100)
        await asyncio.wait_for(slow.blocked.wait(), 10)  # the slow client is stuck on the first frame
        for i in range(1, 6):  # five more frames, two fit in its queue; the first of them brings an event
            push(run, 100 * i, 100, {"t": i, "sample": 100 * i, "overrides": {}} if i == 1 else None)
            await poll(lambda i=i: len(chunks(fast)) == i + 1)  # type: ignore[misc]
        slow.release.set()
        await poll(lambda: len(chunks(slow)) == 2)
        first, second = chunks(slow)
        assert (first["k0"], first["k1"]) == (0, 100) and "dropped" not in first
        assert (second["k0"], second["k1"]) == (400, 600)
        assert second["dropped"] == {"frames": 3, "samples": 300}
        assert [e["sample"] for e in second["events"]] == [100]  # the dropped frame's event
        assert len(second["t"]) == 200 and set(second["lanes"]["adrc"]) == {"u"}
        # the client that kept up got every frame once, the event once, nothing dropped
        got = chunks(fast)
        assert [(c["k0"], c["k1"]) for c in got] == [(100 * i, 100 * i + 100) for i in range(6)]
        assert [len(c["events"]) for c in got] == [0, 1, 0, 0, 0, 0] and not any("dropped" in c for c in got)
        run.publisher.end(run.buffer.n, End("completed", 0.6, "", {}, []))
        await asyncio.wait_for(asyncio.gather(*tasks), 10)
        assert slow.sent[-1]["type"] == "end" and slow.closed == (1000, "completed")

    run_async(main())


def test_decoding_follows_the_documented_layout() -> None:
    t: Array = np.arange(5) * 0.001
    values = np.array([[1.0, np.nan, np.inf, -2.5, 1e-3], np.arange(5.0), np.zeros(5), np.ones(5)])
    shared = frame_codec.body("binary", 10, 15, t, ["adrc", "pd"], ["u", "q"], values, {"status": "running"})
    data = frame_codec.binary(shared, 4, False, {"frames": 1, "samples": 7})
    size = int.from_bytes(data[:4], "little")
    assert (4 + size) % 8 == 0 and len(data) == 4 + size + 5 * 8 + 4 * 5 * 4
    head = json.loads(data[4:4 + size])
    assert head["layout"] == {"n": 5, "t": "<f8", "values": "<f4", "lanes": ["adrc", "pd"], "signals": ["u", "q"]}
    assert (head["seq"], head["k0"], head["k1"], head["dropped"]) == (4, 10, 15, {"frames": 1, "samples": 7})
    row = 1 * 2 + 1  # pd's q
    start = 4 + size + 5 * 8 + 4 * 5 * row
    np.testing.assert_array_equal(np.frombuffer(data[start:start + 20], "<f4"), values[row])
    frame = frame_codec.decode(data)
    assert frame["lanes"]["adrc"]["u"] == [1.0, None, None, -2.5, float(np.float32(1e-3))]


def test_a_drop_in_one_queue_leaves_the_shared_frames_of_the_others_as_they_were() -> None:
    async def main() -> None:
        pub = Publisher(frame_rate=1e9, maxlen=64)
        small, big = pub.subscribe(), pub.subscribe()
        small.maxlen = 1
        for n in range(1, 5):
            if n == 2:
                pub.event({"t": n, "sample": 100 * n})
            pub.changed(100 * n, n * 0.1, "running", {})
        kept, dropped = small.take()
        assert [(f.k0, f.k1) for f in kept] == [(300, 400)] and dropped == {"frames": 3, "samples": 300}
        assert kept[0].events == [{"t": 2, "sample": 200}]  # carried on from the frame it lost
        frames, _ = big.take()
        assert [f.events for f in frames] == [[], [{"t": 2, "sample": 200}], [], []]
        assert frames[-1] is not kept[0]  # a copy carries the events, the shared frame is untouched

    run_async(main())
