"""Any run's recorded signals, chosen (lanes, decimation, a time window) and encoded as JSON, CSV or Parquet.

An export is encoded as it is sent, a piece at a time, from a ``Source``: a finished run's Parquet file read row
group by row group, a running run's buffer (its parts on disk and its window in memory), or signals in memory.
Whatever the run's length, an export holds a few pieces of it (``READ`` samples of a lane; a row group of the
Parquet it writes), and at most ``max_concurrent_exports`` are sent at once (``ExportSlots``).
"""

from __future__ import annotations

import asyncio
import csv
import io
import math
import threading
import weakref
from collections.abc import AsyncIterator, Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import orjson

from server.errors import LimitReached
from server.services.signal_buffer import NAMES, READ, Array, SignalBuffer
from server.store import COLUMNS, LaneSignals, arrow_table, write_row_groups


def select(signals: LaneSignals, lanes: Sequence[str] | None, every: int, t0: float | None,
           t1: float | None, ts: float) -> LaneSignals:
    """The chosen lanes, every ``every``-th sample (sample index k with k % every == 0), t0 <= t <= t1."""
    return {lane: {name: arr[_mask(sig["t"], every, t0, t1, ts)] for name, arr in sig.items()}
            for lane, sig in signals.items() if not lanes or lane in lanes}


def _mask(t: Array, every: int, t0: float | None, t1: float | None, ts: float) -> Any:
    mask = np.rint(t / ts).astype(np.int64) % every == 0
    if t0 is not None:
        mask &= t >= t0
    if t1 is not None:
        mask &= t <= t1
    return mask


def floats(arr: Array) -> list[float | None]:
    """JSON-safe list: nan/inf become null."""
    values: list[float | None] = arr.tolist()
    if not np.isfinite(arr).all():
        values = [v if v is not None and math.isfinite(v) else None for v in values]
    return values


def to_json(signals: LaneSignals) -> dict[str, dict[str, list[float | None]]]:
    return {lane: {name: floats(arr) for name, arr in sig.items()} for lane, sig in signals.items()}


# An export runs in a thread, but one C call (json.dumps, tolist, writerows of a whole table) holds the GIL from
# its start to its end, and the event loop waits for it: exports are encoded in pieces of this many values, each
# short enough not to hold the loop up (csv's writer, which writes each float's repr, is slower: fewer values)
PIECE = 20_000
CSV_VALUES = 2_000
SENT = 1 << 20  # bytes of an export per piece sent (handing the server 40 MB at once costs the loop tens of
# milliseconds of copies; each piece is one hop to a thread)


# ------------------------------------------------------------------------------------------------ sources

class Source(Protocol):
    """A run's recorded signals, read a lane at a time, a piece at a time."""

    lanes: list[str]

    def pieces(self, lane: str, names: Sequence[str], t0: float | None = None, t1: float | None = None
               ) -> Iterator[dict[str, Array]]:
        """The lane's samples in order, in pieces: the signals ``names`` of each; pieces wholly outside t0 .. t1
        may be left out (the caller masks the others)."""
        ...


class MemorySource:
    """Signals already in memory."""

    def __init__(self, signals: LaneSignals) -> None:
        self.signals = signals
        self.lanes = list(signals)

    def pieces(self, lane: str, names: Sequence[str], t0: float | None = None, t1: float | None = None
               ) -> Iterator[dict[str, Array]]:
        sig = self.signals[lane]
        n = len(sig["t"])
        for a in range(0, n, READ):
            yield {name: sig[name][a:a + READ] for name in names}


class BufferSource:
    """A running run's samples as they were when it was asked (its first ``n``), from its buffer."""

    def __init__(self, buffer: SignalBuffer, lanes_status: dict[str, Any], ts: float) -> None:
        self.buffer, self.status, self.ts, self.n = buffer, lanes_status, ts, buffer.n
        self.lanes = list(buffer.lanes)

    def pieces(self, lane: str, names: Sequence[str], t0: float | None = None, t1: float | None = None
               ) -> Iterator[dict[str, Array]]:
        # (sample k is at t = k ts: the pieces before t0 are not read, those after t1 not asked for)
        first = 0 if t0 is None else max(0, math.floor(t0 / self.ts) - 1)
        n = self.n if t1 is None else min(self.n, math.ceil(t1 / self.ts) + 2)
        for _, piece in self.buffer.lane_pieces(self.status, self.ts, n, names, only=[lane], first=first):
            yield piece


class FileSource:
    """A run's Parquet file, read row group by row group (a lane's rows are one after another in it: the row
    groups of other lanes, by their statistics, are not read), only the columns asked for."""

    def __init__(self, path: Path) -> None:
        import pyarrow.parquet as pq

        # (no pre-buffering: a row group's pages are read as they are decoded, not the whole row group at once)
        self.file = pq.ParquetFile(str(path), pre_buffer=False, buffer_size=1 << 20)
        meta = self.file.metadata
        schema = meta.schema.to_arrow_schema()
        lane, self._t = schema.get_field_index("lane"), schema.get_field_index("t")
        self.groups: list[tuple[str | None, str | None]] = []  # each row group's first and last lane
        for i in range(meta.num_row_groups):
            stats = meta.row_group(i).column(lane).statistics
            has = stats is not None and stats.has_min_max
            self.groups.append((str(stats.min), str(stats.max)) if has else (None, None))
        self.lanes = self._lanes()

    def _lanes(self) -> list[str]:
        """The lanes in the order they come (one row group's lane column at a time)."""
        out: list[str] = []
        for i, (lo, hi) in enumerate(self.groups):
            if lo is not None and lo == hi:  # (one lane: by its statistics, nothing read)
                found = [lo]
            else:
                found = [str(x) for x in self.file.read_row_group(i, columns=["lane"]).column("lane").unique()
                         .to_pylist()]
            out.extend(name for name in found if name not in out)
        return out

    def pieces(self, lane: str, names: Sequence[str], t0: float | None = None, t1: float | None = None
               ) -> Iterator[dict[str, Array]]:
        import pyarrow.compute as pc

        for i, (lo, hi) in enumerate(self.groups):
            if lo is not None and hi is not None and not lo <= lane <= hi or not self._within(i, t0, t1):
                continue
            alone = lo == hi == lane  # a row group of this lane alone: its lane column is not read
            for batch in self.file.iter_batches(batch_size=READ, row_groups=[i],
                                                columns=list(names) if alone else ["lane", *names]):
                rows = batch if alone else batch.filter(pc.equal(batch.column("lane"), lane))
                if rows.num_rows:
                    yield {name: rows.column(name).to_numpy() for name in names}

    def _within(self, group: int, t0: float | None, t1: float | None) -> bool:
        """Whether row group ``group`` may hold samples with t0 <= t <= t1 (by its statistics of t)."""
        if t0 is None and t1 is None:
            return True
        stats = self.file.metadata.row_group(group).column(self._t).statistics
        if stats is None or not stats.has_min_max:
            return True
        return (t0 is None or stats.max >= t0) and (t1 is None or stats.min <= t1)


def between(source: Source, names: Sequence[str], t0: float | None, t1: float | None) -> LaneSignals:
    """Every lane's signals ``names`` (``names[0]`` must be ``t``) at t0 <= t <= t1, read a piece at a time from
    the pieces that may hold them: what this costs grows with the span asked for, not with the run's length."""
    assert names[0] == "t"
    out: LaneSignals = {}
    for lane in source.lanes:
        kept: list[dict[str, Array]] = []
        for piece in source.pieces(lane, names, t0, t1):
            t = piece["t"]
            mask = np.ones(t.shape, dtype=bool)
            if t0 is not None:
                mask &= t >= t0
            if t1 is not None:
                mask &= t <= t1
            if mask.any():
                kept.append({name: np.asarray(piece[name], dtype=np.float64)[mask] for name in names})
        out[lane] = {name: np.concatenate([p[name] for p in kept]) if kept else np.zeros(0) for name in names}
    return out


def aligned_blocks(source: Source, names: Sequence[str], size: int) -> Iterator[tuple[list[str], Array]]:
    """Every lane's samples together, ``size`` at a time: (lanes, a (lanes, len(names), m) block), m <= size,
    read a piece at a time (a run of any length costs a few pieces of memory). A lane that ended early (it
    diverged) is padded with nan, its times (``names[0]`` must be ``t``) taken from a lane that goes on."""
    assert names[0] == "t"
    lanes = list(source.lanes)
    gens = {lane: source.pieces(lane, names) for lane in lanes}
    held: dict[str, list[Array]] = {lane: [] for lane in lanes}  # each lane's pieces not sent yet, (names, k)
    count = dict.fromkeys(lanes, 0)
    done: set[str] = set()
    while True:
        for lane in lanes:
            while lane not in done and count[lane] < size:
                piece = next(gens[lane], None)
                if piece is None:
                    done.add(lane)
                else:
                    arr = np.stack([np.asarray(piece[name], dtype=np.float64) for name in names])
                    held[lane].append(arr)
                    count[lane] += arr.shape[1]
        m = min(size, max(count.values(), default=0))
        if m == 0:
            return
        taken: dict[str, Array] = {}
        for lane in lanes:
            have = np.concatenate(held[lane], axis=1) if held[lane] else np.zeros((len(names), 0))
            taken[lane], rest = have[:, :m], have[:, m:]
            held[lane], count[lane] = ([rest] if rest.shape[1] else []), rest.shape[1]
        t = next(arr[0] for arr in taken.values() if arr.shape[1] == m)
        block = np.full((len(lanes), len(names), m), np.nan)
        for i, lane in enumerate(lanes):
            block[i, :, :taken[lane].shape[1]] = taken[lane]
            block[i, 0] = t
        yield lanes, block


# ----------------------------------------------------------------------------------------------- encoders

def stream(run_id: str, source: Source, fmt: str, lanes: Sequence[str] | None, every: int, t0: float | None,
           t1: float | None, ts: float) -> Iterator[bytes]:
    """The chosen signals encoded as ``fmt`` (json, csv or parquet), a piece at a time (CPU-bound: call ``next``
    off the loop), each piece about ``SENT`` bytes at most; a JSON piece holds one signal of one lane at most."""
    chosen = [lane for lane in source.lanes if not lanes or lane in lanes]

    def chosen_pieces(lane: str, names: Sequence[str]) -> Iterator[dict[str, Array]]:
        wanted = list(dict.fromkeys(["t", *names]))
        for piece in source.pieces(lane, wanted, t0, t1):
            mask = _mask(piece["t"], every, t0, t1, ts)
            yield {name: piece[name][mask] for name in names}

    if fmt == "csv":
        return _csv(chosen, chosen_pieces)
    if fmt == "parquet":
        return _parquet(chosen, chosen_pieces)
    return _json(run_id, every, chosen, chosen_pieces)


Pieces = Callable[[str, Sequence[str]], Iterator[dict[str, Array]]]


def _csv(lanes: list[str], pieces: Pieces) -> Iterator[bytes]:
    """The CLI's CSV, one row per lane and sample, floats at repr precision (``CSV_VALUES`` values per
    ``writerows``)."""
    fh = io.StringIO()
    writer = csv.writer(fh)
    writer.writerow(COLUMNS)
    rows = max(1, CSV_VALUES // len(COLUMNS))
    for lane in lanes:
        for piece in pieces(lane, NAMES):
            n = len(piece["t"])
            for a in range(0, n, rows):
                b = min(a + rows, n)
                writer.writerows(zip([lane] * (b - a), *(piece[c][a:b].tolist() for c in NAMES), strict=True))
                if fh.tell() >= SENT:
                    yield fh.getvalue().encode()
                    fh.seek(0)
                    fh.truncate()
    yield fh.getvalue().encode()


def json_array(arr: Array) -> bytes:
    """A float array as JSON text (nan/inf as null), encoded PIECE values at a time."""
    return b"[" + b",".join(_json_values(arr)) + b"]"


def _json_values(arr: Array) -> Iterator[bytes]:
    """A float array's values as JSON, PIECE at a time, without the brackets (no empty pieces)."""
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    for a in range(0, len(arr), PIECE):
        yield orjson.dumps(arr[a:a + PIECE], option=orjson.OPT_SERIALIZE_NUMPY)[1:-1]


def _json(run_id: str, every: int, lanes: list[str], pieces: Pieces) -> Iterator[bytes]:
    """{"run", "every", "columns", "lanes": {lane: {signal: [...]}}}, nan/inf as null: each signal of each lane
    read on its own (a Parquet file's column; a buffer's lane), pieces of one signal of one lane."""
    yield orjson.dumps({"run": run_id, "every": every, "columns": list(NAMES)})[:-1] + b',"lanes":{'
    for i, lane in enumerate(lanes):
        yield (b"," if i else b"") + orjson.dumps(lane) + b":{"
        for j, name in enumerate(NAMES):
            held = [(b"," if j else b"") + orjson.dumps(name) + b":["]
            size, first = 0, True
            for piece in pieces(lane, [name]):
                for values in _json_values(piece[name]):
                    held.append(values if first else b"," + values)
                    size += len(values)
                    first = False
                    if size >= SENT:
                        yield b"".join(held)
                        held, size = [], 0
            held.append(b"]")
            yield b"".join(held)
        yield b"}"
    yield b"}}"


class _Sink:
    """A file a Parquet writer writes to: what it is given is taken (``take``) and sent."""

    def __init__(self) -> None:
        self.held: list[bytes] = []
        self.pos = 0
        self.closed = False

    def write(self, data: Any) -> int:
        chunk = bytes(data)
        self.held.append(chunk)
        self.pos += len(chunk)
        return len(chunk)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True

    def take(self) -> Iterator[bytes]:
        """What was written since, in pieces of at most ``SENT`` bytes (each written piece copied once)."""
        held, self.held = self.held, []
        out: list[bytes] = []
        size = 0
        for chunk in held:
            view = memoryview(chunk)  # (slices of a memoryview are not copies)
            for a in range(0, len(chunk), SENT):
                part = view[a:a + SENT]
                if size + len(part) > SENT:
                    yield b"".join(out)
                    out, size = [], 0
                out.append(bytes(part))
                size += len(part)
        if out:
            yield b"".join(out)


def _parquet(lanes: list[str], pieces: Pieces) -> Iterator[bytes]:
    """The tidy table (``arrow_table``'s columns) as Parquet, a row group of ``ROW_GROUP`` rows at a time."""
    import pyarrow.parquet as pq

    sink = _Sink()
    writer = pq.ParquetWriter(sink, arrow_table({}).schema)
    for _ in write_row_groups(writer, ((lane, piece) for lane in lanes for piece in pieces(lane, NAMES))):
        yield from sink.take()
    writer.close()
    yield from sink.take()


def export_pieces(run_id: str, signals: LaneSignals, fmt: str, lanes: Sequence[str] | None, every: int,
                  t0: float | None, t1: float | None, ts: float) -> list[bytes]:
    """``stream`` of signals in memory, every piece."""
    return list(stream(run_id, MemorySource(signals), fmt, lanes, every, t0, t1, ts))


MEDIA = {"json": "application/json", "csv": "text/csv", "parquet": "application/vnd.apache.parquet"}


# ------------------------------------------------------------------------------------ exports at once

class ExportSlots:
    """How many exports are being sent; one more than ``limit`` is refused (429)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.busy = 0
        self._lock = threading.Lock()  # (released in the threads the exports are encoded in)

    def take(self, what: str = "exports of signals are being sent") -> Callable[[], None]:
        """A slot, or LimitReached naming the setting; returns what gives it back (once)."""
        with self._lock:
            if self.busy >= self.limit:
                raise LimitReached(f"limit max_concurrent_exports = {self.limit}: {self.busy} {what}; try again "
                                   "when one is done, or raise PM1R_MAX_CONCURRENT_EXPORTS")
            self.busy += 1
        given = threading.Event()

        def give_back() -> None:
            with self._lock:
                if not given.is_set():
                    given.set()
                    self.busy -= 1

        return give_back


def _release(releases: list[Callable[[], None]]) -> None:
    for release in releases:
        release()


class Export:
    """An export's pieces, encoded as they are asked for, and what it holds (its slot, the running run's parts)
    given back once: when its last piece is sent, when it fails, when the client leaves (``sent``) or when it is
    dropped."""

    def __init__(self, pieces: Iterator[bytes], releases: list[Callable[[], None]]) -> None:
        self._pieces = pieces
        self._done = weakref.finalize(self, _release, releases)

    def __iter__(self) -> Export:
        return self

    def __next__(self) -> bytes:
        try:
            return next(self._pieces)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        self._done()

    async def sent(self) -> AsyncIterator[bytes]:
        """The pieces, each encoded in a thread as it is to be sent; what the export holds is given back however
        it ends: done, failed, or cancelled (the client left)."""
        try:
            while (piece := await asyncio.to_thread(next, self, None)) is not None:
                yield piece
        finally:
            self.close()


__all__ = ["CSV_VALUES", "MEDIA", "PIECE", "SENT", "BufferSource", "Export", "ExportSlots", "FileSource", "between",
           "MemorySource", "Source", "export_pieces", "floats", "json_array", "select", "stream", "to_json"]
