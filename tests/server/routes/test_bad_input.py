"""Bad input is refused with a clear error (the status, and a message naming the field and the value) and
changes nothing: a refused POST creates no run, a refused PATCH leaves the live run as it was."""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from support import wait_for

from server.config import Settings

Until = Callable[..., dict[str, Any]]
JSON = {"content-type": "application/json"}
LIMIT = Settings.model_fields["max_body_bytes"].default


def run_ids(client: TestClient) -> list[str]:
    return [item["id"] for item in client.get("/api/runs", params={"limit": 500}).json()["items"]]


# (raw JSON body, what the message must say); raw text because JSON's NaN literal and 1e999 (inf) are the point
BAD_RUNS = [
    ('{"preset": "C1", "overrides": {"lanes.adrc.omega": NaN}}', ["lanes.adrc.omega = nan", "finite"]),
    ('{"preset": "C1", "overrides": {"disturbance.amplitude": 1e999}}', ["disturbance.amplitude = inf", "finite"]),
    ('{"preset": "C1", "overrides": {"measurement.noise_std": -Infinity}}', ["measurement.noise_std = -inf"]),
    ('{"mode": "live", "realtime_factor": NaN}', ["realtime_factor = nan", "finite"]),
    ('{"mode": "live", "realtime_factor": 1e999}', ["realtime_factor = inf", "finite"]),
    ('{"mode": "live", "realtime_factor": 1e-9}', ["realtime_factor = 1e-09", "greater than or equal to 0.001"]),
    ('{"mode": "live", "realtime_factor": true}', ["realtime_factor = True", "valid number"]),
    ('{"mode": "live", "realtime_factor": "2"}', ["realtime_factor = '2'", "valid number"]),
    ('{"scenario": {"duration": 1, "ts": NaN}}', ["ts = nan", "finite"]),
    ('{"overrides": {"lanes.pd": {"controller": "pd", "kp": NaN}}}', ["lanes.pd.kp = nan", "finite"]),
    ('{"overrides": NaN}', ["overrides = nan"]),
    ('{"preset": "C1", "overrides": {"ts": 0}}', ["ts = 0", "0.0 < ts <= 10.0"]),
    ('{"preset": "C1", "overrides": {"ts": -0.001}}', ["ts = -0.001", "0.0 < ts"]),
    ('{"preset": "C1", "overrides": {"duration": 0.5, "ts": 1.0}}', ["ts = 1.0 s", "longer than duration = 0.5 s"]),
    ('{"preset": "C1", "overrides": {"duration": 0}}', ["duration = 0", "0.0 < duration"]),
    ('{"preset": "C1", "overrides": {"duration": 4000}}', ["duration = 4000", "duration <= 3600.0 s (server limit)"]),
    ('{"preset": "C1", "overrides": {"ts": 1e-5, "duration": 100}}', ["duration / ts = 10000000 samples",
                                                                       "at most 1000000 samples"]),
    ('{"preset": "C1", "overrides": {"substeps": 5000}}', ["substeps = 5000", "1 <= substeps <= 1000"]),
    # forward Euler's observer poles are at 1 - omega ts: unstable from omega ts = 2 on, 2000 rad/s at 1 ms
    ('{"preset": "C1", "overrides": {"lanes.adrc.discretization": "euler", "lanes.adrc.omega": 3000}}',
     ["lanes.adrc.omega = 3000", "ts = 0.001 s", "unstable", "largest stable omega is below 2000 rad/s"]),
    ('{"preset": "C1", "overrides": {"ts": 0.01, "lanes.adrc.discretization": "euler", "lanes.adrc.omega": 250}}',
     ["lanes.adrc.omega = 250", "ts = 0.01 s", "largest stable omega is below 200 rad/s"]),
    ('{"preset": "C9"}', ["preset = 'C9'", "unknown", "C1"]),
    ('{"preset": ""}', ["preset = ''", "unknown"]),
    ('{"preset": "C1", "overrides": {"lanes.lqr.omega": 1}}', ["lanes.lqr.omega", "no lane 'lqr'", "adrc, mfc"]),
    ('{"preset": "C1", "overrides": {"plant.J2": 1}}', ["plant.J2 = 1", "unknown field 'J2'"]),
    ('{"preset": "C1", "overrides": {"lanes.adrc.omeg": 4}}', ["lanes.adrc.omeg = 4", "unknown field"]),
    ('{"presets": "C1"}', ["presets = 'C1'", "unknown field"]),
    ('{"preset": "C1", "mode": "fast"}', ["mode = 'fast'", "'batch' or 'live'"]),
    (json.dumps({"preset": "C1", "overrides": {f"lanes.l{i}": {"controller": "pd"} for i in range(8)}}),
     ["lanes: 10 lanes", "at most 8"]),
    ('{"preset": "C1", "overrides": {"lanes.adrc.omega": 1e999', ["body: not valid JSON"]),
    ('[1, 2]', ["body = [1, 2]"]),
]


@pytest.mark.parametrize(("body", "said"), BAD_RUNS, ids=[b[:60] for b, _ in BAD_RUNS])
def test_a_bad_run_is_422_naming_the_field_and_value_and_creates_nothing(client: TestClient, body: str,
                                                                        said: list[str]) -> None:
    before = run_ids(client)
    r = client.post("/api/runs", content=body, headers=JSON)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, str)
    for words in said:
        assert words in detail, detail
    assert run_ids(client) == before


@pytest.mark.parametrize(("url", "said"), [
    ("/api/runs?limit=0", ["query parameter limit = '0'", "greater than or equal to 1"]),
    ("/api/runs?status=lost", ["query parameter status = 'lost'"]),
    ("/api/runs/xyz", ["path parameter run_id = 'xyz'", "[0-9a-f]{16}"]),
    ("/api/runs/0123456789abcdef/signals?every=0", ["query parameter every = '0'"]),
])
def test_bad_query_and_path_parameters_are_422_naming_them(client: TestClient, url: str, said: list[str]) -> None:
    r = client.get(url)
    assert r.status_code == 422, r.text
    for words in said:
        assert words in r.json()["detail"]


# ------------------------------------------------------------------------------------------- body size


def test_a_body_over_the_limit_is_413_before_it_is_parsed(client: TestClient) -> None:
    before = run_ids(client)
    big = b'{"preset": "C1", "overrides": {"name": "' + b"x" * LIMIT + b'"}}'
    r = client.post("/api/runs", content=big, headers=JSON)
    assert r.status_code == 413
    assert r.json()["detail"] == (f"request body of {len(big)} bytes: larger than max_body_bytes = {LIMIT} "
                                  "(PM1R_MAX_BODY_BYTES)")
    # not parsed: the same size of invalid JSON gets the same answer, not a JSON error
    assert client.post("/api/runs", content=b"{" * (LIMIT + 1), headers=JSON).status_code == 413
    assert client.patch("/api/runs/0123456789abcdef", content=big, headers=JSON).status_code == 413
    assert run_ids(client) == before


def test_a_chunked_body_over_the_limit_is_413_too(client: TestClient) -> None:
    def pieces() -> Iterator[bytes]:  # no Content-Length: the server counts what arrives
        yield b'{"preset": "C1", "overrides": {"name": "'
        for _ in range(LIMIT // 65536 + 1):
            yield b"x" * 65536
        yield b'"}}'

    before = run_ids(client)
    r = client.post("/api/runs", content=pieces(), headers=JSON)
    assert r.status_code == 413
    assert r.json()["detail"] == f"request body: more than max_body_bytes = {LIMIT} bytes (PM1R_MAX_BODY_BYTES)"
    assert run_ids(client) == before
    # a small chunked body is read whole and handed on
    r = client.post("/api/runs", content=iter([b'{"preset": "C1", ', b'"overrides": {"duration": 0.05}}']),
                    headers=JSON)
    assert r.status_code == 201, r.text


def test_the_body_limit_is_a_setting(client_with: Callable[..., Any]) -> None:
    with client_with(max_body_bytes=2048) as client:
        assert client.get("/api/health").json()["limits"]["max_body_bytes"] == 2048
        body = '{"preset": "C1", "overrides": {"name": "' + "x" * 2100 + '"}}'
        assert client.post("/api/runs", content=body, headers=JSON).status_code == 413
        assert client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.05}}).status_code == 201


# ----------------------------------------------------------------------------------------- live changes


@pytest.fixture(scope="module")
def live(client: TestClient, until_status: Until) -> Iterator[dict[str, Any]]:
    run = client.post("/api/runs", json={"preset": "C1", "mode": "live", "overrides": {"duration": 120}}).json()
    yield until_status(client, run["id"], ("running",))
    client.post(f"/api/runs/{run['id']}/stop")


BAD_PATCHES = [
    ('{"overrides": {"lanes.adrc.omega": NaN}}', 422, ["lanes.adrc.omega = nan", "finite"]),
    ('{"overrides": {"lanes.adrc.kp": 1e999}}', 422, ["lanes.adrc.kp = inf", "finite"]),
    ('{"realtime_factor": NaN}', 422, ["realtime_factor = nan", "finite"]),
    ('{"realtime_factor": 0}', 422, ["realtime_factor = 0", "greater than or equal to 0.001"]),
    ('{"realtime_factor": false}', 422, ["realtime_factor = False", "valid number"]),
    ('{"realtime_factor": 5e-324}', 422, ["realtime_factor = 5e-324", "greater than or equal to 0.001"]),
    ('{"realtime_factor": 5000}', 422, ["realtime_factor = 5000", "max_realtime_factor"]),
    ('{"overrides": {"ts": 0.002}}', 422, ["ts = 0.002", "cannot change during a run"]),
    ('{"overrides": {"lanes.adrc.discretization": "euler", "lanes.adrc.omega": 2500}}', 422,
     ["lanes.adrc.omega = 2500", "largest stable omega is below 2000 rad/s"]),
    ('{"overrides": {"lanes.pd": {"controller": "pd"}}}', 422, ["cannot add or remove lanes"]),
    ('{"overrides": {"lanes.lqr.kp": 1}}', 422, ["no lane 'lqr'"]),
    ('{"overrides": {"plant.J2": 1}}', 422, ["plant.J2 = 1", "unknown field"]),
    ('{"overrides": {"duration": 4000}}', 422, ["duration = 4000", "server limit"]),
    ('{"override": {}}', 422, ["override = {}", "unknown field"]),
]


@pytest.mark.parametrize(("body", "status", "said"), BAD_PATCHES, ids=[b[:50] for b, _, _ in BAD_PATCHES])
def test_a_refused_change_leaves_the_live_run_as_it_was(client: TestClient, live: dict[str, Any], body: str,
                                                        status: int, said: list[str]) -> None:
    before = client.get(f"/api/runs/{live['id']}").json()
    r = client.patch(f"/api/runs/{live['id']}", content=body, headers=JSON)
    assert r.status_code == status, r.text
    for words in said:
        assert words in r.json()["detail"]
    after = client.get(f"/api/runs/{live['id']}").json()
    assert after["status"] == "running" and after["events"] == [] and after["scenario"] == before["scenario"]
    assert after["realtime_factor"] == before["realtime_factor"] and after["t"] >= before["t"]


def test_changes_to_a_finished_run_are_409_naming_its_status(client: TestClient, until_status: Until) -> None:
    run = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.05}}).json()
    until_status(client, run["id"], ("completed",))
    done = wait_for(lambda: (r := client.get(f"/api/runs/{run['id']}").json())["saved"] and r, "its save")
    for method, url, body in [("PATCH", "", {"overrides": {"lanes.adrc.kp": 1}}), ("POST", "/pause", None),
                              ("POST", "/resume", None), ("POST", "/stop", None)]:
        r = client.request(method, f"/api/runs/{run['id']}{url}", json=body)
        assert r.status_code == 409, r.text
        assert f"run {run['id']} is completed" in r.json()["detail"]
    assert client.get(f"/api/runs/{run['id']}").json() == done
