"""The files of a data directory: the names a run's and a sweep's files may have, the tidy columns of a run's
signals (``pm1r run --csv``) and their Arrow table, and ``write_then_rename``, which leaves no half-written file.

File names come from run ids the server generated (``RUN_ID``), never from request text. A data directory that
cannot be written (read-only, full, gone) is a ``StorageError`` naming it and why (``check_data_dir``).
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.errors import StorageError

T = TypeVar("T")
RUN_ID = re.compile(r"^[0-9a-f]{16}$")
# a run's file, or a checkpoint part (.npy since parts are blocks; Parquet as an earlier version wrote them)
_SIGNALS = r"[0-9a-f]{16}(\.parquet|\.part[0-9]{6}\.(npy|parquet))"
SIGNAL_FILE = re.compile(rf"^{_SIGNALS}$")
# what a write in progress looks like: a signal file's temporary name, a worker's unfinished recording
SWEEP_TEMP_FILE = re.compile(r"^\.[0-9a-f]{16}\.parquet\.[0-9]+\.tmp$")  # a sweep table being written
TEMP_FILE = re.compile(rf"^(\.{_SIGNALS}\.[0-9]+\.tmp|[0-9a-f]{{16}}\.rrd\.tmp)$")
MIN_FREE_BYTES = 1 << 20  # a data directory with less room than this is full
COLUMNS = ("lane", *sim_core.SIGNALS)  # the columns of `pm1r run --csv`

LaneSignals = dict[str, dict[str, NDArray[np.float64]]]


def tidy_columns(signals: LaneSignals) -> dict[str, NDArray[Any]]:
    """One row per lane and sample, the columns of ``pm1r run --csv`` (``COLUMNS``)."""
    cols: dict[str, list[NDArray[Any]]] = {c: [] for c in COLUMNS}
    for lane, sig in signals.items():
        cols["lane"].append(np.full(len(sig["t"]), lane, dtype=object))
        for key in sim_core.SIGNALS:
            cols[key].append(sig[key])
    return {k: (np.concatenate(v) if v else np.array([], dtype=object if k == "lane" else np.float64))
            for k, v in cols.items()}


def arrow_table(signals: LaneSignals) -> Any:
    """``tidy_columns`` as a pyarrow Table (lane as a string column), built column by column: the lane column
    from each lane's name and count, not from a Python string per row."""
    import pyarrow as pa

    names = list(signals)
    counts = [len(sig["t"]) for sig in signals.values()]
    codes = pa.array(np.repeat(np.arange(len(names), dtype=np.int32), counts))
    lane = pa.DictionaryArray.from_arrays(codes, pa.array(names, pa.string())).cast(pa.string())
    cols = {key: (np.concatenate([sig[key] for sig in signals.values()]) if names else np.array([], np.float64))
            for key in sim_core.SIGNALS}
    return pa.table({"lane": lane, **cols})


def arrow_piece(lane: str, sig: dict[str, NDArray[np.float64]]) -> Any:
    """Some samples of one lane as a pyarrow Table of ``arrow_table``'s columns (a piece of a run's file)."""
    import pyarrow as pa

    n = len(sig["t"])
    lane_col = pa.DictionaryArray.from_arrays(pa.array(np.zeros(n, np.int32)), pa.array([lane], pa.string()))
    return pa.table({"lane": lane_col.cast(pa.string()), **{key: sig[key] for key in sim_core.SIGNALS}})


ROW_GROUP = 65_536  # rows per row group of a file written piece by piece (10 MB of samples held, at most)


def write_row_groups(writer: Any, pieces: Iterable[tuple[str, dict[str, NDArray[np.float64]]]]) -> Iterator[int]:
    """Write (lane, samples) pieces to a ``pyarrow.parquet.ParquetWriter`` of ``arrow_table``'s schema in row
    groups of ``ROW_GROUP`` rows, holding at most one row group; yields after each row group written (the rows
    so far), so that a caller may send what was written; the writer is left open."""
    import pyarrow as pa

    held: list[Any] = []
    rows = written = 0
    for lane, sig in pieces:
        held.append(arrow_piece(lane, sig))
        rows += len(sig["t"])
        while rows >= ROW_GROUP:
            table = pa.concat_tables(held)
            writer.write_table(table.slice(0, ROW_GROUP), row_group_size=ROW_GROUP)
            held, rows, written = [table.slice(ROW_GROUP)], rows - ROW_GROUP, written + ROW_GROUP
            yield written
    if rows:
        writer.write_table(pa.concat_tables(held), row_group_size=ROW_GROUP)
        yield written + rows


def write_then_rename(path: Path, tmp: Path, write: Callable[[Path], T]) -> T:
    """``write(tmp)``, then ``tmp`` renamed to ``path``, so that ``path`` is only ever whole: an error (or a
    Ctrl-C) in between removes ``tmp`` and leaves ``path`` as it was. Returns what ``write`` returned."""
    try:
        out = write(tmp)
        os.replace(tmp, path)
        return out
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def _why(exc: BaseException) -> str:
    """The reason in the system's words: 'No space left on device', 'Read-only file system', ..."""
    code = re.search(r"\[errno (\d+)\]", str(exc), re.IGNORECASE)  # pyarrow's OSErrors name it in their text
    if code:
        return os.strerror(int(code.group(1)))
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def check_data_dir(root: Path) -> None:
    """Create ``root`` if needed and make sure a file can be written there and there is room; StorageError
    naming the directory and why not."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = root / f".write-test.{os.getpid()}.tmp"
        try:
            with probe.open("wb") as fh:
                fh.write(b"\0" * 4096)
                fh.flush()
                os.fsync(fh.fileno())
        finally:
            probe.unlink(missing_ok=True)
        st = os.statvfs(root)
    except OSError as exc:
        raise StorageError(f"the data directory {root} cannot be written: {_why(exc)}") from None
    free = st.f_bavail * st.f_frsize
    if free < MIN_FREE_BYTES:
        raise StorageError(f"the data directory {root} is full: {free // 1024} KiB free, at least "
                           f"{MIN_FREE_BYTES // 1024} KiB needed")
