"""The sweep manager: checks a sweep up front, queues it, runs it on a backend (local worker processes or Dask)
from a thread so the event loop never waits, follows its progress, and keeps every sweep in the store (the
index row and, once completed, its table as Parquet).

Sweeps run one at a time, each on all the backend's workers, served fairly across owners (``turns``): a sweep
gives the turn up between two chunks to another owner's who has used less, so that a small sweep is not stuck
behind a classmate's large one. The local processes run at a lower priority (``sweep_nice``) than the live runs,
which must keep their pace. A student (class mode) has a share: ``max_sweeps_per_student`` queued or running
(429 beyond) of at most ``max_student_sweep_runs`` runs each (422 beyond).
"""

from __future__ import annotations

import asyncio
import secrets
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import sim_core
from server.access import SOLO, Caller
from server.config import Settings
from server.errors import Conflict, LimitReached, NotFound, OutOfBounds
from server.models import SweepCreate
from server.services.runs import now
from server.services.sweeps.specs import build, check_id, check_size, spec_data
from server.services.sweeps.tables import encoded, result_of, sent_pieces
from server.services.sweeps.turns import Turns
from server.services.sweeps.views import grid_view, sweep_view
from server.store import SWEEP_ACTIVE, SWEEP_FINISHED, SweepRow, SweepStore
from server.workers.sweep_backends import (
    Backend,
    Control,
    InProcess,
    SweepCancelled,
    SweepFailed,
    auto_chunk,
    backend_for,
    runs_inline,
)
from sim_core.metrics import METRIC_NAMES
from sim_core.sweep import Sweep, SweepResult

PROGRESS_WRITE_S = 2.0  # how often a running sweep's progress is written to the index
CANCEL_WAIT_S = 10.0
# class mode: at most this many lane-samples in one chunk (about 100 runs of the demo, well under a second of one
# core), so that another owner's sweep waits for its turn no longer than that
CLASS_CHUNK_LANE_SAMPLES = 5_000_000


@dataclass
class ActiveSweep:
    id: str
    row: SweepRow
    sweep: Sweep
    control: Control = field(default_factory=Control)
    t0: float | None = None  # monotonic start of the simulation
    last_write: float = 0.0
    ended: asyncio.Event = field(default_factory=asyncio.Event)

    @property
    def owner_key(self) -> str:
        return self.row.owner or "solo"


class SweepManager:
    """Every sweep of this server: those queued or running in memory, all of them in the store."""

    def __init__(self, settings: Settings, store: SweepStore) -> None:
        self.settings = settings
        self.store = store
        self.backend: Backend = backend_for(settings.dask_address, settings.sweep_workers, settings.sweep_nice,
                                            settings.dask_retries)
        self.inline = InProcess()  # small sweeps: no pool to start for them
        self.active: dict[str, ActiveSweep] = {}
        self._tasks: set[asyncio.Task[None]] = set()
        self.turns = Turns()  # one sweep at a time (each takes every worker), fairly across owners
        # a thread per sweep begun: one that gave its turn up waits in its thread, so these are not the loop's
        # few default threads (sweeps waiting there would starve every other to_thread, or each other)
        self._threads = ThreadPoolExecutor(settings.max_queued_sweeps, thread_name_prefix="pm1r-sweep")
        self._building = asyncio.Lock()
        self.closing = False
        self.owner_name: Callable[[str | None], str | None] = lambda owner: owner  # (the roster's, in an app)

    # ------------------------------------------------------------------------------------------ create

    def check_size(self, req: SweepCreate, caller: Caller = SOLO) -> None:
        """Refuse a sweep over the limits from its specification alone (``specs.check_size``), and a student's
        beyond ``max_student_sweep_runs``."""
        n_runs = check_size(req, self.settings)
        limit = self.settings.max_student_sweep_runs
        if caller.limited and n_runs > limit:
            raise OutOfBounds(f"runs = {n_runs}: allowed <= {limit} in a student's sweep (max_student_sweep_runs, "
                              "PM1R_MAX_STUDENT_SWEEP_RUNS): fewer axis values or Monte Carlo samples")

    def _build(self, req: SweepCreate) -> tuple[Sweep, str | None]:
        """(In a thread: every axis value is validated on its own, a quarter of a millisecond each.)"""
        return build(req, self.settings)

    def _insert(self, row: SweepRow, sweep: Sweep, preset: str | None, overrides: dict[str, Any]) -> None:
        row.spec = spec_data(sweep, preset, overrides)
        self.store.insert(row)

    def _check_room(self, caller: Caller) -> None:
        if self.closing:
            raise Conflict("the server is shutting down")
        s = self.settings
        if caller.limited:
            mine = sum(1 for job in self.active.values() if job.row.owner == caller.owner)
            if mine >= s.max_sweeps_per_student:
                raise LimitReached(f"sweeps per student: max_sweeps_per_student = {s.max_sweeps_per_student} "
                                   f"(PM1R_MAX_SWEEPS_PER_STUDENT); you have {mine} queued or running: wait for it "
                                   "to end, or cancel it (POST /api/sweeps/{id}/cancel)")
        waiting = len(self.active)
        if waiting >= s.max_queued_sweeps:
            raise LimitReached(f"limit max_queued_sweeps = {s.max_queued_sweeps}: {waiting} sweeps are "
                               "queued or running; cancel one, or raise PM1R_MAX_QUEUED_SWEEPS")

    async def create(self, req: SweepCreate, caller: Caller = SOLO) -> dict[str, Any]:
        self._check_room(caller)
        self.check_size(req, caller)
        async with self._building:  # one sweep is built and saved at a time, off the loop
            sweep, preset = await asyncio.to_thread(self._build, req)
            self._check_room(caller)  # (it may have changed while this one was built)
            row = SweepRow(id=secrets.token_hex(8), created=now(), status="queued", spec={}, total=sweep.n_runs,
                           backend=self._backend(sweep).describe(), owner=caller.owner)
            # its spec holds every axis value (up to max_axis_values) and the scenario: made and saved as JSON
            # in a thread, and held by this lock until the sweep is active, so that max_queued_sweeps holds
            await asyncio.to_thread(self._insert, row, sweep, preset, req.overrides)
            job = ActiveSweep(row.id, row, sweep)
            self.active[row.id] = job
        task = asyncio.get_running_loop().create_task(self._run(job))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return self.view(row)

    # --------------------------------------------------------------------------------------------- run

    def _progress(self, job: ActiveSweep, done: int, total: int) -> None:
        """Called by the backend (in its thread) after each chunk: the progress, and the turn given up if
        another owner's sweep is owed it (this thread then waits for it to come back)."""
        job.row.done = done
        t = time.monotonic()
        if t - job.last_write > PROGRESS_WRITE_S or done >= total:
            job.last_write = t
            self.store.update(job.id, done=done)
        if done < total:
            self.turns.between_chunks(job.id, lambda: job.control.cancelled)

    def _backend(self, sweep: Sweep) -> Backend:
        small = runs_inline(sweep, self.settings.sweep_inline_samples)
        return self.inline if small and not self.settings.dask_address else self.backend

    def _chunk(self, sweep: Sweep) -> int | None:
        if self.settings.dask_address:
            return None  # the backend sizes chunks by the cluster's threads
        # small chunks: progress moves often, and a cancel waits for about two chunks per process
        chunk = auto_chunk(sweep.n_runs, self.settings.sweep_workers, self.settings.sweep_chunk, per_worker=16)
        if self.settings.class_mode:  # a sweep gives its turn up between chunks: each a fraction of a second
            per_run = max(1, sweep.base.n_samples * len(sweep.base.lanes))
            chunk = max(1, min(chunk, CLASS_CHUNK_LANE_SAMPLES // per_run))
        return chunk

    async def _run(self, job: ActiveSweep) -> None:
        row = job.row
        try:
            if not await self.turns.acquire(job.id, job.owner_key):
                return  # cancelled while it waited
            try:
                if row.status != "queued":
                    return
                row.status, row.started = "running", now()
                self.store.update(job.id, status=row.status, started=row.started)
                job.t0 = time.monotonic()
                # a sweep that gives its turn up and waits for it wakes when it is cancelled
                job.control.on_cancel(lambda: self.turns.withdraw(job.id))
                try:
                    result = await asyncio.get_running_loop().run_in_executor(
                        self._threads, self._backend(job.sweep).run, job.sweep, self._chunk(job.sweep),
                        lambda done, total: self._progress(job, done, total), job.control)
                except SweepCancelled as cut:
                    await self._keep_partial(job, cut.partial)
                    return
                except SweepFailed as exc:
                    self._end(job, "failed", str(exc))
                    return
                row.elapsed = time.monotonic() - job.t0
                row.done = row.total
                try:
                    row.results = await asyncio.to_thread(self._write_table, job.id, result)
                except OSError as exc:
                    self._end(job, "failed", f"the table could not be saved: {exc}")
                    return
                row.lanes = dict(result.lanes)
                message = ""
                if result.invalid:
                    first, why = next(iter(result.invalid.items()))
                    message = (f"{len(result.invalid)} run(s) had an invalid scenario and were not simulated "
                               f"(status 'invalid'); first, run {first}: {why}")
                self._end(job, "completed", message)
            finally:
                self.turns.release(job.id)
        except Exception as exc:  # a bug must fail the sweep, never leave it running forever
            self._end(job, "failed", f"{type(exc).__name__}: {exc}")
        finally:
            self.active.pop(job.id, None)
            job.ended.set()

    def _write_table(self, sweep_id: str, result: SweepResult) -> str:
        """(In a thread: a table of a million rows takes a while to build.)"""
        return self.store.write_table(sweep_id, result.to_arrow())

    async def _keep_partial(self, job: ActiveSweep, partial: SweepResult) -> None:
        """A cancelled (or, at a server stop, interrupted) sweep keeps the table of the runs it finished."""
        row = job.row
        status = "interrupted" if self.closing else "cancelled"
        why = "the server stopped" if self.closing else "cancelled"
        row.done = partial.done
        message = f"{why} after {row.done} of {row.total} runs"
        if partial.done:
            try:
                row.results = await asyncio.to_thread(self._write_table, job.id, partial)
            except OSError as exc:
                message += f"; their table could not be saved: {exc}"
            else:
                row.lanes = dict(partial.lanes)
                message += "; the table has their results (the other runs' status is 'cancelled')"
        self._end(job, status, message)

    def _end(self, job: ActiveSweep, status: str, message: str) -> None:
        row = job.row
        row.status, row.message, row.finished = status, message, now()
        if job.t0 is not None and row.elapsed is None:
            row.elapsed = time.monotonic() - job.t0
        self.store.update(job.id, status=status, message=message, finished=row.finished, done=row.done,
                                elapsed=row.elapsed, lanes=row.lanes, results=row.results)

    # ------------------------------------------------------------------------------------------- reads

    def view(self, row: SweepRow) -> dict[str, Any]:
        job = self.active.get(row.id)
        return {**sweep_view(row, job.t0 if job is not None else None), "owner": row.owner,
                "owner_name": self.owner_name(row.owner)}

    def owner_of(self, sweep_id: str) -> str | None:
        """Who made the sweep (NotFound if there is no such sweep)."""
        return self._row(sweep_id).owner

    def _row(self, sweep_id: str) -> SweepRow:
        check_id(sweep_id)
        job = self.active.get(sweep_id)
        if job is not None:
            return job.row
        row = self.store.get(sweep_id)
        if row is None:
            raise NotFound(f"sweep {sweep_id}: no such sweep")
        return row

    async def _found(self, sweep_id: str) -> SweepRow:
        """``_row``, a finished sweep read from the index in a thread (its spec: JSON of up to max_axis_values
        values and the scenario)."""
        check_id(sweep_id)
        job = self.active.get(sweep_id)
        if job is not None:
            return job.row
        row = await asyncio.to_thread(self.store.get, sweep_id)
        if row is None:
            raise NotFound(f"sweep {sweep_id}: no such sweep")
        return row

    async def get(self, sweep_id: str) -> dict[str, Any]:
        return self.view(await self._found(sweep_id))

    async def list(self, status: str | None, limit: int, offset: int, owners: tuple[str, ...] | None = None
                   ) -> tuple[list[dict[str, Any]], int]:
        # in a thread: each row's spec is JSON of up to max_axis_values values (500 rows, a second of CPU)
        rows, total = await asyncio.to_thread(self.store.list, status, limit, offset, owners)
        items = []
        for row in rows:
            job = self.active.get(row.id)
            item = self.view(job.row if job is not None else row)
            item["scenario"] = None  # the list stays small; GET /api/sweeps/{id} has it
            items.append(item)
        return items, total

    async def _with_results(self, sweep_id: str) -> SweepRow:
        row = await self._found(sweep_id)
        if not row.results:
            why = "cancelled before any run was done" if row.status in ("cancelled", "interrupted") else row.status
            raise Conflict(f"sweep {sweep_id} is {why}: results exist once it has completed, or once it is "
                           "cancelled after some runs")
        return row

    async def results(self, sweep_id: str, fmt: str, limit: int | None = None, offset: int = 0
                      ) -> Iterator[bytes]:
        """The table as JSON (columns; a page of ``limit`` rows from ``offset`` if asked), CSV or Parquet, in
        pieces of about ``SENT`` bytes: each is encoded when it is to be sent (``StreamingResponse`` asks for it
        in a thread), so that the whole answer (hundreds of megabytes for a million rows) is never held or
        joined. The table is read here, so that what cannot be read fails before the answer starts."""
        await self._with_results(sweep_id)
        if fmt != "json" and (limit is not None or offset):
            raise sim_core.ScenarioError(f"limit, offset: pages are for format = json, not {fmt!r} (whole tables)")
        if fmt == "parquet":
            data = await asyncio.to_thread(self.store.path(sweep_id).read_bytes)
            return sent_pieces(data)
        table = await asyncio.to_thread(self.store.read_table, sweep_id)
        return encoded(sweep_id, table, fmt, limit, offset)

    async def grid(self, sweep_id: str, lane: str | None, metric: str) -> dict[str, Any]:
        row = await self._with_results(sweep_id)
        if metric not in METRIC_NAMES:
            raise sim_core.ScenarioError(f"metric = {metric!r}: unknown; metrics: {', '.join(METRIC_NAMES)}")
        if lane is not None and lane not in row.lanes:
            raise sim_core.ScenarioError(f"lane = {lane!r}: not a lane of this sweep; lanes: {', '.join(row.lanes)}")
        return await asyncio.to_thread(self._grid, row, [lane] if lane is not None else list(row.lanes), metric)

    def _grid(self, row: SweepRow, lanes: Iterable[str], metric: str) -> dict[str, Any]:
        """(In a thread: the table read back and the grids made as lists, a value at a time in Python.)"""
        return grid_view(row, self._result(row), lanes, metric)

    def _result(self, row: SweepRow) -> SweepResult:
        return result_of(row, self.store.read_table(row.id))

    # ---------------------------------------------------------------------------------------- commands

    async def cancel(self, sweep_id: str) -> dict[str, Any]:
        row = self._row(sweep_id)
        job = self.active.get(sweep_id)
        if job is None or row.status in SWEEP_FINISHED:
            raise Conflict(f"sweep {sweep_id} is {row.status}: it has already ended")
        if row.status == "queued":
            self._end(job, "cancelled", "cancelled before it started")
            self.turns.withdraw(sweep_id)
        else:
            await asyncio.to_thread(job.control.cancel)  # (a Dask backend's hook waits for its client)
            try:
                await asyncio.wait_for(job.ended.wait(), CANCEL_WAIT_S)
            except TimeoutError:
                pass
        return self.view(job.row)

    async def delete(self, sweep_id: str) -> None:
        row = await self._found(sweep_id)
        if row.status in SWEEP_ACTIVE:
            raise Conflict(f"sweep {sweep_id} is {row.status}: cancel it before deleting it")
        await asyncio.to_thread(self.store.delete, sweep_id)

    async def shutdown(self) -> None:
        """Cancel what is queued or running (``interrupted``), then stop the worker processes."""
        self.closing = True
        for job in list(self.active.values()):
            if job.row.status == "queued":
                self._end(job, "interrupted", "the server stopped before the sweep started")
                self.turns.withdraw(job.id)
            await asyncio.to_thread(job.control.cancel)
        if self._tasks:
            await asyncio.wait(list(self._tasks), timeout=30)
        await asyncio.to_thread(self.backend.close)
        self._threads.shutdown(wait=False)


__all__ = ["SweepManager"]
