"""/api/runs through the real app (TestClient, lifespan and worker processes included)."""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient

import sim_core
from server.store import COLUMNS

FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")
Until = Callable[..., dict[str, Any]]


def create(client: TestClient, **body: Any) -> dict[str, Any]:
    r = client.post("/api/runs", json=body)
    assert r.status_code == 201, r.text
    data: dict[str, Any] = r.json()
    assert r.headers["location"] == f"/api/runs/{data['id']}"
    return data


C2_OVERRIDES = {"duration": 1, "lanes.adrc.omega": 200}


@pytest.fixture(scope="module")
def c2_run(client: TestClient, until_status: Until) -> dict[str, Any]:
    """A finished batch run of C2 over 1 s with a retuned ADRC."""
    run = create(client, preset="C2", overrides=C2_OVERRIDES)
    return until_status(client, run["id"], FINISHED)


@pytest.fixture(scope="module")
def c2_result() -> sim_core.Result:
    return sim_core.simulate(sim_core.preset("C2", overrides=C2_OVERRIDES))


# ------------------------------------------------------------------------------------------- create, read


def test_batch_run_completes_with_the_engines_metrics(c2_run: dict[str, Any], c2_result: sim_core.Result) -> None:
    assert c2_run["status"] == "completed"
    assert c2_run["mode"] == "batch" and c2_run["preset"] == "C2"
    assert c2_run["t"] == pytest.approx(1.0)
    assert c2_run["scenario"] == c2_result.scenario.to_data()
    for name, lane in c2_result.lanes.items():
        got = c2_run["lanes"][name]
        assert got["status"] == "completed" and got["controller"] == lane.controller
        assert got["metrics"] == lane.metrics  # bit for bit: the same engine, the same scenario
    assert c2_run["events"] == []
    assert c2_run["created"] <= c2_run["started"] <= c2_run["finished"]
    assert c2_run["links"]["signals"] == f"/api/runs/{c2_run['id']}/signals"


def test_create_answers_201_queued_with_links(client: TestClient) -> None:
    run = create(client, preset="C1", overrides={"duration": 0.05})
    assert run["status"] in ("queued", "running", "completed") and run["saved"] is False
    assert len(run["id"]) == 16 and set(run["links"]) == {"self", "signals", "stream"}


def test_full_scenario_with_overrides(client: TestClient, until_status: Until) -> None:
    scenario = sim_core.preset("C3", overrides={"duration": 0.3}).to_data()
    run = create(client, scenario=scenario, overrides={"lanes.mfc": None})
    done = until_status(client, run["id"], FINISHED)
    assert done["status"] == "completed" and done["preset"] is None
    assert set(done["lanes"]) == {"adrc"}


def test_diverged_run_ends_diverged_at_its_time(client: TestClient, until_status: Until) -> None:
    run = create(client, preset="C1", overrides={"duration": 1, "plant.u_max": None, "lanes.mfc.kp": 1e8,
                                                 "lanes.mfc.kd": 1e5})
    done = until_status(client, run["id"], FINISHED)
    expected = sim_core.simulate(sim_core.preset("C1", overrides={"duration": 1, "plant.u_max": None,
                                                                  "lanes.mfc.kp": 1e8, "lanes.mfc.kd": 1e5}))
    assert done["status"] == "diverged"
    mfc = done["lanes"]["mfc"]
    assert mfc["status"] == "diverged" and mfc["diverged_at"] == expected.lanes["mfc"].diverged_at
    assert "mfc: diverged at t =" in done["message"]
    assert done["lanes"]["adrc"]["status"] == "completed"
    assert done["t"] == pytest.approx(1.0)  # the other lanes ran to the end
    # the diverged lane's signals run up to its divergence, equal to the engine's (non-finite values as null)
    signals = client.get(f"/api/runs/{run['id']}/signals", params={"lanes": "mfc"}).json()["lanes"]["mfc"]
    engine = expected.lanes["mfc"].signals
    assert engine is not None
    assert signals["t"][-1] == pytest.approx(mfc["diverged_at"]) and len(signals["t"]) == len(engine["t"])
    for key in ("t", "q", "u", "e"):
        got = np.array([math.nan if v is None else v for v in signals[key]])
        np.testing.assert_array_equal(got, np.where(np.isfinite(engine[key]), engine[key], math.nan))


@pytest.mark.parametrize(
    ("body", "named"),
    [
        ({"preset": "C1", "overrides": {"lanes.adrc.omega": -1}}, "lanes.adrc.omega"),
        ({"preset": "C1", "overrides": {"lanes.adrc.omeg": 4}}, "omeg"),
        ({"preset": "C9"}, "C9"),
        ({"preset": "C1", "overrides": {"duration": 4000}}, "duration"),
        ({"preset": "C1", "overrides": {"ts": 1e-5, "duration": 100}}, "samples"),
        ({"preset": "C1", "overrides": {f"lanes.l{i}": {"controller": "pd"} for i in range(8)}}, "lanes"),
        ({"preset": "C1", "scenario": {}}, "either"),
        ({"preset": "C1", "mode": "live", "realtime_factor": 5000}, "max_realtime_factor"),
    ],
)
def test_bad_runs_are_422_naming_the_field_or_limit(client: TestClient, body: dict[str, Any], named: str) -> None:
    r = client.post("/api/runs", json=body)
    assert r.status_code == 422, r.text
    assert named in str(r.json()["detail"])


def test_request_shape_errors_are_422(client: TestClient) -> None:
    assert client.post("/api/runs", json={"mode": "fast"}).status_code == 422
    assert client.post("/api/runs", json={"lanes": {}}).status_code == 422  # a scenario goes under "scenario"
    assert client.post("/api/runs", json={"realtime_factor": 0}).status_code == 422


def test_unknown_and_malformed_ids(client: TestClient) -> None:
    assert client.get("/api/runs/0123456789abcdef").status_code == 404
    for bad in ("..%2F..%2Fetc", "ABCDEF0123456789", "123"):
        assert client.get(f"/api/runs/{bad}").status_code in (404, 422)
    assert client.get("/api/runs/0123456789abcdef/signals").status_code == 404


# ------------------------------------------------------------------------------------------------- list


def test_list_is_newest_first_paged_and_filtered(client: TestClient, until_status: Until) -> None:
    ids = [create(client, preset="C1", overrides={"duration": 0.02})["id"] for _ in range(3)]
    for run_id in ids:
        until_status(client, run_id, FINISHED)
    page = client.get("/api/runs", params={"limit": 2}).json()
    assert [item["id"] for item in page["items"]] == ids[::-1][:2]
    assert page["total"] >= 3 and page["limit"] == 2 and page["offset"] == 0
    nxt = client.get("/api/runs", params={"limit": 2, "offset": 2}).json()
    assert nxt["items"][0]["id"] == ids[0]
    done = client.get("/api/runs", params={"status": "completed", "limit": 500}).json()
    assert set(ids) <= {item["id"] for item in done["items"]}
    assert all(item["status"] == "completed" for item in done["items"])
    assert client.get("/api/runs", params={"status": "diverged", "limit": 500}).json()["total"] < page["total"]
    assert client.get("/api/runs", params={"status": "nonsense"}).status_code == 422
    # an offset past SQLite's INTEGER was a 500 (found by the API fuzzer); now a 422 naming it and its bound
    for path in ("/api/runs", "/api/sweeps"):
        r = client.get(path, params={"offset": 2**70})
        assert r.status_code == 422, path
        assert "offset" in r.text and str(2**63 - 1) in r.text, r.text
    assert client.get("/api/runs", params={"offset": 2**63 - 1}).json()["items"] == []


# ---------------------------------------------------------------------------------------------- signals


def test_signals_json_equal_the_engine(client: TestClient, c2_run: dict[str, Any],
                                       c2_result: sim_core.Result) -> None:
    data = client.get(f"/api/runs/{c2_run['id']}/signals").json()
    assert data["columns"] == list(sim_core.SIGNALS)
    for name, lane in c2_result.lanes.items():
        assert lane.signals is not None
        for key in ("t", "u", "y", "d_hat", "energy"):
            np.testing.assert_array_equal(data["lanes"][name][key], lane.signals[key])


def test_signals_lanes_every_and_window(client: TestClient, c2_run: dict[str, Any]) -> None:
    params: dict[str, Any] = {"lanes": "mfc", "every": 10, "t0": 0.2, "t1": 0.5}
    data = client.get(f"/api/runs/{c2_run['id']}/signals", params=params).json()
    assert set(data["lanes"]) == {"mfc"}
    t = np.array(data["lanes"]["mfc"]["t"])
    assert t[0] == pytest.approx(0.2) and t[-1] == pytest.approx(0.5) and len(t) == 31
    assert np.allclose(np.diff(t), 0.01)
    assert client.get(f"/api/runs/{c2_run['id']}/signals", params={"every": 0}).status_code == 422
    r = client.get(f"/api/runs/{c2_run['id']}/signals", params={"lanes": "adrc,pd"})
    assert r.status_code == 422 and "pd" in r.json()["detail"] and "adrc, mfc" in r.json()["detail"]
    assert client.get(f"/api/runs/{c2_run['id']}/signals", params={"format": "xml"}).status_code == 422


def test_signals_csv_has_the_cli_columns(client: TestClient, c2_run: dict[str, Any],
                                         c2_result: sim_core.Result) -> None:
    r = client.get(f"/api/runs/{c2_run['id']}/signals", params={"format": "csv"})
    assert r.headers["content-type"].startswith("text/csv")
    rows = list(csv.reader(io.StringIO(r.text)))
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) - 1 == 2 * 1000
    u = [float(row[COLUMNS.index("u")]) for row in rows[1:1001]]
    assert c2_result.lanes["adrc"].signals is not None
    np.testing.assert_array_equal(u, c2_result.lanes["adrc"].signals["u"])


def test_signals_parquet(client: TestClient, c2_run: dict[str, Any], c2_result: sim_core.Result) -> None:
    r = client.get(f"/api/runs/{c2_run['id']}/signals", params={"format": "parquet", "every": 2})
    table = pq.read_table(pa.BufferReader(r.content))
    assert tuple(table.column_names) == COLUMNS
    assert table.num_rows == 2 * 500
    y = table.filter(pa.compute.equal(table["lane"], "mfc")).column("y").to_numpy()
    assert c2_result.lanes["mfc"].signals is not None
    np.testing.assert_array_equal(y, c2_result.lanes["mfc"].signals["y"][::2])


# ------------------------------------------------------------------------------------ commands, delete


def test_patch_pause_resume_on_a_batch_run_are_409(client: TestClient, c2_run: dict[str, Any]) -> None:
    url = f"/api/runs/{c2_run['id']}"
    r = client.patch(url, json={"overrides": {"lanes.adrc.kp": 20}})
    assert r.status_code == 409 and "live" in r.json()["detail"]
    assert client.post(f"{url}/pause").status_code == 409
    assert client.post(f"{url}/resume").status_code == 409
    assert client.post(f"{url}/stop").status_code == 409


def test_delete_removes_a_finished_run_and_its_file(client: TestClient, until_status: Until, poll: Any) -> None:
    run = create(client, preset="C1", overrides={"duration": 0.05})
    until_status(client, run["id"], FINISHED)
    store = client.app.state.store  # type: ignore[attr-defined]
    names = [f"{run['id']}.parquet", f"{run['id']}.rrd"]  # its signals and its recording

    # saved just after it finishes, and said so: its files are then whole (no temporary ones) and nothing else
    poll(lambda: client.get(f"/api/runs/{run['id']}").json()["saved"], "the run to say it is saved")
    files = sorted(store.signal_dir.glob(f"{run['id']}*"))
    assert [f.name for f in files] == names and not list(store.signal_dir.glob(f".{run['id']}*"))
    assert [f.suffix for f in files] == [".parquet", ".rrd"]  # its signals and its recording
    assert client.delete(f"/api/runs/{run['id']}").status_code == 204
    assert client.get(f"/api/runs/{run['id']}").status_code == 404
    assert not any(f.exists() for f in files)
    assert client.delete(f"/api/runs/{run['id']}").status_code == 404


def test_live_run_patch_pause_resume_stop(client: TestClient, until_status: Until, poll: Any) -> None:
    run = create(client, preset="demo", mode="live", realtime_factor=1.0, overrides={"duration": 60})
    url = f"/api/runs/{run['id']}"
    until_status(client, run["id"], ("running",))
    assert client.delete(url).status_code == 409  # not finished
    r = client.patch(url, json={"overrides": {"lanes.adrc.omega": -3}})
    assert r.status_code == 422 and "lanes.adrc.omega" in r.json()["detail"]
    r = client.patch(url, json={"overrides": {"lanes.mfc": None}})
    assert r.status_code == 422 and "lanes" in r.json()["detail"]  # Run.retune refuses, via the worker
    r = client.patch(url, json={"overrides": {"lanes.adrc.kp": 20, "disturbance.amplitude": 5}})
    assert r.status_code == 200, r.text
    event = r.json()["event"]
    assert event["overrides"] == {"lanes.adrc.kp": 20, "disturbance.amplitude": 5}
    assert 0 <= event["t"] < 60 and event["sample"] == round(event["t"] / 0.001)
    got = client.get(url).json()
    assert got["events"] == [event]
    assert got["scenario"]["lanes"]["adrc"]["kp"] == 20 and got["scenario"]["disturbance"]["amplitude"] == 5
    assert client.post(f"{url}/pause").json()["status"] == "paused"
    t_paused = client.get(url).json()["t"]
    assert client.get(url).json()["t"] == t_paused
    assert client.post(f"{url}/resume").json()["status"] == "running"
    poll(lambda: client.get(url).json()["t"] > t_paused, "the run to go on after resume")
    faster = client.patch(url, json={"realtime_factor": 50})
    assert faster.status_code == 200 and faster.json()["realtime_factor"] == 50 and faster.json()["event"] is None
    t_fast = client.get(url).json()["t"]
    # 10 simulated seconds: 0.2 s at the new pace, 10 s at the old one
    poll(lambda: client.get(url).json()["t"] > t_fast + 10.0, "the run to speed up", timeout=5.0)
    assert client.patch(url, json={"realtime_factor": 1}).json()["t"] < 40  # back to the wall clock's pace
    assert client.patch(url, json={"realtime_factor": 1e6}).status_code == 422
    signals = client.get(f"{url}/signals", params={"lanes": "adrc"}).json()["lanes"]["adrc"]
    assert len(signals["t"]) > 0  # a running run's signals so far
    stopped = client.post(f"{url}/stop").json()
    assert stopped["status"] == "stopped" and "stopped at t =" in stopped["message"]
    assert client.patch(url, json={"overrides": {"lanes.adrc.kp": 1}}).status_code == 409
    final = until_status(client, run["id"], ("stopped",))
    assert final["events"] == [event] and final["t"] < 60
    assert math.isfinite(final["lanes"]["adrc"]["metrics"]["iae"])


def test_live_runs_start_on_a_spare_worker(client: TestClient, until_status: Until, poll: Any) -> None:
    first = create(client, mode="live", overrides={"duration": 60})
    until_status(client, first["id"], ("running",))
    spare = poll(lambda: client.get("/api/health").json()["workers"]["live"]["spare_pid"], "a spare live worker")
    second = create(client, mode="live", overrides={"duration": 60})
    assert until_status(client, second["id"], ("running",))["worker_pid"] == spare
    for run in (first, second):
        assert client.post(f"/api/runs/{run['id']}/stop").json()["status"] == "stopped"


def test_a_live_runs_changed_pace_is_kept_when_it_is_saved(client: TestClient, until_status: Until,
                                                            poll: Any) -> None:
    # 2 s of wall clock at the first pace, so that the PATCH arrives while it runs however loaded the machine is
    run = create(client, preset="C1", mode="live", realtime_factor=2, overrides={"duration": 4.0})
    url = f"/api/runs/{run['id']}"
    until_status(client, run["id"], ("running",))
    r = client.patch(url, json={"realtime_factor": 40})
    assert r.status_code == 200 and r.json()["realtime_factor"] == 40, r.text
    until_status(client, run["id"], FINISHED)
    poll(lambda: client.get(url).json()["saved"], "the run to say it is saved")
    assert client.get(url).json()["realtime_factor"] == 40  # read back from the index, not the creation's 20
