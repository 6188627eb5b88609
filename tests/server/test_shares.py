"""Share links: a run's recording fetched by whoever has the link, without a token, until it expires or is revoked;
made, listed and revoked by the run's owner or the teacher only; the secret kept as its digest; bad links told
apart in words."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

from fastapi.testclient import TestClient
from test_classes import BODY, TEACHER, T, a_class, join

ClientWith = Callable[..., AbstractContextManager[TestClient]]
Until = Callable[..., dict[str, Any]]


def finished_run(client: TestClient, until: Until, headers: dict[str, str]) -> str:
    run_id = str(client.post("/api/runs", json=BODY, headers=headers).json()["id"])
    until(client, run_id, ("completed",), headers=headers)
    return run_id


def test_a_link_opens_one_recording_without_a_token_until_revoked(client_with: ClientWith, until_status: Until,
                                                                   tmp_path: Path) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada, bob = join(client, klass["code"], "Ada"), join(client, klass["code"], "Bob")
        run_id = finished_run(client, until_status, ada)
        recording = client.get(f"/api/runs/{run_id}/recording.rrd", headers=ada).content
        assert recording[:4] == b"RRF2" or len(recording) > 100
        # who may make one: the run's owner and the teacher; a classmate 403, anonymous 401
        assert client.post(f"/api/runs/{run_id}/shares", headers=bob).status_code == 403
        assert client.post(f"/api/runs/{run_id}/shares").status_code == 401
        r = client.post(f"/api/runs/{run_id}/shares", headers=ada)
        assert r.status_code == 201, r.text
        share = r.json()
        secret = share["url"].rsplit("/", 2)[-2]
        assert len(secret) >= 32 and share["working"] and share["run"] == run_id
        assert share["url"].startswith("http") and share["url"].endswith("/recording.rrd")
        # anyone with the link, no token: the recording, readable from any origin (any viewer)
        got = client.get(share["url"])
        assert got.status_code == 200 and got.content == recording
        assert got.headers["access-control-allow-origin"] == "*"
        # the link opens that recording only: the run's other routes still need rights
        assert client.get(f"/api/runs/{run_id}/recording.rrd").status_code == 401
        listed = client.get(f"/api/runs/{run_id}/shares", headers=T).json()
        assert [(s["id"], s["working"], s["url"]) for s in listed] == [(share["id"], True, None)]
        assert client.get(f"/api/runs/{run_id}/shares", headers=bob).status_code == 403
        assert client.delete(f"/api/runs/{run_id}/shares/{share['id']}", headers=bob).status_code == 403
        assert client.delete(f"/api/runs/{run_id}/shares/{share['id']}", headers=ada).status_code == 204
        r = client.get(share["url"])
        assert r.status_code == 404 and "revoked" in r.json()["detail"]
        assert client.delete(f"/api/runs/{run_id}/shares/0000beef", headers=ada).status_code == 404
        # a forged link, and one that is not a link at all
        r = client.get(share["url"].replace(secret, "A" * len(secret)))
        assert r.status_code == 404 and "unknown" in r.json()["detail"]
        assert client.get("/api/shared/<script>/recording.rrd").status_code in (404, 422)
        # the teacher may share any run
        assert client.post(f"/api/runs/{run_id}/shares", headers=T).status_code == 201
    # the index keeps the secret's digest, never the secret
    kept = b"".join(p.read_bytes() for p in (tmp_path / "data").glob("index.sqlite3*"))  # (and its WAL)
    assert share["id"].encode() in kept and secret.encode() not in kept


def test_a_link_expires_and_links_outlive_a_restart(client_with: ClientWith, until_status: Until) -> None:
    with client_with(share_lifetime_s=60) as client:  # solo: the one user makes links too
        run_id = finished_run(client, until_status, {})
        short = client.post(f"/api/runs/{run_id}/shares").json()
        assert client.get(short["url"]).status_code == 200
    with client_with(share_lifetime_s=3600) as client:
        assert client.get(short["url"]).status_code == 200  # after a restart
        long = client.post(f"/api/runs/{run_id}/shares").json()
        later = datetime.fromisoformat(short["expires"]) + timedelta(seconds=1)
        assert later < datetime.fromisoformat(long["expires"])
        client.app.state.shares.now = lambda: later  # type: ignore[attr-defined]
        r = client.get(short["url"])
        assert r.status_code == 404 and "expired" in r.json()["detail"]
        assert client.get(long["url"]).status_code == 200
        assert [s["working"] for s in client.get(f"/api/runs/{run_id}/shares").json()] == [False, True]


def test_a_run_has_a_bounded_number_of_links_and_a_running_runs_link_follows_it(client_with: ClientWith,
                                                                               until_status: Until) -> None:
    with client_with(max_shares_per_run=2) as client:
        run_id = finished_run(client, until_status, {})
        first = client.post(f"/api/runs/{run_id}/shares").json()
        assert client.post(f"/api/runs/{run_id}/shares").status_code == 201
        r = client.post(f"/api/runs/{run_id}/shares")
        assert r.status_code == 429 and "max_shares_per_run = 2" in r.json()["detail"]
        client.delete(f"/api/runs/{run_id}/shares/{first['id']}")  # a revoked one makes room
        assert client.post(f"/api/runs/{run_id}/shares").status_code == 201
        assert client.post("/api/runs/0123456789abcdef/shares").status_code == 404
        # a running run's link: made while it runs, it follows its recording until the run ends, whole
        live = client.post("/api/runs", json={"preset": "C1", "mode": "live", "realtime_factor": 1.0,
                                              "overrides": {"duration": 2.0}}).json()
        until_status(client, live["id"], ("running",))  # (2 s of wall time: seen running)
        r = client.post(f"/api/runs/{live['id']}/shares")
        assert r.status_code == 201, r.text
        followed = client.get(r.json()["url"])  # (the test client reads it to its end: the run's)
        assert followed.status_code == 200
        until_status(client, live["id"], ("completed",))
        assert followed.content == client.get(f"/api/runs/{live['id']}/recording.rrd").content
    with client_with(record=False) as client:  # no recordings: nothing to share, and said why
        run_id = finished_run(client, until_status, {})
        r = client.post(f"/api/runs/{run_id}/shares")
        assert r.status_code == 404 and "PM1R_RECORD=false" in r.json()["detail"]
