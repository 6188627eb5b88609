"""The worker process's side (spawn start method): the engine, never on the server's event loop.

A worker reads commands (``server.protocol``) from one pipe and writes reports to another. A batch worker waits
for a ``Start`` and runs that job to its end (``_Job.execute``) as fast as the engine can, in chunks of
``batch_chunk`` samples, then waits for the next. A live worker hosts many live jobs at once (``_LiveHost``):
one scheduler advances whichever job's next chunk is due (about one frame of wall time each, paced to its
``realtime_factor``), sends the chunks of one tick together as one ``Frames``, and between ticks sleeps on the
command pipe until the next chunk is due or a command comes: ``Start`` (another job), and ``Patch``
(``Run.retune``, applied at the job's next sample), ``Pause``, ``Resume``, ``Rate`` and ``Stop``, each for the
job its ``run`` names. The server's side of the pipes is ``server.services.worker_pool``.

A job that raises is that run's failure (an ``Ended`` saying ``failed``): the other jobs of its worker go on.
The recording is written to ``<id>.rrd.tmp`` and renamed into place once complete; one that cannot be written
(the data directory is full or read-only) is removed and the run goes on without it, with a warning event. A
worker told to exit, or whose server is gone, stops its runs where they are and still completes the recordings.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time
import traceback
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from server.protocol import (
    Command,
    Ended,
    Exit,
    Frames,
    JobCommand,
    LaneReport,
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

MAX_WAIT_S = 60.0  # the longest single wait for a command (a pace far below real time waits in such steps)
LANES_EVERY_S = 0.25  # wall time a live run's lane report (metrics so far) may lag its samples; a status change,
# a change of gains and the last chunk always carry one (the report costs about as much as the chunk's samples)
COALESCE_S = 0.005  # a live host advances, in the same tick, every job whose next chunk is due this soon
RECORD_BATCH_S = 0.25  # wall time a live run's samples may wait to be logged to its recording (and live viewer)


def _finite(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (v if math.isfinite(v) else None) for k, v in d.items()}  # (math's: these are Python floats)


def lane_report(run: Any) -> LaneReport:
    """Each lane's controller, status, divergence time and metrics so far (JSON-safe)."""
    metrics = run.metrics()
    out: dict[str, dict[str, Any]] = {}
    for name, (status, at) in run.lane_status().items():
        out[name] = {"controller": run.scenario.lanes[name].controller, "status": status, "diverged_at": at,
                     "metrics": _finite(metrics[name])}
    return out


def final_status(run: Any) -> tuple[str, str]:
    lanes = run.lane_status()
    bad = {n: at for n, (s, at) in lanes.items() if s == "diverged"}
    if not bad:
        return "completed", ""
    text = "; ".join(f"{n}: diverged at t = {at:g} s (the state went non-finite)" for n, at in bad.items())
    return "diverged", text


def joined(chunks: list[Any]) -> Any:
    """One ``sim_core.Chunk`` of consecutive chunks (the same lanes, the lane status of the last)."""
    import sim_core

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


class _Job:
    def __init__(self, job: Start, cmd: Connection, out: Connection) -> None:
        import sim_core

        self.cmd, self.out = cmd, out
        self.run_id = job.run
        self.run = sim_core.Run(job.scenario, job.limits, keep=False)
        first = self.run.scenario
        changes = [(dict(o), self.run.retune(o)) for o in job.changes]  # made while it was queued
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
        self._reported_status: dict[str, Any] = {}
        self._rebase()
        self.sink: Any = None
        self._unrecorded: list[Any] = []
        self._unrecorded_samples = 0
        self._recorded_at = 0.0
        if job.recording:
            from server.recording.sink import FILE_BATCH_SAMPLES, RecordingSink

            self._file_batch = FILE_BATCH_SAMPLES

            self.recording = Path(job.recording)
            self.partial = self.recording.with_suffix(".rrd.tmp")
            try:
                self.sink = RecordingSink(self.partial, self.run_id, grpc_url=job.rerun_url)
                self.sink.start(first)
                for overrides, scenario in changes:
                    self._log_change(overrides, scenario)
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

    def _record(self, chunk: Any | None = None, now: bool = False) -> bool:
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

    def keep(self, chunk: Any) -> None:
        """Keep a chunk for the recording's next batch (logged by ``_record``)."""
        if self.sink is not None:
            self._unrecorded.append(chunk)
            self._unrecorded_samples += len(chunk.t)

    def _log_change(self, overrides: dict[str, Any], scenario: Any) -> None:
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
        import sim_core

        match command:
            case Patch(req=req, overrides=overrides):
                try:
                    scenario = self.run.retune(overrides)
                except sim_core.ScenarioError as exc:
                    self._send(Reply(req, ok=False, error=str(exc), run=self.run_id))
                    return
                event = self.run.events[-1]
                self._reported_at = -float("inf")  # the next chunk says the lanes' new controllers
                self._record(now=True)  # the samples before the change, with the limits in force until it
                self._log_change(overrides, scenario)
                self._send(Reply(req, ok=True, t=self.run.t, event=event, scenario=scenario, run=self.run_id))
            case Pause(req=req):
                self.paused = True
                self._record(now=True)
                self._send(Reply(req, ok=True, t=self.run.t, run=self.run_id))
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

    def step(self) -> tuple[Samples, Any]:
        """The next chunk: its message for the server, and the chunk itself for the recording."""
        import sim_core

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
        events = [*run.events, *({"t": run.t, "sample": run.k, "warning": w} for w in self.warnings)]
        return Ended(self.run_id, status, message, run.t, lane_report(run), events, wall)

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
        end = self.finish()
        if end is None:
            raise SystemExit(0)
        self._send(end)


def _failure(exc: BaseException) -> str:
    return traceback.format_exception_only(type(exc), exc)[-1].strip()


class _LiveHost:
    """Every live job of one worker process, paced by one scheduler: each tick advances the jobs whose next
    chunk is due and sends their chunks as one ``Frames``; between ticks it sleeps on the command pipe."""

    def __init__(self, cmd: Connection, out: Connection, frame_rate: float) -> None:
        self.cmd, self.out = cmd, out
        self.jobs: dict[str, _Job] = {}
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
            job = _Job(start, self.cmd, self.out)
            job.grid = self.grid
            job.begin()
        except Exception as exc:  # its own failure, not its worker's
            self._send(Ended(start.run, "failed", _failure(exc)))
            return
        self.leaving = self.leaving or job.leaving
        self.jobs[start.run] = job

    def crash(self, job: _Job, exc: BaseException) -> None:
        self.jobs.pop(job.run_id, None)
        job.abandon()
        self._send(Ended(job.run_id, "failed", _failure(exc)))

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

    def _wait(self) -> None:
        """Handle every waiting command; with none, sleep until one comes or the next chunk is due."""
        dues = [j.due_at() for j in self.jobs.values() if not (j.paused or j.stopped or j.run.done)]
        wait = None if not dues else max(0.0, min(dues) - time.monotonic())
        if any(j.stopped or j.run.done for j in self.jobs.values()):
            wait = 0.0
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
        sent: list[tuple[_Job, Samples, Any]] = []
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

    def end(self, job: _Job) -> None:
        del self.jobs[job.run_id]
        job.leaving = job.leaving or self.leaving
        try:
            end = job.finish()
        except Exception as exc:
            job.abandon()
            end = Ended(job.run_id, "failed", _failure(exc))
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


def worker_main(cmd: Connection, out: Connection) -> None:
    """The worker's loop: announce readiness, then run each batch ``Start`` job until told to ``Exit``; the first
    live ``Start`` makes it a live host for good."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the server stops us
    import sim_core
    from sim_core.warmup import kernels_cached

    out.send(Loading(compiling=kernels_cached() is False))  # the server says why runs wait
    # load the compiled kernel and Rerun now, so the first job (its recording) does not pay for them
    sim_core.Run(sim_core.preset("C1", overrides={"duration": 0.002})).advance()
    import server.recording.blueprint

    server.recording.blueprint.warm_up()
    out.send(Ready(os.getpid()))
    while True:
        try:
            command: Command = cmd.recv()
        except (EOFError, OSError):
            return
        match command:
            case Exit():
                return
            case Start(mode="live"):
                _LiveHost(cmd, out, command.frame_rate).serve_first(command)
                return
            case Start():
                job = command
            case _:
                out.send(Reply(command.req, ok=False, error="no job is running", run=command.run))
                continue
        try:
            _Job(job, cmd, out).execute()
        except SystemExit:
            return
        except BaseException as exc:  # a crash of the job is the run's failure, not the worker's
            try:
                out.send(Ended(job.run, "failed", _failure(exc)))
            except OSError:  # the server is gone
                return
        if job.once:
            return
