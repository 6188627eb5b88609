"""A live run whose lane runs against a rig: the request's checks (403, 409, 422), the rig lane equal to its
simulated twin against an ideal rig in lockstep (a change included), round trips and deadline misses against a
real-time rig with latency, and a rig that is not there."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import FINISHED, make_settings, wait_status
from fastapi.testclient import TestClient
from support import Rig, wait_for

import sim_core
from server.main import create_app

C1_FAST = {"ts": 0.002}


def _closed_port() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"udp://127.0.0.1:{s.getsockname()[1]}"


@pytest.fixture(scope="module")
def rigs() -> Iterator[dict[str, Any]]:
    lockstep = Rig("--udp", "127.0.0.1:0", "--preset", "C1", "--lockstep", "--timeout", "2")
    late = Rig("--udp", "127.0.0.1:0", "--preset", "C1", "--set", "ts=0.002", "--latency", "0.1", "--jitter", "0.4",
               "--deadline", "0.8", "--seed", "3")
    yield {"lockstep": lockstep.address, "late": late.address, "dead": _closed_port()}
    lockstep.close()
    late.close()


@pytest.fixture(scope="module")
def client(rigs: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = make_settings(tmp_path_factory.mktemp("data"), rigs=",".join(rigs.values()), record=False)
    with TestClient(create_app(settings)) as c:
        yield c


def _start(client: TestClient, address: str, duration: float, lane: str = "adrc", **kw: Any) -> Any:
    body = {"preset": "C1", "mode": "live", "overrides": {"duration": duration, **kw.pop("overrides", {})},
            "rig": {"lane": lane, "address": address}, **kw}
    return client.post("/api/runs", json=body)


def _signals(client: TestClient, run_id: str) -> dict[str, dict[str, np.ndarray]]:
    data = client.get(f"/api/runs/{run_id}/signals").json()
    return {lane: {k: np.array([np.nan if v is None else v for v in vals], dtype=float) for k, vals in sig.items()}
            for lane, sig in data["lanes"].items()}


def test_the_rig_lane_against_an_ideal_rig_in_lockstep_is_its_simulated_twin_through_a_change(
        client: TestClient, rigs: dict[str, str]) -> None:
    first = _start(client, rigs["lockstep"], 60.0)
    assert first.status_code == 201, first.text
    run_id = first.json()["id"]
    wait_status(client, run_id, ("running",))
    # one run per rig: a second is refused, naming the run that holds it
    second = _start(client, rigs["lockstep"], 1.0)
    assert second.status_code == 409 and run_id in second.json()["detail"], second.text
    assert client.get("/api/rigs").json()["items"][0] == {"address": rigs["lockstep"], "busy": True, "run": run_id}
    # the rig's clock cannot pause nor change its pace
    paused = client.post(f"/api/runs/{run_id}/pause")
    assert paused.status_code == 409 and "cannot pause" in paused.json()["detail"]
    rate = client.patch(f"/api/runs/{run_id}", json={"realtime_factor": 2.0})
    assert rate.status_code == 409 and "pace" in rate.json()["detail"]
    wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["t"] > 0.05, "the run to go on")
    changed = client.patch(f"/api/runs/{run_id}", json={"overrides": {"lanes.adrc.omega": 120.0, "lanes.adrc.kp": 9.0,
                                                                          "lanes.adrc.beta_hat": 2.0}})
    assert changed.status_code == 200, changed.text
    at = changed.json()["event"]["sample"]
    wait_for(lambda: client.get(f"/api/runs/{run_id}").json()["t"] > (at + 200) * 1e-3, "samples after the change")
    stopped = client.post(f"/api/runs/{run_id}/stop").json()
    assert stopped["status"] == "stopped" and stopped["rig"]["lane"] == "adrc"
    sig = _signals(client, run_id)
    assert set(sig) == {"adrc", "mfc", "adrc_rig"}
    n = len(sig["adrc_rig"]["t"])
    assert n > at + 200 and len(sig["adrc"]["t"]) == n
    for key in ("y", "u", "u_cmd", "d_hat", "e"):  # the same plant, the same controller, the same change
        np.testing.assert_allclose(sig["adrc_rig"][key], sig["adrc"][key], rtol=0, atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(sig["adrc_rig"]["q_link"], sig["adrc_rig"]["y"])
    assert np.all(np.isnan(sig["adrc_rig"]["q"])) and np.all(np.isnan(sig["adrc_rig"]["energy"]))
    # the change made a difference from sample ``at`` on: the run without it (simulated here) is the same before
    plain = sim_core.simulate(sim_core.preset("C1", {"duration": n * 1e-3})).lanes["adrc"].signals
    assert plain is not None
    np.testing.assert_allclose(sig["adrc_rig"]["u"][:at], plain["u"][:at], rtol=0, atol=1e-9)
    assert np.abs(sig["adrc_rig"]["d_hat"][at + 1:n] - plain["d_hat"][at + 1:n]).max() > 1e-3  # (a new observer)

    # the rig is free once that run has ended: a new run on it completes, its residual ~0
    again = _start(client, rigs["lockstep"], 0.3)
    assert again.status_code == 201, again.text
    run = wait_status(client, again.json()["id"], FINISHED)
    assert run["status"] == "completed", run["message"]
    assert "adrc_rig" in run["lanes"] and run["lanes"]["adrc_rig"]["status"] == "completed"
    # over the rig lane's arrays, and the kernel's sums for its twin
    mine, twin = run["lanes"]["adrc_rig"]["metrics"], run["lanes"]["adrc"]["metrics"]
    for key in ("iae", "ise", "max_e", "tv_u", "sat_frac"):
        assert mine[key] == pytest.approx(twin[key], rel=1e-6, abs=1e-12), key
    assert mine["iae_true"] is None and mine["energy"] is None  # (the rig does not say where the link truly is)
    assert run["rig"]["samples"] == 300 and run["rig"]["misses"] == 0 and run["rig"]["lost"] == 0
    assert run["events"][-1]["rig"]["samples"] == 300
    rows = client.get(f"/api/runs/{run['id']}/rig").json()
    assert rows["k0"] == 0 and rows["n"] == 300 == rows["next"] and rows["lane"] == "adrc_rig"
    assert max(abs(r) for r in rows["residual"]) < 1e-9
    assert all(f == 0 for f in rows["flags"]) and all(r is not None and r >= 0 for r in rows["rtt"])
    assert rows["summary"]["samples"] == 300
    page = client.get(f"/api/runs/{run['id']}/rig", params={"since": 290}).json()
    assert page["k0"] == 290 and len(page["t"]) == 10 and page["t"][0] == pytest.approx(0.29)
    # kept with the run's files too: read back from there once the server no longer holds them
    manager = client.app.state.manager
    wait_for(lambda: manager.store.rig_path(run["id"]).exists(), "the rig's extras to be written")
    manager.rigs.extras.clear()
    assert client.get(f"/api/runs/{run['id']}/rig").json() == rows


def test_against_a_real_time_rig_round_trips_and_deadline_misses_are_recorded(
        client: TestClient, rigs: dict[str, str]) -> None:
    # ts = 2 ms; each way takes 0.1 to 0.5 ms and the voltage must be in effect 0.8 ms after its sample
    made = _start(client, rigs["late"], 0.6, overrides=C1_FAST)
    assert made.status_code == 201, made.text
    run = wait_status(client, made.json()["id"], FINISHED)
    assert run["status"] == "completed", run["message"]
    rig = run["rig"]
    assert rig["samples"] == 300 and rig["rtt_s"]["median"] > 2e-4
    assert rig["rtt_s"]["p99"] >= rig["rtt_s"]["median"] and rig["rtt_s"]["max"] >= rig["rtt_s"]["p99"]
    rows = client.get(f"/api/runs/{run['id']}/rig").json()
    missed = [f is not None and f & 1 for f in rows["flags"]]
    assert 0 < sum(missed) == rig["misses"] < 300
    assert all(u == 0.0 for u, m in zip(rows["u_rig"], missed, strict=True) if m)  # the watchdog's 0 V
    # its worker runs at the server's priority, not below it as the simulations' do (its deadlines are the rig's)
    pids = [w.pid for w in client.app.state.manager.rig_workers if w.alive]  # (one is kept for the next)
    assert pids and all(os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0) for pid in pids)


def test_a_rig_that_is_not_there_fails_the_run_saying_so(client: TestClient, rigs: dict[str, str]) -> None:
    made = _start(client, rigs["dead"], 0.3)
    assert made.status_code == 201, made.text
    run = wait_status(client, made.json()["id"], FINISHED)
    assert run["status"] == "failed" and f"nothing listens at {rigs['dead']}" in run["message"], run
    assert next(r for r in client.get("/api/rigs").json()["items"] if r["address"] == rigs["dead"])["busy"] is False


def test_bad_rig_requests_are_refused_naming_the_field(client: TestClient, rigs: dict[str, str]) -> None:
    lock = rigs["lockstep"]
    cases: list[tuple[dict[str, Any], int, str]] = [
        ({"mode": "batch"}, 422, "mode = 'batch'"),
        ({"realtime_factor": 2.0}, 422, "realtime_factor = 2 with rig"),
        ({"rig": {"lane": "nope", "address": lock}}, 422, "rig.lane = 'nope': not a lane"),
        ({"overrides": {"lanes.mfc.derivative": "exact"}, "rig": {"lane": "mfc", "address": lock}}, 422,
         "rig.lane = 'mfc': lanes.mfc.derivative = 'exact'"),
        ({"rig": {"lane": "adrc", "address": "udp://10.0.0.1:9"}}, 403, "allowed: " + lock),
        ({"rig": {"lane": "adrc", "address": "tcp://x"}}, 422, "rig.address"),
    ]
    for extra, code, words in cases:
        body = {"preset": "C1", "mode": "live", "rig": {"lane": "adrc", "address": lock}, **extra}
        got = client.post("/api/runs", json=body)
        assert got.status_code == code and words in got.json()["detail"], (extra, got.text)
    assert client.get("/api/rigs").json()["items"][0]["busy"] is False  # none of them took the rig


def test_no_rigs_by_default_and_a_run_without_one_has_no_extras(tmp_path: Path) -> None:
    with TestClient(create_app(make_settings(tmp_path / "data"))) as c:
        assert c.get("/api/rigs").json() == {"items": []}
        got = c.post("/api/runs", json={"preset": "C1", "mode": "live", "rig": {"lane": "adrc",
                                                                                 "address": "udp://127.0.0.1:9"}})
        assert got.status_code == 403 and "it drives none (PM1R_RIGS is empty)" in got.json()["detail"]
        batch = c.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.01}}).json()
        assert c.post(f"/api/runs/{batch['id']}/stop").json()["status"] == "stopped"  # (before it started)
        missing = c.get(f"/api/runs/{batch['id']}/rig")
        assert missing.status_code == 404 and "no rig" in missing.json()["detail"]
