"""The run manager: creates runs, hands them to worker processes, follows their chunks, applies changes,
and persists every finished run to the store.

Everything here runs on the event loop (so the routes that call it are ``async def``, never run in FastAPI's
thread pool); the engine runs in the workers (``server.worker_process``), file writes in threads. A live worker
process hosts up to ``live_runs_per_worker`` live runs, spread: the first ``live_workers`` live runs get a process
each (a core each to pace their runs on), later ones go to the ready one with the fewest runs. ``live_workers``
of them are kept started, and one more once every started one is full, so that past the server's first seconds a
live run does not wait for a process to start. Batch runs wait for a worker of the batch pool.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import itertools
import math
import os
import secrets
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import sim_core
from server.config import Settings
from server.errors import Conflict, LimitReached, NotFound, StorageError, Unavailable
from server.models import RunCreate, RunPatch
from server.protocol import (
    Ended,
    Frames,
    JobCommand,
    Loading,
    Patch,
    Pause,
    Rate,
    Ready,
    Reply,
    Report,
    Resume,
    Samples,
    Start,
    Started,
    Stop,
)
from server.services import presets
from server.services.frame_publisher import End, Publisher
from server.services.signal_buffer import SignalBuffer
from server.services.worker_pool import BatchPool, WorkerHandle
from server.store import ACTIVE, FINISHED, RUN_ID, LaneSignals, RunRecord, RunRow, RunStore

REPLY_TIMEOUT_S = 10.0
CHECKPOINT_S = 5.0  # how often a running run's progress (t, metrics, events) is written to the index
SAVE_RETRY_S = 5.0  # how often a finished run that could not be saved is tried again
PERSIST_CHANGES_S = 0.5  # a live run's changes reach the index this long after a PATCH, at most


BACKGROUND_NICE = 10  # the niceness of the thread that writes checkpoint parts and finished runs' files


def _lower_priority() -> None:
    """(A thread's initializer.) This thread's niceness to BACKGROUND_NICE (Linux keeps one per thread)."""
    with contextlib.suppress(OSError, AttributeError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BACKGROUND_NICE)


def now(wall: float | None = None) -> str:
    """UTC now (or at ``wall``, seconds since the epoch) to the millisecond."""
    moment = datetime.now(UTC) if wall is None else datetime.fromtimestamp(wall, UTC)
    return moment.isoformat(timespec="milliseconds")


@dataclass(kw_only=True)
class ActiveRun(RunRecord):
    """A run the server is following: queued, running, paused, or finished and being saved."""

    scenario: sim_core.Scenario  # as it is now, with every change applied
    buffer: SignalBuffer
    publisher: Publisher
    status: str = "queued"
    worker: WorkerHandle | None = None
    pending: dict[int, asyncio.Future[Reply]] = field(default_factory=dict)
    ended: asyncio.Event = field(default_factory=asyncio.Event)
    saved: asyncio.Event = field(default_factory=asyncio.Event)
    checkpoint: float = 0.0  # loop time of the last progress write
    parts_k: int = 0  # samples already written as checkpoint parts
    part_tasks: list[asyncio.Task[bool]] = field(default_factory=list)
    save_error: str | None = None  # why the index or the files are behind (the data directory cannot be written)
    worker_done: bool = False  # its worker said "end": it has finished with the run's recording
    first: sim_core.Scenario | None = None  # the scenario it was created with (None: ``scenario``)
    changes: list[dict[str, Any]] = field(default_factory=list)  # overrides accepted before its job was sent
    job_sent: float | None = None  # when its worker got its job (wall clock): changes go to the worker from then
    persist_pending: bool = False  # its changes are to be written to the index shortly (_persist_soon)
    changing: int = 0  # PATCHes with overrides on their way to the worker

    @property
    def finished_state(self) -> bool:
        return self.status in FINISHED


def _links(run_id: str) -> dict[str, str]:
    base = f"/api/runs/{run_id}"
    return {"self": base, "signals": f"{base}/signals", "stream": f"{base}/stream"}


def check_id(run_id: str) -> str:
    if not RUN_ID.match(run_id):
        raise NotFound(f"run {run_id!r}: not a run id (16 hex digits)")
    return run_id


class RunManager:
    """Every run of this server: the active ones in memory, all of them in the store."""

    def __init__(self, settings: Settings, store: RunStore) -> None:
        self.settings = settings
        self.store = store
        self.active: dict[str, ActiveRun] = {}
        self.live_workers: list[WorkerHandle] = []  # in the order they were started
        self._req = itertools.count(1)
        self._saving: set[asyncio.Task[None]] = set()
        self.closing = False
        self.started_at = time.monotonic()
        # the live runs' checkpoint parts and the finished runs' files, one after another in one thread of a
        # lower priority: not several Parquet encodings at once contending with the event loop, nor with the
        # live workers (32 runs stopped at once are seconds of Parquet encoding, during which the others fell
        # behind their pace)
        self._background = ThreadPoolExecutor(1, thread_name_prefix="pm1r-save", initializer=_lower_priority)

    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.pool = BatchPool(self.settings.workers, self.loop, self._on_message, self._on_exit)
        if self.settings.warm_workers:  # else they start with the first run of their kind
            self.pool.ensure_started()
            self._balance_live()

    # ------------------------------------------------------------------------------------------ create

    def _check_rate(self, realtime_factor: float) -> None:
        limit = self.settings.max_realtime_factor
        if realtime_factor > limit:
            raise sim_core.ScenarioError(f"realtime_factor = {realtime_factor}: allowed 0 < realtime_factor <= "
                                         f"{limit} (server limit max_realtime_factor)")

    async def create(self, req: RunCreate) -> dict[str, Any]:
        s = self.settings
        if self.closing:
            raise Conflict("the server is shutting down")
        # every override is validated, and a refusal worded, with the whole scenario: tens of milliseconds for a
        # large body, so in a thread (the checks against the server's state below come after it, on the loop)
        scenario = await asyncio.to_thread(presets.requested, req.preset, req.scenario, req.overrides, s.limits)
        if self.closing:
            raise Conflict("the server is shutting down")
        if req.mode == "live":
            self._check_rate(req.realtime_factor)
            live = sum(1 for r in self.active.values() if r.mode == "live" and not r.finished_state)
            if live >= s.max_live_runs:
                raise LimitReached(f"limit max_live_runs = {s.max_live_runs}: {live} live runs are active; stop "
                                   "one, or raise PM1R_MAX_LIVE_RUNS")
        elif self.pool.broken is not None:
            raise Unavailable(f"batch runs cannot start: {self.pool.broken}")
        elif len(self.pool.queue) >= s.max_queued_batch:
            raise LimitReached(f"limit max_queued_batch = {s.max_queued_batch}: {len(self.pool.queue)} batch runs "
                               "are waiting; try again later, or raise PM1R_MAX_QUEUED_BATCH")
        run_id = secrets.token_hex(8)
        run = ActiveRun(
            id=run_id, mode=req.mode, preset=None if req.scenario is not None else (req.preset or
                                                                                     sim_core.DEFAULT_PRESET),
            realtime_factor=req.realtime_factor if req.mode == "live" else None, scenario=scenario,
            created=now(), buffer=SignalBuffer(list(scenario.lanes)),
            publisher=Publisher(s.frame_rate, s.client_queue), first=scenario,
        )
        self.store.insert(RunRow(**run.record(), scenario=scenario.to_data()))
        self.active[run_id] = run
        if req.mode == "live":
            self._start_live(run)
        else:
            self.pool.queue.append(run_id)
            self.pool.ensure_started()
            self._dispatch()
        return self.view(run)

    def _live_worker(self) -> WorkerHandle:
        worker = WorkerHandle("live", self.loop, self._on_message, self._on_exit)
        self.live_workers.append(worker)
        return worker

    def _live_target(self) -> WorkerHandle | None:
        """Where a new live run goes: while fewer than ``live_workers`` processes host runs, one hosting none
        (ready, else still starting: the first runs get a process, a core, each, as the first two got before live
        workers hosted many); then the ready one with room and the fewest runs (the first started of those), else
        one still starting with room. None: a new one is needed."""
        per = self.settings.live_runs_per_worker
        alive = [w for w in self.live_workers if w.alive]
        if sum(1 for w in alive if w.runs) < self.settings.live_workers:
            empty = sorted((w for w in alive if not w.runs), key=lambda w: not w.ready)
            return empty[0] if empty else None
        room = [w for w in alive if w.ready and len(w.runs) < per]
        if room:
            return min(room, key=lambda w: len(w.runs))
        return next((w for w in alive if len(w.runs) < per), None)

    def _start_live(self, run: ActiveRun) -> None:
        """Hand the run to its live worker (``_live_target``; a new one if there is none): one that is ready gets
        the job now, one still starting when it is ready; then see that the next live run finds room too."""
        worker = self._live_target() or self._live_worker()
        worker.runs.add(run.id)
        run.worker = worker
        if worker.ready:
            self._send_job(run, worker, once=False)  # (one that cannot be reached is gone: _on_exit fails it)
        self._balance_live()

    def _balance_live(self) -> None:
        """Keep ``live_workers`` live worker processes started, and one with no run once every started one is
        full; close those with no run beyond that. One starts at a time: not beside another still starting, where
        both would compete for the cores (and, after an install, both compile the kernels)."""
        s = self.settings
        if self.closing or any(not w.ready for w in self.live_workers):
            return
        hosting = [w for w in self.live_workers if w.runs]
        empty = [w for w in self.live_workers if not w.runs]
        room = any(len(w.runs) < s.live_runs_per_worker for w in hosting)
        need = max(s.live_workers - len(hosting), 0 if room else 1)
        if len(empty) < need and len(self.live_workers) < math.ceil(s.max_live_runs / s.live_runs_per_worker) + 1:
            self._live_worker()
        for worker in empty[need:]:
            self.live_workers.remove(worker)
            worker.close()

    def _send_job(self, run: ActiveRun, worker: WorkerHandle, once: bool) -> bool:
        if worker.send(self._job(run, once)):
            run.job_sent = time.time()
            return True
        return False

    def _job(self, run: ActiveRun, once: bool) -> Start:
        s = self.settings
        return Start(run=run.id, scenario=run.scenario if run.first is None else run.first, limits=s.limits,
                     mode="live" if run.mode == "live" else "batch", changes=tuple(run.changes),
                     realtime_factor=run.realtime_factor, frame_rate=s.frame_rate, batch_chunk=s.batch_chunk,
                     once=once, recording=str(self.store.recording_path(run.id)) if s.record else None,
                     rerun_url=s.rerun_url if run.mode == "live" else None)

    def _dispatch(self) -> None:
        for worker in self.pool.idle():
            while self.pool.queue:
                run = self.active.get(self.pool.queue.popleft())
                if run is None or run.status != "queued":
                    continue
                worker.run_id = run.id
                run.worker = worker
                if not self._send_job(run, worker, once=False):
                    self._finish(run, "failed", "the batch worker could not be reached")
                break
            if not self.pool.queue:
                return

    # -------------------------------------------------------------------------------- worker messages

    def _on_message(self, worker: WorkerHandle, report: Report) -> None:
        match report:
            case Loading(compiling):
                worker.compiling = compiling
            case Ready():
                self._on_ready(worker)
            case Reply(req=req, run=run_id):
                run = self.active.get(run_id or worker.run_id or "")
                fut = None if run is None else run.pending.pop(req, None)
                if fut is not None and not fut.done():
                    fut.set_result(report)
            case Frames(samples):
                for chunk in samples:
                    self._on_job_report(worker, chunk)
            case Started() | Samples() | Ended():
                self._on_job_report(worker, report)

    def _on_ready(self, worker: WorkerHandle) -> None:
        worker.compiling = False
        worker.ready = True
        if worker.kind == "batch":
            self._dispatch()
            return
        if self.closing:
            worker.close()
            return
        for run_id in sorted(worker.runs):  # the live runs that waited for it
            run = self.active.get(run_id)
            if run is not None and run.status == "queued" and run.job_sent is None:
                self._send_job(run, worker, once=False)
        self._balance_live()

    def _on_job_report(self, worker: WorkerHandle, report: Started | Samples | Ended) -> None:
        run = self.active.get(report.run)
        if run is None or run.finished_state:
            if isinstance(report, Ended):
                self._worker_free(worker, report.run)
            return
        match report:
            case Started(wall=wall):
                run.status = "running"
                run.started = now(wall)  # the worker's clock when its pace began: t = 0 of a live run
                # the first checkpoint 2.5 .. 5 s in, by the run's id (a short run writes none): the runs of a
                # class, started together, do not all write their parts in the same tick
                run.checkpoint = self.loop.time() - CHECKPOINT_S * int(run.id[:4], 16) / 0x20000
                self._persist(run, status=run.status, started=run.started)
            case Samples(k0=k0, block=block, t=t, lanes=lanes):
                run.buffer.append(k0, block)
                run.t = t
                if lanes is not None:
                    run.lanes = lanes
                run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
                if self.loop.time() - run.checkpoint > CHECKPOINT_S:  # so a crash of the server loses little
                    run.checkpoint = self.loop.time()
                    self._persist(run, t=run.t, lanes=run.lanes, events=run.events)
                    self._write_part(run)
            case Ended(status=status, message=message, t=t, lanes=lanes, events=events, wall=wall):
                if t is not None:
                    run.t = t
                if lanes:
                    run.lanes = lanes
                if events is not None:
                    run.events = list(events)
                run.worker_done = True
                self._finish(run, status, message, wall)
                self._worker_free(worker, run.id)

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

    def _write_part_now(self, run: ActiveRun, index: int, bounds: tuple[int, int]) -> None:
        """(In a thread: the buffer only grows, so samples a .. b - 1 stay as they are while it is read.)"""
        self.store.write_part(run.id, index, run.buffer.lanes, run.buffer.block(*bounds))

    async def _part(self, run: ActiveRun, index: int, bounds: tuple[int, int], previous: asyncio.Task[bool] | None
                    ) -> bool:
        """One checkpoint part, after the one before it; none after one that failed, so that the parts on disk
        are always the run's first samples without a gap."""
        if previous is not None and not await previous:
            return False
        try:
            await self.loop.run_in_executor(self._background, self._write_part_now, run, index, bounds)
        except StorageError as exc:
            run.save_error = f"not saved yet: {exc}"
            return False
        return True

    def _worker_free(self, worker: WorkerHandle, run_id: str) -> None:
        if worker.kind == "batch":
            if worker.run_id == run_id:
                worker.run_id = None
                self._dispatch()
            return
        worker.runs.discard(run_id)
        self._balance_live()

    def _on_exit(self, worker: WorkerHandle, reason: str) -> None:
        """A worker process is gone: exactly the runs it hosted fail, each saying how its worker ended."""
        worker.alive = False
        hosted = sorted(worker.runs) if worker.kind == "live" else [worker.run_id] if worker.run_id else []
        of = f", the live worker of {len(hosted)} runs" if len(hosted) > 1 else ""
        for run_id in hosted:
            run = self.active.get(run_id)
            if run is not None and not run.finished_state:
                self._finish(run, "failed", f"{reason} (pid {worker.pid}{of}) at t = {run.t:g} s")
                self.store.drop_partial_recording(run.id)
        worker.run_id = None
        worker.runs.clear()
        if worker.kind == "batch":
            self.pool.replace(worker, reason)
            if self.pool.broken is not None:
                for run_id in list(self.pool.queue):
                    queued = self.active.get(run_id)
                    if queued is not None and not queued.finished_state:
                        self._finish(queued, "failed", f"batch runs cannot start: {self.pool.broken}")
                self.pool.queue.clear()
            self._dispatch()
        elif worker in self.live_workers:
            self.live_workers.remove(worker)
            self._balance_live()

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
            # (copying every sample into whole arrays takes a while for a long run: off the loop)
            background = functools.partial(self.loop.run_in_executor, self._background)
            signals = await background(run.buffer.lane_signals, run.lanes, run.scenario.ts)
            try:
                name = await background(self.store.write_signals, run.id, signals) if run.buffer.n else None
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
            with contextlib.suppress(StorageError):  # parts left over are removed at the next start
                await background(self.store.drop_parts, run.id)
        finally:
            if not kept:
                self.active.pop(run.id, None)
            run.saved.set()

    def _resave(self, run: ActiveRun) -> None:
        if self.active.get(run.id) is run and not self.closing:
            task = self.loop.create_task(self._save(run))
            self._saving.add(task)
            task.add_done_callback(self._saving.discard)

    # ------------------------------------------------------------------------------------------- reads

    def waiting(self, run: ActiveRun) -> dict[str, Any] | None:
        """Why a queued run has not started, from the server's own state, and since when."""
        if run.status != "queued":
            return None
        if run.job_sent is not None:
            reason, since = "starting the run (its worker has it)", run.job_sent
        else:
            starting = [w for w in ([run.worker] if run.mode == "live" else self.pool.workers)
                        if w is not None and w.alive and not w.ready]
            if run.mode == "batch" and any(w.ready and w.alive for w in self.pool.workers) or not starting:
                ahead = list(self.pool.queue).index(run.id) if run.id in self.pool.queue else 0
                reason = f"waiting for a free batch worker ({ahead} runs ahead)"
                since = datetime.fromisoformat(run.created).timestamp()
            else:
                compiling = any(w.compiling for w in starting)
                reason = ("compiling the kernels (the first run after an install; later ones load them)"
                          if compiling else "starting the engine (a worker process loads the kernels)")
                since = min(w.spawned for w in starting)
        return {"reason": reason, "since": now(since), "seconds": round(max(0.0, time.time() - since), 3)}

    def view(self, run: ActiveRun | RunRow, detail: bool = True) -> dict[str, Any]:
        data = run.record()
        scenario: dict[str, Any]
        if isinstance(run, ActiveRun):
            # (a list shows only the name and duration: no whole scenario as data for each of a class's runs)
            scenario = run.scenario.to_data() if detail else \
                {"name": run.scenario.name, "duration": run.scenario.duration}
            data["worker_pid"] = run.worker.pid if run.worker is not None and not run.finished_state else None
            data["message"] = "; ".join(m for m in (run.message, run.save_error) if m)
            data["saved"] = False
            data["waiting"] = self.waiting(run)
        else:
            scenario = run.scenario
            data["saved"] = True
        data["name"] = scenario.get("name", "")
        data["duration"] = scenario.get("duration", 0.0)
        data["links"] = _links(run.id)
        if data["status"] in FINISHED and self.store.recording_path(run.id).exists():
            data["links"]["recording"] = f"/api/runs/{run.id}/recording.rrd"
        elif data["mode"] == "live" and self.settings.rerun_url and data["status"] not in FINISHED:
            data["links"]["viewer"] = self.settings.rerun_viewer_url or self.settings.rerun_url
        if detail:
            data["scenario"] = scenario
        else:
            data["events"] = []
        return data

    def _lookup(self, run_id: str) -> ActiveRun | RunRow:
        check_id(run_id)
        run = self.active.get(run_id)
        if run is not None:
            return run
        row = self.store.get(run_id)
        if row is None:
            raise NotFound(f"run {run_id}: no such run")
        return row

    def recording(self, run_id: str) -> Path:
        """The path of a finished run's recording, or NotFound saying why there is none."""
        run = self._lookup(run_id)
        path = self.store.recording_path(run_id)
        if isinstance(run, ActiveRun) and run.status not in FINISHED:
            raise NotFound(f"run {run_id}: its recording is written when it ends (status {run.status})")
        if not path.exists():
            why = "recordings are off (PM1R_RECORD=false)" if not self.settings.record else "it has none"
            raise NotFound(f"run {run_id}: no recording ({why})")
        return path

    def lanes_of(self, run_id: str) -> list[str]:
        run = self._lookup(run_id)
        return list(run.scenario.lanes) if isinstance(run, ActiveRun) else list(run.scenario.get("lanes", {}))

    def get(self, run_id: str) -> dict[str, Any]:
        return self.view(self._lookup(run_id))

    async def list(self, status: str | None, limit: int, offset: int) -> tuple[list[dict[str, Any]], int]:
        # (the rows' JSON is parsed in a thread; not that of the runs here, whose state is this process's own)
        rows, total = await asyncio.to_thread(self.store.list, status, limit, offset, False, frozenset(self.active))
        items = []
        for row in rows:
            found: ActiveRun | RunRow | None
            if isinstance(row, str):  # saved meanwhile: its row as it is now (deleted meanwhile: none)
                found = self.active.get(row) or self.store.get(row)
            else:
                found = self.active.get(row.id) or row
            if found is not None:
                items.append(self.view(found, detail=False))
        return items, total

    async def signals(self, run_id: str) -> tuple[LaneSignals, float]:
        """Every recorded sample of a run (finished or running) and its sampling time."""
        run = self._lookup(run_id)
        if isinstance(run, ActiveRun):  # (the buffer only grows: what it had when asked is read in a thread)
            return await asyncio.to_thread(run.buffer.lane_signals, dict(run.lanes), run.scenario.ts), \
                run.scenario.ts
        ts = float(run.scenario["ts"])
        if not run.signals:  # it ended before its first sample: every signal of every lane, empty
            return {name: {key: np.zeros(0) for key in sim_core.SIGNALS} for name in run.scenario.get("lanes", {})}, ts
        return await asyncio.to_thread(self.store.read_signals, run.signals), ts

    # ---------------------------------------------------------------------------------------- commands

    def _live(self, run_id: str, what: str, queued: bool = False) -> ActiveRun:
        run = self._lookup(run_id)
        allowed = ("queued", "running", "paused") if queued else ("running", "paused")
        if not isinstance(run, ActiveRun) or run.mode != "live" or run.status not in allowed:
            status = run.status
            mode = run.mode
            raise Conflict(f"run {run_id} is {status} ({mode}): only a live run that is "
                           f"{', '.join(allowed[:-1])} or {allowed[-1]} accepts {what}")
        return run

    async def _command(self, run: ActiveRun, command: Callable[[int], JobCommand]) -> Reply:
        """Send ``command(req)`` to the run's worker and wait for its reply."""
        assert run.worker is not None
        req = next(self._req)
        fut: asyncio.Future[Reply] = self.loop.create_future()
        run.pending[req] = fut
        if not run.worker.send(dataclasses.replace(command(req), run=run.id)):
            run.pending.pop(req, None)
            raise Conflict(f"run {run.id}: its worker is gone")
        try:
            return await asyncio.wait_for(fut, REPLY_TIMEOUT_S)
        except TimeoutError:
            run.pending.pop(req, None)
            raise Conflict(f"run {run.id}: the worker did not answer within {REPLY_TIMEOUT_S:g} s") from None

    def _patch_queued(self, run: ActiveRun, patch: RunPatch) -> dict[str, Any] | None:
        """A change to a live run whose worker does not have its job yet: checked by the engine's own retune on
        a run at t = 0 (so it is refused or accepted exactly as the worker will), kept with the job, applied by
        the worker before the first sample."""
        event = None
        if patch.overrides:
            probe = sim_core.Run(run.scenario, self.settings.limits, keep=False)
            run.scenario = probe.retune(patch.overrides)
            event = dict(probe.events[-1])
            run.changes.append(dict(patch.overrides))
        if patch.realtime_factor is not None:
            run.realtime_factor = patch.realtime_factor  # the job carries it
        return event

    async def patch(self, run_id: str, patch: RunPatch) -> dict[str, Any]:
        """Apply a change from the run's next sample; one made while the run is queued from its first sample,
        recorded as an event at t = 0."""
        run = self._live(run_id, "changes", queued=True)
        if patch.realtime_factor is not None:
            self._check_rate(patch.realtime_factor)
        if patch.overrides and len(run.events) + run.changing >= self.settings.max_events:
            raise Conflict(f"run {run_id} has had {self.settings.max_events} changes: allowed <= "
                           f"{self.settings.max_events} per run (server limit max_events, PM1R_MAX_EVENTS); start a "
                           "new run to change it further")
        if run.status == "queued" and run.job_sent is None:
            event = self._patch_queued(run, patch)
            if event is not None:
                self._record_event(run, event)
            out = self.view(run)
            out["event"] = event
            return out
        run.changing += bool(patch.overrides)  # (changes on their way to the worker count against the limit)
        try:
            return await self._patch(run, patch)
        finally:
            run.changing -= bool(patch.overrides)

    async def _patch(self, run: ActiveRun, patch: RunPatch) -> dict[str, Any]:
        if patch.overrides:
            # validated here exactly like a new scenario, then by the worker's Run.retune (ts, lanes, ...)
            sim_core.with_overrides(run.scenario, patch.overrides, self.settings.limits)
        if patch.realtime_factor is not None:
            rate = patch.realtime_factor
            await self._command(run, lambda req: Rate(req, rate))
            run.realtime_factor = rate
        event = None
        if patch.overrides:
            overrides = patch.overrides
            reply = await self._command(run, lambda req: Patch(req, overrides))
            if not reply.ok or reply.event is None or reply.scenario is None:
                raise sim_core.ScenarioError(reply.error)
            event = dict(reply.event)
            run.scenario = reply.scenario
            self._record_event(run, event)
        out = self.view(run)
        out["event"] = event
        return out

    def _record_event(self, run: ActiveRun, event: dict[str, Any]) -> None:
        run.events.append(event)
        run.publisher.event(event)
        run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
        self._persist_soon(run)

    async def set_paused(self, run_id: str, paused: bool) -> dict[str, Any]:
        """Pause a live run where it is, or resume a paused one from there."""
        run = self._live(run_id, "pause" if paused else "resume")
        await self._command(run, Pause if paused else Resume)
        if not run.finished_state:
            run.status = "paused" if paused else "running"
            self._persist(run, status=run.status)
            run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
        return self.view(run)

    async def stop(self, run_id: str) -> dict[str, Any]:
        run = self._lookup(run_id)
        if not isinstance(run, ActiveRun) or run.finished_state:
            raise Conflict(f"run {run_id} is {run.status}: it has already ended")
        if run.status == "queued" and run.job_sent is None:  # else its worker has it: it stops it at t = 0
            if run.id in self.pool.queue:
                self.pool.queue.remove(run.id)
            self._finish(run, "stopped", "stopped before it started")
            return self.view(run)
        try:
            await self._command(run, Stop)
        except Conflict:
            if not run.finished_state:
                raise
        # the worker's "end" message follows the reply; wait for it so the answer shows the final state
        try:
            await asyncio.wait_for(run.ended.wait(), REPLY_TIMEOUT_S)
        except TimeoutError:
            pass
        return self.view(run)

    async def delete(self, run_id: str) -> None:
        run = self._lookup(run_id)
        if isinstance(run, ActiveRun):
            if not run.finished_state:
                raise Conflict(f"run {run_id} is {run.status}: stop it before deleting it")
            await run.saved.wait()  # it has just ended: let its files be written first
        await asyncio.to_thread(self.store.delete, run_id)
        self.active.pop(run_id, None)  # one that could not be saved is kept here until then

    # ------------------------------------------------------------------------------------ health, stop

    def health(self) -> dict[str, Any]:
        live = [r for r in self.active.values() if r.mode == "live" and not r.finished_state]
        return {
            "batch": self.pool.state(),
            "live": {"active": len(live), "max": self.settings.max_live_runs,
                     "runs_per_worker": self.settings.live_runs_per_worker, "processes": len(self.live_workers),
                     "spare_pid": next((w.pid for w in self.live_workers if w.ready and w.alive and not w.runs),
                                       None),
                     "workers": [{"pid": w.pid, "ready": w.ready, "runs": len(w.runs)} for w in self.live_workers]},
            "streams": sum(len(r.publisher.subscribers) for r in self.active.values()),
            "tasks": len(asyncio.all_tasks(self.loop)),  # on the event loop: what is left behind shows here
        }

    async def shutdown(self) -> None:
        """Mark every active run interrupted and save what it recorded; then stop every worker."""
        self.closing = True
        self.pool.closing = True
        for run in list(self.active.values()):
            if not run.finished_state:
                self._finish(run, "interrupted", f"the server stopped while the run was {run.status}")
        for run in list(self.active.values()):  # ended before, not saved yet: one last try
            if run.save_error is not None and run.saved.is_set():
                self._saving.add(self.loop.create_task(self._save(run)))
        workers = [*self.pool.workers, *self.live_workers]
        for worker in workers:
            worker.close()
        # (a live worker completes the recording of every run it hosts before it exits: longer for more runs)
        await asyncio.gather(*(asyncio.to_thread(w.join, 5.0 + 0.5 * len(w.runs)) for w in workers))
        for worker in workers:  # (their last reports, read on the loop)
            worker.drain()
        if self._saving:
            await asyncio.gather(*list(self._saving))
        self._background.shutdown(wait=False)


__all__ = ["ACTIVE", "FINISHED", "ActiveRun", "RunManager", "check_id"]
