"""The data directory: its SQLite index of runs and sweeps and their files (see ``server.store.runs``)."""

from server.store.runs import (
    ACTIVE,
    COLUMNS,
    FINISHED,
    RUN_ID,
    STATUSES,
    SWEEP_ACTIVE,
    SWEEP_FINISHED,
    SWEEP_STATUSES,
    LaneSignals,
    RunRecord,
    RunRow,
    RunStore,
    Store,
    SweepRow,
    SweepStore,
    arrow_table,
    check_data_dir,
    tidy_columns,
    write_then_rename,
)

__all__ = ["ACTIVE", "COLUMNS", "FINISHED", "RUN_ID", "STATUSES", "SWEEP_ACTIVE", "SWEEP_FINISHED", "SWEEP_STATUSES",
           "LaneSignals", "RunRecord", "RunRow", "RunStore", "Store", "SweepRow", "SweepStore", "arrow_table",
           "check_data_dir", "tidy_columns", "write_then_rename"]
