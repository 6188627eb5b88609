"""Nothing finished is lost: an SQLite index of every run and sweep (stdlib sqlite3, WAL), one Parquet file of
signals per run and one Parquet table per sweep, each written to a temporary name and renamed into place.

``Store`` is a data directory: one ``Database`` (connection, lock, transactions) shared by ``RunStore`` (the
runs, their signal files and recordings) and ``SweepStore`` (the sweeps and their tables).

File names come from run ids the server generated (``RUN_ID``), never from request text. A data directory that
cannot be written (read-only, full, gone) is a ``StorageError`` naming it and why, never a half-written file:
a write that fails removes its temporary file, and a start removes those a crash left behind.
"""

from __future__ import annotations

import builtins
import contextlib
import json
import os
import re
import sqlite3
import threading
from collections.abc import Callable, Container, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from dataclasses import fields as dataclass_fields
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
ACTIVE = ("queued", "running", "paused")
FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")
STATUSES = (*ACTIVE, *FINISHED)
SWEEP_ACTIVE = ("queued", "running")
SWEEP_FINISHED = ("completed", "cancelled", "failed", "interrupted")
SWEEP_STATUSES = (*SWEEP_ACTIVE, *SWEEP_FINISHED)
COLUMNS = ("lane", *sim_core.SIGNALS)  # the columns of `pm1r run --csv`

LaneSignals = dict[str, dict[str, NDArray[np.float64]]]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    created TEXT NOT NULL,
    started TEXT,
    finished TEXT,
    status TEXT NOT NULL,
    mode TEXT NOT NULL,
    preset TEXT,
    realtime_factor REAL,
    t REAL NOT NULL DEFAULT 0,
    scenario TEXT NOT NULL,
    lanes TEXT NOT NULL DEFAULT '{}',
    events TEXT NOT NULL DEFAULT '[]',
    message TEXT NOT NULL DEFAULT '',
    signals TEXT
);
CREATE INDEX IF NOT EXISTS runs_status ON runs (status, seq);
CREATE TABLE IF NOT EXISTS sweeps (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    created TEXT NOT NULL,
    started TEXT,
    finished TEXT,
    status TEXT NOT NULL,
    spec TEXT NOT NULL,
    total INTEGER NOT NULL,
    done INTEGER NOT NULL DEFAULT 0,
    elapsed REAL,
    backend TEXT NOT NULL DEFAULT '',
    lanes TEXT NOT NULL DEFAULT '{}',
    message TEXT NOT NULL DEFAULT '',
    results TEXT
);
"""


@dataclass(kw_only=True)
class RunRecord:
    """What the index holds of every run and the run manager of each run it follows (``ActiveRun``)."""

    id: str
    created: str
    status: str
    mode: str
    preset: str | None = None
    realtime_factor: float | None = None
    t: float = 0.0
    lanes: dict[str, Any] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    message: str = ""
    started: str | None = None
    finished: str | None = None

    def record(self) -> dict[str, Any]:
        """The fields every run has, by name (the values themselves, not copies)."""
        return {name: getattr(self, name) for name in RECORD_FIELDS}


RECORD_FIELDS = tuple(f.name for f in dataclass_fields(RunRecord))


@dataclass(kw_only=True)
class RunRow(RunRecord):
    """One run as the index holds it: its scenario as data and the name of its signal file."""

    scenario: dict[str, Any]
    signals: str | None = None


@dataclass
class SweepRow:
    """One sweep as the index holds it: what it is (``spec``), how far it got, and its table's file."""

    id: str
    created: str
    status: str
    spec: dict[str, Any]
    total: int
    done: int = 0
    elapsed: float | None = None
    backend: str = ""
    lanes: dict[str, str] = field(default_factory=dict)
    message: str = ""
    started: str | None = None
    finished: str | None = None
    results: str | None = None


def _sweep_row(r: sqlite3.Row) -> SweepRow:
    return SweepRow(
        id=r["id"], created=r["created"], status=r["status"], spec=json.loads(r["spec"]), total=r["total"],
        done=r["done"], elapsed=r["elapsed"], backend=r["backend"], lanes=json.loads(r["lanes"]),
        message=r["message"], started=r["started"], finished=r["finished"], results=r["results"],
    )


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


def _row(r: sqlite3.Row, events: bool = True) -> RunRow:
    return RunRow(
        id=r["id"], created=r["created"], status=r["status"], mode=r["mode"], scenario=json.loads(r["scenario"]),
        preset=r["preset"], realtime_factor=r["realtime_factor"], t=r["t"], lanes=json.loads(r["lanes"]),
        events=json.loads(r["events"]) if events else [], message=r["message"], started=r["started"],
        finished=r["finished"], signals=r["signals"],
    )


class Database:
    """The one SQLite connection of a data directory, its lock and its transactions: the run and sweep stores
    share it, so one lock orders every statement."""

    def __init__(self, path: Path, root: Path) -> None:
        self.root = root
        self.lock = threading.Lock()
        self.conn = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self.conn.row_factory = sqlite3.Row
        self.journal_mode = str(self.conn.execute("PRAGMA journal_mode=WAL").fetchone()[0])
        self.conn.execute("PRAGMA synchronous=NORMAL")
        self.conn.executescript(_SCHEMA)
        # rows by status, kept with every insert, change of status and delete: ``GET /api/health`` reads them
        # without a query (on the loop, a query waits for the lock that a thread's write may hold)
        self._counts: dict[str, dict[str, int]] = {table: {} for table in ("runs", "sweeps")}
        self._counted: list[tuple[str, str, int]] = []  # a transaction's changes to them, kept once it commits
        for table in self._counts:
            self.recount(table)

    def close(self) -> None:
        with self.lock:
            self.conn.close()

    def failed(self, exc: BaseException) -> StorageError:
        return StorageError(f"the data directory {self.root} cannot be written: {_why(exc)}")

    @contextmanager
    def tx(self) -> Iterator[sqlite3.Connection]:
        with self.lock:
            self._counted.clear()
            try:
                self.conn.execute("BEGIN IMMEDIATE")
                try:
                    yield self.conn
                except BaseException:
                    if self.conn.in_transaction:  # SQLite may have rolled back already (a full disk)
                        self.conn.execute("ROLLBACK")
                    raise
                self.conn.execute("COMMIT")
            except sqlite3.Error as exc:
                if self.conn.in_transaction:
                    self.conn.execute("ROLLBACK")
                raise self.failed(exc) from None
            finally:
                counted, self._counted = self._counted, []
            for table, status, by in counted:  # committed
                counts = self._counts[table]
                counts[status] = counts.get(status, 0) + by

    def read(self, sql: str, args: tuple[Any, ...] = ()) -> list[sqlite3.Row]:
        with self.lock:
            return self.conn.execute(sql, args).fetchall()

    def page(self, table: str, status: str | None, limit: int, offset: int) -> tuple[list[sqlite3.Row], int]:
        """Rows of ``table`` (runs or sweeps) newest first, optionally of one status, and how many in all."""
        where, args = ("WHERE status = ?", (status,)) if status else ("", ())
        with self.lock:
            total = int(self.conn.execute(f"SELECT COUNT(*) FROM {table} {where}", args).fetchone()[0])
            rows = self.conn.execute(
                f"SELECT * FROM {table} {where} ORDER BY seq DESC LIMIT ? OFFSET ?", (*args, limit, offset)
            ).fetchall()
        return rows, total

    def recount(self, table: str) -> None:
        """The counts of ``table`` by status queried again (after a statement that changes many rows)."""
        rows = self.read(f"SELECT status, COUNT(*) FROM {table} GROUP BY status")
        self._counts[table] = {str(r[0]): int(r[1]) for r in rows}

    def counts(self, table: str) -> dict[str, int]:
        """Rows of ``table`` by status, from memory (no query, no lock)."""
        return {k: n for k, n in self._counts[table].copy().items() if n}

    def _count(self, table: str, status: str | None, by: int) -> None:
        """(In a transaction: kept if it commits.)"""
        if status is not None:
            self._counted.append((table, status, by))

    def insert(self, table: str, fields: Mapping[str, Any]) -> None:
        """``INSERT INTO table (field, ...) VALUES (value, ...)``, counted by its status."""
        with self.tx() as db:
            db.execute(f"INSERT INTO {table} ({', '.join(fields)}) VALUES ({', '.join('?' * len(fields))})",
                       tuple(fields.values()))
            self._count(table, fields.get("status"), 1)

    def delete(self, table: str, row_id: str) -> None:
        with self.tx() as db:
            gone = db.execute(f"DELETE FROM {table} WHERE id = ? RETURNING status", (row_id,)).fetchall()
            for r in gone:
                self._count(table, str(r[0]), -1)

    def set_fields(self, table: str, row_id: str, fields: Mapping[str, Any], allowed: set[str],
                   as_json: set[str]) -> None:
        """``UPDATE table SET field = value, ... WHERE id = row_id`` for the ``allowed`` fields given."""
        if not fields or not set(fields) <= allowed:
            raise ValueError(f"update: fields {sorted(fields)} not in {sorted(allowed)}")
        values = [json.dumps(v) if k in as_json else v for k, v in fields.items()]
        with self.tx() as db:
            was = db.execute(f"SELECT status FROM {table} WHERE id = ?", (row_id,)).fetchone() \
                if "status" in fields else None
            db.execute(f"UPDATE {table} SET {', '.join(f'{k} = ?' for k in fields)} WHERE id = ?", (*values, row_id))
            if was is not None:
                self._count(table, str(was[0]), -1)
                self._count(table, str(fields["status"]), 1)


class RunStore:
    """The runs in the index, and their signal files, checkpoint parts and recordings under ``signal_dir``."""

    def __init__(self, db: Database, signal_dir: Path) -> None:
        self.db = db
        self.signal_dir = signal_dir
        self.recovered = 0  # runs found cut off at the start (``recover``)

    def recover(self) -> int:
        """Runs the index still holds as active were cut off by a stop of the server: now ``interrupted``, with
        the signals of their checkpoint parts (if any) joined into the run's file."""
        marks = ",".join("?" * len(ACTIVE))
        cut = [str(r[0]) for r in self.db.read(f"SELECT id FROM runs WHERE status IN ({marks})", ACTIVE)]
        with self.db.tx() as db:
            db.execute(
                "UPDATE runs SET status = 'interrupted', message = 'the server stopped while the run was ' || status "
                f"WHERE status IN ({marks})", ACTIVE,
            )
        self.db.recount("runs")
        for path in self.signal_dir.iterdir():  # writes a stop of the server cut off
            if TEMP_FILE.match(path.name):
                path.unlink(missing_ok=True)
        # the parts of the runs cut off, and of runs whose final row was written but not yet their whole file
        # (a run's status is saved as it ends, its signals after)
        with_parts = {name.split(".part", 1)[0] for name in os.listdir(self.signal_dir)
                      if ".part" in name and SIGNAL_FILE.match(name)}
        for run_id in sorted(set(cut) | with_parts):
            parts = self.parts(run_id)
            row = self.get(run_id)
            if parts and row is not None and row.signals is None:
                self.update(run_id, signals=self.write_signals(run_id, self._join(parts, row)))
            self.drop_parts(run_id)
        self.recovered = len(cut)
        return self.recovered

    def _join(self, parts: builtins.list[str], row: RunRow) -> LaneSignals:
        pieces = [self.read_part(name) for name in parts]
        ts = float(row.scenario.get("ts", 1.0))
        out: LaneSignals = {}
        for lane in pieces[0]:
            sig = {key: np.concatenate([p[lane][key] for p in pieces]) for key in sim_core.SIGNALS}
            at = (row.lanes.get(lane) or {}).get("diverged_at")
            if at is not None:  # a diverged lane ends at its divergence, as in a finished run
                sig = {key: arr[: int(round(at / ts)) + 1] for key, arr in sig.items()}
            out[lane] = sig
        return out

    # ---------------------------------------------------------------------------------------- index

    def insert(self, row: RunRow) -> None:
        self.db.insert("runs", {
            "id": row.id, "created": row.created, "status": row.status, "mode": row.mode, "preset": row.preset,
            "realtime_factor": row.realtime_factor, "t": row.t, "scenario": json.dumps(row.scenario),
            "lanes": json.dumps(row.lanes), "events": json.dumps(row.events), "message": row.message})

    def update(self, run_id: str, **fields: Any) -> None:
        self.db.set_fields("runs", run_id, fields, {"status", "started", "finished", "t", "scenario", "lanes",
                                                    "events", "message", "signals", "realtime_factor"},
                           {"scenario", "lanes", "events"})

    def get(self, run_id: str) -> RunRow | None:
        rows = self.db.read("SELECT * FROM runs WHERE id = ?", (run_id,))
        return _row(rows[0]) if rows else None

    def list(self, status: str | None = None, limit: int = 50, offset: int = 0, events: bool = True,
             unread: Container[str] = ()) -> tuple[builtins.list[RunRow | str], int]:
        """Runs newest first, optionally of one status, and how many there are in all; with ``events=False``
        their events are left unread (a list does not show them: up to ``max_events`` each). Each row's JSON is
        parsed here: a page of 500 rows takes a second or more, so a server calls it in a thread. The rows of
        ``unread`` ids (those a server has in memory, running) are only their ids."""
        rows, total = self.db.page("runs", status, limit, offset)
        return [r["id"] if r["id"] in unread else _row(r, events) for r in rows], total

    def counts(self) -> dict[str, int]:
        return self.db.counts("runs")

    def delete(self, run_id: str) -> None:
        row = self.get(run_id)
        self.db.delete("runs", run_id)
        try:
            if row is not None and row.signals:
                self._file(row.signals).unlink(missing_ok=True)
            self.recording_path(run_id).unlink(missing_ok=True)
            self.drop_parts(run_id)
        except OSError as exc:
            raise self.db.failed(exc) from None

    def state(self) -> Mapping[str, Any]:
        """The index as the health check shows it: where it is, its journal, the runs by status."""
        return {"path": str(self.db.root), "journal_mode": self.db.journal_mode, "runs": self.counts(),
                "recovered_at_start": self.recovered}

    # -------------------------------------------------------------------------------------- signals

    def _file(self, name: str) -> Path:
        if not SIGNAL_FILE.match(name):
            raise ValueError(f"signal file {name!r} is not a run's file")
        return self.signal_dir / name

    def recording_path(self, run_id: str) -> Path:
        """Where a run's Rerun recording is kept (ids are server-made: 16 hex digits)."""
        if not RUN_ID.match(run_id):
            raise ValueError(f"run id {run_id!r} is not 16 hex digits")
        return self.signal_dir / f"{run_id}.rrd"

    def drop_partial_recording(self, run_id: str) -> None:
        """Remove what a worker that died left of a run's recording (it is renamed into place only once complete)."""
        path = self.recording_path(run_id)
        with contextlib.suppress(OSError):
            path.with_suffix(".rrd.tmp").unlink(missing_ok=True)

    def parts(self, run_id: str) -> builtins.list[str]:  # (``list`` is a method here)
        """A running run's checkpoint parts, in order."""
        if not RUN_ID.match(run_id):
            raise ValueError(f"run id {run_id!r}")
        return sorted(p.name for p in self.signal_dir.glob(f"{run_id}.part*") if SIGNAL_FILE.match(p.name))

    def drop_parts(self, run_id: str) -> None:
        try:
            for name in self.parts(run_id):
                self._file(name).unlink(missing_ok=True)
        except OSError as exc:
            raise self.db.failed(exc) from None

    def write_part(self, run_id: str, index: int, lanes: Sequence[str], block: NDArray[np.float64]) -> str:
        """Checkpoint some samples of a running run, so a crash of the server does not lose them: its block of
        shape (lanes, len(SIGNALS), n) as it is, after its lanes' and signals' names, three arrays one after the
        other in a ``.npy`` file (a tenth of the CPU of even plain Parquet, and no zip's checksum: the parts of 32
        live runs were the largest cost of the server; they are removed once the run is saved, and joined into
        the run's file after a crash)."""
        if block.shape[:2] != (len(lanes), len(sim_core.SIGNALS)):
            raise ValueError(f"a part of shape {block.shape} for lanes {list(lanes)}")
        name = f"{run_id}.part{index:06d}.npy"
        path = self._file(name)

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.save(f, np.array(list(lanes), dtype=str))
                np.save(f, np.array(list(sim_core.SIGNALS), dtype=str))
                np.save(f, block)

        try:
            write_then_rename(path, path.with_name(f".{name}.{os.getpid()}.tmp"), write)
        except OSError as exc:
            raise self.db.failed(exc) from None
        return name

    def read_part(self, name: str) -> LaneSignals:
        """A checkpoint part's samples (a part an earlier version wrote is Parquet, read as a run's file)."""
        if name.endswith(".parquet"):
            return self.read_signals(name)
        with open(self._file(name), "rb") as f:
            lanes, names = [str(x) for x in np.load(f)], [str(x) for x in np.load(f)]
            block = np.load(f)
        row = {key: names.index(key) for key in sim_core.SIGNALS}
        return {lane: {key: block[i, j] for key, j in row.items()} for i, lane in enumerate(lanes)}

    def write_signals(self, run_id: str, signals: LaneSignals) -> str:
        """Write one run's signals (tidy long format, the CLI's columns) atomically; returns the file name."""
        import pyarrow.parquet as pq

        name = f"{run_id}.parquet"
        path = self._file(name)
        table = arrow_table(signals)
        try:
            write_then_rename(path, path.with_name(f".{name}.{os.getpid()}.tmp"),
                              lambda tmp: pq.write_table(table, str(tmp)))
        except OSError as exc:
            raise self.db.failed(exc) from None
        return name

    def read_signals(self, name: str) -> LaneSignals:
        import pyarrow.parquet as pq

        table = pq.read_table(str(self._file(name)))
        # the lane column as codes into its few names (in the order they first come): no Python object per row
        lanes = table.column("lane").combine_chunks().dictionary_encode()
        codes = lanes.indices.to_numpy(zero_copy_only=False)
        columns = {key: table.column(key).to_numpy() for key in sim_core.SIGNALS}
        out: LaneSignals = {}
        for k, lane in enumerate(lanes.dictionary.to_pylist()):
            rows = np.flatnonzero(codes == k)
            if len(rows) and rows[-1] - rows[0] + 1 == len(rows):  # one lane after another, as written: views
                out[str(lane)] = {key: col[rows[0]:rows[-1] + 1] for key, col in columns.items()}
            else:
                out[str(lane)] = {key: col[rows] for key, col in columns.items()}
        return out


class SweepStore:
    """The sweeps in the index, and their result tables under ``sweep_dir``."""

    def __init__(self, db: Database, sweep_dir: Path) -> None:
        self.db = db
        self.sweep_dir = sweep_dir
        self.recovered = 0  # sweeps found cut off at the start (``recover``)

    def recover(self) -> int:
        """Sweeps the index still holds as active were cut off by a stop of the server: now ``interrupted``."""
        marks = ",".join("?" * len(SWEEP_ACTIVE))
        with self.db.tx() as db:
            self.recovered = db.execute(
                "UPDATE sweeps SET status = 'interrupted', message = 'the server stopped while the sweep was ' || "
                f"status || ' (' || done || ' of ' || total || ' runs done)' WHERE status IN ({marks})",
                SWEEP_ACTIVE,
            ).rowcount
        self.db.recount("sweeps")
        for path in self.sweep_dir.iterdir():
            if SWEEP_TEMP_FILE.match(path.name):
                path.unlink(missing_ok=True)
        return self.recovered

    def insert(self, row: SweepRow) -> None:
        self.db.insert("sweeps", {
            "id": row.id, "created": row.created, "status": row.status, "spec": json.dumps(row.spec),
            "total": row.total, "done": row.done, "backend": row.backend, "message": row.message})

    def update(self, sweep_id: str, **fields: Any) -> None:
        self.db.set_fields("sweeps", sweep_id, fields, {"status", "started", "finished", "done", "elapsed", "lanes",
                                                        "message", "results"}, {"lanes"})

    def get(self, sweep_id: str) -> SweepRow | None:
        rows = self.db.read("SELECT * FROM sweeps WHERE id = ?", (sweep_id,))
        return _sweep_row(rows[0]) if rows else None

    def list(self, status: str | None = None, limit: int = 50, offset: int = 0
             ) -> tuple[builtins.list[SweepRow], int]:
        """Sweeps newest first, optionally of one status, and how many there are in all."""
        rows, total = self.db.page("sweeps", status, limit, offset)
        return [_sweep_row(r) for r in rows], total

    def counts(self) -> dict[str, int]:
        return self.db.counts("sweeps")

    def delete(self, sweep_id: str) -> None:
        self.db.delete("sweeps", sweep_id)
        self.path(sweep_id).unlink(missing_ok=True)

    def path(self, sweep_id: str) -> Path:
        """Where a sweep's table is kept (ids are server-made: 16 hex digits)."""
        if not RUN_ID.match(sweep_id):
            raise ValueError(f"sweep id {sweep_id!r} is not 16 hex digits")
        return self.sweep_dir / f"{sweep_id}.parquet"

    def write_table(self, sweep_id: str, table: Any) -> str:
        """Write a sweep's table (a pyarrow Table) atomically; returns the file name."""
        import pyarrow.parquet as pq

        path = self.path(sweep_id)
        write_then_rename(path, path.with_name(f".{path.name}.{os.getpid()}.tmp"),
                          lambda tmp: pq.write_table(table, str(tmp)))
        return path.name

    def read_table(self, sweep_id: str) -> Any:
        import pyarrow.parquet as pq

        return pq.read_table(str(self.path(sweep_id)))


class Store:
    """A data directory: one index database with its runs (``runs``) and its sweeps (``sweeps``)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.signal_dir = root / "runs"
        self.sweep_dir = root / "sweeps"
        self.path = root / "index.sqlite3"
        try:
            self.signal_dir.mkdir(parents=True, exist_ok=True)
            self.sweep_dir.mkdir(parents=True, exist_ok=True)
            self.db = Database(self.path, root)
            self.runs = RunStore(self.db, self.signal_dir)
            self.sweeps = SweepStore(self.db, self.sweep_dir)
            self.recovered = self.runs.recover()
            self.recovered_sweeps = self.sweeps.recover()
        except (OSError, sqlite3.Error, StorageError) as exc:
            why = str(exc) if isinstance(exc, StorageError) else f"the data directory {root} cannot be used: " \
                f"{_why(exc)}"
            raise StorageError(why) from None

    @property
    def journal_mode(self) -> str:
        return self.db.journal_mode

    def close(self) -> None:
        self.db.close()

    def state(self) -> Mapping[str, Any]:
        return self.runs.state()
