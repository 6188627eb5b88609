"""Any run's recorded signals, chosen (lanes, decimation, a time window) and encoded as JSON, CSV or Parquet."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence

import numpy as np
import orjson

from server.services.signal_buffer import NAMES, Array
from server.store import COLUMNS, LaneSignals, arrow_table, tidy_columns


def select(signals: LaneSignals, lanes: Sequence[str] | None, every: int, t0: float | None,
           t1: float | None, ts: float) -> LaneSignals:
    """The chosen lanes, every ``every``-th sample (sample index k with k % every == 0), t0 <= t <= t1."""
    out: LaneSignals = {}
    for lane, sig in signals.items():
        if lanes and lane not in lanes:
            continue
        t = sig["t"]
        k = np.rint(t / ts).astype(np.int64)
        mask = k % every == 0
        if t0 is not None:
            mask &= t >= t0
        if t1 is not None:
            mask &= t <= t1
        out[lane] = {name: arr[mask] for name, arr in sig.items()}
    return out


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


SENT = 1 << 20  # bytes of a CSV or Parquet export per piece sent (handing the server 40 MB at once costs the
# loop tens of milliseconds of copies)


def csv_pieces(signals: LaneSignals) -> list[bytes]:
    """The CLI's CSV, one row per lane and sample, floats at repr precision, in pieces of about ``SENT`` bytes
    (written ``CSV_VALUES`` values at a time)."""
    cols = tidy_columns(signals)
    fh = io.StringIO()
    writer = csv.writer(fh)
    writer.writerow(COLUMNS)
    pieces = []
    n, rows = len(cols["lane"]), max(1, CSV_VALUES // len(COLUMNS))
    for a in range(0, n, rows):
        writer.writerows(zip(*(cols[c][a:a + rows].tolist() for c in COLUMNS), strict=True))
        if fh.tell() >= SENT:
            pieces.append(fh.getvalue().encode())
            fh.seek(0)
            fh.truncate()
    pieces.append(fh.getvalue().encode())
    return pieces


def to_csv(signals: LaneSignals) -> str:
    """``csv_pieces`` as one text."""
    return b"".join(csv_pieces(signals)).decode()


def json_array(arr: Array) -> bytes:
    """A float array as JSON text (nan/inf as null), encoded PIECE values at a time."""
    pieces = [orjson.dumps(arr[a:a + PIECE], option=orjson.OPT_SERIALIZE_NUMPY)[1:-1]
              for a in range(0, len(arr), PIECE)]
    return b"[" + b",".join(p for p in pieces if p) + b"]"


def to_parquet(signals: LaneSignals) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(arrow_table(signals), sink)
    return bytes(sink.getvalue().to_pybytes())


MEDIA = {"json": "application/json", "csv": "text/csv", "parquet": "application/vnd.apache.parquet"}


def export(run_id: str, signals: LaneSignals, fmt: str, lanes: Sequence[str] | None, every: int,
           t0: float | None, t1: float | None, ts: float) -> bytes:
    """The chosen signals encoded as ``fmt`` (json, csv or parquet); CPU-bound, so call it off the loop."""
    return b"".join(export_pieces(run_id, signals, fmt, lanes, every, t0, t1, ts))


def export_pieces(run_id: str, signals: LaneSignals, fmt: str, lanes: Sequence[str] | None, every: int,
                  t0: float | None, t1: float | None, ts: float) -> list[bytes]:
    """``export`` in pieces whose concatenation is the answer, a JSON piece per signal of a lane: sent one after
    another, they spare the copies of the whole answer (tens of megabytes, each one C call under the GIL)."""
    chosen = select(signals, lanes, every, t0, t1, ts)
    if fmt == "csv":
        return csv_pieces(chosen)
    if fmt == "parquet":
        data = memoryview(to_parquet(chosen))  # (slices of a memoryview are not copies)
        return [bytes(data[a:a + SENT]) for a in range(0, len(data), SENT)] or [b""]
    # {"run", "every", "columns", "lanes": {lane: {signal: [...]}}}, nan/inf as null
    pieces = [orjson.dumps({"run": run_id, "every": every, "columns": list(NAMES)})[:-1] + b',"lanes":{']
    for i, (lane, sig) in enumerate(chosen.items()):
        pieces.append((b"," if i else b"") + orjson.dumps(lane) + b":{")
        for j, (name, arr) in enumerate(sig.items()):
            pieces.append((b"," if j else b"") + orjson.dumps(name) + b":"
                          + json_array(np.ascontiguousarray(arr, dtype=np.float64)))
        pieces.append(b"}")
    pieces.append(b"}}")
    return pieces
