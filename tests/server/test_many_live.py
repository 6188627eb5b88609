"""Many live runs in few worker processes, against a real ``pm1r serve``: 32 live runs at 50 times real time,
each a different scenario, some retuned mid-run; every run's signals are whole and bit-identical to the engine's
run of the same scenario with the same retunes applied at the same samples (the samples its events give). The
retuned ones go at 5 times real time (a pace changes when samples are computed, never what they are), so that
their PATCH lands mid-run however loaded the machine is."""

from __future__ import annotations

import io
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from support import Served, served, wait_for

import sim_core
from server.config import Settings

RUNS = 32
RATE = 50.0  # realtime_factor: 20 s of simulated time in about 0.4 s of wall time
RETUNED_RATE = 5.0  # the retuned runs': 4 s of wall time
RETUNE = {"lanes.adrc.kp": 20.0, "lanes.mfc.kd": 3.0}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("many"), env={"PM1R_MAX_LIVE_RUNS": str(RUNS)})
    yield srv
    srv.stop()


def overrides(i: int) -> dict[str, Any]:
    """Run i's own scenario: a signal that went to the wrong run would not match."""
    return {"duration": 20.0, "lanes.adrc.omega": 20.0 + i}


def expected(i: int, events: list[dict[str, Any]]) -> dict[str, dict[str, np.ndarray]]:
    """The engine's run of that scenario, each change applied at the sample its event names."""
    run = sim_core.Run(sim_core.preset("C1", overrides=overrides(i)))
    for event in events:
        if event["sample"] > run.k:
            run.advance(event["sample"] - run.k)
        run.retune(event["overrides"])
    run.advance()
    out = {}
    for lane, result in run.result().lanes.items():
        assert result.signals is not None
        out[lane] = result.signals
    return out


def signals(srv: Served, run_id: str) -> dict[str, dict[str, np.ndarray]]:
    r = srv.http.get(f"/api/runs/{run_id}/signals", params={"format": "parquet"})
    assert r.status_code == 200, r.text
    table = pq.read_table(io.BytesIO(r.content)).to_pydict()
    lanes = sorted(set(table["lane"]))
    lane_of = np.array(table["lane"])
    return {lane: {k: np.asarray(v)[lane_of == lane] for k, v in table.items() if k != "lane"} for lane in lanes}


def test_32_live_runs_share_few_workers_and_each_equals_the_engine_bit_for_bit(server: Served) -> None:
    runs, patched = [], {}
    for i in range(RUNS):
        retuned = i % 4 == 1
        run = server.create(preset="C1", mode="live", realtime_factor=RETUNED_RATE if retuned else RATE,
                            overrides=overrides(i))
        runs.append(run)
        if retuned:  # once under way
            wait_for(lambda run=run: server.run(run["id"])["t"] > 0.5, "the run to be under way")
            r = server.http.patch(f"/api/runs/{run['id']}", json={"overrides": RETUNE})
            assert r.status_code == 200, r.text
            patched[run["id"]] = r.json()["event"]
            assert patched[run["id"]]["sample"] > 500  # mid-run
    pids = {run["worker_pid"] for run in runs}
    assert None not in pids and len(pids) < RUNS / 4, pids  # processes host many runs each
    # below the server in priority (its answers and streams first), by the default PM1R_WORKER_NICE
    mine = os.getpriority(os.PRIO_PROCESS, 0)  # (the server's: it inherits it)
    assert {os.getpriority(os.PRIO_PROCESS, pid) for pid in pids} == {min(19, mine + Settings().worker_nice)}, pids
    assert os.getpriority(os.PRIO_PROCESS, server.proc.pid) == mine
    for i, run in enumerate(runs):
        done = server.saved(run["id"])
        assert done["status"] == "completed" and done["t"] == pytest.approx(20.0), done
        assert "recording" in done["links"]  # complete and renamed into place
        events = [e for e in done["events"] if "overrides" in e]
        assert events == ([patched[run["id"]]] if run["id"] in patched else [])
        want = expected(i, events)
        got = signals(server, run["id"])
        assert set(got) == set(want)
        for lane, sig in want.items():
            assert len(got[lane]["t"]) == 20_000  # whole: every sample once, in order
            for name, values in sig.items():
                np.testing.assert_array_equal(got[lane][name], values, err_msg=f"run {i} {lane} {name}")
    health = server.http.get("/api/health").json()["workers"]["live"]
    assert health["active"] == 0 and health["max"] == RUNS
