"""/api/lessons: the list, one lesson, and its goal checked on runs of the server (batch and live), with the bad
input answered in words."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml
from fastapi.testclient import TestClient

import sim_core
from server import lessons

Until = Callable[..., dict[str, Any]]
LIBRARY = lessons.load()
WINDOWED = "pd-integral"  # a goal over t0 <= t < t1
WHOLE = "euler-limit"  # a goal over the whole run, with a status condition


def batch(client: TestClient, until_status: Until, lesson_id: str, solution: bool, **extra: Any) -> dict[str, Any]:
    lesson = LIBRARY.lessons[lesson_id]
    overrides = {**lesson.overrides, **(lesson.solution if solution else {}), **extra}
    r = client.post("/api/runs", json={"preset": lesson.preset, "overrides": overrides})
    assert r.status_code == 201, r.text
    return until_status(client, r.json()["id"], ("completed", "diverged"))


def check(client: TestClient, lesson_id: str, run_id: str) -> dict[str, Any]:
    r = client.post(f"/api/lessons/{lesson_id}/check", json={"run": run_id})
    assert r.status_code == 200, r.text
    data: dict[str, Any] = r.json()
    return data


def test_list_has_every_lesson_with_its_goal(client: TestClient) -> None:
    data = client.get("/api/lessons").json()
    assert [x["id"] for x in data["items"]] == list(LIBRARY.lessons)
    assert data["refused"] == []
    first = data["items"][0]
    lesson = LIBRARY.lessons[first["id"]]
    assert first == {"id": lesson.id, "title": lesson.title, "teaches": lesson.teaches, "preset": lesson.preset,
                     "source": "shipped", "steps": len(lesson.steps),
                     "conditions": [c.text for c in lesson.goal.conditions]}


def test_a_lesson_is_whole_with_the_scenario_it_starts_from(client: TestClient) -> None:
    data = client.get(f"/api/lessons/{WINDOWED}").json()
    lesson = LIBRARY.lessons[WINDOWED]
    assert data["scenario"] == sim_core.preset(lesson.preset, lesson.overrides).to_data()
    assert data["controls"] == lesson.controls and data["solution"] == lesson.solution
    assert [c["text"] for c in data["goal"]["conditions"]] == [c.text for c in lesson.goal.conditions]
    assert (data["goal"]["t0"], data["goal"]["t1"]) == (lesson.goal.t0, lesson.goal.t1)
    assert data["steps"][0]["chart"] == lesson.steps[0].chart and data["hints"] == lesson.hints


def test_unknown_and_malformed_lesson_ids(client: TestClient) -> None:
    r = client.get("/api/lessons/no-such-lesson")
    assert r.status_code == 404
    assert r.json()["detail"].startswith("lesson 'no-such-lesson': no such lesson; lessons: plant-and-gear, ")
    r = client.get("/api/lessons/Bad_Id")
    assert r.status_code == 422 and "path parameter lesson_id = 'Bad_Id'" in r.json()["detail"]
    r = client.post("/api/lessons/no-such-lesson/check", json={"run": "0" * 16})
    assert r.status_code == 404 and "no such lesson" in r.json()["detail"]


def test_check_needs_a_run_that_exists(client: TestClient) -> None:
    r = client.post(f"/api/lessons/{WHOLE}/check", json={"run": "0123456789abcdef"})
    assert r.status_code == 404 and r.json()["detail"] == "run 0123456789abcdef: no such run"
    for body, says in (({"run": "xyz"}, "run = 'xyz': String should match pattern"), ({}, "run: required"),
                       ({"run": "0" * 16, "extra": 1}, "extra = 1: unknown field")):
        r = client.post(f"/api/lessons/{WHOLE}/check", json=body)
        assert r.status_code == 422 and says in r.json()["detail"], r.text


@pytest.mark.parametrize("lesson_id", [WHOLE, WINDOWED])
def test_the_start_fails_and_the_solution_passes_on_the_servers_runs(client: TestClient, until_status: Until,
                                                                      lesson_id: str) -> None:
    lesson = LIBRARY.lessons[lesson_id]
    for solution in (False, True):
        run = batch(client, until_status, lesson_id, solution)
        got = check(client, lesson_id, run["id"])
        assert (got["final"], got["setup"], got["passed"]) == (True, [], solution)
        if solution:
            assert got["message"] == "passed: the run meets every condition of the goal"
        else:
            assert got["message"].startswith("not passed: ")
        # the same values as the lesson's own check on a simulation of the same scenario
        expected = lessons.check_result(lesson, lessons.simulate(lesson, solution))
        assert [c["text"] for c in got["conditions"]] == [c.condition.text for c in expected]
        for c, e in zip(got["conditions"], expected, strict=True):
            assert c["met"] == e.met
            if isinstance(e.value, float):
                assert c["value"] == pytest.approx(e.value, rel=1e-9, abs=1e-15)
            else:
                assert c["value"] == e.value
        if not lesson.goal.windowed:  # the run's own metrics
            c0 = next(c for c in got["conditions"] if c["quantity"] != "status")
            assert c0["value"] == run["lanes"][c0["lane"]]["metrics"][c0["quantity"]]


def test_a_run_that_changed_a_locked_field_does_not_pass(client: TestClient, until_status: Until) -> None:
    run = batch(client, until_status, WHOLE, True, **{"lanes.adrc.kp": 7.0})
    got = check(client, WHOLE, run["id"])
    assert got["met"] and not got["passed"]
    assert got["setup"] == [{"path": "lanes.adrc.kp", "lesson": 6.0, "run": 7.0}]
    assert got["message"] == "this run is not the lesson's setup: it changed lanes.adrc.kp, which the lesson locks"


def test_a_live_run_is_checked_so_far_and_judged_when_it_ends(client: TestClient, until_status: Until,
                                                               poll: Callable[..., Any]) -> None:
    lesson = LIBRARY.lessons[WINDOWED]
    r = client.post("/api/runs", json={"preset": lesson.preset, "overrides": {**lesson.overrides, **lesson.solution},
                                       "mode": "live", "realtime_factor": 1.0})
    run_id = r.json()["id"]
    poll(lambda: client.get(f"/api/runs/{run_id}").json()["t"] > 0.2, "the live run to go")
    got = check(client, WINDOWED, run_id)
    assert got["status"] == "running" and not got["final"] and not got["passed"]
    assert got["message"] == "the run is running: values so far, the verdict comes when it has ended"
    client.post(f"/api/runs/{run_id}/stop")
    until_status(client, run_id, ("stopped",))
    got = check(client, WINDOWED, run_id)
    assert got["final"] and not got["passed"] and got["t"] < got["t1"]
    assert got["message"].startswith(f"the run ended at t = {got['t']:g} s, before the goal's window ends at t = 10 s")


def test_a_teachers_lessons_are_listed_and_a_bad_file_is_reported(
        tmp_path: Path, client_with: Callable[..., Any]) -> None:
    folder = tmp_path / "lessons"
    folder.mkdir()
    mine = LIBRARY.lessons[WHOLE].model_dump(mode="json")
    mine["id"] = "my-own"
    mine["goal"]["conditions"] = [c["text"] for c in mine["goal"]["conditions"]]
    (folder / "my-own.yaml").write_text(yaml.safe_dump(mine))
    (folder / "typo.yaml").write_text(yaml.safe_dump({**mine, "id": "typo", "controls": ["lanes.adrc.omgea"]}))
    with client_with(lessons_dir=folder) as c:
        data = c.get("/api/lessons").json()
        assert [x["id"] for x in data["items"]] == [*LIBRARY.lessons, "my-own"]
        assert data["items"][-1]["source"] == "teacher"
        assert data["refused"] == [{"file": str(folder / "typo.yaml"), "error": "typo.yaml: controls: "
                                    "'lanes.adrc.omgea' is not a field of the lesson's scenario"}]
        assert c.get("/api/lessons/my-own").json()["source"] == "teacher"


def test_in_class_mode_the_check_needs_a_token_and_the_reads_do_not(client_with: Callable[..., Any]) -> None:
    with client_with(teacher_token="s3cret") as c:
        assert c.get("/api/lessons").status_code == 200
        assert c.get(f"/api/lessons/{WHOLE}").status_code == 200
        r = c.post(f"/api/lessons/{WHOLE}/check", json={"run": "0" * 16})
        assert r.status_code == 401 and "class mode" in r.json()["detail"]
        r = c.post(f"/api/lessons/{WHOLE}/check", json={"run": "0" * 16}, headers={"Authorization": "Bearer s3cret"})
        assert r.status_code == 404  # past the token: no such run


def test_a_check_over_a_window_takes_a_slot_of_the_exports(client: TestClient, until_status: Until) -> None:
    """A goal over a window reads the run's samples whole: checks and exports at once are bounded together
    (max_concurrent_exports), beyond which a check is 429 naming the setting; a goal over the whole run is not."""
    assert LIBRARY.lessons["pd-integral"].goal.windowed and not LIBRARY.lessons[WHOLE].goal.windowed
    windowed, whole = batch(client, until_status, "pd-integral", True), batch(client, until_status, WHOLE, True)
    slots = client.app.state.manager.exports  # type: ignore[attr-defined]
    taken = [slots.take() for _ in range(slots.limit)]
    try:
        r = client.post("/api/lessons/pd-integral/check", json={"run": windowed["id"]})
        assert r.status_code == 429
        assert "lesson checks" in r.json()["detail"] and "PM1R_MAX_CONCURRENT_EXPORTS" in r.json()["detail"]
        assert check(client, WHOLE, whole["id"])["passed"]
    finally:
        for give_back in taken:
            give_back()
    assert check(client, "pd-integral", windowed["id"])["passed"]
    assert slots.busy == 0
