"""The sweeps in the index (``SweepRow``) and their result tables, one Parquet file per sweep."""

from __future__ import annotations

import builtins
import json
import os
import sqlite3
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from server.store.database import Database
from server.store.files import RUN_ID, SWEEP_TEMP_FILE, write_then_rename

SWEEP_ACTIVE = ("queued", "running")
SWEEP_FINISHED = ("completed", "cancelled", "failed", "interrupted")
SWEEP_STATUSES = (*SWEEP_ACTIVE, *SWEEP_FINISHED)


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
    owner: str | None = None  # "teacher", "student:<id>", or None (solo mode)


def _sweep_row(r: sqlite3.Row) -> SweepRow:
    return SweepRow(
        id=r["id"], created=r["created"], status=r["status"], spec=json.loads(r["spec"]), total=r["total"],
        done=r["done"], elapsed=r["elapsed"], backend=r["backend"], lanes=json.loads(r["lanes"]),
        message=r["message"], started=r["started"], finished=r["finished"], results=r["results"], owner=r["owner"],
    )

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
            "total": row.total, "done": row.done, "backend": row.backend, "message": row.message,
            "owner": row.owner})

    def update(self, sweep_id: str, **fields: Any) -> None:
        self.db.set_fields("sweeps", sweep_id, fields, {"status", "started", "finished", "done", "elapsed", "lanes",
                                                        "message", "results"}, {"lanes"})

    def get(self, sweep_id: str) -> SweepRow | None:
        rows = self.db.read("SELECT * FROM sweeps WHERE id = ?", (sweep_id,))
        return _sweep_row(rows[0]) if rows else None

    def list(self, status: str | None = None, limit: int = 50, offset: int = 0,
             owners: tuple[str, ...] | None = None) -> tuple[builtins.list[SweepRow], int]:
        """Sweeps newest first, optionally of one status and of some owners only, and how many there are in all."""
        rows, total = self.db.page("sweeps", status, limit, offset, owners)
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

