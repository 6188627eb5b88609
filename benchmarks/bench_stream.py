"""The server's CPU per client-frame of a live run's stream, and its bytes per second per dashboard client: JSON
against binary chunk frames, and N clients on one run, against another checkout (before the sharing).

    python benchmarks/bench_stream.py [--clients 1,3,10] [--rounds 3] [--seconds 16] [--baseline /work/main]
                                      [--server [--window 8] [--py-spy PREFIX]] [--json out.json]

One child process per measurement (``PYTHONPATH`` at this tree or at ``--baseline``, so each imports its own
``server``) streams the demo's signals, as the engine computed them, to N in-process clients of one run: the
samples go into a ``SignalBuffer`` a frame (33 samples, 30 frames per second at T_s = 1 ms) at a time, each frame
published (``Publisher.changed``) and sent by ``websocket_stream.serve`` to every client, which asks what the
dashboard asks for (its nine drawn signals, the three lanes, every 2nd sample: ``everyFor`` of the 16 s demo).
The sockets keep only the byte counts: what is measured is building and encoding the frames and the stream's
Python around them (``time.process_time`` of the child over the frames, so the load of other processes on the
machine does not count), not Starlette's and uvicorn's send, which is a little per message and per byte.
``--server``: a real ``pm1r serve`` (from this tree or ``--baseline``) on loopback instead, one live run of the
demo at real time, and for each count of dashboard-like WebSocket clients (this script, another process) a window
of ``--window`` s without a client and one with them: the server process's CPU (psutil) in the second beyond its
rate in the first, per frame a client received; the sends and uvicorn's framing count there.
Variants run interleaved (round 1: every variant in turn, then round 2, ...); each round first measures the driver
alone (the samples appended and the frames published, no client), which is subtracted. Printed: CPU per
client-frame [us], CPU per second of the run for all its clients [% of a core], bytes per second per client. Not a
test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import platform
import signal
import socket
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

    blocks = hasattr(SignalBuffer, "block")
    block = np.stack([whole[lane] for lane in lanes])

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
            if blocks:  # (a buffer of one block per chunk; an older tree's takes a dict of lanes)
                run.buffer.append(k0, block[:, :, k0:k1])
            else:
                run.buffer.append(k0, {lane: whole[lane][:, k0:k1] for lane in lanes})
            state = {lane: {"status": "running", "diverged_at": None, "metrics": metrics[lane]} for lane in lanes}
            frames += 1
            sent["want"] = frames * n_clients
            all_sent.clear()
            run.publisher.changed(k1, k1 * sc.ts, "running", state)
            if n_clients:
                await all_sent.wait()  # every client has sent this frame
            else:
                await asyncio.sleep(0)
        cpu = time.process_time() - cpu0
        run.publisher.end(n, End("completed", n * sc.ts, "", {}, []))
        await asyncio.gather(*tasks)
        seconds = n * sc.ts
        return {"frames": frames, "clients": n_clients, "cpu_s": cpu, "seconds": seconds,
                "bytes_per_s_per_client": sum(s.bytes for s in socks) / max(1, n_clients) / seconds,
                "names": len(NAMES)}

    return asyncio.run(main())


def spy_shares(path: Path) -> dict[str, float]:
    """Shares of the server's busy py-spy samples (the event loop's waits left out) in a few places."""
    total, where = 0, dict.fromkeys(("_pump", "send_chunk", "_body", "WorkerHandle._read", "_write_part_now"), 0)
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(" ")
        frames = stack.split(";")
        if frames[-1].startswith("Runner.run"):  # the loop in select: waiting, not busy
            continue
        total += int(count)
        for name in where:
            if any(f.split(" (", 1)[0].split(".")[-1] == name.split(".")[-1] for f in frames):
                where[name] += int(count)
    return {name: n / max(1, total) for name, n in where.items()}


def served_windows(tree: Path, fmt: str, counts: list[int], window: float, spy: Path | None = None
                   ) -> list[dict[str, Any]]:
    """A real ``pm1r serve`` from ``tree``, one live run of the demo at real time, and in turn 0 and each of
    ``counts`` dashboard-like clients over ``window`` s: the server process's CPU, the frames and bytes received."""
    import httpx
    import psutil
    from websockets.asyncio.client import connect

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    query = f"?signals={','.join(DRAWN)}&every=2" + ("&format=binary" if fmt == "binary" else "")
    out: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="pm1r-stream-") as tmp:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        log = open(Path(tmp) / "server.log", "wb")  # noqa: SIM115 (closed below)
        server = subprocess.Popen([sys.executable, "-m", "server.cli", "serve", "--port", str(port), "--data-dir",
                                   str(Path(tmp) / "data")], env=env, cwd=tree, stdout=log, stderr=subprocess.STDOUT)
        base = f"http://127.0.0.1:{port}"
        try:
            deadline = time.time() + 120
            while True:
                with contextlib.suppress(httpx.TransportError):
                    if httpx.get(f"{base}/api/health", timeout=5).status_code == 200:
                        break
                if server.poll() is not None or time.time() > deadline:
                    raise SystemExit(f"pm1r serve did not start:\n{(Path(tmp) / 'server.log').read_text()}")
                time.sleep(0.2)
            run = httpx.post(f"{base}/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 1.0,
                                                       "overrides": {"duration": 600}}, timeout=30).json()
            while httpx.get(f"{base}/api/runs/{run['id']}", timeout=30).json().get("t", 0) < 5.0:
                time.sleep(0.2)  # (its first seconds: the spare worker's start-up, the first Parquet part)
            proc = psutil.Process(server.pid)

            async def one(n: int) -> dict[str, Any]:
                got = {"frames": 0, "bytes": 0}
                counting = asyncio.Event()

                async def reader() -> None:
                    url = f"ws://127.0.0.1:{port}/api/runs/{run['id']}/stream{query}"
                    async with connect(url, max_size=None, open_timeout=60) as ws:
                        async for message in ws:
                            if counting.is_set():
                                got["frames"] += 1
                                got["bytes"] += len(message)

                tasks = [asyncio.ensure_future(reader()) for _ in range(n)]
                await asyncio.sleep(1.5)  # connected, hello sent, frames flowing
                cpu0, t0 = sum(proc.cpu_times()[:2]), time.monotonic()
                counting.set()
                sampler = None
                if spy is not None and n == max(counts):
                    sampler = await asyncio.create_subprocess_exec(
                        str(Path(sys.executable).with_name("py-spy")), "record", "--pid", str(server.pid),
                        "--duration", str(int(window)), "--rate", "200", "--nonblocking", "--format", "raw",
                        "--output", str(spy), stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.DEVNULL)
                await asyncio.sleep(window)
                if sampler is not None:
                    await sampler.wait()
                counting.clear()
                cpu1, t1 = sum(proc.cpu_times()[:2]), time.monotonic()
                for task in tasks:
                    task.cancel()
                await asyncio.gather(*tasks, return_exceptions=True)
                return {"clients": n, "cpu_s": cpu1 - cpu0, "wall_s": t1 - t0, **got}

            for n in counts:  # each window of clients right after one without: the server's own use drifts
                out.append(asyncio.run(one(0)))
                out.append(asyncio.run(one(n)))
        finally:
            server.send_signal(signal.SIGINT)
            try:
                server.wait(60)
            except subprocess.TimeoutExpired:
                server.kill()
            log.close()
    return out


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
    ap.add_argument("--server", action="store_true",
                    help="measure a real pm1r serve instead (its process's CPU, loopback clients)")
    ap.add_argument("--window", type=float, default=8.0, help="--server: seconds per measured window (default 8)")
    ap.add_argument("--py-spy", metavar="PREFIX", help="--server: sample the server with py-spy in the window of "
                    "the most clients, raw stacks to PREFIX.<round>.<variant>, and print where they are")
    ap.add_argument("--child", nargs=3, metavar=("DATA", "N", "FORMAT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(Path(args.child[0]), int(args.child[1]), args.child[2])))
        return 0

    counts = [int(x) for x in args.clients.split(",")]
    variants = [("this tree, json", REPO, "json"), ("this tree, binary", REPO, "binary")]
    if args.baseline:
        variants.insert(0, ("baseline, json", args.baseline.resolve(), "json"))
    if args.server:
        return server_main(args, variants, counts)

    import sim_core

    result = sim_core.simulate(sim_core.preset("demo", overrides={"duration": args.seconds}))
    driver: dict[int, float] = {}  # round -> CPU of the driver alone (no client): subtracted from the others
    print(f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC; {machine()}")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "demo.npz"
        names = list(sim_core.SIGNALS)
        arrays = {lane: np.vstack([lr.signals[s] for s in names]) for lane, lr in result.lanes.items()
                  if lr.signals is not None}
        metrics = {lane: lr.metrics for lane, lr in result.lanes.items()}
        np.savez(data, metrics=json.dumps(metrics), **arrays)
        def measure(tree: Path, n: int, fmt: str) -> dict[str, Any]:
            env = {**os.environ, "PYTHONPATH": str(tree)}
            out = subprocess.run([sys.executable, __file__, "--child", str(data), str(n), fmt], env=env,
                                 capture_output=True, text=True, check=True, timeout=600)
            got: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
            return got

        for r in range(args.rounds):
            driver[r] = measure(REPO, 0, "json")["cpu_s"]
            print(f"round {r}  the driver alone (samples in, frames published, no client): {driver[r]:.3f} s CPU",
                  flush=True)
            for n in counts:
                for label, tree, fmt in variants:
                    got = measure(tree, n, fmt)
                    got.update(variant=label, round=r, driver_cpu_s=driver[r])
                    rows.append(got)
                    stream = got["cpu_s"] - driver[r]
                    per = stream / (got["frames"] * n) * 1e6
                    share = stream / got["seconds"] * 100
                    print(f"round {r}  clients {n:3d}  {label:18s}  {per:6.1f} us per client-frame  "
                          f"{share:5.2f}% of a core for the run's clients  "
                          f"{got['bytes_per_s_per_client'] / 1e3:6.1f} kB/s per client", flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


def server_main(args: argparse.Namespace, variants: list[tuple[str, Path, str]], counts: list[int]) -> int:
    """Each round, each variant: a fresh server and run; windows of 0, then each count of clients."""
    print(f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC; {machine()}; a real pm1r serve, windows of {args.window:g} s")
    rows: list[dict[str, Any]] = []
    for r in range(args.rounds):
        for label, tree, fmt in variants:
            spy = Path(f"{args.py_spy}.{r}.{label.replace(', ', '-').replace(' ', '_')}") if args.py_spy else None
            windows = served_windows(tree, fmt, counts, args.window, spy)
            if spy is not None and spy.exists():
                print(f"round {r}  {label:18s}  py-spy, {max(counts)} clients, of the server's busy samples: "
                      + ", ".join(f"{k} {100 * v:.1f}%" for k, v in spy_shares(spy).items()), flush=True)
            for before, w in zip(windows[::2], windows[1::2], strict=True):
                idle = before["cpu_s"] / before["wall_s"]  # the server with the run and no client, just before
                w["idle_share"] = idle
                stream = w["cpu_s"] - idle * w["wall_s"]
                per = stream / max(1, w["frames"]) * 1e6
                print(f"round {r}  {label:18s}  clients {w['clients']:3d}  (none: {100 * idle:4.1f}%)  "
                      f"{per:6.1f} us per client-frame  "
                      f"{100 * stream / w['wall_s']:5.2f}% of a core for the clients  "
                      f"{w['bytes'] / w['clients'] / w['wall_s'] / 1e3:6.1f} kB/s per client  "
                      f"{w['frames'] / w['clients'] / w['wall_s']:4.1f} frames/s per client", flush=True)
            rows.extend({**w, "variant": label, "round": r} for w in windows)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
