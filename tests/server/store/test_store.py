"""The run store: SQLite index in WAL mode, Parquet signals written atomically, recovery after a stop."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import sim_core
from server.errors import StorageError
from server.store import COLUMNS, RunRow, Store, arrow_table


def row(run_id: str, status: str = "queued") -> RunRow:
    return RunRow(id=run_id, created="2026-01-01T00:00:00", status=status, mode="batch",
                  scenario=sim_core.preset("C1").to_data(), preset="C1")


def signals() -> dict[str, dict[str, np.ndarray]]:
    result = sim_core.simulate(sim_core.preset("C3", overrides={"duration": 0.2}))
    return {name: dict(lane.signals or {}) for name, lane in result.lanes.items()}


def block(sig: dict[str, dict[str, np.ndarray]]) -> tuple[list[str], np.ndarray]:
    """The lanes and their signals as one (lanes, SIGNALS, n) block, as a live run's buffer holds them."""
    return list(sig), np.stack([[lane[key] for key in sim_core.SIGNALS] for lane in sig.values()])


def test_index_round_trip_newest_first(tmp_path: Path) -> None:
    store = Store(tmp_path)
    assert store.journal_mode == "wal"
    for i in range(5):
        store.runs.insert(row(f"{i:016x}", "completed" if i % 2 else "failed"))
    store.runs.update(f"{1:016x}", t=1.5, lanes={"adrc": {"metrics": {"iae": 1.0}}}, events=[{"t": 0.5}], message="m")
    got = store.runs.get(f"{1:016x}")
    assert got is not None and got.t == 1.5 and got.events == [{"t": 0.5}] and got.message == "m"
    assert got.lanes["adrc"]["metrics"]["iae"] == 1.0 and got.scenario["name"] == "C1"
    rows, total = store.runs.list(limit=2)
    assert total == 5 and [r.id for r in rows] == [f"{4:016x}", f"{3:016x}"]
    rows, total = store.runs.list(status="completed", limit=10, offset=1)
    assert total == 2 and [r.id for r in rows] == [f"{1:016x}"]
    assert store.runs.counts() == {"completed": 2, "failed": 3}
    # the rows a server has in memory (running) come back as their ids alone, their JSON left unread
    rows, total = store.runs.list(limit=3, unread={f"{4:016x}", f"{2:016x}"})
    assert total == 5 and rows[0] == f"{4:016x}" and rows[2] == f"{2:016x}"
    assert isinstance(rows[1], RunRow) and rows[1].scenario["name"] == "C1"
    with pytest.raises(ValueError, match="fields"):
        store.runs.update(f"{1:016x}", id="x")
    store.close()


def test_counts_by_status_follow_every_change_without_a_query(tmp_path: Path) -> None:
    """The counts ``GET /api/health`` shows are kept in memory through inserts, changes of status (and other
    changes), deletes, a failed transaction and a restart's recovery, and equal the index's own count; reading
    them takes no lock (a thread's write may hold it)."""
    store = Store(tmp_path)
    rng = np.random.default_rng(7)
    for i in range(40):
        run_id = f"{i:016x}"
        store.runs.insert(row(run_id, str(rng.choice(["queued", "running"]))))
        if rng.random() < 0.7:
            store.runs.update(run_id, status=str(rng.choice(["completed", "failed", "stopped"])), t=1.0)
        if rng.random() < 0.3:
            store.runs.update(run_id, message="only a message")
        if rng.random() < 0.2:
            store.runs.delete(run_id)
    store.runs.update("ffffffffffffffff", status="completed")  # no such run: nothing counted
    with pytest.raises(StorageError):  # a transaction that fails (the same id again) counts nothing
        store.runs.insert(row(f"{1:016x}", "completed"))
    assert store.runs.counts() == counted_in(store, "runs") and sum(store.runs.counts().values()) > 10
    with store.db.lock:  # held, as a thread's write holds it
        assert store.runs.counts() == counted_in(store, "runs")
    store.close()
    again = Store(tmp_path)  # the active ones are now interrupted
    assert again.recovered > 0 and again.runs.counts() == counted_in(again, "runs")
    assert "queued" not in again.runs.counts() and "running" not in again.runs.counts()
    again.close()


def counted_in(store: Store, table: str) -> dict[str, int]:
    rows = store.db.conn.execute(f"SELECT status, COUNT(*) FROM {table} GROUP BY status").fetchall()
    return {str(r[0]): int(r[1]) for r in rows}


def test_signals_are_written_atomically_and_read_back(tmp_path: Path) -> None:
    store = Store(tmp_path)
    sig = signals()
    name = store.runs.write_signals("00000000000000aa", sig)
    assert name == "00000000000000aa.parquet"
    assert [p.name for p in store.signal_dir.iterdir()] == [name]  # no temporary file left behind
    table = pq.read_table(store.signal_dir / name)
    assert tuple(table.column_names) == COLUMNS
    back = store.runs.read_signals(name)
    assert list(back) == list(sig)
    for lane in sig:
        for key in sim_core.SIGNALS:
            np.testing.assert_array_equal(back[lane][key], sig[lane][key])
    store.close()


def test_file_names_must_be_run_ids(tmp_path: Path) -> None:
    store = Store(tmp_path)
    for bad in ("../index.sqlite3", "x.parquet", "00000000000000aa.csv", "/etc/passwd"):
        with pytest.raises(ValueError, match="not a run's file"):
            store.runs.read_signals(bad)
    with pytest.raises(ValueError):
        store.runs.write_signals("../../escape", signals())
    store.close()


def test_restart_marks_active_runs_interrupted_and_keeps_finished(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000a1", "running"))
    store.runs.insert(row("00000000000000a2", "paused"))
    store.runs.insert(row("00000000000000a3", "queued"))
    store.runs.insert(row("00000000000000a4", "completed"))
    store.runs.update("00000000000000a4", signals=store.runs.write_signals("00000000000000a4", signals()))
    store.close()  # as if the server had died: nothing else is written

    again = Store(tmp_path)
    assert again.recovered == 3
    statuses = {r.id: r.status for r in again.runs.list(limit=10)[0]}
    assert statuses == {"00000000000000a1": "interrupted", "00000000000000a2": "interrupted",
                        "00000000000000a3": "interrupted", "00000000000000a4": "completed"}
    a1 = again.runs.get("00000000000000a1")
    assert a1 is not None and a1.message == "the server stopped while the run was running"
    done = again.runs.get("00000000000000a4")
    assert done is not None and done.signals is not None
    assert set(again.runs.read_signals(done.signals)) == {"adrc", "mfc"}
    again.close()


def test_delete_removes_row_and_file(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000b1", "completed"))
    name = store.runs.write_signals("00000000000000b1", signals())
    store.runs.update("00000000000000b1", signals=name)
    store.runs.delete("00000000000000b1")
    assert store.runs.get("00000000000000b1") is None
    assert not (store.signal_dir / name).exists()
    store.close()


def test_index_is_plain_sqlite(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000c1", "completed"))
    store.close()
    with sqlite3.connect(tmp_path / "index.sqlite3") as db:
        assert db.execute("SELECT id, status FROM runs").fetchall() == [("00000000000000c1", "completed")]
    db.close()


def test_restart_joins_the_checkpoint_parts_of_an_interrupted_run(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000d1", "running"))
    sig = signals()
    lanes, whole = block(sig)
    assert store.runs.write_part("00000000000000d1", 0, lanes, whole[:, :, :120]) == "00000000000000d1.part000000.npy"
    store.runs.write_part("00000000000000d1", 1, lanes, whole[:, :, 120:])
    assert store.runs.parts("00000000000000d1") == ["00000000000000d1.part000000.npy",
                                               "00000000000000d1.part000001.npy"]
    store.close()

    again = Store(tmp_path)
    _assert_joined(again, "00000000000000d1", "interrupted", sig)
    again.close()


def test_restart_joins_checkpoint_parts_an_earlier_version_wrote_as_parquet(tmp_path: Path) -> None:
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000d4", "running"))
    sig = signals()
    first = {lane: {k: v[:120] for k, v in s.items()} for lane, s in sig.items()}
    pq.write_table(arrow_table(first), str(store.signal_dir / "00000000000000d4.part000000.parquet"))
    lanes, whole = block(sig)
    store.runs.write_part("00000000000000d4", 1, lanes, whole[:, :, 120:])
    store.close()

    again = Store(tmp_path)
    _assert_joined(again, "00000000000000d4", "interrupted", sig)
    again.close()


def _assert_joined(store: Store, run_id: str, status: str, sig: dict[str, dict[str, np.ndarray]]) -> None:
    """After a restart: the run is ``status``, with one whole signals file holding ``sig`` and no parts left."""
    got = store.runs.get(run_id)
    assert got is not None and got.status == status and got.signals == f"{run_id}.parquet"
    back = store.runs.read_signals(got.signals)
    assert list(back) == list(sig)
    for lane in sig:
        for key in sim_core.SIGNALS:
            np.testing.assert_array_equal(back[lane][key], sig[lane][key])
    assert store.runs.parts(run_id) == []  # joined, then removed


def test_restart_joins_the_parts_of_a_run_that_ended_before_its_file_was_written(tmp_path: Path) -> None:
    """A run's row takes its final status as the run ends, its signals file after: a stop in between leaves a
    finished row without signals, whose checkpoint parts the next start joins."""
    store = Store(tmp_path)
    store.runs.insert(row("00000000000000d2", "running"))
    sig = signals()
    store.runs.write_part("00000000000000d2", 0, *block(sig))
    store.runs.update("00000000000000d2", status="completed")
    store.runs.insert(row("00000000000000d3", "completed"))  # a finished run with neither parts nor signals
    store.close()

    again = Store(tmp_path)
    _assert_joined(again, "00000000000000d2", "completed", sig)
    other = again.runs.get("00000000000000d3")
    assert other is not None and other.status == "completed" and other.signals is None
    again.close()
