"""Settings: defaults, PM1R_* environment variables, the per-user data folder; built in the lifespan."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from server.config import LIVE_RUNS_PER_CORE, Settings, default_data_dir, default_max_live_runs
from server.main import create_app


def test_defaults(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    s = Settings()
    assert (s.host, s.port, s.teacher_token, s.cors_origins) == ("127.0.0.1", 8000, None, [])
    assert s.data_dir == tmp_path / "pm1r" == default_data_dir()
    assert s.max_live_runs == default_max_live_runs() and s.workers >= 1 and s.warm_workers is True
    monkeypatch.delenv("XDG_DATA_HOME")
    assert default_data_dir() == Path.home() / ".local" / "share" / "pm1r"


@pytest.mark.parametrize(("cores", "live_runs"), [(1, 16), (2, 32), (None, 16), (64, 256)])
def test_the_default_of_live_runs_at_once_follows_the_cores(monkeypatch: pytest.MonkeyPatch, cores: int | None,
                                                             live_runs: int) -> None:
    """LIVE_RUNS_PER_CORE per core (an unknown count is one core), at most 256."""
    monkeypatch.setattr(os, "cpu_count", lambda: cores)
    s = Settings()
    assert s.max_live_runs == live_runs == min(256, LIVE_RUNS_PER_CORE * (cores or 1))
    assert s.live_workers == min(4, cores or 1) and s.live_runs_per_worker == 16


def test_environment_variables(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    env = {"PM1R_HOST": "0.0.0.0", "PM1R_PORT": "9001", "PM1R_DATA_DIR": str(tmp_path), "PM1R_WORKERS": "3",
           "PM1R_API_TOKEN": "tok-123", "PM1R_CORS_ORIGINS": "http://a.example, http://b.example",
           "PM1R_MAX_LIVE_RUNS": "2", "PM1R_MAX_QUEUED_BATCH": "5", "PM1R_MAX_LANES": "4",
           "PM1R_MAX_DURATION": "60", "PM1R_MAX_SAMPLES": "1000"}
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    s = Settings()
    assert (s.host, s.port, s.data_dir, s.workers) == ("0.0.0.0", 9001, tmp_path, 3)
    assert s.teacher_token is not None and s.teacher_token.get_secret_value() == "tok-123"
    assert "tok-123" not in repr(s.teacher_token)
    assert s.cors_origins == ["http://a.example", "http://b.example"]
    assert (s.max_live_runs, s.max_queued_batch, s.max_lanes, s.max_duration, s.max_samples) == (2, 5, 4, 60, 1000)
    assert s.limits.max_samples == 1000 and s.limits.max_lanes == 4


def test_bad_environment_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PM1R_MAX_LIVE_RUNS", "0")
    with pytest.raises(ValueError, match="max_live_runs"):
        Settings()


def test_live_runs_stay_above_sweeps_in_priority(monkeypatch: pytest.MonkeyPatch) -> None:
    assert 0 < Settings().worker_nice < Settings().sweep_nice  # below the server, above the sweeps
    monkeypatch.setenv("PM1R_WORKER_NICE", "15")
    with pytest.raises(ValueError, match=r"worker_nice = 15 with sweep_nice = 15: allowed worker_nice < sweep_nice"):
        Settings()
    monkeypatch.setenv("PM1R_SWEEP_NICE", "0")  # (sweeps not niced: the operator's choice, the live runs' stays)
    assert Settings().worker_nice == 15


def test_app_builds_its_settings_in_the_lifespan(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    app = create_app()
    monkeypatch.setenv("PM1R_DATA_DIR", str(tmp_path / "d"))
    monkeypatch.setenv("PM1R_MAX_LIVE_RUNS", "3")
    with TestClient(app) as client:
        health = client.get("/api/health").json()
    assert health["limits"]["max_live_runs"] == 3
    assert health["store"]["path"] == str(tmp_path / "d")
    assert (tmp_path / "d" / "index.sqlite3").exists()
