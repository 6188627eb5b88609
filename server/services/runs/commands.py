"""The commands to live runs: change (PATCH), pause, resume, stop; and delete a finished run.

A change is checked once, by ``sim_core.run.retuned`` (a pure function of the run's scenario and the change),
whether the run is queued or running: a queued run keeps it with its job, a running run's worker is sent it and
applies it as it is (``Run.apply``), and its reply says only when it took effect.
"""

from __future__ import annotations

import asyncio
import dataclasses
import itertools
from collections.abc import Callable

import sim_core
from server.access import SOLO, Caller
from server.errors import Conflict
from server.models import RunOut, RunPatch
from server.rig.drive import check_lane
from server.services.runs.active import ActiveRun
from server.services.runs.share import check_lane_samples, check_wall, is_student
from server.services.runs.timing import timed
from server.services.runs.views import Views
from server.workers.protocol import Change, Event, JobCommand, Patch, Pause, Rate, Reply, Resume, Stop
from sim_core.run import retuned

REPLY_TIMEOUT_S = 10.0


class Commands(Views):
    """Commands sent to the runs' workers, each answered once the worker has applied it."""

    _req: itertools.count[int]

    def _check_rate(self, realtime_factor: float) -> None:
        limit = self.settings.max_realtime_factor
        if realtime_factor > limit:
            raise sim_core.ScenarioError(f"realtime_factor = {realtime_factor}: allowed 0 < realtime_factor <= "
                                         f"{limit} (server limit max_realtime_factor)")

    def _not_rig(self, run: ActiveRun, what: str) -> None:
        if run.rig is not None:
            raise Conflict(f"run {run.id} runs lane {run.rig.lane} against the rig at {run.rig.address}: it cannot "
                           f"{what}; the rig's clock paces it at real time (stop it instead)")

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
            with timed("worker"):
                return await asyncio.wait_for(fut, REPLY_TIMEOUT_S)
        except TimeoutError:
            run.pending.pop(req, None)
            raise Conflict(f"run {run.id}: the worker did not answer within {REPLY_TIMEOUT_S:g} s") from None

    def _patch_queued(self, run: ActiveRun, patch: RunPatch) -> Event | None:
        """A change to a live run whose worker does not have its job yet: checked (``retuned``), kept with the
        job, applied by the worker before the first sample."""
        event: Event | None = None
        change = None
        if patch.overrides:
            change = Change(dict(patch.overrides), retuned(run.scenario, patch.overrides, self.settings.limits))
            self._check_rig_lane(run, change)
        self._check_share(run, change, patch.realtime_factor)
        if change is not None:
            run.scenario = change.scenario
            event = {"t": 0.0, "sample": 0, "overrides": dict(change.overrides)}
            run.changes.append(change)
        if patch.realtime_factor is not None:
            run.realtime_factor = patch.realtime_factor  # the job carries it
        return event

    async def patch(self, run_id: str, patch: RunPatch) -> RunOut:
        """Apply a change from the run's next sample; one made while the run is queued from its first sample,
        recorded as an event at t = 0."""
        run = self._live(run_id, "changes", queued=True)
        if patch.realtime_factor is not None:
            self._not_rig(run, "change its pace")
            self._check_rate(patch.realtime_factor)
        if patch.overrides and len(run.events) + run.changing >= self.settings.max_events:
            raise Conflict(f"run {run_id} has had {self.settings.max_events} changes: allowed <= "
                           f"{self.settings.max_events} per run (server limit max_events, PM1R_MAX_EVENTS); start a "
                           "new run to change it further")
        if run.status == "queued" and run.job_sent is None:
            event = self._patch_queued(run, patch)
            if event is not None:
                self._record_event(run, event)
            return self.view(run, event=event)
        run.changing += bool(patch.overrides)  # (changes on their way to the worker count against the limit)
        try:
            async with run.patching:  # each change checked against the scenario of the one before it
                return await self._patch(run, patch)
        finally:
            run.changing -= bool(patch.overrides)

    async def _patch(self, run: ActiveRun, patch: RunPatch) -> RunOut:
        change = None
        if patch.overrides:  # checked before anything is sent: a refused change leaves the pace as it was too
            change = Change(dict(patch.overrides), retuned(run.scenario, patch.overrides, self.settings.limits))
            self._check_rig_lane(run, change)
        self._check_share(run, change, patch.realtime_factor)
        if patch.realtime_factor is not None:
            rate = patch.realtime_factor
            await self._command(run, lambda req: Rate(req, rate))
            run.realtime_factor = rate
        event: Event | None = None
        if change is not None:
            checked = change
            reply = await self._command(run, lambda req: Patch(req, checked))
            if not reply.ok or reply.t is None or reply.sample is None:
                raise sim_core.ScenarioError(reply.error)
            event = {"t": reply.t, "sample": reply.sample, "overrides": dict(change.overrides)}
            run.scenario = change.scenario
            self._record_event(run, event)
        return self.view(run, event=event)

    def _check_rig_lane(self, run: ActiveRun, change: Change) -> None:
        """The rig's lane stays one a rig can run (no ``exact`` derivative: a rig does not send it)."""
        if run.rig is not None:
            check_lane(change.scenario, run.rig.lane, "rig.lane =")

    def _check_share(self, run: ActiveRun, change: Change | None, realtime_factor: float | None) -> None:
        """A change to a student's run is held to the bounds of a new one: its lanes x samples (a longer
        duration), and the wall-clock life it has left at its pace (a longer duration or a slower pace)."""
        if not is_student(run.owner) or (change is None and realtime_factor is None):
            return
        scenario = run.scenario if change is None else change.scenario
        if change is not None:
            check_lane_samples(scenario, self.settings, change=True, live=run.mode == "live")
        rate = realtime_factor if realtime_factor is not None else run.realtime_factor
        if rate is not None:
            check_wall(scenario.duration, run.t, rate, self.settings, change=True)

    def _on_pause(self, run: ActiveRun, caller: Caller, paused: bool) -> None:
        """(Who paused a run, for the idle rule: ``IdleEnd``.)"""

    def _record_event(self, run: ActiveRun, event: Event) -> None:
        run.events.append(dict(event))
        run.publisher.event(dict(event))
        run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
        self._persist_soon(run)

    async def set_paused(self, run_id: str, paused: bool, caller: Caller = SOLO) -> RunOut:
        """Pause a live run where it is, or resume a paused one from there (``caller``: who did, for the idle
        rule of a student's run)."""
        run = self._live(run_id, "pause" if paused else "resume")
        self._not_rig(run, "pause" if paused else "resume")
        await self._command(run, Pause if paused else Resume)
        if not run.finished_state:
            self._on_pause(run, caller, paused)
            run.status = "paused" if paused else "running"
            self._persist(run, status=run.status)
            run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
        return self.view(run)

    async def stop(self, run_id: str) -> RunOut:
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
        self.active.pop(run_id, None)
        self.rigs.forget(run_id)  # one that could not be saved is kept here until then


__all__ = ["REPLY_TIMEOUT_S", "Commands"]
