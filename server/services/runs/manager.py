"""The run manager: creates runs, hands them to worker processes, follows their chunks, applies changes,
and persists every finished run to the store.

Everything here runs on the event loop (so the routes that call it are ``async def``, never run in FastAPI's
thread pool); the engine runs in the workers (``server.workers``), file writes in threads. ``RunManager`` is the
façade the routes use; its parts, each of one concern, build on one another: ``Persistence`` (writes to the
store), ``Placement`` (runs onto workers), ``Reports`` (what the workers say), ``Views`` (the answers) and
``Commands`` (changes, pause, resume, stop, delete).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import secrets
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import sim_core
from server.access import SOLO, Caller
from server.config import Settings
from server.errors import Conflict, LimitReached, Unavailable
from server.models import RunCreate, RunOut
from server.services import presets
from server.services.frame_publisher import Publisher
from server.services.runs.active import ActiveRun, now
from server.services.runs.idle import IdleEnd
from server.services.runs.persistence import lower_priority
from server.services.runs.rig import RigBook, check_rig, rig_lane
from server.services.runs.share import check_lane_samples, check_live_count, check_wall
from server.services.signal_buffer import SignalBuffer
from server.store import RunRow, RunStore
from server.workers.pool import BatchPool, WorkerHandle


class RunManager(IdleEnd):
    """Every run of this server: the active ones in memory, all of them in the store."""

    def __init__(self, settings: Settings, store: RunStore) -> None:
        self.settings = settings
        self.store = store
        self.active: dict[str, ActiveRun] = {}
        self.live_workers: list[WorkerHandle] = []  # in the order they were started
        self.rig_workers: list[WorkerHandle] = []  # one per run against a rig
        self.rigs = RigBook()
        self._req = itertools.count(1)
        self._saving: set[asyncio.Task[None]] = set()
        self.closing = False
        self.started_at = time.monotonic()
        self.owner_name: Callable[[str | None], str | None] = lambda owner: owner  # (the roster's, in an app)
        # the live runs' checkpoint parts and the finished runs' files, one after another in one thread of a
        # lower priority: not several Parquet encodings at once contending with the event loop, nor with the
        # live workers (32 runs stopped at once are seconds of Parquet encoding, during which the others fell
        # behind their pace)
        self._background = ThreadPoolExecutor(1, thread_name_prefix="pm1r-save", initializer=lower_priority)
        # the checkpoint parts in a thread of their own at the normal priority: a running run's samples leave
        # memory once they are in a part, so a part writer starved by busy workers was memory growing
        self._parts = ThreadPoolExecutor(1, thread_name_prefix="pm1r-parts")
        self._idle_init()

    async def start(self) -> None:
        self.loop = asyncio.get_running_loop()
        self.pool = BatchPool(self.settings.workers, self.loop, self._on_message, self._on_exit)
        if self.settings.warm_workers:  # else they start with the first run of their kind
            self.pool.ensure_started()
            self._balance_live()
        self._idle_start()

    async def create(self, req: RunCreate, caller: Caller = SOLO) -> RunOut:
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
        rig = None if req.rig is None else check_rig(req.rig, req.mode, req.realtime_factor, scenario, s)
        if caller.limited:  # a student's share: the bounds first (never accepted), then what is in use now
            if req.mode == "live":
                check_wall(scenario.duration, 0.0, req.realtime_factor, s)
            check_lane_samples(scenario, s, live=req.mode == "live")
            if req.mode == "live":
                assert caller.owner is not None
                check_live_count(self.active.values(), caller.owner, s)
        if req.mode == "live":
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
        lanes = list(scenario.lanes)
        if rig is not None:  # (last of the checks: 409 while another run holds it)
            self.rigs.take(rig, run_id, scenario.n_samples)
            lanes.append(rig_lane(rig.lane))
        run = ActiveRun(
            id=run_id, mode=req.mode, preset=None if req.scenario is not None else (req.preset or
                                                                                     sim_core.DEFAULT_PRESET),
            realtime_factor=req.realtime_factor if req.mode == "live" else None, scenario=scenario,
            created=now(),
            buffer=SignalBuffer(lanes, int(s.live_window_mb * 1e6), self.store.part_block),
            publisher=Publisher(s.frame_rate, s.client_queue), first=scenario, owner=caller.owner, rig=rig,
        )
        try:
            self.store.insert(RunRow(**run.record(), scenario=scenario.to_data()))
        except BaseException:
            self.rigs.forget(run_id)  # (no run: the rig it took is free again)
            raise
        self.active[run_id] = run
        self._track_idle(run)
        if rig is not None:
            self._start_rig(run)
        elif req.mode == "live":
            self._start_live(run)
        else:
            self.pool.queue.append(run_id)
            self.pool.ensure_started()
            self._dispatch()
        return self.view(run)

    def _finish(self, run: ActiveRun, status: str, message: str, wall: float | None = None) -> None:
        super()._finish(run, status, message, wall)
        extras = self.rigs.extras.get(run.id)
        self.rigs.release(run.id)  # (however it ended: its rig is free for the next run)
        if extras is not None:  # kept with the run's files, in the background (GET /api/runs/{id}/rig reads it)
            path = self.store.rig_path(run.id)

            def save() -> None:
                with contextlib.suppress(OSError):  # (a data directory that cannot be written: memory only)
                    extras.save(path)

            self._background.submit(save)
        if run.rig is not None and run.job_sent is None:
            self._trim_rig_workers()  # (its worker, still starting, may be one too many now)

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
        self._idle_stop()
        for run in list(self.active.values()):
            if not run.finished_state:
                self._finish(run, "interrupted", f"the server stopped while the run was {run.status}")
        for run in list(self.active.values()):  # ended before, not saved yet: one last try
            if run.save_error is not None and run.saved.is_set():
                self._saving.add(self.loop.create_task(self._save(run)))
        workers = [*self.pool.workers, *self.live_workers, *self.rig_workers]
        for worker in workers:
            worker.close()
        # (a live worker completes the recording of every run it hosts before it exits: longer for more runs)
        await asyncio.gather(*(asyncio.to_thread(w.join, 5.0 + 0.5 * len(w.runs)) for w in workers))
        for worker in workers:  # (their last reports, read on the loop)
            worker.drain()
        if self._saving:
            await asyncio.gather(*list(self._saving))
        self._background.shutdown(wait=False)
        self._parts.shutdown(wait=False)


__all__ = ["RunManager"]
