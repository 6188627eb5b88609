"""A run the server follows (``ActiveRun``), and what every part of the run manager says of runs: ids, times, links."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from datetime import UTC, datetime

import sim_core
from server.errors import NotFound
from server.services.frame_publisher import Publisher
from server.services.signal_buffer import SignalBuffer
from server.store import FINISHED, RUN_ID, RunRecord
from server.workers.pool import WorkerHandle
from server.workers.protocol import Change, Reply, RigSpec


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
    changes: list[Change] = field(default_factory=list)  # changes accepted before its job was sent
    job_sent: float | None = None  # when its worker got its job (wall clock): changes go to the worker from then
    persist_pending: bool = False  # its changes are to be written to the index shortly (_persist_soon)
    changing: int = 0  # PATCHes with overrides on their way to the worker
    patching: asyncio.Lock = field(default_factory=asyncio.Lock)  # one change at a time checked and sent
    rig: RigSpec | None = None  # a lane of it against a rig, in a worker of its own (``server.workers.rig_job``)

    @property
    def finished_state(self) -> bool:
        return self.status in FINISHED


def links(run_id: str) -> dict[str, str]:
    base = f"/api/runs/{run_id}"
    return {"self": base, "signals": f"{base}/signals", "stream": f"{base}/stream"}


def check_id(run_id: str) -> str:
    if not RUN_ID.match(run_id):
        raise NotFound(f"run {run_id!r}: not a run id (16 hex digits)")
    return run_id


__all__ = ["ActiveRun", "check_id", "links", "now"]
