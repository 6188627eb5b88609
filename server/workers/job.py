"""One job of a worker process: a run of the engine paced (live) or not (batch), with its recording.

A ``Job`` turns a ``Start`` into a ``sim_core.Run`` and advances it in chunks: a batch job to its end as fast as
the engine can, in chunks of ``batch_chunk`` samples (``Job.execute``); a live job one chunk of about one frame of
wall time at a time, paced to its ``realtime_factor``, by its worker's ``LiveHost`` (``server.workers.live_host``).
Its commands (``Patch``, ``Pause``, ``Resume``, ``Rate`` and ``Stop``) are handled between two chunks; a
``Patch`` carries a change the server has checked (``Change``), applied as it is (``Run.apply``).

The recording is written to ``<id>.rrd.tmp`` and renamed into place once complete; one that cannot be written
(the data directory is full or read-only) is removed and the run goes on without it, with a warning event.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import sim_core
from server.workers.protocol import (
    Change,
    Command,
    Ended,
    Event,
    Exit,
    JobCommand,
    LaneReport,
    Overrides,
    Patch,
    Pause,
    Rate,
    Reply,
    Report,
    Resume,
    Samples,
    Start,
    Started,
    Stop,
)

if TYPE_CHECKING:  # (imported when a job records: Rerun takes a while to load, and a worker loads it after Loading)
    from server.recording.sink import RecordingSink

MAX_WAIT_S = 60.0  # the longest single wait for a command (a pace far below real time waits in such steps)
LANES_EVERY_S = 0.25  # wall time a live run's lane report (metrics so far) may lag its samples; a status change,
# a change of gains and the last chunk always carry one (the report costs about as much as the chunk's samples)
RECORD_BATCH_S = 0.25  # wall time a live run's samples may wait to be logged to its recording (and live viewer)


def _finite(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}  # (math's: these are Python floats)


def lane_report(run: sim_core.Run) -> LaneReport:
    """Each lane's controller, status, divergence time and metrics so far (JSON-safe)."""
    metrics = run.metrics()
    out: LaneReport = {}
    for name, (status, at) in run.lane_status().items():
        out[name] = {"controller": run.scenario.lanes[name].controller, "status": status, "diverged_at": at,
                     "metrics": _finite(metrics[name])}
    return out


def final_status(run: sim_core.Run) -> tuple[str, str]:
    lanes = run.lane_status()
    bad = {n: at for n, (s, at) in lanes.items() if s == "diverged"}
    if not bad:
        return "completed", ""
    text = "; ".join(f"{n}: diverged at t = {at:g} s (the state went non-finite)" for n, at in bad.items())
    return "diverged", text


def joined(chunks: list[sim_core.Chunk]) -> sim_core.Chunk:
    """One ``sim_core.Chunk`` of consecutive chunks (the same lanes, the lane status of the last)."""
    if len(chunks) == 1:
        return chunks[0]
    first = chunks[0]
    if all(c.block is not None for c in chunks):  # one concatenation of the blocks, the signals its views
        block = np.concatenate([c.block for c in chunks], axis=2)
        lanes = {lane: sim_core.BlockRows(block[i]) for i, lane in enumerate(first.signals)}
        return sim_core.Chunk(first.k0, lanes[next(iter(lanes))]["t"], lanes, dict(chunks[-1].status), block)
    signals = {lane: {name: np.concatenate([c.signals[lane][name] for c in chunks]) for name in sig}
               for lane, sig in first.signals.items()}
    return sim_core.Chunk(first.k0, np.concatenate([c.t for c in chunks]), signals, dict(chunks[-1].status))


def failure(exc: BaseException) -> str:
    """A job's crash in one line: the exception's type and message."""
    return traceback.format_exception_only(type(exc), exc)[-1].strip()


class Job:
    """One run in a worker: the engine's ``Run``, its pace, its commands, its recording."""

    def __init__(self, job: Start, cmd: Connection, out: Connection) -> None:
        self.cmd, self.out = cmd, out
        self.run_id = job.run
        self.run = sim_core.Run(job.scenario, job.limits, keep=False)
        first = self.run.scenario
        self.events: list[Event] = []  # the run's changes as they were applied (the warnings come at its end)
        for change in job.changes:  # made while it was queued
            self._apply(change)
        self.live = job.mode == "live"
        self.rate = float(job.realtime_factor or 1.0)
        self.frame_s = 1.0 / job.frame_rate
        self.batch_chunk = job.batch_chunk
        self.paused = False
        self.stopped = False
        self.leaving = False  # told to exit, or the server is gone: no "end" message, just the recording
        self.ended_wall: float | None = None  # when it stopped advancing (time.time()): stopped or done
        self.warnings: list[str] = []
        self.grid: tuple[float, float] | None = None  # (origin, period) of a live host's frame grid
        self._reported_at = -float("inf")  # when the lane report last went with a chunk (monotonic)
        self._reported_status: dict[str, str] = {}
        self._rebase()
        self.sink: RecordingSink | None = None
        self._unrecorded: list[sim_core.Chunk] = []
        self._unrecorded_samples = 0
        self._recorded_at = 0.0
        if job.recording:
            from server.recording.sink import FILE_BATCH_SAMPLES, RecordingSink  # (see TYPE_CHECKING above)

            self._file_batch = FILE_BATCH_SAMPLES

            self.recording = Path(job.recording)
            self.partial = self.recording.with_suffix(".rrd.tmp")
            try:
                # (a live job's file calls are made in its worker's spare time: ``work``)
                self.sink = RecordingSink(self.partial, self.run_id, grpc_url=job.rerun_url, deferred=self.live)
                self.sink.start(first)
                for change in job.changes:
                    self._log_change(change.overrides, change.scenario)
            except (OSError, RuntimeError) as exc:  # Rerun says RuntimeError for a file it cannot create
                self._drop_recording(exc)

    def _drop_recording(self, exc: BaseException) -> None:
        """The recording cannot be written: remove what there is of it and go on without."""
        sink, self.sink = self.sink, None
        if sink is not None:
            with contextlib.suppress(OSError, RuntimeError):  # the same fault again, most likely
                sink.close()
        with contextlib.suppress(OSError):
            self.partial.unlink(missing_ok=True)
        self.warnings.append(f"Rerun: the recording could not be written to {self.partial.parent} ({exc}): "
                             "the run has none")

    def _record(self, chunk: sim_core.Chunk | None = None, now: bool = False) -> bool:
        """Log chunks to the recording, a live run's in batches: a Rerun call costs much the same whatever its
        size, so one per chunk would cost most of the worker's CPU. With a live viewer, a batch per
        ``RECORD_BATCH_S`` of wall time; with the file alone, per ``FILE_BATCH_SAMPLES`` samples (and at each
        change, pause and the end), joined once. True when it logged a batch."""
        if self.sink is None:
            return False
        if chunk is not None:
            self._unrecorded.append(chunk)
            self._unrecorded_samples += len(chunk.t)
        if not self._unrecorded:
            return False
        if self.sink.streams_live:
            due = time.monotonic() - self._recorded_at >= RECORD_BATCH_S
        else:
            due = self._unrecorded_samples >= self._file_batch
        if now or not self.live or due:
            try:
                self.sink.log_chunk(joined(self._unrecorded))
            except (OSError, RuntimeError) as exc:  # a full disk or a file gone: the run goes on without
                self._drop_recording(exc)
            self._unrecorded, self._unrecorded_samples = [], 0
            self._recorded_at = time.monotonic()
            return True
        return False

    @property
    def queued(self) -> int:
        """The recording's file calls not yet made (a live job's: ``work`` makes them)."""
        return 0 if self.sink is None else self.sink.queued

    def work(self) -> None:
        """Make the recording's next queued file call (about a millisecond)."""
        if self.sink is not None:
            try:
                self.sink.work()
            except (OSError, RuntimeError) as exc:  # a full disk or a file gone: the run goes on without
                self._drop_recording(exc)

    def keep(self, chunk: sim_core.Chunk) -> None:
        """Keep a chunk for the recording's next batch (logged by ``_record``)."""
        if self.sink is not None:
            self._unrecorded.append(chunk)
            self._unrecorded_samples += len(chunk.t)

    def _apply(self, change: Change) -> None:
        """Run on the checked change from the next sample (trusted: the server validated it)."""
        self.run.apply(change.scenario, change.overrides)
        self.events.append({"t": self.run.t, "sample": self.run.k, "overrides": dict(change.overrides)})

    def _log_change(self, overrides: Overrides, scenario: sim_core.Scenario) -> None:
        if self.sink is not None:
            changes = ", ".join(f"{k} = {v!r}" for k, v in overrides.items())
            self.sink.log_event(self.run.t, f"t = {self.run.t:g} s: {changes}", scenario=scenario)

    def _rebase(self) -> None:
        self.base_wall = time.monotonic()
        self.base_t = self.run.t
        if self.grid is not None:  # a live host's jobs tick together: the pace starts at its next frame
            origin, period = self.grid
            self.base_wall = origin + -((origin - self.base_wall) // period) * period

    def due_at(self) -> float:
        """The monotonic time the next chunk is due (live pacing)."""
        return self.base_wall + (self.run.t - self.base_t) / self.rate

    def _chunk_samples(self) -> int:
        if not self.live:
            return self.batch_chunk
        step = self.run.scenario.ts / self.rate  # wall seconds per sample
        if self.grid is None:
            return max(1, round(self.frame_s / step))
        # a live host's jobs: as many samples as bring the next chunk's due time to a point of the frame grid
        # (a frame's samples seldom fill its period exactly: 33 of 1 ms in 33.3 ms would move each job off the
        # grid by its own amount, and the host would tick several times a frame, a few jobs each)
        origin, period = self.grid
        due = self.due_at()
        target = origin + round((due + period - origin) / period) * period
        return max(1, round((target - due) / step))

    def _due(self) -> float:
        """Seconds of wall time until the next chunk is due (live pacing)."""
        if not self.live:
            return 0.0
        return self.base_wall + (self.run.t - self.base_t) / self.rate - time.monotonic()

    def _send(self, report: Report) -> None:
        try:
            self.out.send(report)
        except OSError:  # the server is gone: stop here
            self.stopped = self.leaving = True

    def handle(self, command: JobCommand) -> None:
        match command:
            case Patch(req=req, change=change):
                self._apply(change)
                self._reported_at = -float("inf")  # the next chunk says the lanes' new controllers
                # answered first: the change is in force, and the recording's logging (milliseconds) need not
                # delay the student's answer
                self._send(Reply(req, ok=True, t=self.run.t, sample=self.run.k, run=self.run_id))
                self._record(now=True)  # the samples before the change, with the limits in force until it
                self._log_change(change.overrides, change.scenario)
            case Pause(req=req):
                self.paused = True
                self._send(Reply(req, ok=True, t=self.run.t, run=self.run_id))
                self._record(now=True)
            case Resume(req=req):
                self.paused = False
                self._rebase()
                self._send(Reply(req, ok=True, t=self.run.t, run=self.run_id))
            case Rate(req=req, realtime_factor=realtime_factor):
                self.rate = realtime_factor
                self._rebase()
                self._send(Reply(req, ok=True, t=self.run.t, run=self.run_id))
            case Stop(req=req):
                self.stopped = True
                self.ended_wall = time.time()
                self._send(Reply(req, ok=True, t=self.run.t, run=self.run_id))

    def _commands(self) -> None:
        """Handle every waiting command; while paused or ahead of the pace, wait for one (or the pace)."""
        while not self.stopped:
            due = None if self.paused else max(0.0, self._due())
            try:
                if not self.cmd.poll(None if due is None else min(due, MAX_WAIT_S)):
                    if due is not None and due > MAX_WAIT_S:
                        continue  # a very slow pace: still ahead of it
                    return
                command: Command = self.cmd.recv()
            except (EOFError, OSError):  # the server is gone
                command = Exit()
            match command:
                case Exit():
                    self.stopped = self.leaving = True
                    return
                case Start():  # one job at a time: the server never sends a second
                    continue
                case _:
                    self.handle(command)

    def begin(self) -> None:
        """Say the job started; the pace counts from here."""
        # the pace counts from here, when the server is told the run started, not from before the recording was
        # set up: else a live run runs ahead of its start time by that set-up, its first samples in one burst
        self._rebase()
        self._recorded_at = self.base_wall
        wall = time.time() + max(0.0, self.base_wall - time.monotonic())
        self._send(Started(self.run_id, os.getpid(), self.run.t, wall))

    def step(self) -> tuple[Samples, sim_core.Chunk]:
        """The next chunk: its message for the server, and the chunk itself for the recording."""
        run = self.run
        chunk = run.advance(self._chunk_samples())
        if run.done:
            self.ended_wall = time.time()
        block = chunk.block if chunk.block is not None else \
            np.stack([[sig[k] for k in sim_core.SIGNALS] for sig in chunk.signals.values()])
        lanes = None
        now = time.monotonic()
        if not self.live or run.done or now - self._reported_at >= LANES_EVERY_S or chunk.status != \
                self._reported_status:
            lanes = lane_report(run)
            self._reported_at, self._reported_status = now, dict(chunk.status)
        return Samples(self.run_id, chunk.k0, len(chunk.t), block, run.t, lanes), chunk

    def finish(self) -> Ended | None:
        """Complete the recording; the job's ``Ended``, or None when the worker is leaving (no one to tell)."""
        run = self.run
        wall = self.ended_wall or time.time()
        status, message = ("stopped", f"stopped at t = {run.t:g} s") if self.stopped and not run.done \
            else final_status(run)
        if self.leaving and not run.done:
            status, message = "interrupted", f"the server stopped at t = {run.t:g} s"
        self._record(now=True)
        if self.sink is not None:
            try:
                self.warnings.extend(f"Rerun: {w}" for w in self.sink.finish(run.metrics(), message))
                os.replace(self.partial, self.recording)  # complete, or not there at all
            except (OSError, RuntimeError) as exc:  # Rerun's file writer says RuntimeError on a full disk
                self._drop_recording(exc)
        if self.leaving:
            return None
        warnings: list[Event] = [{"t": run.t, "sample": run.k, "warning": w} for w in self.warnings]
        return Ended(self.run_id, status, message, run.t, lane_report(run), [*self.events, *warnings], wall)

    def abandon(self) -> None:
        """The job crashed: close its recording (left as ``.rrd.tmp``, which the server removes)."""
        sink, self.sink = self.sink, None
        if sink is not None:
            with contextlib.suppress(Exception):
                sink.close()

    def execute(self) -> None:
        """Run the job alone to its end (a batch worker's way; a test's)."""
        self.begin()
        while True:
            self._commands()
            if self.stopped or self.run.done:
                break
            samples, chunk = self.step()
            self._send(samples)
            self._record(chunk)  # after the server has the chunk: the recording never delays the stream
            while self.queued:  # (alone, it has no spare time to wait for)
                self.work()
        end = self.finish()
        if end is None:
            raise SystemExit(0)
        self._send(end)


__all__ = ["Job", "failure", "final_status", "joined", "lane_report"]
