"""Frames: at most frame_rate per second per run, bounded per-client queues that drop old frames and say so."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from support import OneRunManager, SilentClient, run_async

import sim_core
from server.services import websocket_stream
from server.services.frame_publisher import End, Frame, Publisher, Subscriber
from server.services.runs import ActiveRun
from server.services.signal_buffer import NAMES, SignalBuffer


def frame(k0: int, k1: int, events: list[dict[str, Any]] | None = None) -> Frame:
    return Frame(k0, k1, k1 * 0.001, "running", {}, events or [])


def test_subscriber_drops_oldest_frames_and_counts_them() -> None:
    async def main() -> None:
        sub = Subscriber(maxlen=3)
        for i in range(5):
            sub.offer(frame(10 * i, 10 * i + 10, [{"t": i}] if i == 1 else None))
        frames, dropped = sub.take()
        assert [f.k0 for f in frames] == [20, 30, 40]
        assert dropped == {"frames": 2, "samples": 20}
        assert frames[0].events == [{"t": 1}]  # a dropped frame's event still reaches the client
        sub.offer(frame(50, 60))
        assert sub.take() == ([frame(50, 60)], None)  # told once

    run_async(main())


async def poll(fn: Callable[[], bool], timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not fn():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.005)


def test_publisher_coalesces_chunks_to_the_frame_rate() -> None:
    async def main() -> None:
        pub = Publisher(frame_rate=5.0, maxlen=100)  # one frame per 0.2 s
        sub = pub.subscribe()
        for n in range(1, 51):
            pub.changed(10 * n, n * 0.01, "running", {})
        assert [(f.k0, f.k1) for f in sub.frames] == [(0, 10)]  # the first at once, the rest held back
        await poll(lambda: len(sub.frames) == 2)
        assert [(f.k0, f.k1) for f in sub.frames] == [(0, 10), (10, 500)]
        await poll(lambda: pub._pending is None)
        pub.changed(500, 0.5, "paused", {})  # no new samples, but a new status: clients hear of it
        await poll(lambda: len(sub.frames) == 3)
        assert (sub.frames[-1].k0, sub.frames[-1].k1, sub.frames[-1].status) == (500, 500, "paused")
        pub.end(500, End("completed", 0.5, "", {}, []))
        assert sub.end is not None and sub.end.status == "completed"
        late = pub.subscribe()
        assert late.end is not None  # a client joining after the end is told at once

    run_async(main())


class StalledSocket(SilentClient):
    """A WebSocket whose client stops reading after the hello: every send waits for ``release``."""

    def __init__(self) -> None:
        self.sent: list[dict[str, Any]] = []
        self.release = asyncio.Event()
        self.blocked = asyncio.Event()

    async def send_text(self, text: str) -> None:
        data = json.loads(text)
        if data["type"] != "hello" and not self.release.is_set():
            self.blocked.set()
            await self.release.wait()
        self.sent.append(data)



def test_a_stalled_client_loses_old_frames_and_is_told_without_stalling_the_run() -> None:
    async def main() -> None:
        sc = sim_core.preset("C1", overrides={"duration": 1})
        run = ActiveRun(id="00000000000000ff", mode="live", preset="C1", realtime_factor=1.0, scenario=sc,
                        created="", buffer=SignalBuffer(["adrc", "mfc"]), publisher=Publisher(1e9, maxlen=2),
                        status="running")
        ws = StalledSocket()
        task = asyncio.ensure_future(websocket_stream.serve(ws, OneRunManager(run), run.id,  # type: ignore[arg-type]
                                                    websocket_stream.StreamOptions(signals=["u"])))
        await poll(lambda: len(ws.sent) == 1)  # hello

        def push(k0: int, m: int) -> None:
            t = (k0 + np.arange(m)) * sc.ts
            arrays = {lane: np.vstack([t if name == "t" else np.full(m, 1.0) for name in NAMES])
                      for lane in ("adrc", "mfc")}
            run.buffer.append(k0, np.stack(list(arrays.values())))
            run.publisher.changed(run.buffer.n, run.buffer.n * sc.ts, "running", {})

        push(0, 100)
        await asyncio.wait_for(ws.blocked.wait(), 10)  # the client is stuck on the first frame
        for i in range(1, 6):  # the run goes on regardless: five more frames, two fit in the queue
            push(100 * i, 100)
        ws.release.set()
        await poll(lambda: len(ws.sent) == 3)
        first, second = ws.sent[1], ws.sent[2]
        assert (first["k0"], first["k1"]) == (0, 100) and "dropped" not in first
        assert (second["k0"], second["k1"]) == (400, 600)
        assert second["dropped"] == {"frames": 3, "samples": 300}
        assert len(second["t"]) == 200 and set(second["lanes"]["adrc"]) == {"u"}
        run.publisher.end(run.buffer.n, End("completed", 0.6, "", {}, []))
        await asyncio.wait_for(task, 10)
        assert ws.sent[-1]["type"] == "end" and ws.closed == (1000, "completed")

    run_async(main())
