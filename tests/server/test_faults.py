"""Faults against a real ``pm1r serve``: a data directory that is read-only or full (on a small tmpfs of its
own), WebSocket clients that leave in the middle of a frame, and the server stopped (SIGTERM) or killed
(SIGKILL) mid-run and started again.

A file system cannot be made read-only under a running server (the kernel refuses while files are open for
writing), so read-only is checked where it can happen: at start-up, and for a worker's recording; a full one is
checked under a running server, which goes through the same path for any write that fails. (A worker killed with
SIGKILL and a Rerun viewer that is down are in test_live.py and recording/test_sink.py.)
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import multiprocessing
import os
import re
import signal
import socket
import sqlite3
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
import uvicorn
from rerun.chunk import RrdReader
from support import DEADLINE_S, FINISHED, Served, free_port, receive_all, served, stitch, wait_for

import sim_core
from server import cli
from server.errors import StorageError
from server.store import Store

COMPLETE_FILE = re.compile(r"^[0-9a-f]{16}(\.parquet|\.part[0-9]{6}\.npy|\.rrd)$")


# ------------------------------------------------------------------------------------------- helpers


def _mount(*args: str) -> None:
    done = subprocess.run(["mount", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise OSError(f"mount {' '.join(args)}: {done.stderr.strip()}")


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    """A 24 MiB tmpfs of its own, to fill up and to make read-only (mounting needs root)."""
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    try:
        if os.geteuid() != 0:
            raise OSError("not root")
        _mount("-t", "tmpfs", "-o", "size=24m,mode=0755", "tmpfs", str(mnt))
    except OSError as exc:
        pytest.fail(f"the data directory fault tests mount a tmpfs, which needs root: {exc}")
    yield mnt
    subprocess.run(["chattr", "-R", "-i", str(mnt)], capture_output=True)
    subprocess.run(["umount", "-l", str(mnt)], check=True)


def fill(fs: Path) -> Path:
    """Write a file until the file system is full; returns it (remove it to make room again)."""
    filler = fs / "filler"
    with filler.open("wb", buffering=0) as fh:
        for size in (1 << 20, 4096, 1):
            try:
                while True:
                    fh.write(b"\0" * size)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
    assert os.statvfs(fs).f_bavail == 0
    return filler


def serve_fails(data_dir: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> str:
    """``pm1r serve`` on ``data_dir`` must refuse with exit code 1 before it serves; returns what it said."""

    def serving(*args: Any, **kw: Any) -> None:
        raise AssertionError("pm1r serve started serving")

    monkeypatch.setattr(uvicorn, "run", serving)
    assert cli.main(["serve", "--port", str(free_port()), "--data-dir", str(data_dir)]) == 1
    return capsys.readouterr().err


def files(data_dir: Path) -> list[str]:
    return sorted(p.name for p in (data_dir / "runs").iterdir())


def no_half_written_files(data_dir: Path, running: tuple[str, ...] = ()) -> None:
    """Every file in the store is complete: no temporary names (but those of runs still running, which write
    their recordings and checkpoints as they go), every Parquet file readable."""
    names = [n for n in files(data_dir) if not any(n.startswith((f".{r}.", f"{r}.rrd.tmp")) for r in running)]
    assert all(COMPLETE_FILE.match(n) for n in names), names
    for name in names:
        if name.endswith(".parquet"):
            with contextlib.suppress(FileNotFoundError):  # a checkpoint part removed since: its run is saved
                pq.read_table(data_dir / "runs" / name)
    assert not [p for p in data_dir.iterdir() if p.name.endswith(".tmp")]


def run_ids(srv: Served) -> list[str]:
    return [r["id"] for r in srv.http.get("/api/runs", params={"limit": 500}).json()["items"]]


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------------------ read-only or full data


def test_serve_refuses_to_start_on_a_read_only_or_full_data_directory(
        small_fs: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    data = small_fs / "data"
    data.mkdir()
    _mount("-o", "remount,ro", str(small_fs))
    said = serve_fails(data, monkeypatch, capsys)
    assert f"the data directory {data} cannot be written: Read-only file system" in said and "not starting" in said
    said = serve_fails(small_fs / "new", monkeypatch, capsys)  # one that would have to be created
    assert f"the data directory {small_fs / 'new'} cannot be written: Read-only file system" in said
    _mount("-o", "remount,rw", str(small_fs))
    filler = fill(small_fs)
    said = serve_fails(data, monkeypatch, capsys)
    assert f"the data directory {data} cannot be written: No space left on device" in said
    filler.unlink()
    assert list(data.iterdir()) == []  # the start-up check leaves nothing behind
    # the app itself (as tests and other servers build it) refuses such a directory in its lifespan too
    _mount("-o", "remount,ro", str(small_fs))
    with pytest.raises(StorageError, match=f"the data directory {small_fs / 'other'} cannot be used: "
                                           "Read-only file system"):
        Store(small_fs / "other")


def test_a_data_directory_that_fills_up_is_a_clear_error_and_nothing_is_lost_or_half_written(small_fs: Path) -> None:
    data = small_fs / "data"
    # without recordings: a recording that cannot be completed is removed, which would free room again (that
    # part is the worker's test below)
    srv = Served(data, small_fs.parent / "server.log", env={"PM1R_RECORD": "false"}).start()
    try:
        done = srv.saved(srv.create(preset="C1", overrides={"duration": 0.3})["id"])
        kept = srv.http.get(f"/api/runs/{done['id']}/signals").json()
        live = srv.create(preset="C1", mode="live", overrides={"duration": 60})
        wait_for(lambda: srv.run(live["id"])["t"] > 0.3, "the live run to be under way")

        # full: a new run is refused, saying where and why, and nothing is created
        filler = fill(small_fs)
        before = run_ids(srv)
        r = srv.http.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.1}})
        assert r.status_code == 503, r.text
        assert r.json()["detail"].startswith(f"the data directory {data} cannot be written: ")
        assert "full" in r.json()["detail"]  # SQLite's words: "database or disk is full"
        assert run_ids(srv) == before
        # a run that ends now cannot be saved: it says so and keeps its signals in memory, served as before
        assert srv.http.post(f"/api/runs/{live['id']}/stop").json()["status"] == "stopped"
        unsaved = wait_for(lambda: "not saved yet" in (r := srv.run(live["id"]))["message"] and r,
                           "the stopped run to say it is not saved")
        assert f"the data directory {data} cannot be written: No space left on device" in unsaved["message"]
        assert unsaved["saved"] is False
        signals = srv.http.get(f"/api/runs/{live['id']}/signals").json()
        assert len(signals["lanes"]["adrc"]["t"]) == round(unsaved["t"] / 0.001)
        no_half_written_files(data)

        # room again: the run is saved (it is tried again every few seconds) as it was, new runs start
        filler.unlink()
        saved = srv.saved(live["id"])
        assert (data / "runs" / f"{live['id']}.parquet").exists() and "not saved" not in saved["message"]
        assert saved["status"] == "stopped" and saved["t"] == unsaved["t"]
        assert srv.http.get(f"/api/runs/{live['id']}/signals").json() == signals
        after = srv.create(preset="C1", overrides={"duration": 0.1})
        assert srv.saved(after["id"])["status"] == "completed"  # (its files are written a moment after it ends)
        assert srv.http.get(f"/api/runs/{done['id']}/signals").json() == kept
        no_half_written_files(data)
    finally:
        srv.stop()


@pytest.mark.parametrize("fault", ["full", "read-only"])
def test_a_recording_that_cannot_be_written_is_removed_and_the_run_goes_on(small_fs: Path, fault: str) -> None:
    from server.workers.job import Job
    from server.workers.protocol import Ended, Samples, Start

    runs = small_fs / "runs"
    runs.mkdir()
    if fault == "full":
        fill(small_fs)
    else:
        _mount("-o", "remount,ro", str(small_fs))
    scenario = sim_core.preset("C1", overrides={"duration": 0.5})
    run_id = "0123456789abcdef"
    cmd_r, cmd_w = multiprocessing.Pipe(duplex=False)
    out_r, out_w = multiprocessing.Pipe(duplex=False)
    got: list[Any] = []
    reader = threading.Thread(target=lambda: got.extend(iter(out_r.recv, None)), daemon=True)
    reader.start()
    Job(Start(run_id, scenario, sim_core.Limits(max_duration=10.0, max_samples=10_000, max_lanes=8), "batch",
               batch_chunk=100, once=True, recording=str(runs / f"{run_id}.rrd")), cmd_r, out_w).execute()
    out_w.send(None)
    reader.join(DEADLINE_S)
    end = got[-1]
    assert isinstance(end, Ended) and end.status == "completed" and end.t == pytest.approx(0.5)
    assert sum(m.n for m in got if isinstance(m, Samples)) == scenario.n_samples
    warnings = [e["warning"] for e in end.events or () if "warning" in e]
    assert len(warnings) == 1 and f"the recording could not be written to {runs}" in warnings[0]
    assert list(runs.iterdir()) == []  # nothing half-written


# ---------------------------------------------------------------------------------- WebSocket clients


def _leave_mid_frame(port: int, run_id: str, read: int, reset: bool) -> None:
    """A raw WebSocket client: the upgrade, ``read`` bytes of what follows (the hello and the start of the
    history frame), then gone: with a reset (RST) or a plain close (FIN)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=DEADLINE_S)
    sock.sendall((f"GET /api/runs/{run_id}/stream?history=true HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
                  "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  "Sec-WebSocket-Version: 13\r\n\r\n").encode())
    got = b""
    while b"\r\n\r\n" not in got:
        got += sock.recv(4096)
    head, rest = got.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 101")
    while len(rest) < read:
        more = sock.recv(read - len(rest))
        assert more, "the server closed the stream early"
        rest += more
    if reset:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
    sock.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("faults"))
    yield srv
    srv.stop()


def test_clients_that_leave_mid_frame_change_nothing_for_the_run_or_the_others(server: Served) -> None:
    overrides = {"duration": 2.0}
    run = server.create(preset="demo", mode="live", realtime_factor=2.0, overrides=overrides)
    wait_for(lambda: server.run(run["id"])["t"] > 0.3, "the run to be under way")
    log_at = server.log.stat().st_size
    with server.stream(run["id"], "?history=true&signals=u,y") as ws:
        for i in range(4):  # while the good client streams, others come and leave in the middle of a frame
            _leave_mid_frame(server.port, run["id"], read=200 + 5000 * i, reset=i % 2 == 0)
        hello, chunks, end = receive_all(ws)
    assert end["status"] == "completed" and server.run(run["id"])["status"] == "completed"
    # every sample exactly once, in order, equal to the engine's
    assert chunks[0]["k0"] == 0 and all(a["k1"] == b["k0"] for a, b in zip(chunks, chunks[1:], strict=False))
    assert not [c for c in chunks if c.get("dropped")]
    expected = sim_core.simulate(sim_core.preset("demo", overrides=overrides))
    for lane, result in expected.lanes.items():
        assert result.signals is not None
        for key in ("u", "y"):
            t, v = stitch(chunks, lane, key)
            np.testing.assert_array_equal(t, result.signals["t"])
            np.testing.assert_array_equal(v, result.signals[key])
    wait_for(lambda: server.http.get("/api/health").json()["workers"]["streams"] == 0, "the streams to be gone")
    with server.log.open("rb") as log:
        log.seek(log_at)
        assert b"Traceback" not in log.read()
    after = server.create(preset="C1", overrides={"duration": 0.1})
    assert server.until(after["id"], FINISHED)["status"] == "completed"


# ----------------------------------------------------------------------------------- server stopped


def _gone(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")


def complete_recording(path: Path, run_id: str) -> bool:
    """A whole recording of that run: it has an RRD footer (a cut-off file warns, which is an error here)."""
    return [r.recording_id for r in RrdReader(path).recordings()] == [run_id]


def index_is_consistent(data: Path) -> list[tuple[str, str, str | None]]:
    """SQLite says the index is intact, no run is left active, and the files are exactly those it names."""
    with contextlib.closing(sqlite3.connect(f"file:{data / 'index.sqlite3'}?mode=ro", uri=True)) as db:
        assert db.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        rows: list[tuple[str, str, str | None]] = db.execute("SELECT id, status, signals FROM runs").fetchall()
    assert all(status in FINISHED for _, status, _ in rows)
    named = {name for _, _, name in rows if name} | {f"{run_id}.rrd" for run_id, _, _ in rows}
    assert set(files(data)) <= named and all((data / "runs" / name).exists() for _, _, name in rows if name)
    no_half_written_files(data)
    return rows


def test_a_restart_keeps_every_finished_run_and_marks_live_ones_interrupted(server: Served) -> None:
    """(The last test of the module: it stops and starts the module's server.)"""
    srv = server
    data = srv.data_dir
    finished: dict[str, dict[str, Any]] = {}
    for body in ({"preset": "C2", "overrides": {"duration": 0.5}},
                 {"preset": "C1", "mode": "live", "realtime_factor": 5.0, "overrides": {"duration": 0.5}}):
        run = srv.saved(srv.create(**body)["id"])  # (read from disk below)
        assert run["status"] == "completed"
        finished[run["id"]] = {"run": run, "signals": srv.http.get(f"/api/runs/{run['id']}/signals").json(),
                               "recording": digest(data / "runs" / f"{run['id']}.rrd")}

    def intact() -> None:
        for run_id, was in finished.items():
            now = srv.run(run_id)
            assert {k: now[k] for k in ("status", "t", "lanes", "events", "message", "links")} == \
                {k: was["run"][k] for k in ("status", "t", "lanes", "events", "message", "links")}
            assert srv.http.get(f"/api/runs/{run_id}/signals").json() == was["signals"]
            assert digest(data / "runs" / f"{run_id}.rrd") == was["recording"]

    # a clean stop (SIGTERM): the live run is interrupted, saved with its signals, and its worker completes its
    # recording before the server exits
    live = srv.create(preset="demo", mode="live", overrides={"duration": 120})
    wait_for(lambda: srv.run(live["id"])["t"] > 0.2, "the live run to record something")
    assert srv.stop(signal.SIGTERM) in (0, -signal.SIGTERM)  # uvicorn re-raises the signal after shutting down
    assert complete_recording(data / "runs" / f"{live['id']}.rrd", live["id"])
    index_is_consistent(data)
    srv.start()
    intact()
    cut = srv.run(live["id"])
    assert cut["status"] == "interrupted" and 0.2 < cut["t"] < 120 and "recording" in cut["links"]
    assert "server stopped" in cut["message"]
    kept = srv.http.get(f"/api/runs/{live['id']}/signals", params={"lanes": "adrc"}).json()["lanes"]["adrc"]
    assert len(kept["t"]) == round(cut["t"] / 0.001)

    # a server killed mid-run (SIGKILL): at the next start its live run is interrupted with its progress and
    # signals as last checkpointed; its worker, left without a server, completes the recording and leaves
    lost = srv.create(preset="demo", mode="live", overrides={"duration": 120})
    wait_for((data / "runs" / f"{lost['id']}.part000000.npy").exists, "the live run's first checkpoint")
    pid = srv.run(lost["id"])["worker_pid"]
    srv.stop(signal.SIGKILL)
    wait_for(lambda: _gone(pid), "the live worker to finish its recording and leave")
    srv.start()
    intact()
    gone = srv.run(lost["id"])
    assert gone["status"] == "interrupted" and "server stopped while the run was running" in gone["message"]
    assert gone["t"] > 0 and set(gone["lanes"]) == {"adrc", "mfc", "pd"}
    cut_off = srv.http.get(f"/api/runs/{lost['id']}/signals", params={"lanes": "pd"}).json()["lanes"]["pd"]
    assert 0 < len(cut_off["t"]) <= round(gone["t"] / 0.001)
    assert "recording" in gone["links"] and complete_recording(data / "runs" / f"{lost['id']}.rrd", lost["id"])
    rows = index_is_consistent(data)
    assert {row[0] for row in rows} >= {*finished, live["id"], lost["id"]}
