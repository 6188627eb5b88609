"""Helpers shared by the test packages (on pytest's pythonpath): polling with a deadline, loopback ports, reading
Rerun recordings back, and a real ``pm1r serve`` in a subprocess with its streams."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any, TypeVar

import httpx
import numpy as np
import pytest
from websockets.exceptions import ConnectionClosedOK
from websockets.sync.client import ClientConnection, connect

T = TypeVar("T")

REPO = Path(__file__).resolve().parents[1]

DEADLINE_S = 60.0  # generous: a worker may have to compile the kernel when its cache is stale
FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")


def wait_for(fn: Callable[[], Any], what: str, timeout: float = DEADLINE_S) -> Any:
    """Poll ``fn`` until it returns something truthy (and return that), or fail after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = fn()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.02)


def run_async(main: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run(main)`` in a thread of its own: the browser tests' Playwright keeps its event loop running in
    the main thread of the process they share with the other tests (under pytest-xdist, any of them)."""
    out: list[T] = []
    failed: list[BaseException] = []

    def go() -> None:
        try:
            out.append(asyncio.run(main))
        except BaseException as exc:  # (re-raised in the caller's thread)
            failed.append(exc)

    thread = threading.Thread(target=go, name="run_async")
    thread.start()
    thread.join()
    if failed:
        raise failed[0]
    return out[0]


def free_port() -> int:
    """A loopback TCP port nothing listens on (closed again at once)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
    return port


def pm1r_command() -> list[str]:
    """The ``pm1r`` command of this environment."""
    script = Path(sys.executable).with_name("pm1r")
    return [str(script)] if script.exists() else [sys.executable, "-m", "server.cli"]


def recorded_lanes(path: Path) -> set[str]:
    """Lanes whose applied voltage a Rerun recording holds, read back without a viewer."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (app_id, _rec_id), = [(s.application_id, s.recording_id) for s in reader.recordings()]
    assert app_id == "pm1r"
    paths = {str(chunk.entity_path) for chunk in reader.stream()}
    return {p.split("/")[2] for p in paths if p.startswith("/lanes/") and p.endswith("/control/u")}


class Rig:
    """A ``pm1r rig`` subprocess, its address from its 'listening on' line, its output kept. (A process of its own:
    in a thread of the test, the server's TestClient would hold the GIL for milliseconds at a time, and each
    lockstep sample would wait for it.)"""

    def __init__(self, *args: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO), "PM1R_RESIDENT": "0"}
        self.proc = subprocess.Popen([sys.executable, "-m", "server.cli", "rig", *args], cwd=REPO, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        try:
            line = wait_for(lambda: next((x for x in self.lines if x.startswith("listening on ")), None)
                            or self.proc.poll() is not None, f"pm1r rig {' '.join(args)} to listen")
        except AssertionError:
            self.close()
            raise
        assert isinstance(line, str), f"pm1r rig {' '.join(args)} ended: {self.lines}"
        self.address = line.removeprefix("listening on ")

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)
        self._reader.join(5)
        assert self.proc.stdout is not None
        self.proc.stdout.close()


class Served:
    """``pm1r serve`` in a subprocess on its own data directory; ``env`` adds PM1R_* settings. Its python-control
    is imported at its first analysis, not at its start (``PM1R_PRELOAD_ANALYSIS``): the suite starts about 40
    servers, and most never analyse."""

    def __init__(self, data_dir: Path, log: Path, env: dict[str, str] | None = None) -> None:
        self.data_dir = data_dir
        self.log = log
        self.env = {**os.environ, "PM1R_PRELOAD_ANALYSIS": "false", **(env or {})}
        self.proc: subprocess.Popen[bytes] | None = None
        self.auth: dict[str, str] = {}  # the headers of create, run and until (a class's token)

    def start(self, port: int | None = None) -> Served:
        """Start the server on a free port, or on ``port`` (the one it had: a restart under open pages)."""
        self.port = port or free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(
                [*pm1r_command(), "serve", "--port", str(self.port), "--data-dir", str(self.data_dir),
                 "--workers", "1"], stdout=log, stderr=subprocess.STDOUT, env=self.env)
        self.http = httpx.Client(base_url=self.base, timeout=30)
        wait_for(self._up, "the server to answer /api/health")
        return self

    def _up(self) -> bool:
        assert self.proc is not None
        if self.proc.poll() is not None:
            raise AssertionError(f"pm1r serve exited with {self.proc.returncode}:\n{self.log.read_text()}")
        try:
            return self.http.get("/api/health").status_code == 200
        except httpx.TransportError:
            return False

    def stop(self, sig: int = signal.SIGTERM) -> int:
        assert self.proc is not None
        self.http.close()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)
        return self.proc.returncode

    def create(self, **body: Any) -> dict[str, Any]:
        r = self.http.post("/api/runs", json=body, headers=self.auth)
        assert r.status_code == 201, r.text
        data: dict[str, Any] = r.json()
        return data

    def run(self, run_id: str) -> dict[str, Any]:
        data: dict[str, Any] = self.http.get(f"/api/runs/{run_id}", headers=self.auth).json()
        return data

    def until(self, run_id: str, statuses: tuple[str, ...], timeout: float = DEADLINE_S) -> dict[str, Any]:
        def check() -> dict[str, Any] | None:
            data = self.run(run_id)
            return data if data["status"] in statuses else None

        result: dict[str, Any] = wait_for(check, f"run {run_id} to be {statuses}", timeout)
        return result

    def saved(self, run_id: str, timeout: float = DEADLINE_S) -> dict[str, Any]:
        """The run once its signals and final state are on disk (a run is finished a moment before that)."""
        result: dict[str, Any] = wait_for(lambda: (data := self.run(run_id))["saved"] and data,
                                          f"run {run_id} to be saved", timeout)
        return result

    def stream(self, run_id: str, query: str = "") -> ClientConnection:
        return connect(f"ws://127.0.0.1:{self.port}/api/runs/{run_id}/stream{query}", open_timeout=30)


def served(root: Path, env: dict[str, str] | None = None) -> Served:
    """A started ``Served`` with its data directory and log under ``root``."""
    return Served(root / "data", root / "server.log", env=env).start()


def receive_all(ws: ClientConnection, on_chunk: Callable[[dict[str, Any]], None] | None = None
                ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    """hello, the chunk frames and the end frame of one stream, until the server closes it."""
    hello = json.loads(ws.recv(timeout=DEADLINE_S))
    chunks: list[dict[str, Any]] = []
    while True:
        frame = json.loads(ws.recv(timeout=DEADLINE_S))
        if frame["type"] == "end":
            with pytest.raises(ConnectionClosedOK):  # the server closes the socket after the end frame
                ws.recv(timeout=DEADLINE_S)
            return hello, chunks, frame
        assert frame["type"] == "chunk"
        chunks.append(frame)
        if on_chunk is not None:
            on_chunk(frame)


def stitch(chunks: list[dict[str, Any]], lane: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    t = np.concatenate([np.array(c["t"], dtype=float) for c in chunks])
    v = np.concatenate([np.array(c["lanes"][lane][key], dtype=float) for c in chunks])
    return t, v


def define_sweep(page: Any, axes: list[tuple[str, str]], duration: str = "1", press: str = "click") -> None:
    """Fill the sweep page's form: C3 over ``duration`` seconds with these (path, values) axes, the rows beyond
    them removed by ``press`` ("click", or "tap" on a touch screen)."""
    page.select_option("#preset", "C3")
    page.fill("#duration", duration)
    while page.locator(".axis-row").count() > len(axes):
        getattr(page.locator(".axis-remove").last, press)()
    for i, (path, values) in enumerate(axes):
        page.locator(".axis-path").nth(i).fill(path)
        page.locator(".axis-values").nth(i).fill(values)


def run_sweep(page: Any, press: str = "click") -> None:
    """Run the sweep defined on the page and wait until it is completed and its plots are drawn."""
    getattr(page, press)("#btn-run")
    page.wait_for_selector("#sweep-status[data-status='completed']", timeout=120_000)
    page.wait_for_selector("body[data-drawn]")


class SilentClient:
    """What a fake WebSocket needs beside its sends to be served a stream: a client that never says anything,
    and the close it was given."""

    closed: tuple[int, str] | None = None

    async def receive(self) -> dict[str, Any]:
        await asyncio.Event().wait()
        return {}

    async def close(self, code: int, reason: str) -> None:
        self.closed = (code, reason)


class OneRunManager:
    """The part of a RunManager that ``websocket_stream.serve`` reads, holding one active run."""

    def __init__(self, run: Any) -> None:
        from server.config import Settings

        self.active = {run.id: run}
        self.settings = Settings()
