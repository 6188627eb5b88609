"""A live job one of whose lanes runs against a rig, in a worker process of its own (``RigJob``).

The rig's clock paces it: each sample, the rig's ``Sample`` is received, the lane's readable controller stepped
and its ``Voltage`` sent (``server.rig.drive.RigSession``, as ``pm1r run --rig`` does). About once a frame the
simulated ``sim_core.Run`` of the scenario is advanced by the same samples and one ``Samples`` sent: its block has
the scenario's lanes and one more, ``<lane>_rig``, the rig's (``rig_lane_block``), and its ``RigRows`` the rig's
extras (round trip, flags, the residual y_rig - y_twin against the simulated lane, the voltage the rig applied).

A change (``Patch``) is applied at the same sample to the simulated run and to the rig's controller; ``Stop`` ends
the rig's session (``Close``); the rig's clock cannot pause, so ``Pause``, ``Resume`` and ``Rate`` are refused. A
rig that does not answer, refuses or sends garbage only ends the run ``failed`` with its message; the samples
done so far are kept.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import Future, ThreadPoolExecutor
from multiprocessing.connection import Connection

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.rig.drive import RigError, RigRun, RigSession, connect_session
from server.rig.link import parse_address
from server.workers.job import Job, lane_report
from server.workers.protocol import (
    RIG_ROWS,
    Command,
    Ended,
    Event,
    Exit,
    LaneReport,
    Patch,
    Pause,
    Rate,
    Reply,
    Resume,
    RigRows,
    RigSpec,
    RigSummary,
    Samples,
    Start,
    Stop,
)
from sim_core.metrics import lane_metrics

Array = NDArray[np.float64]
ROW = {name: i for i, name in enumerate(sim_core.SIGNALS)}
LANES_EVERY_S = 0.25  # as a live job's (``server.workers.job``)


def rig_lane(lane: str) -> str:
    """The name of the rig's lane beside the simulated lane ``lane``."""
    return f"{lane}_rig"


def rig_lane_block(reference: Array, rows: dict[str, Array]) -> Array:
    """The rig lane's ``(len(SIGNALS), n)`` rows: t and the reference rows from ``reference`` (a simulated lane's
    block), y = the rig's angle, u, u_cmd, e and d_hat the controller's, q_link = y (the arm where the rig says it
    is); the plant's true state, which a rig does not send, NaN."""
    out = np.full_like(reference, math.nan)
    for name in ("t", "q_ref", "dq_ref", "ddq_ref"):
        out[ROW[name]] = reference[ROW[name]]
    for name in ("y", "u", "u_cmd", "e", "d_hat"):
        out[ROW[name]] = rows[name]
    out[ROW["q_link"]] = rows["y"]
    return out


def rig_metrics(signals: dict[str, Array], done: int, ts: float, settle: float) -> dict[str, float | None]:
    """A rig lane's metrics over its first ``done`` samples, the max-error ones from ``settle`` [s] on (None: not
    finite, as those of the true state that a rig does not send)."""
    if not done:
        return {}
    sig = {k: v[:done] for k, v in signals.items()}  # (rows below ``done`` are written and stay as they are)
    nan = np.full(done, math.nan)
    metrics = lane_metrics(sig["t"], sig["q_ref"], sig["y"], nan, sig["u"], sig["u_cmd"], nan, ts, settle)
    return {k: (v if math.isfinite(v) else None) for k, v in metrics.items()}


def summary(run: RigRun) -> RigSummary:
    """The exchange so far, JSON-safe."""
    rtt = {k: (v if math.isfinite(v) else None) for k, v in run.rtt_summary().items()}
    return {"lane": run.lane, "address": run.address, "samples": run.done, "misses": run.misses, "lost": run.lost,
            "garbage": run.garbage, "rtt_s": rtt}


class RigJob(Job):
    """A live run with one lane against a rig: paced by the rig's clock, one ``Samples`` about once a frame."""

    def __init__(self, job: Start, cmd: Connection, out: Connection) -> None:
        super().__init__(job, cmd, out)
        assert job.rig is not None
        self.spec: RigSpec = job.rig
        self.lane = self.spec.lane
        self.index = list(self.run.scenario.lanes).index(self.lane)
        n = self.run.scenario.n_samples
        self.residual = np.full(n, math.nan)
        self.sent = 0  # the rig's extras sent so far (rows 0 .. sent - 1)
        self.session: RigSession | None = None
        self.error = ""
        self._lanes_at = -math.inf
        self._metrics_pool = ThreadPoolExecutor(1, thread_name_prefix="pm1r-rig-metrics")
        self._metrics_job: Future[dict[str, float | None]] | None = None
        self._metrics: dict[str, float | None] = {}

    # ------------------------------------------------------------------------------------------- commands

    def _take(self) -> None:
        """Handle the commands waiting now, without waiting (the rig's clock does not wait)."""
        try:
            while not self.stopped and self.cmd.poll(0):
                command: Command = self.cmd.recv()
                self._on(command)
        except (EOFError, OSError):  # the server is gone
            self.stopped = self.leaving = True

    def _on(self, command: Command) -> None:
        match command:
            case Exit():
                self.stopped = self.leaving = True
            case Start():
                pass
            case Pause(req=req) | Resume(req=req) | Rate(req=req):
                self._send(Reply(req, ok=False, error="a run against a rig cannot pause or change its pace: the "
                                 "rig's clock paces it", run=self.run_id))
            case Patch(change=change):
                self._flush()  # the simulated lanes brought to the rig's sample: both change at the same one
                if self.session is not None:
                    self.session.retune(change.scenario)
                self.handle(command)
            case Stop():
                self.handle(command)

    # ------------------------------------------------------------------------------------------- samples

    def _rig_metrics(self, session: RigSession, now: bool) -> dict[str, float | None]:
        """The rig lane's metrics over its samples so far: at the end at once; while it runs, as last computed in
        the metrics thread, which is then given the samples there are now. (Over a long run they take tens of
        milliseconds, NumPy's loops without the GIL: the exchange with the rig does not wait for them.)"""
        job = self._metrics_job
        if job is not None and (job.done() or now):
            self._metrics = job.result()
            self._metrics_job = job = None
        args = (session.run.signals, session.k, self.run.scenario.ts, self.run.scenario.settle)
        if now:
            self._metrics = rig_metrics(*args)
        elif job is None:
            self._metrics_job = self._metrics_pool.submit(rig_metrics, *args)
        return self._metrics

    def _lanes(self, session: RigSession, force: bool) -> LaneReport | None:
        now = time.monotonic()
        if not force and now - self._lanes_at < LANES_EVERY_S:
            return None
        self._lanes_at = now
        report = lane_report(self.run)
        status = "completed" if session.k >= self.run.n_total and not self.error else "running"
        report[rig_lane(self.lane)] = {"controller": self.run.scenario.lanes[self.lane].controller,
                                       "status": status, "diverged_at": None,
                                       "metrics": self._rig_metrics(session, force)}
        return report

    def _flush(self, force: bool = False) -> None:
        """The simulated run advanced to the rig's sample, and the ``Samples`` of those samples sent."""
        session = self.session
        if session is None:
            return
        run, k0 = self.run, self.run.k
        m = session.k - k0
        if m <= 0 and session.run.done <= self.sent and not force:
            return
        if m > 0:
            chunk = run.advance(m)
            sim = chunk.block if chunk.block is not None else \
                np.stack([[sig[k] for k in sim_core.SIGNALS] for sig in chunk.signals.values()])
            rows = {k: v[k0:k0 + m] for k, v in session.run.signals.items()}
            mine = rig_lane_block(sim[self.index], rows)
            self.residual[k0:k0 + m] = rows["y"] - sim[self.index, ROW["y"]]
            block = np.concatenate([sim, mine[None]], axis=0)
            self.keep(chunk)
        else:
            block = np.empty((len(run.scenario.lanes) + 1, len(sim_core.SIGNALS), 0))
        done = session.run.done
        sig = session.run.signals
        extras = np.stack([sig["t"][self.sent:done], sig["rtt"][self.sent:done], sig["flags"][self.sent:done],
                           self.residual[self.sent:done], sig["u_rig"][self.sent:done]])
        assert extras.shape[0] == len(RIG_ROWS)
        rig = RigRows(self.sent, extras, summary(session.run))
        self.sent = done
        self._send(Samples(self.run_id, k0, max(m, 0), block, run.t, self._lanes(session, force), rig))
        self._record()

    # ------------------------------------------------------------------------------------------- the loop

    def execute(self) -> None:
        """Run the job to its end (or its stop, or the rig's failure), alone in its worker."""
        self.begin()
        frame = max(1, round(self.frame_s / self.run.scenario.ts))
        try:
            self.session = session = connect_session(self.run.scenario, self.lane, parse_address(self.spec.address),
                                                     self.spec.timeout)
        except RigError as exc:
            self.error = str(exc)
        else:
            try:
                session.open()
                more = True
                while more and not self.stopped:
                    self._take()
                    if self.stopped:
                        break
                    more = session.exchange()
                    if session.k - self.run.k >= frame:
                        self._flush()
                session.close()
            except RigError as exc:
                self.error = str(exc)
            finally:
                session.link.close()
            self.ended_wall = time.time()
            self._flush(force=True)
        end = self.finish()
        if end is None:
            raise SystemExit(0)
        if self.error:
            end = Ended(end.run, "failed", self.error, end.t, end.lanes, end.events, end.wall)
        self._send(end)

    def finish(self) -> Ended | None:
        self._metrics_pool.shutdown(wait=True)
        end = super().finish()
        if end is None or self.session is None:
            return end
        event: Event = {"t": self.run.t, "sample": self.run.k, "rig": summary(self.session.run)}
        lanes = self._lanes(self.session, force=True) or end.lanes
        return Ended(end.run, end.status, end.message, end.t, lanes, [*(end.events or []), event], end.wall)


__all__ = ["RigJob", "rig_lane", "rig_lane_block", "rig_metrics", "summary"]
