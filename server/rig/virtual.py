"""A virtual PM1R: the scenario's plant (``sim_core.stepper.CompiledPlant``, the kernel's) behind the rig
protocol, in real time or in lockstep, with what real rigs have and the model lacks (an encoder's counts,
backlash, latency and jitter). ``pm1r rig`` serves one on a UDP port or a pseudo-terminal (docs/rig.md).

A session, opened by a controller's ``Open``: the plant starts from its initial state; at each sample n the rig
measures y(n) and sends it, with the voltage it applied over the period before and that period's flags. In
real time the samples are T_s apart on the monotonic clock, and the voltage for [t_n, t_n + T_s) is the
controller's answer to sample n if it takes effect (after the latency and jitter) within the deadline after
the sample was taken: then the plant integrates the period with it, as the simulation's zero-order hold does.
An answer that misses the deadline, or none, gets 0 V for the period (the watchdog) and the WATCHDOG flag in
the next sample. In lockstep there is no clock: each sample waits for its answer. Either end clamps the voltage
to the limit u_max; the rig flags what it clamped (CLAMPED).
"""

from __future__ import annotations

import heapq
import math
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import sim_core
from sim_core.stepper import CompiledPlant, voltage_limit

from .link import Link, Received
from .protocol import Close, Flag, Open, ProtocolError, Refusal, Sample, Voltage


@dataclass(frozen=True)
class RigOptions:
    """What the rig adds to the model, and how it keeps time."""

    encoder_counts: int | None = None  # counts per turn of the measured angle; None: no encoder rounding
    backlash: float = 0.0  # play between the drive and the measured angle [rad]
    latency: float = 0.0  # added to each sample's sending and to each voltage's taking effect [s]
    jitter: float = 0.0  # a further delay drawn uniformly in [0, jitter] for each, seeded [s]
    deadline: float | None = None  # after its sample, by when a voltage must take effect [s]; None: T_s
    lockstep: bool = False  # no clock: each sample waits for its answer
    timeout: float = 5.0  # a session ends after this long without an answer [s]
    seed: int = 0  # of the jitter
    record: bool = False  # keep each period's row in the session's report (``SessionReport.periods``)


@dataclass(frozen=True)
class Period:
    """What the rig did over one sample's period [t_k, t_k + T_s): its record, for ``pm1r rig --csv``."""

    k: int
    t: float  # the rig's time of sample k, k T_s [s]
    y: float  # the angle it measured and sent [rad]
    u: float  # the voltage it applied over the period [V]: the answer, 0 V (the watchdog) or its limit
    rtt: float  # sample k to its voltage in effect, on the rig's clock [s]; NaN: no answer came in the period
    flags: Flag  # the period's flags, as Sample k + 1 carries them


@dataclass
class SessionReport:
    """What one session did, for the rig's log."""

    peer: Any
    samples: int = 0
    misses: int = 0  # periods the watchdog applied 0 V to
    clamped: int = 0
    garbage: int = 0
    overruns: int = 0
    ended: str = "closed by the controller"
    rtts: list[float] = field(default_factory=list)
    periods: list[Period] = field(default_factory=list)  # with ``RigOptions.record``

    def line(self) -> str:
        rtt = ""
        if self.rtts:
            ordered = sorted(self.rtts)
            rtt = (f", rtt median {ordered[len(ordered) // 2] * 1e3:.3f} ms, max {ordered[-1] * 1e3:.3f} ms")
        return (f"session with {_peer(self.peer)}: {self.samples} samples, {self.misses} deadline misses (0 V), "
                f"{self.clamped} clamped, {self.overruns} overruns, {self.garbage} garbage{rtt}; {self.ended}")


def _peer(peer: Any) -> str:
    if peer is None:
        return "the serial line"
    if isinstance(peer, tuple) and len(peer) >= 2:
        return f"{peer[0]}:{peer[1]}"
    return str(peer)


class _Backlash:
    """A play operator: the measured angle follows the drive's only once the gap of ``width`` is closed."""

    def __init__(self, width: float, start: float) -> None:
        self.half = width / 2.0
        self.out = start

    def __call__(self, q: float) -> float:
        if q > self.out + self.half:
            self.out = q - self.half
        elif q < self.out - self.half:
            self.out = q + self.half
        return self.out


class VirtualRig:
    """The scenario's plant behind the protocol; ``serve`` answers sessions on a link until ``stop()``."""

    def __init__(self, scenario: sim_core.Scenario, options: RigOptions, say: Callable[[str], None],
                 ended: Callable[[SessionReport], None] | None = None) -> None:
        self.scenario = scenario
        self.options = options
        self.say = say
        self.ended = ended  # called with each session's report as it ends
        self.u_max = voltage_limit(scenario)
        self.deadline = scenario.ts if options.deadline is None else options.deadline
        self._random = random.Random(options.seed)
        self._stopped = False
        self.reports: list[SessionReport] = []

    def stop(self) -> None:
        """Make ``serve`` return within its poll interval."""
        self._stopped = True

    # ----------------------------------------------------------------------------------------- the plant

    def _open(self) -> None:
        self.plant = CompiledPlant(self.scenario)
        self._backlash = _Backlash(self.options.backlash, self.plant.q) if self.options.backlash > 0 else None

    def _measure(self) -> float:
        q = self.plant.q
        counts = self.options.encoder_counts
        if counts is not None:
            step = 2.0 * math.pi / counts
            q = step * math.floor(q / step + 0.5)
        if self._backlash is not None:
            q = self._backlash(q)
        return self.plant.measure(q)

    def _clamp(self, u: float) -> tuple[float, bool]:
        v = min(max(u, -self.u_max), self.u_max)
        return v, v != u

    def _limited(self, u: float, flags: Flag, report: SessionReport) -> tuple[float, Flag]:
        """The voltage ``u`` within the rig's limit, and the flags with CLAMPED if it was not (counted)."""
        v, clamped = self._clamp(u)
        if clamped:
            report.clamped += 1
            return v, flags | Flag.CLAMPED
        return v, flags

    def _apply(self, sample: Sample, u: float, rtt: float, flags: Flag, report: SessionReport) -> None:
        """``u`` applied for the period after ``sample``: recorded (``--csv``), the plant stepped, counted."""
        if self.options.record:
            report.periods.append(Period(sample.seq, sample.t, sample.q, u, rtt, flags))
        self.plant.step(u)
        report.samples += 1

    def _delay(self) -> float:
        jitter = self.options.jitter
        return self.options.latency + (self._random.uniform(0.0, jitter) if jitter > 0 else 0.0)

    # -------------------------------------------------------------------------------------------- serving

    def serve(self, link: Link, poll: float = 0.25) -> None:
        """Answer sessions one after the other until ``stop()``; bytes that are not messages are reported and
        ignored, and the rig keeps serving."""
        while not self._stopped:
            got = link.receive(poll)
            if got is None:
                continue
            msg = got.message
            if isinstance(msg, ProtocolError):
                self.say(f"ignored bytes from {_peer(got.peer)}: {msg}")
            elif isinstance(msg, Open):
                self._session(link, got)
            # a Voltage or Close outside a session is a late one of a session that ended: nothing to do

    def _refuses(self, link: Link, got: Received) -> bool:
        """Whether ``got``, an Open, is refused (a sampling time that is not the rig's)."""
        assert isinstance(got.message, Open)
        if got.message.ts != self.scenario.ts:
            why = (f"this rig samples at ts = {self.scenario.ts!r} s, the controller at {got.message.ts!r} s: "
                   "give both the same scenario's ts")
            link.send(Refusal(why), got.peer)
            self.say(f"refused {_peer(got.peer)}: {why}")
            return True
        return False

    def _session(self, link: Link, first: Received) -> None:
        opening: Received | None = first
        while opening is not None and not self._refuses(link, opening):
            self.say(f"session opened by {_peer(opening.peer)}")
            report = SessionReport(opening.peer)
            self._open()
            run = self._lockstep if self.options.lockstep else self._real_time
            opening = run(link, opening.peer, report)  # another Open of the same peer: a new session
            self.reports.append(report)
            if self.ended is not None:  # before the line: whoever reads it finds the record written
                self.ended(report)
            self.say(report.line())

    def _other(self, link: Link, got: Received, peer: Any, report: SessionReport) -> Received | None:
        """Handle what is not this session's Voltage; returns an Open of the session's peer (it starts over)."""
        msg = got.message
        if got.peer != peer:
            if not isinstance(msg, ProtocolError):
                link.send(Refusal(f"busy: a session with {_peer(peer)} is open"), got.peer)
            return None
        if isinstance(msg, ProtocolError):
            if report.garbage == 0:
                self.say(f"ignored bytes from {_peer(got.peer)}: {msg}")
            report.garbage += 1
        elif isinstance(msg, Open):
            report.ended = "opened again by the controller"
            return got
        return None

    def _lockstep(self, link: Link, peer: Any, report: SessionReport) -> Received | None:
        u_applied, rtt, flags = 0.0, math.nan, Flag(0)
        while not self._stopped:
            sample = Sample(self.plant.k, self.plant.t, self._measure(), u_applied, rtt, flags)
            sent = time.monotonic()
            link.send(sample, peer)
            flags = Flag(0)
            end = sent + self.options.timeout
            while True:
                got = link.receive(min(end - time.monotonic(), 0.25))
                if self._stopped:
                    report.ended = "the rig stopped"
                    return None
                if got is None:
                    if time.monotonic() >= end:
                        report.ended = f"no answer to sample {sample.seq} within {self.options.timeout:g} s"
                        return None
                    continue
                msg = got.message
                if got.peer == peer and isinstance(msg, Voltage) and msg.seq == sample.seq:
                    break
                if got.peer == peer and isinstance(msg, Close):
                    return None
                if got.peer == peer and isinstance(msg, ProtocolError):
                    flags |= Flag.GARBAGE
                again = self._other(link, got, peer, report)
                if again is not None:
                    return again
            rtt = time.monotonic() - sent
            report.rtts.append(rtt)
            u_applied, flags = self._limited(msg.u, flags, report)
            self._apply(sample, u_applied, rtt, flags, report)
        report.ended = "the rig stopped"
        return None

    def _real_time(self, link: Link, peer: Any, report: SessionReport) -> Received | None:
        ts = self.scenario.ts
        start = time.monotonic()
        sends: list[tuple[float, int, Sample]] = []  # (when, seq, sample): sent after their delay
        u_applied, rtt, flags = 0.0, math.nan, Flag(0)
        silent_since = start
        while not self._stopped:
            tick = start + self.plant.k * ts
            now = time.monotonic()
            if now - tick > ts / 2:
                flags |= Flag.OVERRUN
                report.overruns += 1
            sample = Sample(self.plant.k, self.plant.t, self._measure(), u_applied, rtt, flags)
            heapq.heappush(sends, (now + self._delay(), sample.seq, sample))
            flags, rtt, answer = Flag(0), math.nan, None
            next_tick = tick + ts
            while True:
                now = time.monotonic()
                while sends and sends[0][0] <= now:
                    link.send(heapq.heappop(sends)[2], peer)
                if now >= next_tick:
                    break
                wake = min(next_tick, sends[0][0]) if sends else next_tick
                got = link.receive(wake - now)
                if got is None:
                    continue
                msg = got.message
                if got.peer == peer and isinstance(msg, Voltage):
                    if msg.seq == sample.seq and answer is None:
                        effect = time.monotonic() + self._delay()
                        rtt = effect - tick
                        report.rtts.append(rtt)
                        if rtt <= self.deadline:
                            answer = msg.u
                            silent_since = effect
                    continue  # an answer to an earlier sample, come too late: dropped
                if got.peer == peer and isinstance(msg, Close):
                    return None
                if got.peer == peer and isinstance(msg, ProtocolError):
                    flags |= Flag.GARBAGE
                again = self._other(link, got, peer, report)
                if again is not None:
                    return again
            if answer is None:
                u_applied = 0.0
                flags |= Flag.WATCHDOG
                report.misses += 1
                if time.monotonic() - silent_since > self.options.timeout:
                    report.ended = f"no answer in time for {self.options.timeout:g} s"
                    return None
            else:
                u_applied, flags = self._limited(answer, flags, report)
            self._apply(sample, u_applied, rtt, flags, report)
        report.ended = "the rig stopped"
        return None


__all__ = ["Period", "RigOptions", "SessionReport", "VirtualRig"]
