"""The server's CPU per client-frame of a live run's stream, and its bytes per second per dashboard client: JSON
against binary chunk frames, and N clients on one run, against another checkout (before the sharing).

    python benchmarks/bench_stream.py [--clients 1,3,10] [--rounds 3] [--seconds 16] [--baseline /work/main]
                                      [--json out.json]

One child process per measurement (``PYTHONPATH`` at this tree or at ``--baseline``, so each imports its own
``server``) streams the demo's signals, as the engine computed them, to N in-process clients of one run: the
samples go into a ``SignalBuffer`` a frame (33 samples, 30 frames per second at T_s = 1 ms) at a time, each frame
published (``Publisher.changed``) and sent by ``websocket_stream.serve`` to every client, which asks what the
dashboard asks for (its nine drawn signals, the three lanes, every 2nd sample: ``everyFor`` of the 16 s demo).
The sockets keep only the byte counts: what is measured is building and encoding the frames and the stream's
Python around them (``time.process_time`` of the child over the frames, so the load of other processes on the
machine does not count), not Starlette's and uvicorn's send, which is a little per message and per byte.
Variants run interleaved (round 1: every variant in turn, then round 2, ...). Printed: CPU per client-frame [us],
CPU per second of the run for all its clients [% of a core], bytes per second per client. Not a test.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
DRAWN = ["q_ref", "y", "q", "u", "e", "e_true", "d_hat", "d_true", "q_link"]  # web/frames.js
FRAME = 33  # samples per frame: 30 frames per second at T_s = 1 ms


def child(data: Path, n_clients: int, fmt: str) -> dict[str, Any]:
    """In the child: stream the saved run to ``n_clients`` clients; CPU and bytes."""
    import sim_core
    from server.config import Settings
    from server.services import websocket_stream
    from server.services.frame_publisher import End, Publisher
    from server.services.runs import ActiveRun
    from server.services.signal_buffer import NAMES, SignalBuffer

    saved = np.load(data, allow_pickle=False)
    lanes = ["adrc", "mfc", "pd"]
    whole = {lane: saved[lane] for lane in lanes}  # (len(NAMES), n) each
    metrics = json.loads(str(saved["metrics"]))
    n = whole["adrc"].shape[1]
    sc = sim_core.preset("demo")
    run = ActiveRun(id="00000000000000aa", mode="live", preset="demo", realtime_factor=1.0, scenario=sc,
                    created="", buffer=SignalBuffer(lanes), publisher=Publisher(1e9, maxlen=64), status="running")

    sent = {"chunks": 0, "want": 0}
    all_sent = asyncio.Event()

    class Socket:
        def __init__(self) -> None:
            self.bytes = 0
            self.hello = False

        def _chunk(self, size: int) -> None:
            self.bytes += size
            sent["chunks"] += 1
            if sent["chunks"] == sent["want"]:
                all_sent.set()

        async def send_text(self, text: str) -> None:
            if text.startswith('{"type":"chunk"'):  # (hello and end: json.dumps, with a space)
                self._chunk(len(text.encode()))
            else:
                self.hello = True

        async def send_bytes(self, data: bytes) -> None:
            self._chunk(len(data))

        async def receive(self) -> dict[str, Any]:
            await asyncio.Event().wait()
            return {}

        async def close(self, code: int, reason: str) -> None:
            pass

    class Manager:
        def __init__(self) -> None:
            self.active = {run.id: run}
            self.settings = Settings()

    async def main() -> dict[str, Any]:
        kw: dict[str, Any] = {"signals": DRAWN, "every": 2}
        if fmt != "json":
            kw["format"] = fmt
        socks = [Socket() for _ in range(n_clients)]
        tasks = [asyncio.ensure_future(websocket_stream.serve(s, Manager(), run.id,  # type: ignore[arg-type]
                                                              websocket_stream.StreamOptions(**kw)))
                 for s in socks]
        while not all(s.hello for s in socks):
            await asyncio.sleep(0.01)
        frames = 0
        cpu0 = time.process_time()
        for k0 in range(0, n, FRAME):
            k1 = min(k0 + FRAME, n)
            run.buffer.append(k0, {lane: whole[lane][:, k0:k1] for lane in lanes})
            state = {lane: {"status": "running", "diverged_at": None, "metrics": metrics[lane]} for lane in lanes}
            frames += 1
            sent["want"] = frames * n_clients
            all_sent.clear()
            run.publisher.changed(k1, k1 * sc.ts, "running", state)
            await all_sent.wait()  # every client has sent this frame
        cpu = time.process_time() - cpu0
        run.publisher.end(n, End("completed", n * sc.ts, "", {}, []))
        await asyncio.gather(*tasks)
        seconds = n * sc.ts
        return {"frames": frames, "clients": n_clients, "cpu_s": cpu, "seconds": seconds,
                "bytes_per_s_per_client": sum(s.bytes for s in socks) / n_clients / seconds,
                "names": len(NAMES)}

    return asyncio.run(main())


def machine() -> str:
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{platform.node()}: {os.cpu_count()} CPUs, {cpu}; load average {os.getloadavg()[0]:.1f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clients", default="1,3,10", help="clients on the run, comma separated (default 1,3,10)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=16.0, help="simulated seconds of the demo (default 16)")
    ap.add_argument("--baseline", type=Path, help="another checkout (JSON only), e.g. /work/main")
    ap.add_argument("--json", metavar="FILE", help="also write every measurement as JSON")
    ap.add_argument("--child", nargs=3, metavar=("DATA", "N", "FORMAT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(Path(args.child[0]), int(args.child[1]), args.child[2])))
        return 0

    import sim_core

    result = sim_core.simulate(sim_core.preset("demo", overrides={"duration": args.seconds}))
    variants = [("this tree, json", REPO, "json"), ("this tree, binary", REPO, "binary")]
    if args.baseline:
        variants.insert(0, ("baseline, json", args.baseline.resolve(), "json"))
    counts = [int(x) for x in args.clients.split(",")]
    print(f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC; {machine()}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "demo.npz"
        names = list(sim_core.SIGNALS)
        arrays = {lane: np.vstack([lr.signals[s] for s in names]) for lane, lr in result.lanes.items()
                  if lr.signals is not None}
        metrics = {lane: lr.metrics for lane, lr in result.lanes.items()}
        np.savez(data, metrics=json.dumps(metrics), **arrays)
        for r in range(args.rounds):
            for n in counts:
                for label, tree, fmt in variants:
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    out = subprocess.run([sys.executable, __file__, "--child", str(data), str(n), fmt], env=env,
                                         capture_output=True, text=True, check=True, timeout=600)
                    got = json.loads(out.stdout.strip().splitlines()[-1])
                    got.update(variant=label, round=r)
                    rows.append(got)
                    per = got["cpu_s"] / (got["frames"] * n) * 1e6
                    share = got["cpu_s"] / got["seconds"] * 100
                    print(f"round {r}  clients {n:3d}  {label:20s}  {per:7.1f} us per client-frame  "
                          f"{share:5.2f}% of a core for the run's clients  "
                          f"{got['bytes_per_s_per_client'] / 1e3:7.1f} kB/s per client", flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
