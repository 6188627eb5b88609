"""The worker protocol: every message survives the pipe's pickling whole, and a worker dispatches on the class."""

from __future__ import annotations

import dataclasses
import pickle
import signal
from multiprocessing import Pipe

import numpy as np
import pytest

import sim_core
from server.config import Settings
from server.workers import protocol
from server.workers.job import lane_report
from server.workers.process import worker_main
from server.workers.protocol import Change, Ended, Exit, Loading, Patch, Ready, Reply, Samples, Start
from sim_core.run import retuned


def messages() -> list[object]:
    """One of each message, with the fields a real run gives them."""
    scenario = sim_core.preset("C3", overrides={"duration": 0.05})
    run = sim_core.Run(scenario, keep=False)
    chunk = run.advance(20)
    block = np.stack([[sig[k] for k in sim_core.SIGNALS] for sig in chunk.signals.values()])
    change = Change({"lanes.adrc.omega": 300.0}, retuned(scenario, {"lanes.adrc.omega": 300.0}))
    run.apply(change.scenario, change.overrides)
    samples = Samples("0123456789abcdef", chunk.k0, len(chunk.t), block, run.t, lane_report(run))
    rig = protocol.RigSpec("adrc", "udp://127.0.0.1:9999")
    return [
        Start("0123456789abcdef", scenario, Settings().limits, "live",
              (Change({"lanes.adrc.kp": 20.0}, retuned(scenario, {"lanes.adrc.kp": 20.0})),), 1.0),
        change,  # (what a Start and a Patch carry)
        Start("0123456789abcdef", scenario, Settings().limits, "live", rig=rig),
        rig,  # (what a rig run's Start carries)
        protocol.RigRows(3, np.arange(15.0).reshape(len(protocol.RIG_ROWS), 3), {
            "lane": "adrc", "address": rig.address, "samples": 3, "misses": 1, "lost": 0, "garbage": 0,
            "rtt_s": {"median": 2e-4, "p99": 3e-4, "max": None}}),  # (what a rig run's Samples carry)
        Patch(3, change), protocol.Pause(4), protocol.Resume(5), protocol.Rate(6, 2.0),
        protocol.Stop(7), Exit(), Loading(True), Ready(4242),
        protocol.Started("0123456789abcdef", 4242, 0.0, 1.7e9),
        samples, protocol.Frames((samples, samples)),
        Reply(3, True, t=run.t, sample=run.k, run="0123456789abcdef"),
        Ended("0123456789abcdef", "completed", "", run.t, lane_report(run), list(run.events)),
    ]


def test_every_message_is_declared_and_survives_pickling() -> None:
    sent = messages()
    names = protocol.__all__
    declared = {getattr(protocol, n) for n in names if dataclasses.is_dataclass(getattr(protocol, n))}
    assert {type(m) for m in sent} == declared  # one of each, and nothing undeclared
    for msg in sent:
        back = pickle.loads(pickle.dumps(msg, pickle.HIGHEST_PROTOCOL))
        assert type(back) is type(msg)
        for f in dataclasses.fields(msg):  # type: ignore[arg-type]
            a, b = getattr(msg, f.name), getattr(back, f.name)
            if isinstance(a, np.ndarray):
                assert a.shape == b.shape and np.array_equal(a, b)
            elif isinstance(a, tuple) and a and all(isinstance(v, Samples) for v in a):
                assert [(v.run, v.k0, v.n, v.t, v.lanes) for v in a] == [(v.run, v.k0, v.n, v.t, v.lanes) for v in b]
                assert all(np.array_equal(v.block, w.block) for v, w in zip(a, b, strict=True))
            else:
                assert a == b, f.name
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(msg, "x", 1)  # noqa: B010  (frozen: a message is never changed after it is made)


def test_an_idle_worker_answers_a_job_command_with_an_error_and_leaves_on_exit() -> None:
    cmd_r, cmd_w = Pipe(duplex=False)
    out_r, out_w = Pipe(duplex=False)
    scenario = sim_core.preset("C1")
    change = Change({"lanes.adrc.kp": 20.0}, retuned(scenario, {"lanes.adrc.kp": 20.0}))
    cmd_w.send(Patch(9, change))  # no job is running: refused by its class
    cmd_w.send(Exit())
    previous = signal.getsignal(signal.SIGINT)
    try:
        worker_main(cmd_r, out_w)  # (in this thread: it returns on Exit)
    finally:
        signal.signal(signal.SIGINT, previous)
    got = []
    while out_r.poll(0):
        got.append(out_r.recv())
    assert [type(m) for m in got] == [Loading, Ready, Reply]
    assert got[2] == Reply(9, ok=False, error="no job is running")
