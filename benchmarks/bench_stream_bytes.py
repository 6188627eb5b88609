"""The bytes per second a dashboard with the demo's three lanes receives on its stream: as it asked before (every
2nd sample of its nine drawn signals) against what its charts can show (``px`` and ``window``: min and max per
pixel column, the eight signals the demo's charts, arms and Analysis panel read), in the same run.

    python benchmarks/bench_stream_bytes.py [--px 700] [--window 10] [--json out.json]

The demo's signals, as the engine computed them, go into a ``SignalBuffer`` a frame (33 samples: 30 frames per
second at T_s = 1 ms) at a time, each frame published and sent by ``websocket_stream.serve`` to one client per
variant, whose socket counts the bytes of its chunk messages; bytes per second of the run. Not a test: nothing
here fails on a figure.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
from typing import Any

DRAWN = ["q_ref", "y", "q", "u", "e", "e_true", "d_hat", "d_true", "q_link"]  # web/frames.js
FRAME = 33


def cpu_model() -> str:
    try:
        for line in open("/proc/cpuinfo"):  # noqa: SIM115
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def measure(px: int, window: float) -> dict[str, Any]:
    import numpy as np

    import sim_core
    from server.services import websocket_stream
    from server.services.frame_publisher import End, Publisher
    from server.services.runs import ActiveRun
    from server.services.signal_buffer import NAMES, SignalBuffer
    from server.services.websocket_stream import StreamOptions

    sc = sim_core.preset("demo")
    result = sim_core.simulate(sc)
    lanes = list(result.lanes)
    block = np.stack([np.vstack([result.lanes[lane].signals[name] for name in NAMES]) for lane in lanes])
    n = block.shape[2]
    metrics = {lane: result.lanes[lane].metrics for lane in lanes}
    run = ActiveRun(id="00000000000000bb", mode="live", preset="demo", realtime_factor=1.0, scenario=sc,
                    created="", buffer=SignalBuffer(lanes), publisher=Publisher(1e9, maxlen=64), status="running")
    variants = {
        "today (every=2, 9 signals)": StreamOptions(every=2, signals=DRAWN, format="binary"),
        f"reduced (px={px}, window={window:g})": StreamOptions(signals=[s for s in DRAWN if s != "e_true"],
                                                              format="binary", px=px, window=window),
    }

    class Socket:
        def __init__(self) -> None:
            self.bytes = 0
            self.chunks = 0
            self.hello = False

        async def send_text(self, text: str) -> None:
            self.hello = True

        async def send_bytes(self, data: bytes) -> None:
            self.bytes += len(data)
            self.chunks += 1

        async def receive(self) -> dict[str, Any]:
            await asyncio.Event().wait()
            return {}

        async def close(self, code: int, reason: str) -> None:
            pass

    class Manager:
        def __init__(self) -> None:
            from server.config import Settings

            self.active = {run.id: run}
            self.settings = Settings()

    async def main() -> dict[str, Any]:
        socks = {name: Socket() for name in variants}
        tasks = [asyncio.ensure_future(websocket_stream.serve(socks[name], Manager(), run.id, opts))  # type: ignore[arg-type]
                 for name, opts in variants.items()]
        while not all(s.hello for s in socks.values()):
            await asyncio.sleep(0.01)
        frames = 0
        for k0 in range(0, n, FRAME):
            k1 = min(k0 + FRAME, n)
            run.buffer.append(k0, block[:, :, k0:k1])
            state = {lane: {"status": "running", "diverged_at": None, "metrics": metrics[lane]} for lane in lanes}
            run.publisher.changed(k1, k1 * sc.ts, "running", state)
            frames += 1
            while any(s.chunks < frames for s in socks.values()):
                await asyncio.sleep(0)
        run.publisher.end(n, End("completed", n * sc.ts, "", {}, []))
        await asyncio.gather(*tasks)
        seconds = n * sc.ts
        return {name: {"bytes_per_s": s.bytes / seconds, "chunks": s.chunks} for name, s in socks.items()}

    return asyncio.run(main())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--px", type=int, default=700)
    ap.add_argument("--window", type=float, default=10.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    got = measure(args.px, args.window)
    machine = {"nproc": os.cpu_count(), "cpu": cpu_model()}
    print(f"machine: {machine['nproc']} cores, {machine['cpu']}")
    for name, row in got.items():
        print(f"{name:40s} {row['bytes_per_s'] / 1000:8.1f} kB/s  ({row['chunks']} chunks)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine, "variants": got}, f, indent=2)


if __name__ == "__main__":
    main()
