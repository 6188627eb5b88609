"""Class mode on a real ``pm1r serve``: the findings of a curious student with the old shared word, each refused
now (another's run, the wipe loop, reading without a token), and the teacher's link said once."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support import Served, served, wait_for

TEACHER = "a-real-teachers-token"
T = {"Authorization": f"Bearer {TEACHER}"}
BODY = {"preset": "C1", "overrides": {"duration": 0.05}}


@pytest.fixture(scope="module")
def school(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("school"), env={"PM1R_TEACHER_TOKEN": TEACHER})
    srv.auth = T
    yield srv
    srv.stop()


def join(srv: Served, code: str, name: str) -> dict[str, str]:
    r = srv.http.post("/api/join", json={"code": code, "name": name})
    assert r.status_code == 201, r.text
    return {"Authorization": f"Bearer {r.json()['token']}"}


def finished(srv: Served, run_id: str, headers: dict[str, str]) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        data: dict[str, Any] = srv.http.get(f"/api/runs/{run_id}", headers=headers).json()
        return data if data["status"] in ("completed", "stopped") else None

    result: dict[str, Any] = wait_for(check, f"run {run_id} to end")
    return result


def test_b_cannot_touch_as_live_run_and_the_wipe_loop_removes_only_bs(school: Served) -> None:
    code = school.http.post("/api/classes", json={"name": "2B"}, headers=T).json()["code"]
    a, b = join(school, code, "A"), join(school, code, "B")
    live = school.http.post("/api/runs", json={**BODY, "mode": "live", "realtime_factor": 0.1,
                                                "overrides": {"duration": 20}}, headers=a).json()
    mine = [school.http.post("/api/runs", json=BODY, headers=a).json()["id"] for _ in range(2)]
    theirs = [school.http.post("/api/runs", json=BODY, headers=b).json()["id"] for _ in range(2)]
    for run_id in mine:
        finished(school, run_id, a)
    for run_id in theirs:
        finished(school, run_id, b)
    url = f"/api/runs/{live['id']}"
    for method, path, body in (("PATCH", url, {"overrides": {"lanes.adrc.omega": 1}}), ("POST", f"{url}/pause", None),
                               ("POST", f"{url}/stop", None), ("DELETE", url, None)):
        r = school.http.request(method, path, json=body, headers=b)
        assert r.status_code == 403 and "belongs to A" in r.json()["detail"], (method, r.text)
    for path in (url, f"{url}/signals", f"{url}/rig"):  # nor read it: its signals, a rig's extras (before a 404)
        assert school.http.get(path, headers=b).status_code == 403, path
    assert school.http.get(f"{url}/rig", headers=a).status_code == 404  # (its owner: a run without a rig)
    # the list-stop-delete loop, as B: it reaches B's runs only
    answers = []
    for run in school.http.get("/api/runs", params={"limit": 500}, headers=b).json()["items"]:
        school.http.post(f"/api/runs/{run['id']}/stop", headers=b)
        answers.append(school.http.delete(f"/api/runs/{run['id']}", headers=b).status_code)
    assert answers == [204, 204]
    left = {r["id"] for r in school.http.get("/api/runs", params={"limit": 500}, headers=T).json()["items"]}
    assert {live["id"], *mine} <= left and not set(theirs) & left
    assert school.http.get(url, headers=a).json()["status"] in ("queued", "running")
    assert school.http.post(f"{url}/stop", headers=a).status_code == 200


def test_without_a_token_nothing_of_the_class_can_be_read(school: Served) -> None:
    run = school.create(**BODY)
    finished(school, run["id"], T)
    health = school.http.get("/api/health").json()
    assert health["status"] == "ok" and "workers" not in health and "store" not in health
    assert str(school.data_dir) not in school.http.get("/api/health").text
    for path in ("/api/runs", f"/api/runs/{run['id']}", f"/api/runs/{run['id']}/signals?format=csv",
                 f"/api/runs/{run['id']}/recording.rrd", f"/api/runs/{run['id']}/rig", "/api/sweeps", "/api/rigs"):
        assert school.http.get(path).status_code == 401, path
    assert school.http.post("/api/analysis", json={}).status_code == 401
    assert school.http.get("/").status_code == 200 and school.http.get("/api/presets").status_code == 200


def test_class_mode_without_a_token_says_the_teachers_link_once(tmp_path: Path) -> None:
    srv = served(tmp_path, env={"PM1R_MODE": "class"})
    try:
        found = re.search(r"#teacher=(\S+)", srv.log.read_text())
        assert found is not None, srv.log.read_text()
        token = found.group(1)
        me = srv.http.get("/api/me", headers={"Authorization": f"Bearer {token}"}).json()
        assert me == {"mode": "class", "role": "teacher", "student": None, "class": None}
    finally:
        srv.stop()
    srv.start()
    try:
        second = srv.log.read_text().rsplit("starting the server", 1)[1]
        assert token not in second and "the one shown at the first start" in second  # said at the first start only
        assert srv.http.get("/api/me", headers={"Authorization": f"Bearer {token}"}).json()["role"] == "teacher"
    finally:
        srv.stop()


def test_a_students_share_holds_on_a_real_server(school: Served) -> None:
    """A student's third live run is refused while a classmate's first is accepted; the 41-day run is refused
    whatever is running; a classmate's 3-run sweep finishes while a large sweep runs."""
    code = school.http.post("/api/classes", json={"name": "share"}, headers=T).json()["code"]
    a, b = join(school, code, "Ann"), join(school, code, "Ben")
    live = {"preset": "C1", "mode": "live", "realtime_factor": 1.0, "overrides": {"duration": 60}}
    mine = [school.http.post("/api/runs", json=live, headers=a) for _ in range(3)]
    assert [r.status_code for r in mine] == [201, 201, 429]
    assert "PM1R_MAX_LIVE_RUNS_PER_STUDENT" in mine[2].json()["detail"]
    theirs = school.http.post("/api/runs", json=live, headers=b)
    assert theirs.status_code == 201
    days = {**live, "realtime_factor": 0.001, "overrides": {"duration": 3600, "ts": 0.004}}
    r = school.http.post("/api/runs", json=days, headers=b)
    assert r.status_code == 422 and "41.7 days" in r.json()["detail"]
    for run in (*mine[:2], theirs):
        assert school.http.post(f"/api/runs/{run.json()['id']}/stop", headers=T).status_code == 200
    large = school.http.post("/api/sweeps", headers=a, json={
        "preset": "demo", "overrides": {"duration": 5.0}, "monte_carlo": ["plant.J=rel:0.2"], "samples": 8000})
    assert large.status_code == 201, large.text
    url = f"/api/sweeps/{large.json()['id']}"
    wait_for(lambda: school.http.get(url, headers=a).json()["done"] > 0, "the large sweep to run")
    small = school.http.post("/api/sweeps", headers=b, json={
        "preset": "C1", "overrides": {"duration": 1.0}, "monte_carlo": ["plant.J=rel:0.2"], "samples": 3}).json()
    done = wait_for(lambda: (s := school.http.get(f"/api/sweeps/{small['id']}", headers=b).json())["status"]
                    in ("completed", "failed") and s, "the small sweep to end")
    assert done["status"] == "completed"
    still = school.http.get(url, headers=a).json()
    assert still["status"] == "running" and still["done"] < still["total"], still
    assert school.http.post(f"{url}/cancel", headers=a).json()["status"] == "cancelled"
