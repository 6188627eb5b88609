"""Helpers shared by the test packages (on pytest's pythonpath): polling with a deadline, loopback ports, reading
Rerun recordings back."""

from __future__ import annotations

import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

DEADLINE_S = 60.0  # generous: a worker may have to compile the kernel when its cache is stale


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
