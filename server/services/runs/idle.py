"""The idle rule of class mode: a student's live run paused by them, or with no stream watching it, for
``idle_end_s`` is ended (``stopped``, its message saying why), so that a run left behind does not hold one of
the class's live slots. A pause by the teacher is not idleness: such a run waits for them.

One task on the event loop looks at every live run each ``idle_check_s`` (a pass over 256 runs is a few
hundred microseconds); a run is ended at most ``idle_check_s`` after its bound.
"""

from __future__ import annotations

import asyncio
import logging

from server.access import TEACHER_OWNER, Caller
from server.errors import Conflict
from server.services.runs.active import ActiveRun
from server.services.runs.commands import Commands
from server.services.runs.share import is_student, span

log = logging.getLogger(__name__)


class IdleEnd(Commands):
    """Follows when each student's live run became idle (paused by them, or unwatched) and ends it after
    ``idle_end_s``."""

    def _idle_init(self) -> None:
        self.idle_since: dict[str, float] = {}  # run id -> loop time it became idle
        self.paused_by: dict[str, str | None] = {}  # run id -> the owner of the caller who paused it
        self._idle_ending: dict[str, str] = {}  # run id -> why it is being ended
        self._idle_task: asyncio.Task[None] | None = None
        self._idle_tasks: set[asyncio.Task[None]] = set()

    def _idle_start(self) -> None:
        """In class mode only: solo mode has no idle bound."""
        if self.settings.class_mode:
            self._idle_task = self.loop.create_task(self._watch_idle())

    def _idle_stop(self) -> None:
        if self._idle_task is not None:
            self._idle_task.cancel()
            self._idle_task = None

    def _track_idle(self, run: ActiveRun) -> None:
        """A new run: a student's live run is unwatched until a stream opens."""
        if run.mode == "live" and is_student(run.owner):
            self.idle_since[run.id] = self.loop.time()

    def _on_pause(self, run: ActiveRun, caller: Caller, paused: bool) -> None:
        if paused:
            self.paused_by[run.id] = caller.owner
            if caller.owner == TEACHER_OWNER:
                self.idle_since.pop(run.id, None)
            else:  # from the pause, even if a stream watches it (or from earlier, if no stream did)
                self.idle_since.setdefault(run.id, self.loop.time())
        else:
            self.paused_by.pop(run.id, None)
            self.idle_since.pop(run.id, None)  # (unwatched: the next pass starts its clock)

    def _idle_why(self, run: ActiveRun) -> str | None:
        """Why the run is idle now (``paused``, ``unwatched``), or None: watched and not paused, paused by the
        teacher, or not a student's live run."""
        if run.mode != "live" or run.finished_state or not is_student(run.owner):
            return None
        if run.status == "paused":
            return None if self.paused_by.get(run.id) == TEACHER_OWNER else "paused"
        return None if run.publisher.subscribers else "unwatched"

    def check_idle(self) -> list[str]:
        """One pass: the idle clocks brought up to date, and the runs idle for ``idle_end_s`` ended (their ids)."""
        now = self.loop.time()
        bound = self.settings.idle_end_s
        for run_id in [r for r in self.idle_since if r not in self.active]:
            self.idle_since.pop(run_id, None)
        for run_id in [r for r in self.paused_by if r not in self.active]:
            self.paused_by.pop(run_id, None)
        ended = []
        for run in list(self.active.values()):
            why = self._idle_why(run)
            if why is None:
                self.idle_since.pop(run.id, None)
                continue
            since = self.idle_since.setdefault(run.id, now)
            if now - since >= bound and run.id not in self._idle_ending:
                self._idle_ending[run.id] = (f"ended after {span(bound)} {why} (idle_end_s = {bound:g} s, "
                                             "PM1R_IDLE_END_S)")
                task = self.loop.create_task(self._end_idle(run))
                self._idle_tasks.add(task)  # (held until done)
                task.add_done_callback(self._idle_tasks.discard)
                ended.append(run.id)
        return ended

    async def _end_idle(self, run: ActiveRun) -> None:
        try:
            await self.stop(run.id)
        except Conflict:  # it ended meanwhile
            pass
        except Exception:  # the watcher goes on for the other runs
            log.exception("could not end the idle run %s", run.id)
        if run.finished_state:
            self._idle_ending.pop(run.id, None)

    async def _watch_idle(self) -> None:
        while True:
            await asyncio.sleep(self.settings.idle_check_s)
            try:
                self.check_idle()
            except Exception:  # a bug here must not end the watch of every other run
                log.exception("the idle pass failed")

    def _finish(self, run: ActiveRun, status: str, message: str, wall: float | None = None) -> None:
        why = self._idle_ending.pop(run.id, None)
        if why is not None and status == "stopped":
            message = f"{message}: {why}" if message else why
        self.idle_since.pop(run.id, None)
        self.paused_by.pop(run.id, None)
        super()._finish(run, status, message, wall)


__all__ = ["IdleEnd"]
