"""The runs in the index (``RunRow``) and their files: one Parquet file of signals per run, checkpoint parts of a
running run, and its Rerun recording; runs a stop of the server cut off are recovered at the next start."""

from __future__ import annotations

import builtins
import contextlib
import json
import os
import sqlite3
from collections.abc import Callable, Container, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from dataclasses import fields as dataclass_fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.store.database import Database
from server.store.files import (
    RUN_ID,
    SIGNAL_FILE,
    TEMP_FILE,
    LaneSignals,
    arrow_table,
    write_row_groups,
    write_then_rename,
)

ACTIVE = ("queued", "running", "paused")
FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")
STATUSES = (*ACTIVE, *FINISHED)
Piece = tuple[str, dict[str, NDArray[np.float64]]]  # a lane's next samples: its name, its signals by name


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
    owner: str | None = None  # "teacher", "student:<id>", or None (solo mode)

    def record(self) -> dict[str, Any]:
        """The fields every run has, by name (the values themselves, not copies)."""
        return {name: getattr(self, name) for name in RECORD_FIELDS}


RECORD_FIELDS = tuple(f.name for f in dataclass_fields(RunRecord))


@dataclass(kw_only=True)
class RunRow(RunRecord):
    """One run as the index holds it: its scenario as data and the name of its signal file."""

    scenario: dict[str, Any]
    signals: str | None = None

    @property
    def lane_names(self) -> list[str]:
        """The lanes of its signals: the scenario's, then any other its lane report has (a rig run's rig lane)."""
        names = list(self.scenario.get("lanes", {}))
        return names + [name for name in self.lanes if name not in names]


def _row(r: sqlite3.Row, events: bool = True) -> RunRow:
    return RunRow(
        id=r["id"], created=r["created"], status=r["status"], mode=r["mode"], scenario=json.loads(r["scenario"]),
        preset=r["preset"], realtime_factor=r["realtime_factor"], t=r["t"], lanes=json.loads(r["lanes"]),
        events=json.loads(r["events"]) if events else [], message=r["message"], started=r["started"],
        finished=r["finished"], signals=r["signals"], owner=r["owner"],
    )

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
                self.update(run_id, signals=self.write_signal_pieces(run_id, self._joined(parts, row)))
            self.drop_parts(run_id)
        self.recovered = len(cut)
        return self.recovered

    def _joined(self, parts: builtins.list[str], row: RunRow) -> Iterator[Piece]:
        """The parts' samples lane after lane, a part at a time (never the whole run in memory); a diverged lane
        ends at its divergence, as in a finished run."""
        ts = float(row.scenario.get("ts", 1.0))
        for lane in self.read_part(parts[0]):
            at = (row.lanes.get(lane) or {}).get("diverged_at")
            end = None if at is None else int(round(at / ts)) + 1
            k = 0
            for name in parts:
                if end is not None and k >= end:
                    break
                sig = self.read_part(name)[lane]
                n = len(sig["t"]) if end is None else min(len(sig["t"]), end - k)
                k += n
                yield lane, {key: np.array(arr[:n]) for key, arr in sig.items()}

    # ---------------------------------------------------------------------------------------- index

    def insert(self, row: RunRow) -> None:
        self.db.insert("runs", {
            "id": row.id, "created": row.created, "status": row.status, "mode": row.mode, "preset": row.preset,
            "realtime_factor": row.realtime_factor, "t": row.t, "scenario": json.dumps(row.scenario),
            "lanes": json.dumps(row.lanes), "events": json.dumps(row.events), "message": row.message,
            "owner": row.owner})

    def update(self, run_id: str, **fields: Any) -> None:
        self.db.set_fields("runs", run_id, fields, {"status", "started", "finished", "t", "scenario", "lanes",
                                                    "events", "message", "signals", "realtime_factor"},
                           {"scenario", "lanes", "events"})

    def get(self, run_id: str) -> RunRow | None:
        rows = self.db.read("SELECT * FROM runs WHERE id = ?", (run_id,))
        return _row(rows[0]) if rows else None

    def list(self, status: str | None = None, limit: int = 50, offset: int = 0, events: bool = True,
             unread: Container[str] = (), owners: tuple[str, ...] | None = None
             ) -> tuple[builtins.list[RunRow | str], int]:
        """Runs newest first, optionally of one status, and how many there are in all; with ``events=False``
        their events are left unread (a list does not show them: up to ``max_events`` each). Each row's JSON is
        parsed here: a page of 500 rows takes a second or more, so a server calls it in a thread. The rows of
        ``unread`` ids (those a server has in memory, running) are only their ids; ``owners``: only theirs."""
        rows, total = self.db.page("runs", status, limit, offset, owners)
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
            self.rig_path(run_id).unlink(missing_ok=True)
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

    def rig_path(self, run_id: str) -> Path:
        """Where a rig run's extras per sample are kept once it has ended (``server.services.runs.rig``)."""
        if not RUN_ID.match(run_id):
            raise ValueError(f"run id {run_id!r} is not 16 hex digits")
        return self.signal_dir / f"{run_id}.rig.npy"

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

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                np.save(f, np.array(list(lanes), dtype=str))
                np.save(f, np.array(list(sim_core.SIGNALS), dtype=str))
                np.save(f, block)

        return self._written(name, write)

    def read_part(self, name: str) -> LaneSignals:
        """A checkpoint part's samples (a part an earlier version wrote is Parquet, read as a run's file), as
        views of the file mapped into memory: only what is read of them is read from the disk."""
        if name.endswith(".parquet"):
            return self.read_signals(name)
        lanes, names, block = self._part(name)
        row = {key: names.index(key) for key in sim_core.SIGNALS}
        return {lane: {key: block[i, j] for key, j in row.items()} for i, lane in enumerate(lanes)}

    def part_block(self, name: str) -> NDArray[np.float64]:
        """A checkpoint part's block of shape (lanes, len(SIGNALS), n) as ``write_part`` was given it, mapped into
        memory (a copy of what is read of it, not the whole file, is what it costs)."""
        if name.endswith(".parquet"):
            sig = self.read_signals(name)
            return np.stack([np.stack([lane[key] for key in sim_core.SIGNALS]) for lane in sig.values()])
        return self._part(name)[2]

    def _part(self, name: str) -> tuple[builtins.list[str], builtins.list[str], NDArray[np.float64]]:
        path = self._file(name)
        fmt = np.lib.format
        with open(path, "rb") as f:
            lanes, names = [str(x) for x in np.load(f)], [str(x) for x in np.load(f)]
            version = fmt.read_magic(f)
            header = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, fortran, dtype = header(f)
            offset = f.tell()
        if not all(shape):  # (an empty part: nothing to map)
            return lanes, names, np.zeros(shape, dtype)
        block = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran else "C")
        return lanes, names, block

    def write_signals(self, run_id: str, signals: LaneSignals) -> str:
        """Write one run's signals (tidy long format, the CLI's columns) atomically; returns the file name."""
        import pyarrow.parquet as pq

        table = arrow_table(signals)
        return self._written(f"{run_id}.parquet", lambda tmp: pq.write_table(table, str(tmp)))

    def write_signal_pieces(self, run_id: str, pieces: Iterable[Piece]) -> str:
        """``write_signals`` of the samples given piece by piece, lane after lane (each a lane's next samples, in
        order): the same table in row groups of ``ROW_GROUP`` rows, with no more than one of them in memory."""
        import pyarrow.parquet as pq

        def write(tmp: Path) -> None:
            with pq.ParquetWriter(str(tmp), arrow_table({}).schema) as writer:
                for _ in write_row_groups(writer, pieces):
                    pass

        return self._written(f"{run_id}.parquet", write)

    def _written(self, name: str, write: Callable[[Path], object]) -> str:
        """The file ``name`` written by ``write(tmp)`` to a temporary name and renamed into place; a failure is a
        StorageError naming the data directory. Returns the name."""
        path = self._file(name)
        try:
            write_then_rename(path, path.with_name(f".{name}.{os.getpid()}.tmp"), write)
        except OSError as exc:
            raise self.db.failed(exc) from None
        return name

    def signal_path(self, name: str) -> Path:
        """Where a run's signal file is (to be read piece by piece)."""
        return self._file(name)

    def read_signals(self, name: str, names: Sequence[str] = tuple(sim_core.SIGNALS)) -> LaneSignals:
        """A run's file whole, its signals ``names`` only (the others are not read)."""
        import pyarrow.parquet as pq

        table = pq.read_table(str(self._file(name)), columns=["lane", *names])
        # the lane column as codes into its few names (in the order they first come): no Python object per row
        lanes = table.column("lane").combine_chunks().dictionary_encode()
        codes = lanes.indices.to_numpy(zero_copy_only=False)
        columns = {key: table.column(key).to_numpy() for key in names}
        out: LaneSignals = {}
        for k, lane in enumerate(lanes.dictionary.to_pylist()):
            rows = np.flatnonzero(codes == k)
            if len(rows) and rows[-1] - rows[0] + 1 == len(rows):  # one lane after another, as written: views
                out[str(lane)] = {key: col[rows[0]:rows[-1] + 1] for key, col in columns.items()}
            else:
                out[str(lane)] = {key: col[rows] for key, col in columns.items()}
        return out

