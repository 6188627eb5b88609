"""The Rerun viewer that ships in the rerun-sdk wheel, run as a child process bound to 127.0.0.1.

``pm1r serve --rerun`` starts it as a gRPC proxy (live runs stream into it) plus the bundled web viewer, and
stops it on shutdown. The SDK's own ``serve_grpc``/``serve_web_viewer`` listen on every interface, which is why
the binary is started here with ``--bind 127.0.0.1`` instead.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote


def _binary() -> str:
    beside = Path(sys.executable).with_name("rerun")  # the wheel's console script, in the same environment
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if not found:
        raise RuntimeError(f"the rerun binary is neither beside {sys.executable} nor on the PATH (rerun-sdk has it)")
    return found


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


class BundledViewer:
    """A running ``rerun --serve-web`` on loopback: its gRPC proxy URL and its web viewer URL."""

    def __init__(self, grpc_port: int, web_port: int, data_dir: Path) -> None:
        self.grpc_port, self.web_port = grpc_port, web_port
        home = data_dir / "rerun"
        home.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "XDG_CONFIG_HOME": str(home), "XDG_DATA_HOME": str(home), "XDG_CACHE_HOME": str(home)}
        self.log = (home / "viewer.log").open("ab")
        # The wheel's ``rerun`` script runs the viewer binary as its child: in a process group of their own,
        # both stop together.
        self.proc = subprocess.Popen(
            [_binary(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port),
             "--web-viewer-port", str(web_port)],
            stdin=subprocess.DEVNULL, stdout=self.log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
        )
        deadline = time.monotonic() + 20.0
        while not (_listening(grpc_port) and _listening(web_port)):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"the Rerun viewer did not start on 127.0.0.1:{grpc_port} and :{web_port} "
                                   f"(see {home / 'viewer.log'}); are the ports free?")
            time.sleep(0.05)

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"

    @property
    def web_origin(self) -> str:
        """The web viewer's origin: the recordings' route lets it read them (CORS)."""
        return f"http://127.0.0.1:{self.web_port}"

    @property
    def web_url(self) -> str:
        """The web viewer showing the gRPC proxy, which live runs stream into."""
        return f"{self.web_origin}/?url={quote(self.grpc_url, safe='')}"

    def state(self) -> dict[str, object]:
        return {"pid": self.proc.pid, "running": self.proc.poll() is None, "grpc": self.grpc_url,
                "viewer": self.web_url, "web": self.web_origin + "/"}

    def _group_alive(self) -> bool:
        try:
            os.killpg(self.proc.pid, 0)
        except ProcessLookupError:
            return False
        return True

    def stop(self) -> None:
        """Stop the script and the viewer binary it started (the whole process group), within seconds."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not self._group_alive():
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + 5.0
            while self._group_alive() and time.monotonic() < deadline:
                self.proc.poll()  # reap the script, so only a live binary keeps the group
                time.sleep(0.05)
        self.proc.poll()
        self.log.close()
