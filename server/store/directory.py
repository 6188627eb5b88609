"""A data directory: one ``Database`` (connection, lock, transactions) shared by ``RunStore`` (the runs, their
signal files and recordings) and ``SweepStore`` (the sweeps and their tables)."""

from __future__ import annotations

import sqlite3
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from server.errors import StorageError
from server.store.classes import ClassStore
from server.store.database import Database
from server.store.files import _why
from server.store.runs import RunStore
from server.store.sweeps import SweepStore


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
            self.classes = ClassStore(self.db, root)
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
