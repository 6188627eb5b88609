"""The teacher's console over REST: the roster with each student's live runs and lesson progress, the progress as
CSV, pause and resume of the class's live runs (and only those), a push that the students see and a lock that
refuses their changes, the spotlight; what is kept outlives a restart, and no student can read or do any of it."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

from fastapi.testclient import TestClient
from test_classes import BODY, LIVE, TEACHER, T, a_class, join

from server import lessons

ClientWith = Callable[..., AbstractContextManager[TestClient]]
Until = Callable[..., dict[str, Any]]
LIBRARY = lessons.load()
WHOLE = "euler-limit"  # a goal over the whole run: its solution passes, its start does not


def lesson_run(client: TestClient, until: Until, headers: dict[str, str], solution: bool) -> str:
    lesson = LIBRARY.lessons[WHOLE]
    overrides = {**lesson.overrides, **(lesson.solution if solution else {})}
    r = client.post("/api/runs", json={"preset": lesson.preset, "overrides": overrides}, headers=headers)
    assert r.status_code == 201, r.text
    return str(until(client, r.json()["id"], ("completed", "diverged"), headers=headers)["id"])


def checked(client: TestClient, headers: dict[str, str], run_id: str, step: int) -> dict[str, Any]:
    r = client.post(f"/api/lessons/{WHOLE}/check", json={"run": run_id, "step": step}, headers=headers)
    assert r.status_code == 200, r.text
    data: dict[str, Any] = r.json()
    return data


def test_the_roster_shows_live_runs_lessons_and_passes_and_the_csv_says_the_same(
        client_with: ClientWith, until_status: Until) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada, bob, cy = (join(client, klass["code"], n) for n in ("Ada", "Bob", "Cy"))
        live = client.post("/api/runs", json=LIVE, headers=ada).json()
        until_status(client, live["id"], ("running",), headers=ada)
        failing = lesson_run(client, until_status, bob, solution=False)
        assert not checked(client, bob, failing, step=1)["passed"]
        passing = lesson_run(client, until_status, bob, solution=True)
        passed = checked(client, bob, passing, step=3)
        assert passed["passed"]
        # a later check that does not pass leaves the pass, with the values that made it
        assert not checked(client, bob, failing, step=2)["passed"]
        roster = client.get(f"/api/classes/{klass['id']}", headers=T).json()
        by = {s["name"]: s for s in roster["students"]}
        assert [r["id"] for r in by["Ada"]["live"]] == [live["id"]]
        assert by["Ada"]["live"][0]["status"] == "running" and by["Ada"]["live"][0]["duration"] == 30
        assert by["Ada"]["lesson"] is None and by["Ada"]["passed"] == [] and by["Ada"]["last_seen"]
        bob_row = by["Bob"]
        assert (bob_row["live"], bob_row["lesson"], bob_row["step"], bob_row["passed"]) == ([], WHOLE, 3, [WHOLE])
        assert by["Cy"]["lesson"] is None and by["Cy"]["passed"] == []
        # the student sees their own progress (another machine too: it is the server's)
        mine = client.get("/api/me/progress", headers=bob).json()
        assert [(p["lesson"], p["passed"], p["step"], p["checks"]) for p in mine] == [(WHOLE, True, 3, 3)]
        assert mine[0]["metrics"] == {c["text"]: c["value"] for c in passed["conditions"]}
        assert client.get("/api/me/progress", headers=cy).json() == []
        r = client.get(f"/api/classes/{klass['id']}/progress.csv", headers=T)
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        rows = list(csv.DictReader(io.StringIO(r.text)))
        assert len(rows) == 3 * len(LIBRARY.lessons)  # one per student and lesson
        bobs = {row["lesson"]: row for row in rows if row["student"] == "Bob"}
        assert bobs[WHOLE]["passed"] == "true" and bobs[WHOLE]["passed_at"] == mine[0]["passed_at"]
        assert json.loads(bobs[WHOLE]["metrics"]) == mine[0]["metrics"]
        assert {row["passed"] for row in rows if row["student"] != "Bob" or row["lesson"] != WHOLE} == {"false"}
        client.post(f"/api/runs/{live['id']}/stop", headers=ada)
    with client_with(teacher_token=TEACHER) as client:  # a restart keeps progress
        assert client.get("/api/me/progress", headers=bob).json() == mine
        assert client.get(f"/api/classes/{klass['id']}/progress.csv", headers=T).text == r.text


def test_pause_all_pauses_the_classs_live_runs_and_only_those(client_with: ClientWith, until_status: Until) -> None:
    with client_with(teacher_token=TEACHER, max_live_runs=8) as client:
        mine, other = a_class(client, "2B"), a_class(client, "3C")
        ada, bob = join(client, mine["code"], "Ada"), join(client, mine["code"], "Bob")
        eve = join(client, other["code"], "Eve")
        runs = {name: client.post("/api/runs", json=LIVE, headers=h).json()["id"]
                for name, h in (("ada", ada), ("bob", bob), ("eve", eve), ("teacher", T))}
        for run_id in runs.values():
            until_status(client, run_id, ("running",), headers=T)
        r = client.post(f"/api/classes/{mine['id']}/pause", headers=T)
        assert r.status_code == 200, r.text
        assert sorted(r.json()["changed"]) == sorted([runs["ada"], runs["bob"]])
        status = {name: client.get(f"/api/runs/{run_id}", headers=T).json()["status"] for name, run_id in runs.items()}
        assert status == {"ada": "paused", "bob": "paused", "eve": "running", "teacher": "running"}
        again = client.post(f"/api/classes/{mine['id']}/pause", headers=T).json()  # nothing left to pause
        assert again["changed"] == [] and set(again["skipped"]) == {runs["ada"], runs["bob"]}
        r = client.post(f"/api/classes/{mine['id']}/resume", headers=T)
        assert sorted(r.json()["changed"]) == sorted([runs["ada"], runs["bob"]])
        assert {client.get(f"/api/runs/{i}", headers=T).json()["status"] for i in runs.values()} == {"running"}
        for run_id in runs.values():
            client.post(f"/api/runs/{run_id}/stop", headers=T)


def test_a_push_is_what_students_see_a_lock_refuses_their_changes_and_both_outlive_a_restart(
        client_with: ClientWith, until_status: Until) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        url = f"/api/classes/{klass['id']}/push"
        # checked as a Start is: the field, the value and what is allowed
        r = client.post(url, json={"preset": "C1", "overrides": {"lanes.adrc.omega": -5}}, headers=T)
        assert r.status_code == 422 and "lanes.adrc.omega" in r.json()["detail"]
        r = client.post(url, json={"lesson": "no-such-lesson"}, headers=T)
        assert r.status_code == 404 and "no-such-lesson" in r.json()["detail"]
        assert client.post(url, json={"lesson": WHOLE, "preset": "C1"}, headers=T).status_code == 422
        pushed = {"preset": "C1", "overrides": {"lanes.adrc.omega": 120.0}}
        r = client.post(url, json={**pushed, "locked": True}, headers=T)
        assert r.status_code == 200, r.text
        assert {k: r.json()["push"][k] for k in pushed} == pushed and r.json()["locked"]
        me = client.get("/api/me", headers=ada).json()
        assert me["class"]["push"] == r.json()["push"] and me["class"]["locked"]
        assert me["class"]["students"] is None  # a student's view of the class names no classmate
        live = client.post("/api/runs", json=LIVE, headers=ada).json()
        until_status(client, live["id"], ("running",), headers=ada)
        r = client.patch(f"/api/runs/{live['id']}", json={"overrides": {"lanes.adrc.omega": 90}}, headers=ada)
        assert r.status_code == 403 and "locked" in r.json()["detail"]
        assert client.patch(f"/api/runs/{live['id']}", json={"overrides": {"lanes.adrc.omega": 90}},
                            headers=T).status_code == 200  # the teacher is not locked out
        assert client.post(f"/api/runs/{live['id']}/stop", headers=ada).status_code == 200  # stopping is allowed
    with client_with(teacher_token=TEACHER) as client:
        me = client.get("/api/me", headers=ada).json()
        assert {k: me["class"]["push"][k] for k in pushed} == pushed and me["class"]["locked"]
        r = client.post(url, json={}, headers=T)  # taken back, unlocked
        assert r.json()["push"] is None and not r.json()["locked"]
        assert client.get("/api/me", headers=ada).json()["class"]["push"] is None


def test_the_spotlight_is_a_run_of_the_class_and_is_kept(client_with: ClientWith, until_status: Until) -> None:
    with client_with(teacher_token=TEACHER) as client:
        mine, other = a_class(client, "2B"), a_class(client, "3C")
        ada, eve = join(client, mine["code"], "Ada"), join(client, other["code"], "Eve")
        adas, eves = (client.post("/api/runs", json=BODY, headers=h).json()["id"] for h in (ada, eve))
        url = f"/api/classes/{mine['id']}/spotlight"
        r = client.post(url, json={"run_id": eves}, headers=T)
        assert r.status_code == 409 and "not a run of this class" in r.json()["detail"]
        assert client.post(url, json={"run_id": "0" * 16}, headers=T).status_code == 404
        r = client.post(url, json={"run_id": adas, "hide_names": True}, headers=T)
        assert r.status_code == 200, r.text
        spot = r.json()["spotlight"]
        assert (spot["run_id"], spot["hide_names"], spot["owner_name"]) == (adas, True, "Ada")
    with client_with(teacher_token=TEACHER) as client:
        assert client.get(f"/api/classes/{mine['id']}", headers=T).json()["spotlight"] == spot
        assert client.post(url, json={"run_id": None}, headers=T).json()["spotlight"] is None


def test_no_student_reads_or_does_the_teachers_part_and_anonymous_is_refused(client_with: ClientWith) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        base = f"/api/classes/{klass['id']}"
        routes = (("GET", base, None), ("GET", f"{base}/progress.csv", None), ("POST", f"{base}/pause", None),
                  ("POST", f"{base}/resume", None), ("POST", f"{base}/push", {"lesson": WHOLE}),
                  ("POST", f"{base}/spotlight", {"run_id": None}))
        for method, path, body in routes:
            assert client.request(method, path, json=body).status_code == 401, path
            r = client.request(method, path, json=body, headers=ada)
            assert r.status_code == 403 and "only the teacher" in r.json()["detail"], path
        assert client.get("/api/me/progress").status_code == 401
        assert client.get("/api/me/progress", headers=T).status_code == 409  # the teacher's is in their browser
        assert client.get(f"{base}", headers=T).json()["push"] is None  # nothing the student asked for happened


def test_solo_mode_has_no_console(client: TestClient) -> None:
    assert client.get("/api/classes/0123abcd/progress.csv").status_code == 409
    r = client.get("/api/me/progress")
    assert r.status_code == 409 and "browser" in r.json()["detail"]
