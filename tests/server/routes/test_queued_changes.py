"""PATCH on a live run that is still queued (its worker is starting): the change is accepted, applied from the
first sample and recorded as an event at t = 0, exactly as if the run had been created with it."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from support import wait_for

import sim_core
import sim_core.scenario

FINISHED = ("completed", "stopped", "failed", "diverged", "interrupted")
Until = Callable[..., dict[str, Any]]
ClientWith = Callable[..., contextlib.AbstractContextManager[TestClient]]
BASE = {"duration": 0.5}
CHANGE = {"lanes.adrc.kp": 25, "reference.amplitude": 0.3}


def live(client: TestClient, **overrides: Any) -> dict[str, Any]:
    r = client.post("/api/runs", json={"preset": "demo", "mode": "live", "realtime_factor": 5,
                                       "overrides": {**BASE, **overrides}})
    assert r.status_code == 201, r.text
    data: dict[str, Any] = r.json()
    return data


def test_a_change_to_a_queued_run_applies_from_its_first_sample(client_with: ClientWith, until_status: Until
                                                                ) -> None:
    # a fresh server without warm workers: the first live run waits for its worker to start
    with client_with() as client:
        run = live(client)
        assert run["status"] == "queued"
        assert run["waiting"]["reason"].startswith(("starting the engine", "compiling the kernels"))
        assert run["waiting"]["since"] >= run["created"] and run["waiting"]["seconds"] >= 0  # its worker, spawned now
        url = f"/api/runs/{run['id']}"
        r = client.patch(url, json={"overrides": CHANGE, "realtime_factor": 10})
        assert r.status_code == 200, r.text
        answer = r.json()
        assert answer["event"] == {"t": 0.0, "sample": 0, "overrides": CHANGE}
        assert answer["realtime_factor"] == 10
        assert answer["scenario"]["lanes"]["adrc"]["kp"] == 25
        assert client.get(url).json()["events"] == [answer["event"]]  # visible at once, before it starts
        final = until_status(client, run["id"], FINISHED)
        assert final["status"] == "completed"
        assert final["events"] == [answer["event"]]  # the worker's own record of it: the same
        assert final["realtime_factor"] == 10 and final["waiting"] is None
        signals = client.get(f"{url}/signals").json()["lanes"]

    # a change at t = 0 is the run created with it: the same engine gives the same samples
    expected = sim_core.simulate(sim_core.preset("demo", overrides={**BASE, **CHANGE}))
    for name, lane in expected.lanes.items():
        assert lane.signals is not None
        for key in ("q_ref", "y", "u"):
            np.testing.assert_allclose(signals[name][key], lane.signals[key], rtol=1e-12, atol=1e-12)
    unchanged = sim_core.simulate(sim_core.preset("demo", overrides=BASE)).lanes["adrc"].signals
    assert unchanged is not None and not np.allclose(signals["adrc"]["q_ref"], unchanged["q_ref"])


def test_a_queued_run_refuses_what_a_running_one_refuses(client_with: ClientWith, until_status: Until) -> None:
    with client_with() as client:
        run = live(client, duration=30)
        url = f"/api/runs/{run['id']}"
        r = client.patch(url, json={"overrides": {"lanes.adrc.omega": -3}})
        assert r.status_code == 422 and "lanes.adrc.omega" in r.json()["detail"]
        r = client.patch(url, json={"overrides": {"ts": 0.002}})
        assert r.status_code == 422 and "ts" in r.json()["detail"]  # Run.retune's own rule
        r = client.patch(url, json={"overrides": {"lanes.mfc": None}})
        assert r.status_code == 422 and "lanes" in r.json()["detail"]
        assert client.patch(url, json={"realtime_factor": 1e9}).status_code == 422
        assert client.get(url).json()["events"] == []  # nothing refused is kept
        stopped = client.post(f"{url}/stop").json()
        assert stopped["status"] == "stopped"
        assert client.patch(url, json={"overrides": {"lanes.adrc.kp": 1}}).status_code == 409
        final = until_status(client, run["id"], FINISHED)
        assert final["events"] == [] and final["t"] == 0.0
        # it ended before its first sample: its signals are every lane's columns, empty, before and after its save
        empty = {lane: {key: [] for key in sim_core.SIGNALS} for lane in ("adrc", "mfc", "pd")}
        assert client.get(f"{url}/signals").json()["lanes"] == empty
        wait_for(lambda: client.get(url).json()["saved"], "the stopped run to be saved")
        assert client.get(f"{url}/signals").json()["lanes"] == empty
        csv = client.get(f"{url}/signals", params={"format": "csv", "lanes": "mfc"})
        assert csv.status_code == 200 and csv.text.splitlines()[1:] == []


REFUSED = [
    {"overrides": {"lanes.adrc.omega": -3}},
    {"overrides": {"ts": 0.002}},
    {"overrides": {"lanes.mfc": None}},
    {"overrides": {"lanes.adrc.controller": "pd"}},
    {"overrides": {"lanes.adrc.no_such_gain": 1}},
    {"overrides": {"reference.amplitude": "high"}},
    {"realtime_factor": 1e9},
    {"overrides": {"lanes.adrc.kp": 30}, "realtime_factor": 1e9},
]


def waiting_for_its_worker(client: TestClient, url: str) -> bool:
    """The run is queued and its worker does not have its job: a PATCH takes the queued path."""
    run = client.get(url).json()
    return bool(run["status"] == "queued" and not run["waiting"]["reason"].startswith("starting the run"))


def test_a_queued_and_a_running_run_refuse_the_same_changes_with_the_same_answers(client_with: ClientWith,
                                                                                 until_status: Until) -> None:
    with client_with() as client:
        run = live(client, duration=30)
        url = f"/api/runs/{run['id']}"
        assert waiting_for_its_worker(client, url)
        queued = [client.patch(url, json=body) for body in REFUSED]
        assert waiting_for_its_worker(client, url)  # (every answer above came from the queued path)
        until_status(client, run["id"], ("running",))
        running = [client.patch(url, json=body) for body in REFUSED]
        assert [(r.status_code, r.json()) for r in running] == [(r.status_code, r.json()) for r in queued]
        assert all(r.status_code == 422 for r in queued), [r.text for r in queued]
        assert client.get(url).json()["events"] == []  # nothing refused is kept
        client.post(f"{url}/stop")


def test_a_change_is_validated_once_whether_the_run_is_queued_or_running(
        client_with: ClientWith, until_status: Until, monkeypatch: pytest.MonkeyPatch) -> None:
    validated: list[object] = []
    real = sim_core.scenario.validate

    def counted(*args: Any, **kw: Any) -> sim_core.Scenario:
        validated.append(args)
        return real(*args, **kw)

    with client_with() as client:
        run = live(client, duration=30)
        url = f"/api/runs/{run['id']}"
        assert waiting_for_its_worker(client, url)
        monkeypatch.setattr(sim_core.scenario, "validate", counted)
        r = client.patch(url, json={"overrides": {"lanes.adrc.kp": 25}})
        assert r.status_code == 200 and r.json()["event"]["t"] == 0.0
        assert len(validated) == 1  # queued: checked once, kept with its job (the worker applies it as it is)
        monkeypatch.undo()
        until_status(client, run["id"], ("running",))
        wait_for(lambda: client.get(url).json()["t"] > 0, "the run's first samples")
        validated.clear()
        monkeypatch.setattr(sim_core.scenario, "validate", counted)
        r = client.patch(url, json={"overrides": {"lanes.adrc.kp": 30}})
        assert r.status_code == 200 and r.json()["event"]["t"] > 0.0
        assert len(validated) == 1  # running: checked once here, and the worker trusts it (test_worker_process)
        assert r.json()["scenario"]["lanes"]["adrc"]["kp"] == 30
        monkeypatch.undo()
        client.post(f"{url}/stop")
