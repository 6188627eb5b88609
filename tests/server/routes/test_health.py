"""GET /api/health, /openapi.json, /docs."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

from fastapi.testclient import TestClient

import sim_core
from server.config import default_max_live_runs


def test_health_reports_version_workers_store_and_limits(client: TestClient) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    data = r.json()
    assert data["status"] == "ok"
    assert data["version"] == sim_core.__version__
    assert data["auth"] is False
    assert data["workers"]["batch"]["size"] == 1
    assert data["workers"]["live"]["max"] == default_max_live_runs()  # (the app's settings leave it as it is)
    assert data["store"]["journal_mode"] == "wal"
    limits = data["limits"]
    assert limits["max_live_runs"] == default_max_live_runs()
    assert {"max_queued_batch", "max_lanes", "max_duration", "max_samples"} <= set(limits)


def test_openapi_and_docs(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    for path in ("/api/health", "/api/presets", "/api/presets/{name}", "/api/runs", "/api/runs/{run_id}",
                 "/api/runs/{run_id}/signals", "/api/runs/{run_id}/pause", "/api/runs/{run_id}/resume",
                 "/api/runs/{run_id}/stop"):
        assert path in paths, path
    assert {"get", "patch", "delete"} <= set(paths["/api/runs/{run_id}"])
    docs = client.get("/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()


def test_warm_workers_are_started_with_the_app(client_with: Callable[..., AbstractContextManager[TestClient]],
                                               poll: Callable[..., Any]) -> None:
    with client_with(warm_workers=True) as client:
        def warm() -> dict[str, Any] | None:
            workers: dict[str, Any] = client.get("/api/health").json()["workers"]
            return workers if workers["batch"]["ready"] == 1 and workers["live"]["spare_pid"] else None

        workers = poll(warm, "the batch worker and a spare live worker to be ready")
        assert workers["live"]["active"] == 0 and workers["batch"]["busy"] == 0
