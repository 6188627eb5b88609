"""The live stream of a recording to a viewer (gRPC), beside its file.

Liveness: a gRPC URL adds a second recording stream with the same ids, fed by a daemon thread through a bounded
queue, so a viewer that is down or goes away never blocks or fails the run: Rerun 0.41 blocks for seconds in
``set_sinks`` and again in ``disconnect`` when the URL does not answer (docs/performance.md), and raises from
``flush`` on timeout; all of that happens on the thread, and ``finish`` waits at most ``live_timeout`` seconds for
it, then returns a warning instead.
"""

from __future__ import annotations

import queue
import socket
import threading
from collections.abc import Callable
from urllib.parse import urlsplit

import rerun as rr

from server.recording.blueprint import APP_ID

LIVE_QUEUE = 1024  # pending live operations; beyond this the live stream drops them (the file never does)

Op = Callable[[rr.RecordingStream], None]


def _host_port(url: str) -> tuple[str, int]:
    """Host and port of a ``rerun://``, ``rerun+http://`` or ``rerun+https://`` URL."""
    parts = urlsplit(url)
    if parts.scheme not in ("rerun", "rerun+http", "rerun+https") or not parts.hostname:
        raise ValueError(f"{url!r} is not a Rerun gRPC URL (rerun+http://HOST:PORT/proxy)")
    return parts.hostname, parts.port or (80 if parts.scheme == "rerun+http" else 443)


class LiveStream:
    """A second recording stream with the run's ids, streaming to ``url`` from a daemon thread.

    Operations queue up (bounded: when full they are dropped and counted) and the thread applies them. A
    viewer that is down is found by a TCP connect (bounded by ``timeout``), one that answers but does not take
    the stream by a bounded flush; either way ``error`` is set and queued and later operations are dropped, so
    nothing piles up.
    """

    def __init__(self, url: str, recording_id: str, timeout: float) -> None:
        self.url = url
        self.timeout = timeout
        self.dropped = 0
        self.error: str | None = None
        self._queue: queue.Queue[Op] = queue.Queue(maxsize=LIVE_QUEUE)
        self._closing = threading.Event()
        self._done = threading.Event()
        self._recording_id = recording_id
        self._thread = threading.Thread(target=self._work, name=f"rerun-live-{recording_id}", daemon=True)
        self._thread.start()

    def submit(self, op: Op) -> None:
        if self.error is not None:
            return
        try:
            self._queue.put_nowait(op)
        except queue.Full:
            self.dropped += 1

    def _work(self) -> None:
        rec: rr.RecordingStream | None = None
        try:
            # Rerun's gRPC client blocks for seconds in set_sinks and again at shutdown (also the interpreter's) when
            # nothing listens; a plain TCP connect first finds a viewer that is down without starting it at all
            host, port = _host_port(self.url)
            socket.create_connection((host, port), timeout=self.timeout).close()
            rec = rr.RecordingStream(APP_ID, recording_id=self._recording_id)
            rec.set_sinks(rr.GrpcSink(self.url))
            rec.flush(timeout_sec=self.timeout)  # raises when what answered is not taking the stream
            while not (self._closing.is_set() and self._queue.empty()):
                try:
                    op = self._queue.get(timeout=0.05)
                except queue.Empty:
                    continue
                op(rec)
            rec.flush(timeout_sec=self.timeout)
        except Exception as exc:  # whatever the viewer does, it must never fail the run
            self.error = f"{type(exc).__name__}: {exc}"
            while not self._queue.empty():
                self._queue.get_nowait()
        finally:
            self._done.set()
            if rec is not None:
                rec.disconnect()  # may block again on a URL that never answered; nobody waits for it

    def close(self) -> list[str]:
        """Let the thread send what is queued, wait at most ``timeout`` s; warnings, if any."""
        self._closing.set()
        finished = self._done.wait(self.timeout)
        out: list[str] = []
        if self.error is not None:
            out.append(f"live Rerun viewer at {self.url}: {self.error}; the recording file is complete")
        elif not finished:
            out.append(f"live Rerun viewer at {self.url} did not take the recording within {self.timeout:g} s; "
                       "the recording file is complete")
        if self.dropped:
            out.append(f"live Rerun viewer at {self.url}: {self.dropped} updates dropped (the viewer fell behind)")
        return out
