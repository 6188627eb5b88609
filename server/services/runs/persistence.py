"""The run manager's writes: a running run's progress and checkpoint parts, a finished run's signals and row.

A data directory that cannot be written fails no run: the run goes on in memory and says so in its message, and a
finished run's save is tried again until it succeeds. The finished runs' files are written one after another in
one thread of a lower priority (``BACKGROUND_NICE``); the checkpoint parts in another, of the normal priority: a
running run's samples leave memory once they are in a part (``live_window_mb``), so parts must keep up.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from server.config import Settings
from server.errors import Conflict, StorageError
from server.services.frame_publisher import End
from server.services.runs.active import ActiveRun, now
from server.services.runs.rig import RigBook
from server.store import RunStore
from server.workers.pool import BatchPool, WorkerHandle

CHECKPOINT_S = 5.0  # how often a running run's progress (t, metrics, events) is written to the index
SAVE_RETRY_S = 5.0  # how often a finished run that could not be saved is tried again
PERSIST_CHANGES_S = 0.5  # a live run's changes reach the index this long after a PATCH, at most
PARTS_WAIT_S = 1.0  # how often a saved run's parts are tried again for removal while a stream of it reads them


BACKGROUND_NICE = 10  # the niceness of the thread that writes finished runs' files


def lower_priority() -> None:
    """(A thread's initializer.) This thread's niceness to BACKGROUND_NICE (Linux keeps one per thread)."""
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BACKGROUND_NICE)


class Persistence:
    """The run manager's state (set by ``RunManager``) and its writes to the store."""

    settings: Settings
    store: RunStore
    active: dict[str, ActiveRun]
    loop: asyncio.AbstractEventLoop
    pool: BatchPool
    live_workers: list[WorkerHandle]  # in the order they were started
    rig_workers: list[WorkerHandle]  # one per run against a rig
    rigs: RigBook  # who holds which rig, and the rig runs' extras
    closing: bool
    _saving: set[asyncio.Task[None]]
    _background: ThreadPoolExecutor
    _parts: ThreadPoolExecutor  # (the checkpoint parts': at the normal priority, see RunManager)

    def _persist(self, run: ActiveRun, **fields: Any) -> None:
        """An index update that a data directory which cannot be written does not fail: the run goes on in
        memory and says so in its message."""
        try:
            self.store.update(run.id, **fields)
        except StorageError as exc:
            run.save_error = f"not saved yet: {exc}"
        else:
            run.save_error = None

    def _persist_soon(self, run: ActiveRun) -> None:
        """The run's changes and scenario to the index within PERSIST_CHANGES_S: one write for a burst of
        PATCHes, not one each (the events grow with every change, and the write is on the loop)."""
        if run.persist_pending:
            return
        run.persist_pending = True

        def write() -> None:
            run.persist_pending = False
            if not run.finished_state:  # (a finished run's row is written whole by _save)
                self._persist(run, events=run.events, scenario=run.scenario.to_data())

        self.loop.call_later(PERSIST_CHANGES_S, write)

    def _write_part(self, run: ActiveRun) -> None:
        """The samples since the last part, written in a thread as the next part file."""
        previous = run.part_tasks[-1] if run.part_tasks else None
        bounds = (run.parts_k, run.buffer.n)
        run.part_tasks.append(self.loop.create_task(self._part(run, len(run.part_tasks), bounds, previous)))
        run.parts_k = run.buffer.n

    def _write_part_now(self, run: ActiveRun, index: int, bounds: tuple[int, int]) -> str:
        """(In a thread: samples a .. b - 1 stay in memory until they are in a part, so they are read there.)"""
        return self.store.write_part(run.id, index, run.buffer.lanes, run.buffer.block(*bounds))

    async def _part(self, run: ActiveRun, index: int, bounds: tuple[int, int], previous: asyncio.Task[bool] | None
                    ) -> bool:
        """One checkpoint part, after the one before it; none after one that failed, so that the parts on disk
        are always the run's first samples without a gap."""
        if previous is not None and not await previous:
            return False
        try:
            name = await self.loop.run_in_executor(self._parts, self._write_part_now, run, index, bounds)
        except StorageError as exc:
            run.save_error = f"not saved yet: {exc}"
            return False
        run.buffer.spilled(*bounds, name)  # (those samples may leave memory now: they are read from the part)
        return True

    def _finish(self, run: ActiveRun, status: str, message: str, wall: float | None = None) -> None:
        """The run's end (at ``wall``, when its worker says it stopped advancing; else now): tell its clients,
        fail its pending commands, save it (in the background)."""
        run.status = status
        run.message = message
        run.finished = now(wall)
        if run.mode == "live" and run.worker is not None and run.job_sent is None:  # its worker never had it
            run.worker.runs.discard(run.id)
        for fut in run.pending.values():
            if not fut.done():
                fut.set_exception(Conflict(f"run {run.id} ended ({status}) before the command was applied"))
        run.pending.clear()
        run.publisher.end(run.buffer.n, End(status, run.t, message, run.lanes, run.events))
        run.ended.set()
        # the row's status now, so that listing by status agrees with the run's own view at once (its signals
        # and the rest of the row follow in _save, which also retries when the store cannot be written)
        with contextlib.suppress(StorageError):
            self.store.update(run.id, status=status, finished=run.finished, t=run.t, message=message)
        task = self.loop.create_task(self._save(run))
        self._saving.add(task)
        task.add_done_callback(self._saving.discard)

    async def _save(self, run: ActiveRun) -> None:
        """Write the run's signals and its final row. While the data directory cannot be written the run stays
        here (its signals too, served as before) and the save is tried again every SAVE_RETRY_S."""
        kept = False
        try:
            await asyncio.gather(*run.part_tasks, return_exceptions=True)  # no part may land after the cleanup
            # (reading the parts back and encoding a long run's file take a while: off the loop)
            background = functools.partial(self.loop.run_in_executor, self._background)
            # (the samples lane after lane, a piece at a time, from the parts and the window in memory: never the
            # whole run in memory, whatever its length)
            pieces = run.buffer.lane_pieces(dict(run.lanes), run.scenario.ts)
            try:
                name = await background(self.store.write_signal_pieces, run.id, pieces) if run.buffer.n else None
                self.store.update(run.id, status=run.status, finished=run.finished, t=run.t,
                                  scenario=run.scenario.to_data(), lanes=run.lanes, events=run.events,
                                  message=run.message, signals=name, realtime_factor=run.realtime_factor)
            except StorageError as exc:
                run.save_error = f"not saved yet: {exc}"
                kept = True
                if not self.closing:
                    self.loop.call_later(SAVE_RETRY_S, self._resave, run)
                return
            run.save_error = None
            if run.worker_done:  # what its worker could not remove (a read-only directory); else it may still write
                self.store.drop_partial_recording(run.id)
            self._drop_parts(run)
        finally:
            if not kept:
                self.active.pop(run.id, None)
            run.saved.set()

    def _drop_parts(self, run: ActiveRun) -> None:
        """Remove the run's parts once nothing reads them: no stream of it (a late joiner reads its history
        there) and no export of it as it was running."""
        if run.publisher.subscribers and not self.closing:
            self.loop.call_later(PARTS_WAIT_S, self._drop_parts, run)
            return

        def drop() -> None:
            with contextlib.suppress(StorageError):  # parts left over are removed at the next start
                self.store.drop_parts(run.id)

        def soon() -> None:
            # (in the parts' thread, not behind the finished runs' saves: 32 runs ended at once kept every part
            # until the last file was written, their parts and their files on the disk together)
            with contextlib.suppress(RuntimeError):  # (the server is stopping: the next start removes them)
                self._parts.submit(drop)

        run.buffer.when_unread(soon)

    def _resave(self, run: ActiveRun) -> None:
        if self.active.get(run.id) is run and not self.closing:
            task = self.loop.create_task(self._save(run))
            self._saving.add(task)
            task.add_done_callback(self._saving.discard)


__all__ = ["BACKGROUND_NICE", "CHECKPOINT_S", "Persistence"]
