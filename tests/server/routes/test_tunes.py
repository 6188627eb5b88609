"""/api/tunes through the real app (TestClient, lifespan): a tune created (201) and followed to its result, which
equals ``pm1r tune --json``'s for the same seed; progress seen while it runs; cancel; who may see and cancel a tune
in class mode (anonymous 401, a classmate 403, beyond the queue 429) and their turns across owners; bad input
refused at once with 422; only the last finished tunes kept."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable
from typing import Any

import pytest
from fastapi.testclient import TestClient
from support import wait_for

from server.cli import main

ClientWith = Callable[..., contextlib.AbstractContextManager[TestClient]]
FINISHED = ("completed", "failed", "cancelled")
TOKEN = "teacher-s3cret"
TEACHER = {"Authorization": f"Bearer {TOKEN}"}

BODY: dict[str, Any] = {
    "preset": "C1-motor", "overrides": {"duration": 1.0}, "lane": "adrc",
    "params": {"lanes.adrc.omega": [50, 1500], "lanes.adrc.kp": [1, 1e4]},
    "objective": "iae", "constraints": ["tv_u<40"], "budget": 40, "seed": 5,
}
CLI = ["tune", "--preset", "C1-motor", "--lane", "adrc", "--duration", "1", "--param", "lanes.adrc.omega=50:1500",
       "--param", "lanes.adrc.kp=1:1e4", "--objective", "iae", "--constraint", "tv_u<40", "--budget", "40",
       "--seed", "5", "--json"]
# long enough to be seen running and to be cancelled: 5000 runs of 10 s (seconds of one core)
LONG: dict[str, Any] = {**BODY, "overrides": {"duration": 10.0}, "budget": 5000, "constraints": []}


def create(client: TestClient, body: dict[str, Any], headers: dict[str, str] | None = None) -> dict[str, Any]:
    r = client.post("/api/tunes", json=body, headers=headers)
    assert r.status_code == 201, r.text
    data: dict[str, Any] = r.json()
    assert r.headers["location"] == f"/api/tunes/{data['id']}" == data["links"]["self"]
    return data


def until(client: TestClient, tune_id: str, check: Callable[[dict[str, Any]], bool],
          headers: dict[str, str] | None = None, what: str = "finished") -> dict[str, Any]:
    def seen() -> dict[str, Any] | None:
        data: dict[str, Any] = client.get(f"/api/tunes/{tune_id}", headers=headers).json()
        return data if check(data) else None

    found: dict[str, Any] = wait_for(seen, f"tune {tune_id} {what}", 60)
    return found


def test_a_tune_gives_the_cli_result_for_the_same_seed(client: TestClient,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    tune = create(client, BODY)
    assert tune["status"] in ("queued", "running") and tune["budget"] == 40 and tune["lane"] == "adrc"
    assert tune["params"] == {"lanes.adrc.omega": [50, 1500], "lanes.adrc.kp": [1, 1e4]}
    done = until(client, tune["id"], lambda d: d["status"] in FINISHED)
    assert done["status"] == "completed", done["message"]
    assert main(CLI) == 0
    cli = json.loads(capsys.readouterr().out)
    result = done["result"]
    assert result["best"] == cli["best"] and result["metrics"] == cli["metrics"]
    assert result == cli  # every field: evaluations, feasibility, history
    assert result["feasible"] is True and result["metrics"]["tv_u"] < 40
    # the progress is the history of the best so far, ending where the result is
    assert done["progress"]["evaluations"] == result["evaluations"] <= 40
    assert done["history"] == result["history"]
    assert done["progress"]["best"]["objective"] == result["metrics"]["iae"]
    evaluations = [h["evaluations"] for h in done["history"]]
    assert evaluations == sorted(evaluations) and len(evaluations) >= 2
    assert any(t["id"] == tune["id"] for t in client.get("/api/tunes").json()["items"])
    assert client.post(f"/api/tunes/{tune['id']}/cancel").status_code == 409  # it has ended


def test_progress_is_seen_and_a_tune_is_cancelled(client: TestClient) -> None:
    tune = create(client, LONG)
    running = until(client, tune["id"], lambda d: d["progress"]["evaluations"] > 0 or d["status"] in FINISHED,
                    what="with progress")
    assert running["status"] == "running", running["message"]
    assert 0 < running["progress"]["evaluations"] < 5000 and running["progress"]["best"]["feasible"] is True
    r = client.post(f"/api/tunes/{tune['id']}/cancel")
    assert r.status_code == 200, r.text
    ended = until(client, tune["id"], lambda d: d["status"] in FINISHED)
    assert ended["status"] == "cancelled" and ended["result"] is None
    assert ended["progress"]["evaluations"] < 5000 and "cancelled after" in ended["message"]
    listed = client.get("/api/tunes", params={"status": "cancelled"}).json()["items"]
    assert [t["id"] for t in listed] == [tune["id"]]


@pytest.mark.parametrize(("change", "field", "words"), [
    ({"budget": 10_000}, "budget", ["budget = 10000", "1..5000", "PM1R_MAX_TUNE_BUDGET"]),
    ({"budget": 0}, "budget", ["greater than or equal to 1"]),
    ({"params": {"lanes.adrc.omega": [1500, 50]}}, "params", ["params.lanes.adrc.omega = [1500.0, 50.0]",
                                                              "below the high end"]),
    ({"params": {}}, "params", ["at least one"]),
    ({"params": {"lanes.adrc.nonsense": [1, 2]}}, "params", ["lanes.adrc.nonsense", "known: controller, omega"]),
    ({"params": {"lanes.adrc.omega": [50]}}, "params", ["at least 2"]),
    ({"lane": "pid"}, "lane", ["lane = 'pid'", "adrc"]),
    ({"objective": "speed"}, "objective", ["speed", "iae"]),
    ({"constraints": ["tv_u<40", "tv_u=4"]}, "constraints[1] = 'tv_u=4'", ["QUANTITY<VALUE", "phase_margin_deg"]),
    ({"preset": "nope"}, "preset", ["nope"]),
    ({"overrides": {"duration": -1}}, "duration", ["duration"]),
])
def test_bad_input_is_refused_at_once_naming_the_field(client: TestClient, change: dict[str, Any], field: str,
                                                       words: list[str]) -> None:
    r = client.post("/api/tunes", json={**BODY, **change})
    assert r.status_code == 422, r.text
    detail = json.dumps(r.json()["detail"])
    assert field in detail, detail
    for word in words:
        assert word in detail, detail


def test_class_mode_owners_queue_and_refusals(client_with: ClientWith) -> None:
    settings = {"teacher_token": TOKEN, "preload_analysis": False, "max_tunes_per_owner": 1}
    with client_with(**settings) as client:
        r = client.post("/api/classes", json={"name": "7B"}, headers=TEACHER)
        assert r.status_code == 201, r.text
        code = r.json()["code"]

        def join(name: str) -> dict[str, str]:
            r = client.post("/api/join", json={"code": code, "name": name})
            assert r.status_code == 201, r.text
            return {"Authorization": f"Bearer {r.json()['token']}"}

        ada, bo = join("Ada"), join("Bo")
        assert client.post("/api/tunes", json=BODY).status_code == 401
        assert client.get("/api/tunes").status_code == 401
        tune = create(client, LONG, ada)
        assert tune["owner_name"] == "Ada"
        until(client, tune["id"], lambda d: d["progress"]["evaluations"] > 0, TEACHER, "running")
        # turns across owners: Bo's small tune is not held behind Ada's large one; it runs between two of its batches
        small = create(client, BODY, bo)
        assert until(client, small["id"], lambda d: d["status"] in FINISHED, bo)["status"] == "completed"
        ada_now = client.get(f"/api/tunes/{tune['id']}", headers=ada).json()
        assert ada_now["status"] == "running" and ada_now["progress"]["evaluations"] < 5000
        assert client.get(f"/api/tunes/{tune['id']}").status_code == 401
        # a student's candidates are bounded as their batch runs are (the teacher's: not)
        big = client.post("/api/tunes", json={**BODY, "overrides": {"duration": 500.0}}, headers=bo)
        assert big.status_code == 422, big.text
        assert "samples = 500000" in big.text and "allowed <= 400000" in big.text
        assert "PM1R_MAX_STUDENT_LANE_SAMPLES" in big.text
        second = client.post("/api/tunes", json=BODY, headers=ada)
        assert second.status_code == 429
        assert "max_tunes_per_owner = 1" in second.json()["detail"] and "you have 1" in second.json()["detail"]
        for verb in ("get", "cancel", "delete"):
            r = (client.get(f"/api/tunes/{tune['id']}", headers=bo) if verb == "get" else
                 client.post(f"/api/tunes/{tune['id']}/cancel", headers=bo) if verb == "cancel" else
                 client.delete(f"/api/tunes/{tune['id']}", headers=bo))
            assert r.status_code == 403, (verb, r.text)
            assert "belongs to Ada" in r.json()["detail"]
        assert [t["id"] for t in client.get("/api/tunes", headers=bo).json()["items"]] == [small["id"]]
        assert [t["id"] for t in client.get("/api/tunes", headers=ada).json()["items"]] == [tune["id"]]
        assert [t["id"] for t in client.get("/api/tunes", headers=TEACHER).json()["items"]] == [small["id"], tune["id"]]
        assert client.get(f"/api/tunes/{tune['id']}", headers=ada).status_code == 200
        assert client.get("/api/tunes/0123456789abcdef", headers=TEACHER).status_code == 404
        r = client.delete(f"/api/tunes/{tune['id']}", headers=TEACHER)  # the teacher may cancel anyone's
        assert r.status_code == 200, r.text
        until(client, tune["id"], lambda d: d["status"] == "cancelled", TEACHER)
        create(client, BODY, ada)  # room again


def test_only_the_last_finished_tunes_are_kept(client: TestClient, monkeypatch: pytest.MonkeyPatch) -> None:
    from server.services import tunes

    monkeypatch.setattr(tunes, "KEPT", 1)
    older = [t["id"] for t in client.get("/api/tunes").json()["items"]]
    assert older  # (the tunes of the tests above)
    tune = create(client, {**BODY, "budget": 8})
    until(client, tune["id"], lambda d: d["status"] in FINISHED)
    assert [t["id"] for t in client.get("/api/tunes").json()["items"]] == [tune["id"]]
    assert client.get(f"/api/tunes/{older[0]}").status_code == 404
