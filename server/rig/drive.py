"""A lane's controller driving a rig: ``pm1r run --lane L --rig ADDRESS``.

The lane's readable controller (``sim_core.stepper.lane_controller``) is fed the rig's measured angle and the
scenario's reference at each sample, and answers with its voltage; the rig is paced by its own clock (or by the
answers, in lockstep). Each row of the result describes one sample's period: what the controller saw and
commanded, and what the rig says of it in the next sample (the voltage it applied, the round trip, its flags).
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

import sim_core
from sim_core.batch import sample_inputs, sample_times
from sim_core.controllers import ADRC
from sim_core.controllers.adrc import ADRCController
from sim_core.controllers.mfc import MFCController
from sim_core.controllers.pd import PDController
from sim_core.stepper import lane_controller, retuned_controller, voltage_limit

from .link import Link, RigAddress, connect
from .protocol import Close, Flag, Open, ProtocolError, Refusal, Sample, Voltage

Array = NDArray[np.float64]
T = TypeVar("T")

COLUMNS = {  # the CSV's columns after lane and t, with their units
    "q_ref": "rad", "y": "rad", "e": "rad", "u": "V", "u_cmd": "V", "d_hat": "rad/s^2", "rtt": "s",
    "u_rig": "V", "t_rig": "s", "flags": "1",
}


class RigError(Exception):
    """The rig did not answer, refused, or sent what is not the protocol; ``run`` holds the samples done."""

    def __init__(self, message: str, run: RigRun | None = None) -> None:
        super().__init__(message)
        self.run = run


@dataclass
class RigRun:
    """One lane run against a rig: a row per sample (``COLUMNS``; NaN where the rig said nothing)."""

    scenario: sim_core.Scenario
    lane: str
    address: str
    signals: dict[str, Array]
    done: int = 0  # samples completed
    garbage: int = 0  # datagrams or lines that were no message
    lost: int = 0  # samples the rig sent that never arrived
    first_garbage: str = ""
    wall: float = 0.0  # [s]

    @property
    def misses(self) -> int:
        """Periods the rig's watchdog applied 0 V to: the controller's answer missed its deadline."""
        flags = self.signals["flags"][: self.done]
        return int(np.sum((np.nan_to_num(flags).astype(np.int64) & int(Flag.WATCHDOG)) != 0))

    def rtt_summary(self) -> dict[str, float]:
        """The round trips the rig measured [s]: median, 99th percentile, max (NaN if none)."""
        rtt = self.signals["rtt"][: self.done]
        rtt = rtt[np.isfinite(rtt)]
        if rtt.size == 0:
            return {"median": math.nan, "p99": math.nan, "max": math.nan}
        return {"median": float(np.median(rtt)), "p99": float(np.percentile(rtt, 99)), "max": float(rtt.max())}

    def report(self) -> str:
        """Deadline misses and round trips, in a few lines."""
        sc = self.scenario
        r = self.rtt_summary()
        lines = [
            f"{sc.name}: lane {self.lane} against the rig at {self.address}: {self.done} of {sc.n_samples} samples "
            f"(ts = {sc.ts:g} s) in {self.wall:.3f} s",
            f"deadline misses: {self.misses} (the rig applied 0 V for those periods)",
            f"round trip (sample taken to voltage in effect, the rig's clock): median {r['median'] * 1e3:.3f} ms, "
            f"p99 {r['p99'] * 1e3:.3f} ms, max {r['max'] * 1e3:.3f} ms",
        ]
        if self.lost or self.garbage:
            lines.append(f"lost samples: {self.lost}; ignored garbage: {self.garbage}"
                         + (f" (first: {self.first_garbage})" if self.first_garbage else ""))
        return "\n".join(lines)

    def to_data(self) -> dict[str, Any]:
        """What ``--json`` prints."""
        rtt = {k: None if math.isnan(v) else v for k, v in self.rtt_summary().items()}
        return {"lane": self.lane, "rig": self.address, "samples": self.done, "misses": self.misses, "rtt_s": rtt,
                "lost": self.lost, "garbage": self.garbage, "wall_s": self.wall, "scenario": self.scenario.to_data()}

    def rows(self) -> tuple[list[str], list[list[Any]]]:
        """The CSV's header and rows: ``lane``, ``t``, then ``COLUMNS``."""
        names = ["lane", "t", *COLUMNS]
        cols = [self.signals[k][: self.done].tolist() for k in names[1:]]
        return names, [[self.lane, *row] for row in zip(*cols, strict=True)]


def check_lane(scenario: sim_core.Scenario, lane: str | None, field: str = "--lane") -> str:
    """The lane to run against the rig (``lane``, or the scenario's only one), or ScenarioError naming ``field``
    (the command line's ``--lane``, a request's ``rig.lane =``)."""
    names = list(scenario.lanes)
    if lane is None:
        if len(names) == 1:
            return names[0]
        raise sim_core.ScenarioError(f"--rig runs one lane: name it with --lane (lanes: {', '.join(names)})")
    if lane not in scenario.lanes:
        raise sim_core.ScenarioError(f"{field} {lane!r}: not a lane of {scenario.name} (lanes: {', '.join(names)})")
    cfg = scenario.lanes[lane]
    if not isinstance(cfg, ADRC) and cfg.derivative == "exact":
        where = "" if field == "--lane" else f"{field} {lane!r}: "
        raise sim_core.ScenarioError(
            f"{where}lanes.{lane}.derivative = 'exact': reads the plant's true derivatives, which a rig does not send; "
            "allowed against a rig: 'difference' or 'algebraic'")
    return lane


class _Receiver:
    """Samples from the rig, in order; garbage counted and skipped; silence and refusals are errors."""

    def __init__(self, link: Link, run: RigRun, timeout: float) -> None:
        self.link = link
        self.run = run
        self.timeout = timeout

    def sample(self, after: int) -> Sample:
        """The next sample whose seq is ``after`` or later."""
        end = time.monotonic() + self.timeout
        while True:
            got = self.link.receive(end - time.monotonic())  # (a closed UDP port: ConnectionRefusedError)
            if got is None:
                if time.monotonic() < end:
                    continue
                what = "no sample" if after == 0 else f"no sample after sample {after - 1}"
                extra = "" if not self.run.garbage else (
                    f"; it sent {self.run.garbage} datagrams or lines that are not the rig protocol v1 (the "
                    f"first: {self.run.first_garbage})")
                raise RigError(f"the rig at {self.run.address} sent {what} within {self.timeout:g} s{extra}",
                               self.run)
            msg = got.message
            if isinstance(msg, ProtocolError):
                self.run.garbage += 1
                self.run.first_garbage = self.run.first_garbage or str(msg)
            elif isinstance(msg, Refusal):
                raise RigError(f"the rig at {self.run.address} refused: {msg.message}", self.run)
            elif isinstance(msg, Sample) and msg.seq >= after:
                return msg


class RigSession:
    """The per-sample exchange of a lane's readable controller with a rig, on a link already made: ``open``, then
    ``exchange`` once per sample (receive the rig's ``Sample``, step the controller, send the ``Voltage``) until it
    says the scenario's samples are done, then ``close``. Each exchange writes its row of ``run.signals``; the
    link's failures come out as RigError naming the rig."""

    def __init__(self, scenario: sim_core.Scenario, lane: str, address: RigAddress, link: Link,
                 timeout: float = 2.0) -> None:
        sc = scenario
        self.n = n = sc.n_samples
        self.ref, _dout = sample_inputs(sc, sample_times(0, n, sc.ts))
        signals = {key: np.full(n, math.nan) for key in COLUMNS}
        signals["t"] = sample_times(0, n, sc.ts)
        signals["q_ref"] = self.ref[0].copy()
        self.run = RigRun(sc, lane, str(address), signals)
        self.address = address
        self.link = link
        self.ctrl: ADRCController | MFCController | PDController = lane_controller(sc.lanes[lane], sc.ts)
        self.u_max = voltage_limit(sc)
        self.receiver = _Receiver(link, self.run, timeout)
        self.k = 0  # the next sample the controller answers

    def open(self) -> None:
        self._guarded(lambda: self.link.send(Open(self.run.scenario.ts)))

    def exchange(self) -> bool:
        """One sample: the rig's, the controller's answer to it; False once the rig has said the last period's
        (every row done: nothing more to answer)."""
        return self._guarded(self._exchange)

    def _exchange(self) -> bool:
        run, signals, n = self.run, self.run.signals, self.n
        k = self.k
        s = self.receiver.sample(k)
        if s.seq > 0:  # what the rig says of the period before
            j = min(s.seq, n) - 1
            signals["rtt"][j], signals["u_rig"][j], signals["flags"][j] = s.rtt, s.u, int(s.flags)
            run.done = j + 1
        if s.seq > k:  # samples lost on the way: the controller steps on from the one that came
            run.lost += s.seq - k
            self.k = k = s.seq
        if k >= n:
            return False
        r, dr, ddr = self.ref[:, k]
        u, u_cmd, d_hat = self.ctrl.step(s.q, r, dr, ddr, self.u_max)
        self.link.send(Voltage(k, float(u)))
        signals["y"][k], signals["t_rig"][k] = s.q, s.t
        signals["e"][k] = r - s.q
        signals["u"][k], signals["u_cmd"][k], signals["d_hat"][k] = u, u_cmd, d_hat
        self.k = k + 1
        return True

    def retune(self, scenario: sim_core.Scenario) -> None:
        """The lane of ``scenario`` (the same controller, new settings) from the next sample, its state kept as a
        simulated lane's is (``sim_core.stepper.retuned_controller``)."""
        k = self.k
        u_prev = float(self.run.signals["u"][k - 1]) if k > 0 else 0.0
        self.ctrl = retuned_controller(self.ctrl, scenario.lanes[self.run.lane], scenario.ts,
                                       u_prev, self.run.signals["y"][:k])
        self.u_max = voltage_limit(scenario)
        self.run.scenario = scenario

    def close(self) -> None:
        """End the rig's session (at the last sample answered)."""
        self._guarded(lambda: self.link.send(Close(max(min(self.k, self.n) - 1, 0))))

    def _guarded(self, fn: Callable[[], T]) -> T:
        try:
            return fn()
        except ConnectionRefusedError:
            raise RigError(f"nothing listens at {self.address} (the port is closed: is pm1r rig running there?)",
                           self.run) from None
        except OSError as exc:
            raise RigError(f"the link to the rig at {self.address} failed: {exc.strerror or exc}", self.run) \
                from None


def connect_session(scenario: sim_core.Scenario, lane: str, address: RigAddress, timeout: float = 2.0
                    ) -> RigSession:
    """A session of ``lane`` of ``scenario`` with the rig at ``address`` (RigError if the link cannot be made)."""
    lane = check_lane(scenario, lane)
    try:
        link = connect(address)
    except OSError as exc:
        raise RigError(f"cannot reach the rig at {address}: {exc.strerror or exc}") from None
    return RigSession(scenario, lane, address, link, timeout)


def drive(scenario: sim_core.Scenario, lane: str, address: RigAddress, timeout: float = 2.0) -> RigRun:
    """Run ``lane`` of ``scenario`` against the rig at ``address`` for the scenario's duration.

    RigError if the link cannot be made, the rig refuses, or sends no sample within ``timeout`` seconds."""
    session = connect_session(scenario, lane, address, timeout)
    start = time.monotonic()
    try:
        session.open()
        while session.exchange():
            pass
        session.close()
    except KeyboardInterrupt:  # Ctrl-C: the rig's session ends now, not at its timeout
        session.close()
        raise
    finally:
        session.run.wall = time.monotonic() - start
        session.link.close()
    return session.run


def write_csv(run: RigRun, path: Path) -> int:
    """The run's rows as CSV (floats at repr precision); returns the number of rows."""
    names, rows = run.rows()
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        writer.writerows(rows)
    return len(rows)


__all__ = ["COLUMNS", "RigError", "RigRun", "RigSession", "check_lane", "connect_session", "drive", "write_csv"]
