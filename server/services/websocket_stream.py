"""One WebSocket client watching one run: a hello, optionally the history from t = 0, then batched chunk
frames as the run goes, and an end frame before the socket closes with the run's final status.

Frames (JSON text; with ``format=binary`` each chunk is one binary message instead, laid out as in
``server.services.frame_codec``):

- ``{"type": "hello", "run", "status", "mode", "ts", "duration", "lanes", "signals", "every", "history",
  "format", "frame_rate", "events"}``
- ``{"type": "chunk", "seq", "history", "k0", "k1", "t": [...], "lanes": {lane: {signal: [...]}},
  "metrics": {lane: {...}}, "lane_status": {lane: {"status", "diverged_at"}}, "status", "t_reached",
  "events": [...], "dropped": {"frames", "samples"}}`` -- samples k0 .. k1 - 1 (those with k % every == 0);
  ``dropped`` only when this client lagged and lost frames since its last one; nan/inf are null
- with ``px`` and ``window`` (binary only: what a chart of that many pixel columns over that many seconds can
  show, ``server.services.stream_view``) the hello also has ``view`` {"px", "window", "samples"} (``samples`` per
  column, null where the stream sends every sample because a column would be two samples or fewer) and
  ``metric_names``; each chunk holds the columns that were completed by its samples (the last, incomplete one too
  once the run pauses or ends), and with every 6th frame, a frame whose status is not running, and the history,
  the frame's last samples (``last``), the metrics and ``lane_status`` (between, the last column is the latest
  a chart and the arm need); ``events`` only when there are some
- ``{"type": "end", "status", "t_reached", "message", "metrics", "lane_status", "events"}``
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from fastapi import WebSocket, WebSocketDisconnect

from server.services import frame_codec, stream_view
from server.services.frame_codec import Format
from server.services.frame_publisher import End, Frame, Subscriber
from server.services.runs import ActiveRun, RunManager
from server.services.signal_buffer import NAMES, Array
from server.services.signal_export import FileSource, aligned_blocks
from server.store import RunRow
from sim_core.metrics import METRIC_NAMES

HISTORY_VALUES = 200_000  # values per history frame (samples x lanes x signals): one encoding holds the GIL
ENCODE_INLINE = 2_000  # frames of more samples are encoded in a thread
_T = NAMES.index("t")
Block = tuple[Sequence[str], Array]  # some lanes, and their signals: shape (lanes, len(NAMES), samples)
NO_BLOCK: Block = ((), np.zeros((0, len(NAMES), 0)))


@dataclass
class StreamOptions:
    history: bool = False
    every: int = 1
    lanes: Sequence[str] | None = None
    signals: Sequence[str] | None = None
    format: Format = "json"
    px: int | None = None  # with window: the chart's pixel columns and seconds shown (server.services.stream_view)
    window: float | None = None


def options(known: Sequence[str], history: bool, every: int, lanes: str | None, signals: str | None,
            fmt: Format = "json", px: int | None = None, window: float | None = None) -> StreamOptions:
    """Stream options from the query; ValueError naming what is unknown (stream_view.ViewError for a bad view)."""
    chart = stream_view.check(px, window)
    if chart is not None and fmt != "binary":
        raise stream_view.ViewError(f"px = {px}: needs format=binary (a chart's columns are sent as binary chunks)")
    if chart is not None and every != 1:
        raise stream_view.ViewError(f"every = {every} with px: allowed 1 only (a column's extremes take every "
                                    "sample)")
    wanted = [x.strip() for x in lanes.split(",") if x.strip()] if lanes else None
    bad = sorted(set(wanted or ()) - set(known))
    if bad:
        raise ValueError(f"lanes {','.join(bad)}: not in this run ({', '.join(known)})")
    names = [x.strip() for x in signals.split(",") if x.strip()] if signals else None
    bad = [n for n in names or () if n not in NAMES]
    if bad:
        raise ValueError(f"signals {','.join(bad)}: unknown; e.g. t, q, y, u, e, d_hat")
    return StreamOptions(history=history, every=every, lanes=wanted, signals=names, format=fmt, px=px, window=window)


def _number(value: Any) -> float:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else math.nan


def _metrics(lanes: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    metrics = {n: lane.get("metrics", {}) for n, lane in lanes.items()}
    status = {n: {"status": lane.get("status"), "diverged_at": lane.get("diverged_at")} for n, lane in lanes.items()}
    return metrics, status


class Session:
    def __init__(self, ws: WebSocket, opts: StreamOptions, lanes: Sequence[str], ts: float = 1e-3) -> None:
        self.ws = ws
        self.opts = opts
        self.lanes = [lane for lane in lanes if not opts.lanes or lane in opts.lanes]
        wanted = opts.signals or [n for n in NAMES if n != "t"]
        self.rows = [(name, NAMES.index(name)) for name in wanted if name != "t"]
        self.seq = 0
        # samples per history frame: a frame's encoding and its sending hold the loop's thread, so its size is
        # bounded in values, whatever the lanes and signals
        self.piece = max(100, HISTORY_VALUES // max(1, len(self.lanes) * (len(self.rows) + 1)))

        self.view = stream_view.view_for(opts.px, opts.window, ts) \
            if opts.px is not None and opts.window is not None else None
        # what every client watching this run the same way shares: one encoding of a frame per such key (a chart
        # whose columns would be two samples or fewer is sent the exact samples, as a stream without px is)
        self.key: tuple[Any, ...] = (opts.format, tuple(self.lanes), tuple(self.rows), opts.every)
        if self.view is not None:
            self.key += (self.view.samples,)
        self._picks: dict[tuple[str, ...], tuple[list[str], Any]] = {}  # a block's lanes -> what this client takes

    def _pick(self, have: Sequence[str]) -> tuple[list[str], Any]:
        """The lanes of a block with these lanes that this client wants, and the index of their wanted rows."""
        key = tuple(have)
        pick = self._picks.get(key)
        if pick is None:
            lanes = [lane for lane in self.lanes if lane in have]
            rows = [row for _, row in self.rows]
            index = np.ix_([key.index(lane) for lane in lanes], rows) if lanes and rows else None
            pick = self._picks[key] = (lanes, index)
        return pick

    def start(self, k0: int, k1: int, history: bool) -> int:
        """The first sample a chunk of samples k0 .. k1 - 1 reads: a reduced live chunk's columns start before k0,
        and its last samples are sample k1 - 1's even when it has no new one."""
        if self.view is None or history:
            return k0
        return min(k0 // self.view.samples * self.view.samples, max(0, k1 - 1))

    def _view_body(self, k0: int, k1: int, a: int, block: Block, tail: dict[str, Any], *, whole: bool,
                   state: bool) -> frame_codec.Body:
        """Columns of samples a .. k1 - 1 (all of them when ``whole``, else those complete at k1), the last
        samples, and with ``state`` the metrics and lane status."""
        assert self.view is not None
        c = self.view.samples
        have, values = block
        rows = [row for _, row in self.rows]
        m = values.shape[2] if have else 0
        wanted = np.full((len(self.lanes), len(rows), m), np.nan)
        for i, lane in enumerate(self.lanes):
            if lane in have and rows:
                wanted[i] = values[list(have).index(lane)][rows]
        picked = wanted.reshape(len(self.lanes) * len(rows), m)
        end = k1 if whole else max(a, k1 // c * c)
        if end > a and m:
            j0, cols = stream_view.columns(picked[:, :end - a], a, c)
        else:
            j0, cols = a // c, np.zeros((picked.shape[0], 0))
        # the latest samples (the arm, the readouts) with the state only: between, a page reads the last column's
        last = (picked[:, -1] if m else np.full(picked.shape[0], np.nan)) if state else None
        metrics = None
        small = {"status": tail["status"], "t_reached": tail["t_reached"]}
        if tail["events"]:
            small["events"] = tail["events"]
        if state:
            small["lane_status"] = {lane: tail["lane_status"].get(lane) for lane in self.lanes}
            got = tail["metrics"]
            metrics = np.array([[_number(got.get(lane, {}).get(name)) for name in METRIC_NAMES]
                                for lane in self.lanes]).reshape(len(self.lanes), len(METRIC_NAMES))
        return frame_codec.view_body(k0, k1, j0, c, cols, last, metrics, small)

    def _body(self, k0: int, k1: int, block: Block, tail: dict[str, Any]) -> frame_codec.Body:
        names = [name for name, _ in self.rows]
        have, values = block
        if not have:
            return frame_codec.body(self.opts.format, k0, k1, np.zeros(0), [], names, np.zeros((0, 0)), tail)
        lanes, index = self._pick(have)
        first = -k0 % self.opts.every  # the index of the first sample with k % every == 0
        wanted = values[:, :, first::self.opts.every]
        t = wanted[0, _T]
        # one indexing of the block: the wanted lanes' wanted rows at the wanted samples
        picked = wanted[index].reshape(len(lanes) * len(names), -1) if index is not None else np.zeros((0, len(t)))
        return frame_codec.body(self.opts.format, k0, k1, t, lanes, names, picked, tail)

    async def send_chunk(self, k0: int, k1: int, block: Block, *, history: bool, status: str,
                         t_reached: float, lanes: dict[str, Any], events: list[dict[str, Any]],
                         dropped: dict[str, int] | None = None, frame: Frame | None = None,
                         a: int | None = None, state: bool = True) -> None:
        """Send samples k0 .. k1 - 1 of ``block`` (its lanes, and their (lanes, NAMES, k1 - a) signals from sample
        ``a``, k0 if not given: ``start``); ``frame``: the one published frame they are, whose encoding is shared;
        ``state``: a reduced chunk carries the metrics and lane status."""
        body = frame.encoded.get(self.key) if frame is not None else None
        if body is None:
            metrics, lane_status = _metrics(lanes)
            tail: dict[str, Any] = {"metrics": metrics, "lane_status": lane_status, "status": status,
                                    "t_reached": t_reached, "events": events}
            encode: Any = self._body
            args: tuple[Any, ...] = (k0, k1, block, tail)
            if self.view is not None:
                encode = functools.partial(self._view_body, whole=history or status != "running", state=state)
                args = (k0, k1, k0 if a is None else a, block, tail)
            if k1 - k0 > ENCODE_INLINE:  # a big frame (history) is encoded off the loop
                body = await asyncio.to_thread(encode, *args)
            else:
                body = encode(*args)
            if frame is not None:
                frame.encoded[self.key] = body
        seq = self.seq
        self.seq += 1
        if self.opts.format == "binary":
            await self.ws.send_bytes(frame_codec.binary(body, seq, history, dropped))
        else:
            await self.ws.send_text(frame_codec.text(body, seq, history, dropped))

    async def send_end(self, end: End) -> None:
        metrics, lane_status = _metrics(end.lanes)
        await self.ws.send_text(json.dumps({
            "type": "end", "status": end.status, "t_reached": end.t, "message": end.message, "metrics": metrics,
            "lane_status": lane_status, "events": end.events,
        }, allow_nan=False))
        await self.ws.close(code=1000, reason=end.status)


async def _finished(ws: WebSocket, manager: RunManager, row: RunRow, opts: StreamOptions) -> None:
    session = Session(ws, opts, row.lane_names, float(row.scenario.get("ts", 1e-3)))
    await ws.send_text(json.dumps(_hello(row.id, row.status, row.mode, row.scenario, row.events, row.t, opts,
                                         manager.settings.frame_rate, session, row.lane_names)))
    if opts.history and row.signals:
        # read from the run's file a block of every lane at a time, in a thread: a run of any length costs the
        # server a few pieces of memory, not the run
        source = await asyncio.to_thread(FileSource, manager.store.signal_path(row.signals))
        blocks = aligned_blocks(source, NAMES, session.piece)
        a = 0
        while (found := await asyncio.to_thread(next, blocks, None)) is not None:
            lanes, block = found
            b = a + block.shape[2]
            await session.send_chunk(a, b, (lanes, block), history=True, status=row.status, t_reached=row.t,
                                     lanes=row.lanes, events=[])
            a = b
    await session.send_end(End(row.status, row.t, row.message, row.lanes, row.events))


def _hello(run_id: str, status: str, mode: str, scenario: dict[str, Any], events: list[dict[str, Any]], t: float,
           opts: StreamOptions, frame_rate: float, session: Session, recorded: list[str]) -> dict[str, Any]:
    lanes = [lane for lane in recorded if not opts.lanes or lane in opts.lanes]
    hello = {"type": "hello", "run": run_id, "status": status, "mode": mode, "ts": scenario.get("ts"),
             "duration": scenario.get("duration"), "t_reached": t, "lanes": lanes,
             "signals": ["t", *[n for n in (opts.signals or NAMES) if n != "t"]], "every": opts.every,
             "history": opts.history, "format": opts.format, "frame_rate": frame_rate, "events": events}
    if opts.px is not None:
        hello["view"] = {"px": opts.px, "window": opts.window,
                         "samples": session.view.samples if session.view is not None else None}
        hello["metric_names"] = list(METRIC_NAMES)
    return hello


async def _pump(session: Session, run: ActiveRun, sub: Subscriber, start: int) -> None:
    if session.opts.history:
        for a in range(0, start, session.piece):
            b = min(a + session.piece, start)
            block = await asyncio.to_thread(run.buffer.block, a, b)  # (a copy: off the loop)
            await session.send_chunk(a, b, (run.buffer.lanes, block), history=True, status=run.status, t_reached=run.t,
                                     lanes=run.lanes, events=[])
    while True:
        await sub.wake.wait()
        frames, dropped = sub.take()
        if frames:
            k0, k1 = frames[0].k0, frames[-1].k1
            last = frames[-1]
            events = [e for f in frames for e in f.events]
            # one frame, as a client that keeps up takes them: its encoding is shared with the run's other clients
            shared = last if len(frames) == 1 else None
            a = session.start(k0, k1, history=False)
            samples = (run.buffer.lanes, run.buffer.block(a, k1)) \
                if shared is None or session.key not in shared.encoded else NO_BLOCK
            state = any(f.index % stream_view.STATE_EVERY == 0 for f in frames)
            await session.send_chunk(k0, k1, samples, history=False, status=last.status, t_reached=last.t,
                                     lanes=last.lanes, events=events, dropped=dropped, frame=shared, a=a,
                                     state=state or last.status != "running")
        if sub.end is not None and not sub.frames:
            await session.send_end(sub.end)
            return


async def _drain(ws: WebSocket) -> None:
    """Read (and ignore) what the client sends, so a disconnect is noticed."""
    with contextlib.suppress(WebSocketDisconnect):
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return


async def serve(ws: WebSocket, manager: RunManager, run_id: str, opts: StreamOptions) -> None:
    """Stream one run to one accepted WebSocket until the run ends or the client leaves."""
    run = manager.active.get(run_id)
    if run is None:
        row = manager.store.get(run_id)
        assert row is not None  # the route looked it up
        await _finished(ws, manager, row, opts)
        return
    session = Session(ws, opts, run.buffer.lanes, run.scenario.ts)
    start = run.publisher.published  # history below this sample, frames from it on: same loop step, no gap
    sub = run.publisher.subscribe()
    await ws.send_text(json.dumps(_hello(run.id, run.status, run.mode, run.scenario.to_data(), run.events, run.t,
                                         opts, manager.settings.frame_rate, session, run.buffer.lanes)))
    pump = asyncio.ensure_future(_pump(session, run, sub, start))
    drain = asyncio.ensure_future(_drain(ws))
    try:
        done, _ = await asyncio.wait({pump, drain}, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if task is pump and not task.cancelled():
                exc = task.exception()
                if exc is not None and not isinstance(exc, WebSocketDisconnect | RuntimeError):
                    raise exc
    finally:
        run.publisher.unsubscribe(sub)
        for task in (pump, drain):
            task.cancel()
        await asyncio.gather(pump, drain, return_exceptions=True)
