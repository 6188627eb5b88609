"""The files the commands write: a run's signals (CSV, Parquet), its Rerun recording, JSON, a sweep's table.

Every file is written beside its name and renamed into place once whole (``write``): an error or a Ctrl-C
leaves no half-written file. The heavy writers (pyarrow, rerun) are imported where they are used.
"""

from __future__ import annotations

import csv
import json
import os
import secrets
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import CliError

if TYPE_CHECKING:
    import sim_core
    from sim_core import SweepResult


def write(what: str, path: Path, fn: Callable[..., int | None], *args: Any) -> None:
    """``fn(*args, path)`` into a temporary file beside ``path`` (its suffix kept, for writers that go by it),
    renamed into place once whole: an error or a Ctrl-C leaves no half-written file."""
    from ..store import write_then_rename

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = write_then_rename(path, path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}"),
                                 lambda tmp: fn(*args, tmp))
    except OSError as exc:
        raise CliError(f"cannot write {what} {path}: {exc.strerror or exc}") from None
    print(f"wrote {path}" + (f" ({rows} rows)" if rows is not None else ""), file=sys.stderr)


def write_csv(result: sim_core.Result, path: Path) -> int:
    """Tidy long format (``Result.to_columns``), floats at repr precision; returns the number of rows."""
    cols = result.to_columns()
    names = ["lane", "t", *(k for k in cols if k not in ("lane", "t"))]
    columns = [cols[k].tolist() for k in names]
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        writer.writerows(zip(*columns, strict=True))
    return len(columns[0]) if columns else 0


def write_parquet(result: sim_core.Result, path: Path) -> int:
    """The table of ``write_csv`` as Parquet; returns the number of rows."""
    import pyarrow.parquet as pq

    table = result.to_arrow()
    table = table.select(["lane", "t", *(k for k in table.column_names if k not in ("lane", "t"))])
    pq.write_table(table, str(path))
    return int(table.num_rows)


def write_rrd(result: sim_core.Result, path: Path) -> None:
    """A Rerun recording of the whole result; its recording id is new for every file."""
    from ..recording.sink import write_recording

    write_recording(result, path, secrets.token_hex(8))


def write_json(data: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


def write_sweep_csv(result: SweepResult, path: Path) -> int:
    """A sweep's table, one row per run; returns the number of rows."""
    cols = result.to_columns()
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(cols)
        writer.writerows(zip(*(c.tolist() for c in cols.values()), strict=True))
    return len(result)


def write_sweep_parquet(result: SweepResult, path: Path) -> int:
    """A sweep's table as Parquet; returns the number of rows."""
    import pyarrow.parquet as pq

    pq.write_table(result.to_arrow(), str(path))
    return len(result)
