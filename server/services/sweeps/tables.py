"""A sweep's table read back and sent: as JSON columns, CSV or Parquet, in pieces encoded as they are sent, and
as the ``SweepResult`` its grids come from."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
import orjson

from server.services.signal_export import CSV_VALUES, PIECE
from server.services.sweeps.specs import sweep_from_spec
from server.store import SweepRow
from sim_core.sweep import SweepResult

MEDIA = {"json": "application/json", "csv": "text/csv", "parquet": "application/vnd.apache.parquet"}
SENT = 1 << 20  # bytes of an export per piece sent: each is one hop to a thread for the loop


def _gathered(pieces: Iterable[bytes], size: int = SENT) -> Iterator[bytes]:
    """``pieces`` joined into pieces of at least ``size`` bytes (the last may be smaller)."""
    held: list[bytes] = []
    n = 0
    for piece in pieces:
        held.append(piece)
        n += len(piece)
        if n >= size:
            yield b"".join(held)
            held, n = [], 0
    if held:
        yield b"".join(held)


def _csv_pieces(table: Any) -> Iterator[bytes]:
    """A table as CSV, ``CSV_VALUES`` values per ``writerows`` (each float's repr is made under the GIL)."""
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(table.column_names)
    for batch in table.to_batches(max_chunksize=max(1, CSV_VALUES // max(1, table.num_columns))):
        writer.writerows(zip(*batch.to_pydict().values(), strict=True))
        yield out.getvalue().encode()
        out.seek(0)
        out.truncate()
    yield out.getvalue().encode()


def _json_pieces(sweep_id: str, table: Any, limit: int | None, offset: int) -> Iterator[bytes]:
    """``{"id", "rows", "total", "offset", "columns": {name: [...]}}``, ``PIECE`` values per orjson call (one
    call over a whole column would hold the GIL, and so the event loop, for as long as it takes); orjson writes
    nan and inf as null."""
    total = table.num_rows
    table = table.slice(min(offset, total), limit)
    yield orjson.dumps({"id": sweep_id, "rows": table.num_rows, "total": total, "offset": offset})[:-1]
    yield b',"columns":{'
    for i, name in enumerate(table.column_names):
        yield (b"," if i else b"") + orjson.dumps(name) + b":["
        first = True
        for a in range(0, table.num_rows, PIECE):
            piece = orjson.dumps(table.column(name).slice(a, PIECE).to_pylist())[1:-1]
            if piece:
                yield piece if first else b"," + piece
                first = False
        yield b"]"
    yield b"}}"


def _columns(table: Any) -> dict[str, Any]:
    """A table's columns as numpy arrays: numbers as they are, text ``PIECE`` values per conversion (a whole
    table's ``to_pydict`` is one C call that makes a Python object per cell: seconds under the GIL for a million
    rows, with the event loop waiting)."""
    import pyarrow as pa

    out: dict[str, Any] = {}
    for name in table.column_names:
        col = table.column(name)
        if pa.types.is_integer(col.type) or pa.types.is_floating(col.type):
            out[name] = col.to_numpy()
        else:
            pieces = [col.slice(a, PIECE).to_numpy(zero_copy_only=False) for a in range(0, len(col), PIECE)]
            out[name] = np.concatenate(pieces) if pieces else np.array([], dtype=object)
    return out


def encoded(sweep_id: str, table: Any, fmt: str, limit: int | None, offset: int) -> Iterator[bytes]:
    """The table as CSV or as JSON (a page of ``limit`` rows from ``offset`` if asked), in pieces of about
    ``SENT`` bytes."""
    return _gathered(_csv_pieces(table) if fmt == "csv" else _json_pieces(sweep_id, table, limit, offset))


def sent_pieces(data: bytes) -> Iterator[bytes]:
    """A file's bytes (the Parquet table) in pieces of ``SENT`` bytes."""
    return iter([data[a:a + SENT] for a in range(0, len(data), SENT)] or [b""])


def result_of(row: SweepRow, table: Any) -> SweepResult:
    """The ``SweepResult`` of a sweep's row and its table read back."""
    return SweepResult.from_columns(sweep_from_spec(row.spec), _columns(table), row.lanes)
