"""Fixtures for the server: settings on a temporary data directory, a TestClient with its lifespan, polling."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

# Starlette 1.x prefers httpx2 for its TestClient and warns once, at import, when it finds httpx; the project's
# test dependencies have httpx. Only this one warning is silenced; every other stays an error.
with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

from support import DEADLINE_S, wait_for

from server.config import Settings
from server.main import create_app


def make_settings(data_dir: Path, **kw: Any) -> Settings:
    # workers start on demand: most tests need few of them, and 2 cores are shared by the whole suite
    return Settings(data_dir=data_dir, **{"workers": 1, "warm_workers": False, **kw})


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """One app per test module (its batch worker is started once), on the module's own data directory."""
    app = create_app(make_settings(tmp_path_factory.mktemp("data")))
    with TestClient(app) as c:
        yield c


def wait_status(client: TestClient, run_id: str, statuses: tuple[str, ...], timeout: float = DEADLINE_S,
                headers: dict[str, str] | None = None) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        data: dict[str, Any] = client.get(f"/api/runs/{run_id}", headers=headers).json()
        return data if data["status"] in statuses else None

    return wait_for(check, f"run {run_id} to be {' or '.join(statuses)}", timeout)


FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")


@pytest.fixture(scope="session")
def poll() -> Callable[..., Any]:
    """``poll(fn, what, timeout=...)``: wait for ``fn()`` to be truthy, with a deadline."""
    return wait_for


@pytest.fixture(scope="session")
def until_status() -> Callable[..., dict[str, Any]]:
    """``until_status(client, run_id, ("completed",))``: poll GET /api/runs/{id} until the status is one of those."""
    return wait_status


@pytest.fixture
def client_with(tmp_path: Path) -> Callable[..., contextlib.AbstractContextManager[TestClient]]:
    """``with client_with(max_live_runs=1) as c:`` a TestClient on an app with those settings."""

    @contextlib.contextmanager
    def make(**kw: Any) -> Iterator[TestClient]:
        app = create_app(make_settings(tmp_path / "data", **kw))
        with TestClient(app) as c:
            yield c

    return make


@pytest.fixture(scope="session")
def dask_cluster() -> Iterator[Any]:
    """A real Dask cluster on loopback: a scheduler and two single-threaded worker processes (nannies), shared
    by the tests that need one (it takes seconds to start). Its HTTP endpoint takes a free port: with None,
    Dask still listens on 8787, and a second cluster on the machine (another test run) would be in the way."""
    from distributed import LocalCluster

    with LocalCluster(processes=True, n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster:
        yield cluster
