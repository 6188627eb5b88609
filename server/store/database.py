"""The one SQLite connection of a data directory (stdlib sqlite3, WAL): its schema, lock, transactions and the
rows of each table counted by status."""

from __future__ import annotations

import json
import sqlite3
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from server.errors import StorageError
from server.store.files import _why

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
    signals TEXT,
    owner TEXT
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
    results TEXT,
    owner TEXT
);
CREATE TABLE IF NOT EXISTS classes (
    id TEXT PRIMARY KEY,
    created TEXT NOT NULL,
    name TEXT NOT NULL,
    code TEXT UNIQUE
);
CREATE TABLE IF NOT EXISTS students (
    id TEXT PRIMARY KEY,
    class_id TEXT NOT NULL REFERENCES classes (id),
    created TEXT NOT NULL,
    name TEXT NOT NULL,
    token_sha256 BLOB NOT NULL UNIQUE,
    revoked TEXT
);
CREATE TABLE IF NOT EXISTS progress (
    student_id TEXT NOT NULL REFERENCES students (id),
    lesson_id TEXT NOT NULL,
    opened TEXT NOT NULL,
    updated TEXT NOT NULL,
    step INTEGER NOT NULL DEFAULT 0,
    checks INTEGER NOT NULL DEFAULT 0,
    run_id TEXT,
    passed_at TEXT,
    metrics TEXT NOT NULL DEFAULT '{}',
    PRIMARY KEY (student_id, lesson_id)
);
CREATE TABLE IF NOT EXISTS shares (
    id TEXT PRIMARY KEY,
    run_id TEXT NOT NULL,
    secret_sha256 BLOB NOT NULL UNIQUE,
    created TEXT NOT NULL,
    expires TEXT NOT NULL,
    revoked TEXT,
    owner TEXT
);
CREATE TABLE IF NOT EXISTS class_state (
    class_id TEXT PRIMARY KEY REFERENCES classes (id),
    push TEXT,
    spotlight TEXT,
    locked INTEGER NOT NULL DEFAULT 0
);
"""
# columns added since a data directory was first made: (table, column, type), added to an older index at start
_ADDED = (("runs", "owner", "TEXT"), ("sweeps", "owner", "TEXT"))
_INDEXES = """
CREATE INDEX IF NOT EXISTS runs_owner ON runs (owner, seq);
CREATE INDEX IF NOT EXISTS sweeps_owner ON sweeps (owner, seq);
"""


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
        for table, column, kind in _ADDED:
            have = {str(r[1]) for r in self.conn.execute(f"PRAGMA table_info({table})")}
            if column not in have:
                self.conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
        self.conn.executescript(_INDEXES)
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

    def page(self, table: str, status: str | None, limit: int, offset: int,
             owners: tuple[str, ...] | None = None) -> tuple[list[sqlite3.Row], int]:
        """Rows of ``table`` (runs or sweeps) newest first, optionally of one status and of some owners only, and
        how many in all."""
        conditions: list[str] = []
        args: tuple[Any, ...] = ()
        if status:
            conditions.append("status = ?")
            args += (status,)
        if owners is not None:
            conditions.append(f"owner IN ({', '.join('?' * len(owners))})")
            args += owners
        where = f"WHERE {' AND '.join(conditions)}" if conditions else ""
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
