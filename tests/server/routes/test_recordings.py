"""GET /api/runs/{id}/recording.rrd: every run's Rerun recording, written by its worker; live streaming to a
viewer that is not there never fails a run."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from rerun.chunk import RrdReader
from support import free_port

from server.config import Settings
from server.main import create_app

FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("data"), workers=1, warm_workers=False,
                              rerun_url=url))
    with TestClient(app) as c:
        yield c


def _read(client: TestClient, run: dict[str, Any], tmp_path: Path) -> tuple[set[tuple[str, str]], dict[str, int]]:
    r = client.get(run["links"]["recording"])
    assert r.status_code == 200 and r.headers["content-type"] == "application/octet-stream"
    path = tmp_path / "run.rrd"
    path.write_bytes(r.content)
    reader = RrdReader(path)
    ids = {(s.application_id, s.recording_id) for s in reader.recordings()}
    rows: dict[str, int] = {}
    for chunk in reader.stream():
        if chunk.is_static:
            continue
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.to_record_batch().num_rows
    return ids, rows


def test_a_batch_run_has_a_recording_of_every_lane(client: TestClient, tmp_path: Path, until_status: Any) -> None:
    run = client.post("/api/runs", json={"preset": "C2", "overrides": {"duration": 1.0}}).json()
    assert "recording" not in run["links"]  # written when the run ends
    assert client.get(f"/api/runs/{run['id']}/recording.rrd").status_code == 404
    done = until_status(client, run["id"], FINISHED)
    assert done["status"] == "completed"
    ids, rows = _read(client, done, tmp_path)
    assert ids == {("pm1r", run["id"])}  # application id pm1r, recording id = the run id
    for lane in ("adrc", "mfc"):
        assert rows[f"/lanes/{lane}/control/u"] == 1000  # one row per sample
    # only the bundled viewer's page may read recordings from another origin; this server runs none
    r = client.get(done["links"]["recording"], headers={"Origin": "http://127.0.0.1:9090"})
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    assert client.delete(f"/api/runs/{run['id']}").status_code == 204
    assert client.get(f"/api/runs/{run['id']}/recording.rrd").status_code == 404


def test_a_live_run_streams_to_a_missing_viewer_and_still_completes(client: TestClient, tmp_path: Path,
                                                                   until_status: Any, poll: Any) -> None:
    run = client.post("/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 4.0,
                                         "overrides": {"duration": 2.0}}).json()
    url = f"/api/runs/{run['id']}"
    running = until_status(client, run["id"], ("running",))
    assert running["links"]["viewer"].startswith("rerun+http://127.0.0.1:")
    poll(lambda: client.get(url).json()["t"] > 0.5, "the live run to pass t = 0.5 s")
    patched = client.patch(url, json={"overrides": {"lanes.adrc.omega": 120}})
    assert patched.status_code == 200, patched.text
    done = until_status(client, run["id"], FINISHED)
    assert done["status"] == "completed"  # the viewer that is not there did not fail the run
    warnings = [e["warning"] for e in done["events"] if e.get("warning")]
    assert [e["overrides"] for e in done["events"] if not e.get("warning")] == [{"lanes.adrc.omega": 120}]
    assert warnings and all(w.startswith("Rerun: ") for w in warnings)
    _ids, rows = _read(client, done, tmp_path)
    assert rows["/lanes/adrc/control/u"] == 2000
    assert rows.get("/events", 0) >= 1  # the PATCH, logged at its simulated time


def test_recordings_can_be_switched_off(client_with: Any, until_status: Any) -> None:
    with client_with(record=False) as c:
        run = c.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.2}}).json()
        done = until_status(c, run["id"], FINISHED)
        assert "recording" not in done["links"]
        r = c.get(f"/api/runs/{run['id']}/recording.rrd")
        assert r.status_code == 404 and "PM1R_RECORD=false" in r.json()["detail"]


def test_followed_recordings_are_bounded_and_one_more_is_refused_until_one_ends(client_with: Any, poll: Any,
                                                                               until_status: Any) -> None:
    with client_with(max_followed_recordings=1) as c:
        run = c.post("/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 1.0,
                                        "overrides": {"duration": 30.0}}).json()
        until_status(c, run["id"], ("running",))
        url = f"/api/runs/{run['id']}/recording.rrd"
        with c.stream("GET", url, params={"follow": "true"}) as first:
            assert first.status_code == 200
            refused = poll(lambda: (r := c.get(url, params={"follow": "true"})).status_code == 429 and r,
                           "a second follow refused while the first is open")
            assert "1 recordings of running runs are being followed at once" in refused.json()["detail"]
        # the first closed: a follow is let in again (its answer's head is enough to know)
        def admitted() -> bool:
            with c.stream("GET", url, params={"follow": "true"}) as again:
                return again.status_code == 200
        poll(admitted, "a follow admitted once the first has closed")
        c.post(f"/api/runs/{run['id']}/stop")
