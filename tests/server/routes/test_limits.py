"""Beyond a limit the API answers 429 (too many runs now) or 422 (a run too big), naming the limit."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

from fastapi.testclient import TestClient

ClientWith = Callable[..., AbstractContextManager[TestClient]]
SLOW = {"duration": 100, "substeps": 1000, "lanes.mfc": None}  # seconds of engine time


def test_live_runs_at_once(client_with: ClientWith, until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(max_live_runs=1) as client:
        first = client.post("/api/runs", json={"mode": "live", "overrides": {"duration": 60}}).json()
        r = client.post("/api/runs", json={"mode": "live"})
        assert r.status_code == 429
        assert "max_live_runs = 1" in r.json()["detail"] and "PM1R_MAX_LIVE_RUNS" in r.json()["detail"]
        assert client.get("/api/health").json()["limits"]["max_live_runs"] == 1
        until_status(client, first["id"], ("running",))
        assert client.post(f"/api/runs/{first['id']}/stop").json()["status"] == "stopped"
        again = client.post("/api/runs", json={"mode": "live", "overrides": {"duration": 60}})
        assert again.status_code == 201
        client.post(f"/api/runs/{again.json()['id']}/stop")


def test_queued_batch_runs(client_with: ClientWith, until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(max_queued_batch=1, workers=1, batch_chunk=500) as client:  # short chunks: quick stop
        busy = client.post("/api/runs", json={"preset": "C1", "overrides": SLOW}).json()
        until_status(client, busy["id"], ("running",))
        waiting = client.post("/api/runs", json={"preset": "C1", "overrides": SLOW}).json()
        assert waiting["status"] == "queued"
        r = client.post("/api/runs", json={"preset": "C1"})
        assert r.status_code == 429 and "max_queued_batch = 1" in r.json()["detail"]
        assert client.get("/api/health").json()["workers"]["batch"]["queued"] == 1
        stopped = client.post(f"/api/runs/{waiting['id']}/stop").json()
        assert stopped["status"] == "stopped" and stopped["message"] == "stopped before it started"
        done = client.post(f"/api/runs/{busy['id']}/stop").json()
        assert done["status"] == "stopped" and 0 < done["t"] < 100


def test_run_size_limits_are_422(client_with: ClientWith) -> None:
    with client_with(max_lanes=2, max_duration=5, max_samples=1000) as client:
        r = client.post("/api/runs", json={"preset": "demo", "overrides": {"duration": 0.5}})
        assert r.status_code == 422 and "at most 2 per run" in r.json()["detail"]
        r = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 6}})
        assert r.status_code == 422 and "duration <= 5.0 s (server limit)" in r.json()["detail"]
        r = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 2}})
        assert r.status_code == 422 and "at most 1000 samples" in r.json()["detail"]
