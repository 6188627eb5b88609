"""What runs in a worker process, run here in a thread: a live job's pace counts from the moment it says it
started, whatever its recording took to set up; its recording is logged in batches, every sample once and in
order, and what came before a change is logged before the change."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from multiprocessing import Pipe
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sim_core
import sim_core.scenario
from server.config import Settings
from server.recording.sink import FILE_BATCH_SAMPLES, RecordingSink
from server.workers.job import RECORD_BATCH_S, Job
from server.workers.protocol import Change, Ended, Patch, Reply, Report, Samples, Start, Started, Stop
from sim_core.run import retuned

SETUP_S = 0.4  # a slow recording set-up (Rerun's first import alone can take longer on a loaded machine)


class Sent:
    """The worker's message pipe, stamping each message with the monotonic time it was sent."""

    def __init__(self) -> None:
        self.messages: list[tuple[float, Report]] = []

    def send(self, msg: Report) -> None:
        self.messages.append((time.monotonic(), msg))


def start_message(scenario: sim_core.Scenario, tmp_path: Path) -> Start:
    return Start("0123456789abcdef", scenario, Settings(data_dir=tmp_path).limits, "live", realtime_factor=1.0,
                 frame_rate=30.0, recording=str(tmp_path / "run.rrd"))


def test_live_pace_counts_from_the_start_not_from_before_the_recording(monkeypatch: pytest.MonkeyPatch,
                                                                         tmp_path: Path) -> None:
    real_start = RecordingSink.start

    def slow_start(self: RecordingSink, scenario: sim_core.Scenario, title: str = "Scenario") -> None:
        time.sleep(SETUP_S)
        real_start(self, scenario, title)

    monkeypatch.setattr(RecordingSink, "start", slow_start)
    sim_core.Run(sim_core.preset("C1", overrides={"duration": 0.002})).advance()  # the kernel, as worker_main does
    scenario = sim_core.preset("C1", overrides={"duration": 0.5})
    cmd_r, cmd_w = Pipe(duplex=False)
    out = Sent()
    job = Job(start_message(scenario, tmp_path), cmd_r, out)  # type: ignore[arg-type]
    before = time.time()
    thread = threading.Thread(target=job.execute)
    thread.start()
    thread.join(60)
    assert not thread.is_alive()
    cmd_w.close()
    first, last = out.messages[0][1], out.messages[-1][1]
    assert isinstance(first, Started) and isinstance(last, Ended) and last.status == "completed"
    started = out.messages[0][0]
    # the server dates the run's start by the worker's clock at the moment its pace began: that is t = 0
    assert before <= first.wall <= before + (started - job.base_wall) + (time.monotonic() - started)
    chunks = [(at, m.k0 * scenario.ts) for at, m in out.messages if isinstance(m, Samples)]
    assert sum(m.n for _, m in out.messages if isinstance(m, Samples)) == scenario.n_samples
    # a chunk is computed when its first sample is due: never before that sample's time after the start (a
    # loaded machine only makes it later)
    early = [(round(t0, 3), round(at - started, 3)) for at, t0 in chunks if at - started < t0 - 0.01]
    assert not early, f"chunks sent before their time (t0, sent at): {early}"
    assert (tmp_path / "run.rrd").exists()


def spied_job(tmp_path: Path, duration: float = 1.0) -> tuple[sim_core.Scenario, Job, Sent, list[tuple[str, Any]],
                                                            Any]:
    """A 1 s C1 live job recording into tmp_path, with its outbox, the calls it makes to its recording and the
    write end of its command pipe (keep it: the job takes a closed pipe for a parent gone)."""
    scenario = sim_core.preset("C1", overrides={"duration": duration})
    cmd_r, _cmd_w = Pipe(duplex=False)
    out = Sent()
    job = Job(start_message(scenario, tmp_path), cmd_r, out)  # type: ignore[arg-type]
    return scenario, job, out, spy(job), _cmd_w


def spy(job: Job) -> list[tuple[str, Any]]:
    """Every call the job makes to its recording: ("chunk", (k0, n)) or ("event", text)."""
    calls: list[tuple[str, Any]] = []
    sink = job.sink
    log_chunk, log_event = sink.log_chunk, sink.log_event

    def chunk(c: sim_core.Chunk) -> None:
        calls.append(("chunk", (c.k0, len(c.t))))
        log_chunk(c)

    def event(t: float, text: str, **kw: Any) -> None:
        calls.append(("event", text))
        log_event(t, text, **kw)

    sink.log_chunk, sink.log_event = chunk, event
    return calls


class FakeLive:
    """A live viewer's stream that takes every operation and is never late."""

    error = None

    def submit(self, op: Any) -> None:
        pass

    def close(self) -> list[str]:
        return []


@pytest.mark.parametrize("viewer", [False, True])
def test_a_live_recording_is_logged_in_batches_every_sample_once(tmp_path: Path, viewer: bool) -> None:
    # (without a viewer: one and a half file batches of C1's 1 ms samples)
    scenario, job, out, calls, _cmd_w = spied_job(tmp_path, duration=1.0 if viewer else
                                                  1.5 * FILE_BATCH_SAMPLES * 0.001)
    if viewer:
        job.sink._live = FakeLive()
    rate = 1.0 if viewer else 10.0  # (the run without a viewer takes 1.5 s, in 45 chunks)
    job.rate = rate
    job.execute()
    sent = [m for _, m in out.messages if isinstance(m, Samples)]
    logged = [args for kind, args in calls if kind == "chunk"]
    assert [k0 for k0, _ in logged] == list(np.cumsum([0] + [n for _, n in logged[:-1]]))  # in order, no gap
    assert sum(n for _, n in logged) == scenario.n_samples == sum(m.n for m in sent)
    if viewer:  # a batch per RECORD_BATCH_S of wall time (and the rest at the end)
        assert len(logged) <= scenario.duration / rate / RECORD_BATCH_S + 2 < len(sent), (len(logged), len(sent))
    else:  # the file alone: batches of FILE_BATCH_SAMPLES samples, whatever the pace
        chunk = max(m.n for m in sent)
        assert all(FILE_BATCH_SAMPLES <= n < FILE_BATCH_SAMPLES + chunk for _, n in logged[:-1]), logged
        assert len(logged) == 2 and len(sent) > 40, (logged, len(sent))
    assert (tmp_path / "run.rrd").exists()


def test_a_stopped_job_ends_at_the_moment_it_was_stopped(tmp_path: Path) -> None:
    scenario, job, out, calls, cmd_w = spied_job(tmp_path, duration=60.0)
    thread = threading.Thread(target=job.execute)
    thread.start()
    time.sleep(0.3)
    asked, asked_mono = time.time(), time.monotonic()
    cmd_w.send(Stop(7))
    thread.join(60)
    end = out.messages[-1][1]
    replied, reply = next((at, m) for at, m in out.messages if isinstance(m, Reply))
    # its end is dated when it stopped advancing: before it replied, not once its recording was completed
    assert isinstance(end, Ended) and end.status == "stopped" and end.wall is not None
    assert asked <= end.wall <= asked + (replied - asked_mono) + 0.001
    assert isinstance(reply, Reply) and end.t == reply.t and 0 < end.t < 60


def test_samples_before_a_change_are_logged_before_it(tmp_path: Path) -> None:
    scenario, job, out, calls, _cmd_w = spied_job(tmp_path)
    job._recorded_at = time.monotonic()
    job._record(job.run.advance(10))
    job._record(job.run.advance(10))
    job.handle(Patch(1, Change({"lanes.adrc.kp": 20.0}, retuned(job.run.scenario, {"lanes.adrc.kp": 20.0}))))
    job._record(job.run.advance(10), now=True)
    assert [kind for kind, _ in calls] == ["chunk", "event", "chunk"] or \
        [kind for kind, _ in calls] == ["chunk", "chunk", "event", "chunk"]  # a stalled machine: no batch
    assert [args for kind, args in calls if kind == "chunk"][-1] == (20, 10)
    reply = out.messages[-1][1]
    assert isinstance(reply, Reply) and reply.ok is True
    job.sink.close()


def serve_until_ended(host: Any, out: Sent, cmd_w: Any, jobs: int, first: Callable[[], None] | None = None
                      ) -> None:
    """Serve a live host here until ``jobs`` of its jobs have ended (60 s at most), then tell it to exit; in
    another thread, ``first`` before that."""
    from server.workers.protocol import Exit

    def leave_when_done() -> None:
        if first is not None:
            first()
        deadline = time.monotonic() + 60
        while sum(isinstance(m, Ended) for _, m in out.messages) < jobs and time.monotonic() < deadline:
            time.sleep(0.01)
        cmd_w.send(Exit())

    watcher = threading.Thread(target=leave_when_done)
    watcher.start()
    host.serve()
    watcher.join()


def test_a_live_host_paces_its_jobs_together_and_a_job_that_raises_fails_alone(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from server.workers.live_host import LiveHost
    from server.workers.protocol import Frames

    scenario = sim_core.preset("C1", overrides={"duration": 0.3})
    limits = Settings(data_dir=tmp_path).limits
    ids = [f"{i:016x}" for i in range(3)]
    cmd_r, cmd_w = Pipe(duplex=False)
    for run_id in ids:
        cmd_w.send(Start(run_id, scenario, limits, "live", realtime_factor=1.0, frame_rate=30.0))
    real_step = Job.step

    def step(self: Job) -> tuple[Samples, Any]:
        if self.run_id == ids[1] and self.run.k > 100:
            raise RuntimeError("a fault in this job")
        return real_step(self)

    monkeypatch.setattr(Job, "step", step)
    out = Sent()
    host = LiveHost(cmd_r, out, 30.0)  # type: ignore[arg-type]

    serve_until_ended(host, out, cmd_w, 3)
    ends = {m.run: m for _, m in out.messages if isinstance(m, Ended)}
    assert ends[ids[1]].status == "failed" and "a fault in this job" in ends[ids[1]].message
    assert ends[ids[0]].status == ends[ids[2]].status == "completed"
    frames = [m for _, m in out.messages if isinstance(m, Frames)]
    expected = sim_core.simulate(scenario).lanes["adrc"].signals
    assert expected is not None
    for run_id in (ids[0], ids[2]):  # every sample once, in order, as the engine gives it
        mine = [s for f in frames for s in f.samples if s.run == run_id]
        assert [s.k0 for s in mine] == list(np.cumsum([0] + [s.n for s in mine[:-1]]))
        u = np.concatenate([s.block[list(scenario.lanes).index("adrc"), list(sim_core.SIGNALS).index("u")]
                            for s in mine])
        np.testing.assert_array_equal(u, expected["u"])
    # one message per tick carries the chunks of every job then due: the jobs share a frame grid
    assert max(len(f.samples) for f in frames) == 3
    assert len(frames) < sum(len(f.samples) for f in frames)


def test_jobs_begun_at_different_frames_still_tick_together(tmp_path: Path) -> None:
    from server.workers.live_host import LiveHost
    from server.workers.protocol import Frames

    limits = Settings(data_dir=tmp_path).limits
    first, second = "0" * 16, "1" * 16
    cmd_r, cmd_w = Pipe(duplex=False)
    cmd_w.send(Start(first, sim_core.preset("C1", overrides={"duration": 2.5}), limits, "live", realtime_factor=1.0,
                     frame_rate=30.0))
    out = Sent()
    host = LiveHost(cmd_r, out, 30.0)  # type: ignore[arg-type]

    def later() -> None:
        time.sleep(0.75)  # 22.5 frames: a frame's 33 samples of 1 ms would put the two jobs 7.5 ms apart
        cmd_w.send(Start(second, sim_core.preset("C1", overrides={"duration": 1.0}), limits, "live",
                         realtime_factor=1.0, frame_rate=30.0))

    serve_until_ended(host, out, cmd_w, 2, first=later)
    frames = [{s.run for s in m.samples} for _, m in out.messages if isinstance(m, Frames)]
    both = [i for i, runs in enumerate(frames) if second in runs]
    assert len(both) >= 25
    # while both run (its first and last frames aside), every tick carries a chunk of each
    alone = [i for i in both[1:-1] if frames[i] != {first, second}]
    assert not alone, (len(alone), len(both))


def test_a_change_is_applied_between_the_recordings_of_a_tick(monkeypatch: pytest.MonkeyPatch,
                                                              tmp_path: Path) -> None:
    """A tick that logs several recordings' batches handles the commands that came meanwhile after each batch,
    not after all of them (each takes milliseconds), and the samples before a change are still logged first."""
    from server.workers.live_host import LiveHost

    scenario = sim_core.preset("C1", overrides={"duration": 5.0})
    limits = Settings(data_dir=tmp_path).limits
    ids = [f"{i:016x}" for i in range(3)]
    cmd_r, cmd_w = Pipe(duplex=False)
    host = LiveHost(cmd_r, Sent(), 30.0)  # type: ignore[arg-type]
    for i, run_id in enumerate(ids):
        host.add(Start(run_id, scenario, limits, "live", realtime_factor=1.0, frame_rate=30.0,
                       recording=str(tmp_path / f"{i}.rrd")))
    order: list[tuple[str, str, int]] = []
    for job in host.jobs.values():
        job._file_batch = 1  # every chunk is a batch of its own
        logged = job.sink.log_chunk

        def log(chunk: sim_core.Chunk, logged: Any = logged, run_id: str = job.run_id) -> None:
            order.append(("logged", run_id, chunk.k0 + len(chunk.t)))
            logged(chunk)

        job.sink.log_chunk = log
    handle = Job.handle

    def handled(self: Job, command: Any) -> None:
        order.append(("patch", self.run_id, self.run.k))
        handle(self, command)

    monkeypatch.setattr(Job, "handle", handled)
    change = Change({"lanes.adrc.kp": 20.0}, retuned(host.jobs[ids[2]].run.scenario, {"lanes.adrc.kp": 20.0}))
    cmd_w.send(Patch(1, change, run=ids[2]))
    time.sleep(max(0.0, max(j.due_at() for j in host.jobs.values()) - time.monotonic()))
    host.tick()
    # the first job's batch, then the change (the third job's samples of this tick logged before it), then the rest
    assert [(kind, run) for kind, run, _ in order] == [("logged", ids[0]), ("patch", ids[2]), ("logged", ids[2]),
                                                      ("logged", ids[1])], order
    assert order[1][2] == order[2][2] > 0  # the change at the sample after the ones logged before it
    for job in list(host.jobs.values()):
        job.stopped = True
        host.end(job)


def test_a_change_is_applied_as_the_server_checked_it_not_validated_again(monkeypatch: pytest.MonkeyPatch,
                                                                         tmp_path: Path) -> None:
    scenario, job, out, _calls, _cmd_w = spied_job(tmp_path)
    job.run.advance(10)
    change = Change({"lanes.adrc.kp": 20.0}, retuned(job.run.scenario, {"lanes.adrc.kp": 20.0}))
    validated: list[object] = []
    real = sim_core.scenario.validate

    def counted(*args: Any, **kw: Any) -> sim_core.Scenario:
        validated.append(args)
        return real(*args, **kw)

    monkeypatch.setattr(sim_core.scenario, "validate", counted)
    job.handle(Patch(1, change))
    assert validated == []  # the worker trusts the change: no second validation
    assert job.run.scenario is change.scenario and job.run.scenario.lanes["adrc"].kp == 20.0
    reply = out.messages[-1][1]
    # the reply says when it took effect, and nothing the server already has (no scenario, no overrides)
    assert reply == Reply(1, ok=True, t=10 * scenario.ts, sample=10, run=job.run_id)
    assert job.events == [{"t": 10 * scenario.ts, "sample": 10, "overrides": {"lanes.adrc.kp": 20.0}}]
    job.sink.close()
    # a change made while the run was queued comes with its job, checked: applied before the first sample as it is
    start = dataclasses.replace(start_message(scenario, tmp_path / "queued"), changes=(change,))
    (tmp_path / "queued").mkdir()
    cmd_r, _keep = Pipe(duplex=False)
    queued = Job(start, cmd_r, Sent())  # type: ignore[arg-type]
    assert validated == [] and queued.run.scenario is change.scenario
    assert queued.events == [{"t": 0.0, "sample": 0, "overrides": {"lanes.adrc.kp": 20.0}}]
    assert queued.sink is not None
    queued.sink.close()


def test_a_live_host_makes_its_recordings_calls_in_its_spare_time_a_change_first(tmp_path: Path) -> None:
    """The recordings' file calls are made between ticks, until the next is due, and a change that comes
    meanwhile is answered after the call being made, not after the queue (a class's 16 runs of a worker fall due
    for their files' batches together: half a second of calls); a worker with no spare time makes its backlog
    over ``QUEUED_MAX`` at the end of a tick."""
    from server.workers.live_host import QUEUED_MAX, LiveHost

    scenario = sim_core.preset("C1", overrides={"duration": 5.0})
    limits = Settings(data_dir=tmp_path).limits
    ids = [f"{i:016x}" for i in range(2)]
    cmd_r, cmd_w = Pipe(duplex=False)
    out = Sent()
    host = LiveHost(cmd_r, out, 30.0)  # type: ignore[arg-type]
    for i, run_id in enumerate(ids):
        host.add(Start(run_id, scenario, limits, "live", realtime_factor=1.0, frame_rate=30.0,
                       recording=str(tmp_path / f"{i}.rrd")))
    for job in host.jobs.values():
        job.base_wall += 0.2  # the next tick 0.2 s away at least: 0.4 s of calls do not fit before it
    made: list[float] = []

    def call(rec: Any) -> None:
        time.sleep(0.002)
        made.append(time.monotonic())

    sink = host.jobs[ids[0]].sink
    assert sink is not None
    sink._queued.extend([call] * 200)
    sent_at: list[float] = []

    def change_meanwhile() -> None:
        time.sleep(0.05)
        change = Change({"lanes.adrc.kp": 20.0}, retuned(scenario, {"lanes.adrc.kp": 20.0}))
        cmd_w.send(Patch(1, change, run=ids[1]))
        sent_at.append(time.monotonic())

    sender = threading.Thread(target=change_meanwhile)
    sender.start()
    due = min(j.due_at() for j in host.jobs.values())
    host._wait()
    sender.join()
    assert time.monotonic() >= due - 0.001  # it waited for the tick
    assert 0 < len(made) < 200 and sink.queued == 200 - len(made)  # calls made until the tick was due, no more
    assert made[-1] < due + 0.5, (made[-1] - due)  # (a call at most past it, on a loaded machine too)
    replied = next(at for at, m in out.messages if isinstance(m, Reply) and m.req == 1)
    assert sum(sent_at[0] < at < replied for at in made) <= 1  # answered once the call being made was done
    # no spare time: a backlog over QUEUED_MAX is made at the end of a tick, down to QUEUED_MAX
    sink._queued.extend([lambda rec: None] * (QUEUED_MAX + 50))
    time.sleep(max(0.0, due - time.monotonic()))
    host.tick()
    assert sink.queued == QUEUED_MAX
    for job in list(host.jobs.values()):
        job.stopped = True
        host.end(job)
