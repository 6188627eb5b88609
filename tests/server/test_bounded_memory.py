"""A run's cost in the server's memory does not grow with its length, against a real ``pm1r serve``: a long live
run keeps only a window of its samples in memory (``live_window_mb``) and reads the rest back from its checkpoint
parts, and what it serves (its signals as it runs, a late joiner's history, its file once saved) is the engine's
run bit for bit; a large run's export streams from its file with the server's resident memory within a bound far
below the file's size; beyond ``max_concurrent_exports`` exports at once, 429 naming the setting."""

from __future__ import annotations

import io
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pyarrow.parquet as pq
import pytest
from support import Served, receive_all, stitch, wait_for
from websockets.sync.client import connect

import sim_core
from server.store import RunRow, Store

WINDOW_MB = 2  # the live run's window: 0.45 MB per simulated second of the demo's three lanes, about 4 s
DURATION = 600.0  # simulated seconds: 270 MB of samples were they all kept
RATE = 100.0  # realtime_factor: about 6 s of wall time
GROWTH_MIB = 50  # the most the server's resident memory may grow by over half that run (all of it kept: 150)

LANES = ("adrc", "mfc", "pd")
SAMPLES = 1_000_000  # per lane of the large finished run: its file holds 3 x 1e6 rows, 460 MB of floats
EXPORT_MIB = 150  # the most the server's resident memory may grow by while it sends that run


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


class Peak:
    """The highest resident memory of a process while the block runs, sampled every 10 ms."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.start = self.peak = rss_mib(pid)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _watch(self) -> None:
        while not self._stop.wait(0.01):
            self.peak = max(self.peak, rss_mib(self.pid))

    def __enter__(self) -> Peak:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    @property
    def growth(self) -> float:
        return self.peak - self.start


def parquet_signals(content: bytes) -> dict[str, dict[str, np.ndarray]]:
    table = pq.read_table(io.BytesIO(content))
    lane_of = np.array(table.column("lane").to_pylist())
    return {lane: {k: table.column(k).to_numpy()[lane_of == lane] for k in sim_core.SIGNALS}
            for lane in dict.fromkeys(lane_of.tolist())}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    root = tmp_path_factory.mktemp("memory")
    big = "00000000000000b1"
    store = Store(root / "data")  # a large finished run, written before the server starts
    rng = np.random.default_rng(1)

    def pieces() -> Iterator[tuple[str, dict[str, np.ndarray]]]:
        for lane in LANES:
            for a in range(0, SAMPLES, 100_000):
                piece = {k: rng.standard_normal(100_000) for k in sim_core.SIGNALS}
                piece["t"] = np.arange(a, a + 100_000) * 0.001
                yield lane, piece

    store.runs.insert(RunRow(id=big, created="2026-12-24T00:00:00.000+00:00", status="completed", mode="batch",
                             scenario={"ts": 0.001, "lanes": {lane: {} for lane in LANES}}))
    store.runs.update(big, signals=store.runs.write_signal_pieces(big, pieces()))
    store.close()
    srv = Served(root / "data", root / "server.log", env={
        "PM1R_RECORD": "false", "PM1R_LIVE_WINDOW_MB": str(WINDOW_MB), "PM1R_MAX_CONCURRENT_EXPORTS": "1"}).start()
    srv.big = big  # type: ignore[attr-defined]
    # what the first read of a Parquet file costs once (pyarrow's modules, its allocator's arenas: 100 MB that
    # stay whatever is read next) is not an export's
    assert srv.http.get(f"/api/runs/{big}/signals", params={"format": "parquet", "t1": "1"}).status_code == 200
    yield srv
    srv.stop()


def test_a_long_live_run_keeps_a_window_in_memory_and_serves_every_sample(server: Served) -> None:
    assert server.proc is not None
    overrides = {"duration": DURATION}
    expected = sim_core.simulate(sim_core.preset("demo", overrides=overrides)).lanes
    # first a short run, saved and exported: what the first of each costs once (pyarrow's modules, its memory
    # pool) is not the run's
    short = server.create(preset="demo", mode="live", realtime_factor=RATE, overrides={"duration": 5.0})
    server.saved(short["id"])
    assert server.http.get(f"/api/runs/{short['id']}/signals", params={"format": "parquet"}).status_code == 200
    with Peak(server.proc.pid) as peak:  # (while nothing reads it: what the run itself holds)
        run = server.create(preset="demo", mode="live", realtime_factor=RATE, overrides=overrides)
        wait_for(lambda: server.run(run["id"])["t"] > DURATION / 2, "the run to be half way", 120)
    assert peak.growth < GROWTH_MIB, f"the server grew by {peak.growth:.0f} MiB over half the run"
    # its signals as it runs: the engine's first samples, read back from its parts and its window
    r = server.http.get(f"/api/runs/{run['id']}/signals", params={"format": "parquet", "lanes": "pd"})
    assert r.status_code == 200, r.text
    now = parquet_signals(r.content)["pd"]
    n = len(now["t"])
    assert n > 3 * WINDOW_MB * 1e6 / (3 * 19 * 8)  # more than the window: most of it from disk
    for name in ("t", "y", "u", "energy"):
        np.testing.assert_array_equal(now[name], expected["pd"].signals[name][:n], err_msg=name)
    # a late joiner's history from sample 0, most of it no longer in memory
    with connect(f"ws://127.0.0.1:{server.port}/api/runs/{run['id']}/stream?history=true&signals=u",
                 open_timeout=30, max_size=None) as ws:
        _, chunks, end = receive_all(ws)
    done = server.saved(run["id"], 120)
    assert end["status"] == done["status"] == "completed"
    t, u = stitch(chunks, "adrc", "u")
    np.testing.assert_array_equal(t, expected["adrc"].signals["t"])
    np.testing.assert_array_equal(u, expected["adrc"].signals["u"])
    # its file, written from its parts and its window a piece at a time: the engine's run bit for bit
    r = server.http.get(f"/api/runs/{run['id']}/signals", params={"format": "parquet"})
    got = parquet_signals(r.content)
    assert list(got) == list(expected)
    for lane, result in expected.items():
        assert result.signals is not None
        for name, values in result.signals.items():
            np.testing.assert_array_equal(got[lane][name], values, err_msg=f"{lane} {name}")


@pytest.mark.parametrize("fmt", ["parquet", "json", "csv"])
def test_a_large_runs_export_streams_in_bounded_memory(server: Served, fmt: str) -> None:
    assert server.proc is not None
    big = server.big  # type: ignore[attr-defined]
    # CSV is the slowest to encode (each float's repr): a tenth of the samples, the whole file still read
    params = {"format": fmt, **({"every": "10"} if fmt == "csv" else {})}
    received = 0
    last = b""
    with Peak(server.proc.pid) as peak, httpx.Client(base_url=server.base, timeout=120) as http, \
            http.stream("GET", f"/api/runs/{big}/signals", params=params) as r:
        assert r.status_code == 200
        for piece in r.iter_raw():
            received += len(piece)
            last = (last + piece)[-64:]
    rows = SAMPLES * len(LANES) // (10 if fmt == "csv" else 1)
    assert received > rows * 8  # the whole answer: more than one float per row
    assert last.endswith(b"}}" if fmt == "json" else b"PAR1" if fmt == "parquet" else b"\n")
    assert peak.growth < EXPORT_MIB, f"the server grew by {peak.growth:.0f} MiB sending {received >> 20} MiB"


def test_exports_beyond_the_limit_are_refused_until_one_ends(server: Served) -> None:
    big = server.big  # type: ignore[attr-defined]
    with httpx.Client(base_url=server.base, timeout=60) as http:
        with http.stream("GET", f"/api/runs/{big}/signals", params={"format": "csv"}) as first:
            assert first.status_code == 200
            # under way, and held: the iterator is kept, for a dropped one closes the connection when the
            # garbage collector finds it (whenever that is), and the server rightly gives the slot back
            pieces = first.iter_raw()
            next(pieces)
            r = http.get(f"/api/runs/{big}/signals", params={"format": "json"})
            assert r.status_code == 429
            assert "max_concurrent_exports = 1" in r.json()["detail"]
            assert "PM1R_MAX_CONCURRENT_EXPORTS" in r.json()["detail"]
            pieces.close()
        # the client left: its slot is given back
        wait_for(lambda: http.get(f"/api/runs/{big}/signals", params={"format": "json", "t1": "0.01"}
                                  ).status_code == 200, "the first export's slot to be given back")
