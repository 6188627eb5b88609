"""A live worker's jobs, paced by one scheduler (``LiveHost``).

The first live ``Start`` makes a worker a live host for good: it hosts many live jobs at once. One scheduler
advances whichever job's next chunk is due (about one frame of wall time each, paced to its ``realtime_factor``),
sends the chunks of one tick together as one ``Frames``, and between ticks sleeps on the command pipe until the
next chunk is due or a command comes: ``Start`` (another job), and ``Patch``, ``Pause``, ``Resume``, ``Rate`` and
``Stop``, each for the job its ``run`` names. A job that raises is that run's failure (an ``Ended`` saying
``failed``): the other jobs of its worker go on.

The recordings' file calls (``Job.work``, a millisecond each) are made in the spare time before a tick, a
command that comes meanwhile first; only a backlog of more than ``QUEUED_MAX`` of them (a worker with no spare
time) is made at the end of a tick.
"""

from __future__ import annotations

import time
from multiprocessing.connection import Connection

import sim_core
from server.workers.job import MAX_WAIT_S, Job, failure
from server.workers.protocol import Command, Ended, Exit, Frames, Reply, Report, Samples, Start

COALESCE_S = 0.005  # a live host advances, in the same tick, every job whose next chunk is due this soon
QUEUED_MAX = 1000  # recording calls a live host may keep queued for its spare time (about 25 MB and 1 s of CPU)


class LiveHost:
    """Every live job of one worker process, paced by one scheduler: each tick advances the jobs whose next
    chunk is due and sends their chunks as one ``Frames``; between ticks it sleeps on the command pipe."""

    def __init__(self, cmd: Connection, out: Connection, frame_rate: float) -> None:
        self.cmd, self.out = cmd, out
        self.jobs: dict[str, Job] = {}
        self.leaving = False
        self.grid = (time.monotonic(), 1.0 / frame_rate)

    def _send(self, report: Report) -> None:
        if self.leaving:
            return
        try:
            self.out.send(report)
        except OSError:  # the server is gone: stop every job here, complete the recordings
            self.leaving = True

    def add(self, start: Start) -> None:
        try:
            job = Job(start, self.cmd, self.out)
            job.grid = self.grid
            job.begin()
        except Exception as exc:  # its own failure, not its worker's
            self._send(Ended(start.run, "failed", failure(exc)))
            return
        self.leaving = self.leaving or job.leaving
        self.jobs[start.run] = job

    def crash(self, job: Job, exc: BaseException) -> None:
        self.jobs.pop(job.run_id, None)
        job.abandon()
        self._send(Ended(job.run_id, "failed", failure(exc)))

    def command(self, command: Command) -> None:
        match command:
            case Exit():
                self.leaving = True
            case Start(mode="live"):
                self.add(command)
            case Start():
                self._send(Ended(command.run, "failed", "a live worker was sent a batch job"))
            case _:
                job = self.jobs.get(command.run)
                if job is None:
                    self._send(Reply(command.req, ok=False, error=f"run {command.run} is not running in this "
                                     "worker", run=command.run))
                    return
                try:
                    job.handle(command)
                except Exception as exc:
                    self.crash(job, exc)
                self.leaving = self.leaving or job.leaving

    def _until_due(self) -> float | None:
        """Seconds until the next tick is due (0: now); None when no job advances (all paused)."""
        dues = [j.due_at() for j in self.jobs.values() if not (j.paused or j.stopped or j.run.done)]
        if any(j.stopped or j.run.done for j in self.jobs.values()):
            return 0.0
        return None if not dues else max(0.0, min(dues) - time.monotonic())

    def _spare(self) -> bool:
        """Make one of the recordings' queued file calls; False when none is queued."""
        job = next((j for j in self.jobs.values() if j.queued), None)
        if job is None:
            return False
        try:
            job.work()
        except Exception as exc:
            self.crash(job, exc)
        return True

    def _wait(self) -> None:
        """Handle every waiting command; until the next chunk is due, make the recordings' queued calls (a
        command that comes meanwhile first); then sleep until a command comes or the next chunk is due."""
        while not self.leaving and self._until_due() != 0.0:
            self._take_commands()
            if not self._spare():
                break
        wait = self._until_due()
        timeout = None if wait is None else min(wait, MAX_WAIT_S)
        try:
            ready = self.cmd.poll(timeout)
            while ready and not self.leaving:
                self.command(self.cmd.recv())
                ready = self.cmd.poll(0)
        except (EOFError, OSError):  # the server is gone
            self.leaving = True

    def tick(self) -> None:
        soon = time.monotonic() + COALESCE_S
        due = [j for j in self.jobs.values() if not (j.paused or j.stopped or j.run.done) and j.due_at() <= soon]
        sent: list[tuple[Job, Samples, sim_core.Chunk]] = []
        for job in due:
            try:
                samples, chunk = job.step()
            except Exception as exc:
                self.crash(job, exc)
                continue
            sent.append((job, samples, chunk))
        if sent:
            self._send(Frames(tuple(samples for _, samples, _ in sent)))
        # after the server has the chunks: the recordings never delay the streams. Every chunk is kept first, so
        # that a change handled between two jobs' batches comes after the samples before it
        for job, _, chunk in sent:
            job.keep(chunk)
        for job, _, _ in sent:
            try:
                logged = job._record()
            except Exception as exc:
                self.crash(job, exc)
                continue
            if logged:  # a batch takes milliseconds: the commands that came meanwhile do not wait for the next
                self._take_commands()
        while not self.leaving and sum(j.queued for j in self.jobs.values()) > QUEUED_MAX:  # no spare time
            self._take_commands()
            self._spare()
        for job in [j for j in self.jobs.values() if j.stopped or j.run.done]:
            if job.run_id in self.jobs:  # (a command may have ended it meanwhile)
                self.end(job)
                self._take_commands()  # (completing a recording takes longer still)

    def _take_commands(self) -> None:
        """Handle the commands waiting now, without waiting for one."""
        try:
            while not self.leaving and self.cmd.poll(0):
                self.command(self.cmd.recv())
        except (EOFError, OSError):  # the server is gone
            self.leaving = True

    def end(self, job: Job) -> None:
        del self.jobs[job.run_id]
        job.leaving = job.leaving or self.leaving
        try:
            end = job.finish()
        except Exception as exc:
            job.abandon()
            end = Ended(job.run_id, "failed", failure(exc))
        if end is not None:
            self._send(end)

    def serve_first(self, start: Start) -> None:
        self.add(start)
        self.serve()

    def serve(self) -> None:
        """Run until told to exit (or the server is gone); then stop every job, completing its recording."""
        while not self.leaving:
            self._wait()
            if not self.leaving:
                self.tick()
        for job in list(self.jobs.values()):
            job.stopped = True
            self.end(job)


__all__ = ["COALESCE_S", "QUEUED_MAX", "LiveHost"]
