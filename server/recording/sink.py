"""Rerun recordings of runs: one ``.rrd`` per run with a ready layout (``blueprint``), and optionally a live
stream to a viewer (``live``).

Size: each recorded signal is its own entity, a float64 value and both timelines per sample (the ten
``DEFAULT_SIGNALS`` of each lane and the arm; the bytes per simulated second: ``docs/performance.md``).

Batches: the file gets everything, a live run's chunks and events joined until ``FILE_BATCH_SAMPLES`` samples
are pending (the rest at ``finish``/``close``), then one ``send_columns`` per entity: a call costs much the same
CPU whatever its size, and each adds a chunk header to the file; a viewer streamed live gets each chunk at once.

Deferred (``deferred=True``, a live worker's): a batch's calls (about one per entity, a millisecond each) are
queued, not made, and ``work()`` makes the next one; the live worker makes them in its spare time between two
frames, a command that comes meanwhile first. A batch made at once would hold its worker for tens of
milliseconds, and the batches of runs started together fall due together (a class's 16 runs of a worker: half a
second), the frames and the students' changes waiting behind them.
"""

from __future__ import annotations

import json
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from numpy.typing import NDArray

import sim_core
from server.recording.blueprint import (
    APP_ID,
    ARM_DRAW_L,
    ARM_HZ,
    ARM_SPACING,
    DEFAULT_SIGNALS,
    GROUP_OF,
    LIMIT_COLOR,
    PALETTE,
    SERIES_STYLE,
    default_blueprint,
    entity,
    lane_colors,
    metrics_markdown,
    packed,
    rgba,
    scenario_markdown,
    time_ns_step,
)
from server.recording.live import LiveStream, Op

CHUNK_SAMPLES = 10_000  # samples per send_columns call in write_recording
FILE_BATCH_SAMPLES = 10_000  # a live run's chunks are joined into batches of at least this many for the file
_NAN_AFTER_DIVERGENCE = tuple(s for s in GROUP_OF if s not in ("q_ref", "dq_ref", "ddq_ref"))

Event = tuple[float, str] | Mapping[str, Any]


@dataclass(frozen=True)
class _Piece:
    """A lane's samples ``k`` of one or more chunks: the kept signals and the saturation limits' points."""

    k: NDArray[np.int64]
    signals: dict[str, NDArray[np.float64]]
    limits: tuple[NDArray[np.int64], NDArray[np.float64]] | None

    @staticmethod
    def join(pieces: Sequence[_Piece]) -> _Piece:
        if len(pieces) == 1:
            return pieces[0]
        limits = [p.limits for p in pieces if p.limits is not None]
        return _Piece(np.concatenate([p.k for p in pieces]),
                      {name: np.concatenate([p.signals[name] for p in pieces]) for name in pieces[0].signals},
                      (np.concatenate([lim[0] for lim in limits]), np.concatenate([lim[1] for lim in limits]))
                      if limits else None)


class RecordingSink:
    """The Rerun recording of one run: a file at ``path`` and, with ``grpc_url``, a live stream to a viewer.

    Call ``start(scenario)`` first, then ``log_chunk`` for each chunk in order, ``log_event`` for live
    changes, and ``finish(metrics)`` (or ``close()``) at the end; ``finish`` and ``close`` return warnings
    about the live stream (never raise for it). Usable as a context manager, which closes it.
    Never touches Rerun's global recording, never spawns or serves a viewer.

    Parameters
    ----------
    path : the ``.rrd`` file to write (overwritten; its folder must exist)
    run_id : the recording id
    grpc_url : a viewer or proxy to stream to as well, ``rerun+http://HOST:PORT/proxy``; None for the file only
    live_timeout : [s] the longest ``finish``/``close`` waits for the live stream, and each of its flushes
    signals : the lane signals recorded (``DEFAULT_SIGNALS``; ``tuple(GROUP_OF)`` adds the ``state`` group)
    deferred : queue the file's batches, made a call at a time by ``work()`` (the rest by ``finish``/``close``)
    """

    def __init__(self, path: str | Path, run_id: str, grpc_url: str | None = None, live_timeout: float = 2.0,
                 signals: Sequence[str] = DEFAULT_SIGNALS, deferred: bool = False) -> None:
        unknown = [s for s in signals if s not in GROUP_OF]
        if unknown:
            raise ValueError(f"signals: {', '.join(unknown)} unknown; allowed: {', '.join(GROUP_OF)}")
        self.path = Path(path)
        self.run_id = run_id
        self.signals = tuple(signals)
        self.warnings: list[str] = []
        self._rec = rr.RecordingStream(APP_ID, recording_id=run_id)
        self._rec.set_sinks(rr.FileSink(str(self.path)))
        self._live = LiveStream(grpc_url, run_id, live_timeout) if grpc_url else None
        self._scenario: sim_core.Scenario | None = None
        self._colors: dict[str, str] = {}
        self._lane_index: dict[str, int] = {}
        self._kept = tuple(dict.fromkeys([*self.signals, "q_link", "q_ref"]))  # the arm needs both
        self._pending: list[dict[str, _Piece]] = []  # chunks not yet in the file
        self._pending_samples = 0
        self._pending_events: list[tuple[int, str, str]] = []  # (sample, text, level) not yet in the file
        self._deferred = deferred
        self._queued: deque[Op] = deque()  # the file's calls not yet made (deferred), in order
        self._closed = False

    # ------------------------------------------------------------------------------------------ plumbing

    @property
    def streams_live(self) -> bool:
        """Whether it also streams to a live viewer (which wants each chunk soon; the file wants few, large ones)."""
        return self._live is not None

    @property
    def live_error(self) -> str | None:
        """Why the live stream stopped (the viewer is down, ...), as soon as that is known; None while fine."""
        return None if self._live is None else self._live.error

    @property
    def queued(self) -> int:
        """The file's calls queued and not yet made (``deferred``)."""
        return len(self._queued)

    def work(self) -> bool:
        """Make the file's next queued call (about a millisecond); False when none is queued."""
        if not self._queued:
            return False
        self._queued.popleft()(self._rec)
        return True

    def _drain(self) -> None:
        while self.work():
            pass

    def _emit(self, op: Op) -> None:
        if self._closed:
            raise sim_core.RunStateError(f"the recording of run {self.run_id} is closed")
        self._drain()  # (after what was queued before it)
        op(self._rec)
        if self._live is not None:
            self._live.submit(op)

    def _indexes(self, k: NDArray[np.int64]) -> list[rr.TimeColumn]:
        step = time_ns_step(self._need_scenario().ts)
        return [rr.TimeColumn("time", duration=(k * step).astype("timedelta64[ns]")),
                rr.TimeColumn("sample", sequence=k)]

    def _need_scenario(self) -> sim_core.Scenario:
        if self._scenario is None:
            raise sim_core.RunStateError("RecordingSink.start(scenario) must come first")
        return self._scenario

    # ------------------------------------------------------------------------------------------ logging

    def start(self, scenario: sim_core.Scenario, title: str = "Scenario") -> None:
        """Static content: the scenario document, series styles, arm pivots and the default blueprint."""
        self._scenario = scenario
        self._colors = lane_colors(scenario)
        self._lane_index = {name: i for i, name in enumerate(scenario.lanes)}
        lanes = list(scenario.lanes)
        size = self._arm_length()
        blueprint = default_blueprint(lanes, size)
        doc = scenario_markdown(scenario, title)
        colors = dict(self._colors)
        signals = self.signals
        u_limits = scenario.plant.u_max is not None
        pivots = {name: self._pivot(name) for name in lanes}

        def op(rec: rr.RecordingStream) -> None:
            rec.send_recording_name(f"{scenario.name} {self.run_id}")
            rec.send_blueprint(blueprint, make_active=True, make_default=True)
            rec.log("scenario", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True, strict=True)
            for lane in lanes:
                base = colors[lane]
                for sig in signals:
                    shade, width = SERIES_STYLE.get(sig, (0.0, 1.5))
                    rec.log(entity(lane, sig), rr.SeriesLines(colors=[rgba(base, shade)], widths=[width],
                                                              names=[f"{lane} {sig}"]), static=True, strict=True)
                if u_limits:
                    for name, label in (("u_max", "+u_max"), ("u_min", "-u_max")):
                        rec.log(f"lanes/{lane}/control/{name}",
                                rr.SeriesLines(colors=[rgba(LIMIT_COLOR)], widths=[1.0], names=[f"{lane} {label}"]),
                                static=True, strict=True)
                rec.log(f"lanes/{lane}/arm/pivot",
                        rr.Points2D([pivots[lane]], radii=[0.06 * size], colors=[rgba(base, -0.35)], labels=[lane],
                                    show_labels=True), static=True, strict=True)

        self._emit(op)

    def _arm_length(self) -> float:
        length = self._need_scenario().plant.L
        return length if length > 0 else ARM_DRAW_L

    def _pivot(self, lane: str) -> tuple[float, float]:
        return (self._lane_index.get(lane, 0) * ARM_SPACING * self._arm_length(), 0.0)

    def log_chunk(self, chunk: sim_core.Chunk) -> None:
        """One chunk of every lane with ``send_columns``: all signals, the limits and the decimated arm.

        Samples after a lane diverged (NaN-filled by the engine) are not logged, so a lane has the samples its
        ``LaneResult`` keeps. The live stream gets the chunk at once; the file gets it in batches of at least
        ``FILE_BATCH_SAMPLES`` samples (and the rest at ``finish``/``close``): a ``send_columns`` call costs
        much the same CPU whatever its size, and every call adds a chunk header to the file.
        """
        if self._closed:
            raise sim_core.RunStateError(f"the recording of run {self.run_id} is closed")
        sc = self._need_scenario()
        u_max = sc.plant.u_max
        part: dict[str, _Piece] = {}
        for lane, sig in chunk.signals.items():
            n = len(sig["q"])
            if chunk.status.get(lane) == "diverged":  # the engine NaN-fills the lane's samples after it
                finite = np.zeros(n, dtype=bool)
                for name in _NAN_AFTER_DIVERGENCE:
                    finite |= np.isfinite(sig[name])
                where = np.flatnonzero(finite)
                n = int(where[-1]) + 1 if where.size else 0
            if n == 0:
                continue
            k = chunk.k0 + np.arange(n, dtype=np.int64)
            ends = np.unique(k[[0, -1]])
            # the limits in force for this chunk: two points, so that they follow a retune between chunks
            limits = (ends, np.full(ends.size, u_max)) if u_max is not None else None
            part[lane] = _Piece(k, {name: sig[name][:n] for name in self._kept}, limits)
        if not part:
            return
        if self._live is not None:
            for op in self._chunk_ops(part):
                self._live.submit(op)
        self._pending.append(part)
        self._pending_samples += max(piece.k.size for piece in part.values())
        if self._pending_samples >= FILE_BATCH_SAMPLES:
            self._flush_file()

    def _flush_file(self) -> None:
        """Log the pending chunks to the file, each lane's joined into one ``send_columns`` per entity, and the
        pending events in one call: made now, or queued for ``work`` (``deferred``)."""
        if self._pending_events:
            self._queued.append(self._events_op(self._pending_events))
            self._pending_events = []
        if self._pending:
            lanes: dict[str, list[_Piece]] = {}
            for part in self._pending:
                for lane, piece in part.items():
                    lanes.setdefault(lane, []).append(piece)
            self._pending, self._pending_samples = [], 0
            joined = {lane: _Piece.join(pieces) for lane, pieces in lanes.items()}
            self._queued.extend(self._chunk_ops(joined, per_entity=True))
        if not self._deferred:
            self._drain()

    def _chunk_ops(self, part: Mapping[str, _Piece], per_entity: bool = False) -> list[Op]:
        """The calls that log ``part``: per lane, its signals, limits and arm; ``per_entity``, a call per signal
        (the file's batches, a millisecond each: see ``deferred``), else one for all of a lane's signals."""
        ops: list[Op] = []
        for lane, piece in part.items():
            indexes = self._indexes(piece.k)
            for names in ([(name,) for name in self.signals] if per_entity else [self.signals]):
                ops.append(self._signals_op(lane, piece.signals, indexes, piece.k.size, names))
            if piece.limits is not None:
                ops.append(self._limits_op(lane, *piece.limits))
            arm = self._arm_op(lane, piece.signals, piece.k, piece.k.size)
            if arm is not None:
                ops.append(arm)
        return ops

    def _signals_op(self, lane: str, sig: Mapping[str, NDArray[np.float64]], indexes: list[rr.TimeColumn], n: int,
                    names: Sequence[str]) -> Op:
        columns = {entity(lane, name): np.ascontiguousarray(sig[name][:n], dtype=np.float64) for name in names}

        def op(rec: rr.RecordingStream) -> None:
            for path, values in columns.items():
                rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=values), strict=True)

        return op

    def _limits_op(self, lane: str, k: NDArray[np.int64], values: NDArray[np.float64]) -> Op:
        indexes = self._indexes(k)

        def op(rec: rr.RecordingStream) -> None:
            for name, sign in (("u_max", 1.0), ("u_min", -1.0)):
                rec.send_columns(f"lanes/{lane}/control/{name}", indexes=indexes,
                                 columns=rr.Scalars.columns(scalars=sign * values), strict=True)

        return op

    def _arm_op(self, lane: str, sig: Mapping[str, NDArray[np.float64]], k: NDArray[np.int64], n: int) -> Op | None:
        sc = self._need_scenario()
        stride = max(1, round(1.0 / (ARM_HZ * sc.ts)))
        pick = np.flatnonzero((k % stride == 0) & np.isfinite(sig["q_link"][:n]) & np.isfinite(sig["q_ref"][:n]))
        if pick.size == 0:
            return None
        length = self._arm_length()
        x0, y0 = self._pivot(lane)
        ghost_gain = sc.plant.eta / sc.plant.out_gain

        def strips(angle: NDArray[np.float64]) -> NDArray[np.float32]:
            out = np.empty((angle.size, 2, 2), dtype=np.float32)
            out[:, 0, 0], out[:, 0, 1] = x0, y0
            out[:, 1, 0] = x0 + length * np.sin(angle)
            out[:, 1, 1] = y0 + length * np.cos(angle)  # y down on screen: see recording.blueprint
            return out

        link = strips(sig["q_link"][:n][pick])
        ghost = strips(ghost_gain * sig["q_ref"][:n][pick])
        indexes = self._indexes(k[pick])
        base = self._colors.get(lane, PALETTE[0])
        m = pick.size
        link_colors = np.full(m, packed(rgba(base)), dtype=np.uint32)
        ghost_colors = np.full(m, packed(rgba(base, 0.3, 80)), dtype=np.uint32)

        def op(rec: rr.RecordingStream) -> None:
            rec.send_columns(f"lanes/{lane}/arm/link", indexes=indexes, columns=rr.LineStrips2D.columns(
                strips=link, radii=np.full(m, 0.04 * length, dtype=np.float32), colors=link_colors,
                draw_order=np.full(m, 2.0, dtype=np.float32)), strict=True)
            rec.send_columns(f"lanes/{lane}/arm/reference", indexes=indexes, columns=rr.LineStrips2D.columns(
                strips=ghost, radii=np.full(m, 0.025 * length, dtype=np.float32), colors=ghost_colors,
                draw_order=np.full(m, 1.0, dtype=np.float32)), strict=True)

        return op

    def log_event(self, t: float, text: str, level: str = "INFO", scenario: sim_core.Scenario | None = None) -> None:
        """A text log entry at simulated time ``t`` [s] (snapped to its sample), e.g. a live retune.

        ``scenario``: the scenario in force from then on, if it changed (the saturation limits follow it).
        """
        if self._closed:
            raise sim_core.RunStateError(f"the recording of run {self.run_id} is closed")
        sc = self._need_scenario()
        if scenario is not None:
            self._scenario = scenario
        event = (max(0, round(t / sc.ts)), text, level)
        if self._live is not None:
            self._live.submit(self._events_op([event]))
        self._pending_events.append(event)  # to the file with the next batch of chunks: one call for many

    def _events_op(self, events: Sequence[tuple[int, str, str]]) -> Op:
        indexes = self._indexes(np.array([k for k, _, _ in events], dtype=np.int64))
        texts = [text for _, text, _ in events]
        levels = [level for _, _, level in events]

        def op(rec: rr.RecordingStream) -> None:
            rec.send_columns("events", indexes=indexes, columns=rr.TextLog.columns(text=texts, level=levels),
                             strict=True)

        return op

    def finish(self, metrics: Mapping[str, Mapping[str, float]], message: str = "") -> list[str]:
        """Log the metrics (a static table, and per lane static values) and close; returns warnings."""
        doc = metrics_markdown(metrics, message)
        values = {lane: {m: float(v) for m, v in vals.items()} for lane, vals in metrics.items()}

        def op(rec: rr.RecordingStream) -> None:
            rec.log("metrics", rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN), static=True, strict=True)
            for lane, vals in values.items():
                record = rr.AnyValues()
                for name, value in vals.items():
                    record = record.with_component_from_data(name, [value])
                rec.log(f"lanes/{lane}/metrics", record, static=True, strict=True)

        self._emit(op)
        return self.close()

    def close(self) -> list[str]:
        """Flush and close the file; give the live stream at most ``live_timeout`` s. Returns the warnings."""
        if self._closed:
            return list(self.warnings)
        self._closed = True
        try:
            self._flush_file()
            self._drain()
            self._rec.flush(timeout_sec=120.0)
        finally:
            self._rec.disconnect()
        if self._live is not None:
            self.warnings.extend(self._live.close())
        return list(self.warnings)

    def __enter__(self) -> RecordingSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _event(event: Event) -> tuple[float, str]:
    if isinstance(event, tuple):
        return float(event[0]), str(event[1])
    text = event.get("text")
    if text is None:
        text = "retune " + json.dumps(event.get("overrides", {}), sort_keys=True)
    return float(event["t"]), str(text)


def write_recording(result: sim_core.Result, path: str | Path, run_id: str, events: Iterable[Event] = (),
                    chunk_samples: int = CHUNK_SAMPLES, signals: Sequence[str] = DEFAULT_SIGNALS) -> list[str]:
    """Write a finished result as a recording at ``path``, in chunks of at most ``chunk_samples`` samples.

    ``events``: ``(t, text)`` pairs or ``Run.events`` entries (``{"t", "overrides"}`` or ``{"t", "text"}``),
    logged as text at their simulated time. The scenario document shows ``result.scenario``, which is the
    scenario at the end of the run when it was retuned. Returns warnings (none for a file).
    """
    lanes = {name: lane.signals for name, lane in result.lanes.items()}
    if any(sig is None for sig in lanes.values()):
        raise sim_core.RunStateError("this result kept no signals (simulate_many(..., keep_signals=False))")
    data = {name: sig for name, sig in lanes.items() if sig is not None}
    evs = [_event(e) for e in events]
    title = "Scenario at the end of the run" if evs else "Scenario"
    n_max = max((len(sig["t"]) for sig in data.values()), default=0)
    step = max(1, int(chunk_samples))
    with RecordingSink(path, run_id, signals=signals) as sink:
        sink.start(result.scenario, title)
        for t, text in evs:
            sink.log_event(t, text)
        for k0 in range(0, n_max, step):
            part = {name: {key: arr[k0 : k0 + step] for key, arr in sig.items()}
                    for name, sig in data.items() if len(sig["t"]) > k0}
            first = next(iter(part.values()))
            sink.log_chunk(sim_core.Chunk(k0, first["t"], part, {}))
        statuses = [f"{name}: {lane.message}" for name, lane in result.lanes.items() if lane.message]
        return sink.finish(result.metrics(), result.message or "; ".join(statuses))
