"""The server's side of the worker processes: a handle per process (two pipes) and the batch pool that keeps
``size`` of them, replacing any that dies. (Live workers, each hosting many live runs, are placed by
``server.services.placement``.)

Commands go down and reports come up as ``server.workers.protocol`` messages; the process runs
``server.workers.process.worker_main``. The reports are read on the event loop (``loop.add_reader`` on the
message pipe, set non-blocking): whatever bytes are there are read at once and every whole message among them is
handled in the same callback, so nothing waits on a pipe. (A reader thread per worker that handed each report
over with ``call_soon_threadsafe`` was about half of the server's CPU at 32 live runs: a GIL hand-off and a
loop wake-up per message; ``docs/performance.md``, "Load".) Only a process's exit is waited for in a thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import multiprocessing as mp
import os
import pickle
import signal
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from server.workers.process import worker_main
from server.workers.protocol import Command, Exit, Report

SPAWN = mp.get_context("spawn")
MAX_FAILED_STARTS = 3
PIPE_BYTES = 1 << 20  # what a worker's message pipe holds (with Linux's default a tick's frames of many runs went
# in pieces, the worker waiting for the loop to read each, a wake-up each: docs/performance.md)
READ_BYTES = PIPE_BYTES  # read per wake-up of the loop, into a buffer made once (not a new bytes object each)

OnMessage = Callable[["WorkerHandle", Report], None]
OnExit = Callable[["WorkerHandle", str], None]


def describe_exit(code: int | None) -> str:
    if code is None:
        return "the worker process closed its channel and did not exit"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the worker process was killed by {name}"
    return f"the worker process exited with code {code}"


def read_messages(view: memoryview) -> tuple[list[Report], int]:
    """The whole messages at the head of ``view`` and the bytes they took, framed as
    ``multiprocessing.Connection.send`` frames them: a big-endian int32 length (-1: a uint64 length follows),
    then the pickle."""
    messages: list[Report] = []
    at, end = 0, len(view)
    while end - at >= 4:
        (size,) = struct.unpack_from("!i", view, at)
        head = 4
        if size == -1:
            if end - at < 12:
                break
            (size,) = struct.unpack_from("!Q", view, at + 4)
            head = 12
        if end - at < head + size:
            break
        messages.append(pickle.loads(view[at + head:at + head + size]))
        at += head + size
    return messages, at


def take_messages(buf: bytearray) -> list[Report]:
    """The whole messages at the head of ``buf``, removed from it (``read_messages``)."""
    with memoryview(buf) as view:
        messages, used = read_messages(view)
    if used:
        del buf[:used]
    return messages


class WorkerHandle:
    """One spawn-started worker process: a command pipe to it, a message pipe from it."""

    def __init__(self, kind: str, loop: asyncio.AbstractEventLoop, on_message: OnMessage, on_exit: OnExit) -> None:
        self.kind = kind  # "live" or "batch"
        self.loop = loop
        self._on_message = on_message
        self._on_exit = on_exit
        self.ready = False
        self.alive = True
        self.run_id: str | None = None  # a batch worker's job
        self.runs: set[str] = set()  # a live worker's jobs (it hosts many)
        self.spawned = time.time()  # wall clock: "since" of a run waiting for this worker to start
        self.compiling = False  # it said it compiles the kernels (numba's cache has none for this machine)
        cmd_r, cmd_w = SPAWN.Pipe(duplex=False)
        out_r, out_w = SPAWN.Pipe(duplex=False)
        self.process = SPAWN.Process(target=worker_main, args=(cmd_r, out_w), name=f"pm1r-{kind}-worker",
                                     daemon=True)
        self.process.start()
        cmd_r.close()  # the child holds these ends now; closing ours lets EOF tell us the child is gone
        out_w.close()
        self._cmd = cmd_w
        self._out = out_r
        self._send_lock = threading.Lock()
        self.pid = self.process.pid
        self._fd = self._out.fileno()
        self._pending = bytearray()  # bytes read from the pipe that do not make a whole message yet
        self._read = bytearray(READ_BYTES)
        with contextlib.suppress(OSError, AttributeError):  # (Linux; a lower pipe-max-size: the default)
            fcntl.fcntl(self._fd, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self._thread: threading.Thread | None = None  # waits for the process once its pipe is closed
        os.set_blocking(self._fd, False)
        self.loop.add_reader(self._fd, self._readable)

    def _post(self, fn: Callable[..., None], *args: Any) -> None:
        try:
            self.loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:  # the loop is closed: the server is gone
            pass

    def _readable(self) -> bool:
        """(On the loop.) The bytes there are, then every whole message in what has been read, in order; False
        if there were none to read yet."""
        try:
            got = os.readv(self._fd, [self._read])
        except (BlockingIOError, InterruptedError):
            return False
        except OSError:
            got = 0
        if self._pending or not got:
            with memoryview(self._read) as view:
                self._pending += view[:got]
            reports = take_messages(self._pending)
        else:  # (the common case, whole messages: read where they were read to, not copied on first)
            with memoryview(self._read) as view, view[:got] as fresh:
                reports, used = read_messages(fresh)
                self._pending += fresh[used:]
        for report in reports:
            self._on_message(self, report)
        if not got:  # EOF: the child closed its end (it exited, or is about to)
            self._gone()
        return True

    def drain(self) -> None:
        """(On the loop, once the process has exited.) Handle what is left in its pipe, to the end."""
        while not self._out.closed and self._readable():
            pass

    def _gone(self) -> None:
        """(On the loop.) Stop reading; wait for the process in a thread, then report how it ended."""
        self.loop.remove_reader(self._fd)
        self._out.close()

        def reap() -> None:
            self.process.join(10)
            self._post(self._on_exit, self, describe_exit(self.process.exitcode))

        thread = threading.Thread(target=reap, name=f"pm1r-reaper-{self.pid}", daemon=True)
        thread.start()
        self._thread = thread  # (only once started: join() may look at it from another thread)

    def send(self, command: Command) -> bool:
        """Send a command; False if the worker is gone."""
        try:
            with self._send_lock:
                self._cmd.send(command)
        except (OSError, ValueError):
            return False
        return True

    def close(self) -> None:
        """Ask the worker to exit and close our end of its command pipe; one still starting up holds nothing
        worth waiting for and is terminated."""
        self.send(Exit())
        with self._send_lock:
            self._cmd.close()
        if not self.ready and self.run_id is None and not self.runs and self.process.is_alive():
            self.process.terminate()

    def join(self, timeout: float) -> None:
        """Wait for the process (then kill it) and for the reader thread; blocking, so call it off the loop."""
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout)
        if self._thread is not None:
            self._thread.join(timeout)


class BatchPool:
    """``size`` batch workers, started on first use; runs wait in ``queue`` for an idle one."""

    def __init__(self, size: int, loop: asyncio.AbstractEventLoop, on_message: OnMessage, on_exit: OnExit) -> None:
        self.size = size
        self.loop = loop
        self._on_message = on_message
        self._on_exit = on_exit
        self.workers: list[WorkerHandle] = []
        self.queue: deque[str] = deque()
        self.replaced = 0
        self.closing = False
        self.failed_starts = 0  # workers in a row that died before they were ready
        self.broken: str | None = None  # why the pool gave up replacing workers

    def _spawn(self) -> WorkerHandle:
        worker = WorkerHandle("batch", self.loop, self._on_message, self._on_exit)
        self.workers.append(worker)
        return worker

    def ensure_started(self) -> None:
        while not self.closing and self.broken is None and len(self.workers) < self.size:
            self._spawn()

    def idle(self) -> list[WorkerHandle]:
        return [w for w in self.workers if w.ready and w.alive and w.run_id is None]

    def replace(self, worker: WorkerHandle, reason: str) -> None:
        """A worker is gone: start another, unless workers keep dying before they are ready."""
        if worker not in self.workers:
            return
        self.workers.remove(worker)
        self.failed_starts = 0 if worker.ready else self.failed_starts + 1
        if self.failed_starts >= MAX_FAILED_STARTS:
            self.broken = f"{self.failed_starts} batch workers in a row died while starting; the last: {reason}"
        if not self.closing and self.broken is None:
            self.replaced += 1
            self._spawn()

    def state(self) -> dict[str, int | str | None]:
        return {
            "size": self.size, "started": len(self.workers), "ready": sum(w.ready for w in self.workers),
            "busy": sum(w.run_id is not None for w in self.workers), "queued": len(self.queue),
            "replaced": self.replaced, "broken": self.broken,
        }
