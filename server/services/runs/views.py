"""The run manager's answers: a run as ``RunOut``, why a queued run waits, a run's signals and recording."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import time
from collections.abc import AsyncGenerator, Callable, MutableSequence, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

import sim_core
from server.errors import LimitReached, NotFound
from server.models import RunOut, WaitingOut
from server.services.bulk import BulkPacer
from server.services.runs.active import ActiveRun, check_id, links, now
from server.services.runs.reports import Reports
from server.services.runs.rig import RigExtras
from server.services.signal_export import (
    BufferSource,
    Export,
    ExportSlots,
    FileSource,
    MemorySource,
    Source,
    between,
    stream,
)
from server.store import FINISHED, LaneSignals, RunRow
from server.workers.protocol import Event

TAIL_POLL_S = 0.25  # how often a followed recording is looked at for more
TAIL_READ = 1 << 18


class Views(Reports):
    """Reads: every answer about runs, from the active runs in memory and the store."""

    owner_name: Callable[[str | None], str | None]  # an owner's name as runs show it (set by ``RunManager``)
    tails: int = 0  # running runs' recordings being followed (``recording_or_tail``)

    def waiting(self, run: ActiveRun) -> WaitingOut | None:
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
        return WaitingOut(reason=reason, since=now(since), seconds=round(max(0.0, time.time() - since), 3))

    def view(self, run: ActiveRun | RunRow, detail: bool = True, event: Event | None = None) -> RunOut:
        """The run as the API answers it (a PATCH's with the ``event`` it made)."""
        return RunOut.model_validate(self._data(run, detail, event))

    def _data(self, run: ActiveRun | RunRow, detail: bool = True, event: Event | None = None) -> dict[str, Any]:
        """The fields of the run's ``RunOut``: a list's without the scenario and the events."""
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
        data["owner_name"] = self.owner_name(run.owner)
        data["links"] = links(run.id)
        rig = self.rig_summary(run)
        if rig is not None:
            data["rig"] = rig
            data["links"]["rig"] = f"/api/runs/{run.id}/rig"
        if data["status"] in FINISHED and self.store.recording_path(run.id).exists():
            data["links"]["recording"] = f"/api/runs/{run.id}/recording.rrd"
        elif data["mode"] == "live" and self.settings.rerun_url and data["status"] not in FINISHED:
            data["links"]["viewer"] = self.settings.rerun_viewer_url or self.settings.rerun_url
        if detail:
            data["scenario"] = scenario
        else:
            data["events"] = []
        if event is not None:
            data["event"] = event
        return data

    def rig_summary(self, run: ActiveRun | RunRow) -> dict[str, Any] | None:
        """A rig run's summary: as its worker last sent it, else as its end's event says (a saved run's)."""
        extras = self.rigs.extras.get(run.id)
        if extras is not None:
            return extras.summary_data()
        ends = [e["rig"] for e in run.events if isinstance(e.get("rig"), dict)]
        return dict(ends[-1]) if ends else None

    async def rig_rows(self, run_id: str, since: int) -> dict[str, Any]:
        """A page of a rig run's extras from sample ``since`` (``RigExtras.page``): those of a run the server
        follows or has just followed, else the file its end left; NotFound for a run without."""
        run = self._lookup(run_id)
        if run.id in self.rigs.extras:
            return self.rigs.of(run_id).page(since)
        ends = [e["rig"] for e in run.events if isinstance(e.get("rig"), dict)]
        path = self.store.rig_path(run_id)
        if not ends or not path.exists():
            return self.rigs.of(run_id).page(since)  # (NotFound, saying why)
        summary = ends[-1]

        def read() -> dict[str, Any]:
            return RigExtras.load(path, summary).page(since)

        return await asyncio.to_thread(read)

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

    @functools.cached_property
    def bulk(self) -> BulkPacer:
        """The pace every bulk send of this server shares (``bulk_mb_per_s``): recordings, the viewer's files."""
        return BulkPacer(self.settings.bulk_mb_per_s * 1e6)

    def has_recording(self, run_id: str) -> None:
        """Nothing if the run has a recording, finished or being written (a running run's); else NotFound saying
        why not."""
        run = self._lookup(run_id)
        if not isinstance(run, ActiveRun) or (run.finished_state and run.worker_done):
            self.recording(run_id)
        elif not self.settings.record:
            raise NotFound(f"run {run_id}: no recording (recordings are off: PM1R_RECORD=false)")

    def recording_or_tail(self, run_id: str) -> Path | AsyncGenerator[bytes, None]:
        """A finished run's recording (its path), or a running one's as it is being written: the bytes so far and
        then the rest as they come, ending when its worker has closed it (``tail``), at the bulk pace."""
        run = self._lookup(run_id)
        self.has_recording(run_id)
        if not isinstance(run, ActiveRun) or (run.finished_state and run.worker_done):
            return self.recording(run_id)
        most = self.settings.max_followed_recordings
        if self.tails >= most:
            raise LimitReached(f"{most} recordings of running runs are being followed at once: the most this "
                               "server follows; try again when one has ended")
        return self.bulk.paced(self._tail(run, self.store.recording_path(run_id)))

    async def _tail(self, run: ActiveRun, path: Path) -> AsyncGenerator[bytes, None]:
        self.tails += 1
        f = None
        try:
            while f is None:  # the worker makes <id>.rrd.tmp when it starts the run, and renames it when done
                for candidate in (path.with_suffix(".rrd.tmp"), path):
                    with contextlib.suppress(FileNotFoundError):
                        f = candidate.open("rb")
                        break
                if f is None:
                    if run.worker_done:
                        return  # it ended without a recording (a failed run's is removed)
                    await asyncio.sleep(TAIL_POLL_S)
            while True:  # (the open file follows the renamed one: the same file, complete at the end)
                data = await asyncio.to_thread(f.read, TAIL_READ)
                if data:
                    yield data
                elif run.worker_done:
                    rest = await asyncio.to_thread(f.read)
                    if rest:
                        yield rest
                    return
                else:
                    await asyncio.sleep(TAIL_POLL_S)
        finally:
            self.tails -= 1
            if f is not None:
                f.close()

    def lanes_of(self, run_id: str) -> list[str]:
        run = self._lookup(run_id)
        return list(run.buffer.lanes) if isinstance(run, ActiveRun) else run.lane_names

    def get(self, run_id: str) -> RunOut:
        return self.view(self._lookup(run_id))

    def owner_of(self, run_id: str) -> str | None:
        """Who made the run (NotFound if there is no such run)."""
        return self._lookup(run_id).owner

    async def list(self, status: str | None, limit: int, offset: int, owners: tuple[str, ...] | None = None
                   ) -> tuple[list[RunOut], int]:
        """A page of the runs, newest first; ``owners``: only theirs (a student's list: their own and the
        teacher's)."""
        # (the rows' JSON is parsed in a thread; not that of the runs here, whose state is this process's own)
        rows, total = await asyncio.to_thread(self.store.list, status, limit, offset, False, frozenset(self.active),
                                              owners)
        items = []
        for row in rows:
            found: ActiveRun | RunRow | None
            if isinstance(row, str):  # saved meanwhile: its row as it is now (deleted meanwhile: none)
                found = self.active.get(row) or self.store.get(row)
            else:
                found = self.active.get(row.id) or row
            if found is not None:
                items.append(self._data(found, detail=False))
        # (the answers of a page of runs are validated in a thread, as their encoding is, not on the loop)
        return await asyncio.to_thread(lambda: [RunOut.model_validate(item) for item in items]), total

    @functools.cached_property
    def exports(self) -> ExportSlots:
        return ExportSlots(self.settings.max_concurrent_exports)

    async def export(self, run_id: str, fmt: str, lanes: Sequence[str] | None, every: int, t0: float | None,
                     t1: float | None) -> Export:
        """A run's chosen signals encoded as ``fmt`` as they are sent (``signal_export.stream``): a running run's
        from its buffer as it is now (its parts stay until the export ends), a finished one's from its file;
        LimitReached beyond ``max_concurrent_exports`` at once."""
        releases = [self.exports.take()]
        try:
            source, ts = await self._source(self._lookup(run_id), releases)
        except BaseException:
            for release in releases:
                release()
            raise
        return Export(stream(run_id, source, fmt, lanes, every, t0, t1, ts), releases)

    async def signals_between(self, run_id: str, names: Sequence[str], t0: float | None, t1: float | None,
                              busy: str = "exports are reading runs") -> tuple[LaneSignals, float]:
        """A run's signals ``names`` (``t`` first) at t0 <= t <= t1 (finished or running), and its sampling time:
        read from the pieces that hold that span alone, so the cost is the span's, whatever the run's length.
        It takes one of the exports' slots while it reads (LimitReached, saying ``busy``, when none is free)."""
        releases = [self.exports.take(busy)]
        try:
            source, ts = await self._source(self._lookup(run_id), releases)
            return await asyncio.to_thread(between, source, names, t0, t1), ts
        finally:
            for release in releases:
                release()

    async def _source(self, run: ActiveRun | RunRow, releases: MutableSequence[Callable[[], None]]
                      ) -> tuple[Source, float]:
        """Where a run's samples are read from, and its sampling time; what ends the reading goes to
        ``releases`` (a running run's parts stay on disk until then)."""
        if isinstance(run, ActiveRun):
            releases.append(run.buffer.reader())
            return BufferSource(run.buffer, dict(run.lanes), run.scenario.ts), run.scenario.ts
        ts = float(run.scenario["ts"])
        if not run.signals:  # it ended before its first sample: every signal of every lane, empty
            return MemorySource({name: {key: np.zeros(0) for key in sim_core.SIGNALS}
                                 for name in run.lane_names}), ts
        # (its metadata read in a thread: what cannot be read fails before an answer starts)
        return await asyncio.to_thread(FileSource, self.store.signal_path(run.signals)), ts


__all__ = ["Views"]
