"""Nothing finished is lost: an SQLite index of every run and sweep (stdlib sqlite3, WAL), one Parquet file of
signals per run and one Parquet table per sweep, each written to a temporary name and renamed into place.

``Store`` (``directory.py``) is a data directory: one ``Database`` (``database.py``: connection, lock,
transactions) shared by ``RunStore`` (``runs.py``: the runs, their signal files and recordings) and ``SweepStore``
(``sweeps.py``: the sweeps and their tables); ``files.py`` holds the file names, the signals' columns and
``write_then_rename``.

File names come from run ids the server generated (``RUN_ID``), never from request text. A data directory that
cannot be written (read-only, full, gone) is a ``StorageError`` naming it and why, never a half-written file:
a write that fails removes its temporary file, and a start removes those a crash left behind.
"""

from server.store.classes import ClassRow, ClassState, ClassStore, ProgressRow, ShareRow, StudentRow
from server.store.database import Database
from server.store.directory import Store
from server.store.files import (
    COLUMNS,
    ROW_GROUP,
    RUN_ID,
    LaneSignals,
    arrow_piece,
    arrow_table,
    check_data_dir,
    tidy_columns,
    write_row_groups,
    write_then_rename,
)
from server.store.runs import ACTIVE, FINISHED, STATUSES, RunRecord, RunRow, RunStore
from server.store.sweeps import SWEEP_ACTIVE, SWEEP_FINISHED, SWEEP_STATUSES, SweepRow, SweepStore

__all__ = ["ACTIVE", "COLUMNS", "FINISHED", "ROW_GROUP", "RUN_ID", "STATUSES", "SWEEP_ACTIVE", "SWEEP_FINISHED",
           "SWEEP_STATUSES", "ClassRow", "ClassState", "ClassStore", "Database", "LaneSignals", "ProgressRow",
           "RunRecord", "RunRow", "RunStore", "ShareRow", "Store", "StudentRow", "SweepRow", "SweepStore",
           "arrow_piece", "arrow_table", "check_data_dir", "tidy_columns", "write_row_groups", "write_then_rename"]
