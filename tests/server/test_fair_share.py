"""A student's fair share in class mode (issue 28, items 4 and 5): live runs at once, a live run's wall-clock
life, lanes x samples of a run, idle live runs ended, sweeps per student and their size, the sweep queue served
fairly across owners, one analysis in flight per student. Solo mode and the teacher are held to none of them."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import AbstractContextManager, contextmanager
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.services import analysis

ClientWith = Callable[..., AbstractContextManager[TestClient]]
Poll = Callable[..., Any]
TOKEN = "teacher-s3cret"
TEACHER = {"Authorization": f"Bearer {TOKEN}"}
LIVE = {"preset": "demo", "mode": "live", "realtime_factor": 1.0, "overrides": {"duration": 60.0}}
# every sweep in the server's process: no pool of sweep processes to start in a test
QUICK = {"teacher_token": TOKEN, "preload_analysis": False, "sweep_inline_samples": 10**12}


def join(client: TestClient, code: str, name: str) -> dict[str, str]:
    r = client.post("/api/join", json={"code": code, "name": name})
    assert r.status_code == 201, r.text
    return {"Authorization": f"Bearer {r.json()['token']}"}


@contextmanager
def a_class(client_with: ClientWith, **settings: Any) -> Iterator[tuple[TestClient, dict[str, str], dict[str, str]]]:
    """A class-mode app, a class, and two students' headers."""
    with client_with(**{**QUICK, **settings}) as client:
        r = client.post("/api/classes", json={"name": "7B"}, headers=TEACHER)
        assert r.status_code == 201, r.text
        code = r.json()["code"]
        yield client, join(client, code, "Ada"), join(client, code, "Bo")


def stop_all(client: TestClient, headers: dict[str, str] = TEACHER) -> None:
    for run in client.get("/api/runs", headers=headers).json()["items"]:
        if run["status"] in ("queued", "running", "paused"):
            client.post(f"/api/runs/{run['id']}/stop", headers=headers)


def test_live_runs_per_student_wall_clock_life_and_lane_samples(client_with: ClientWith) -> None:
    with a_class(client_with, max_student_live_lane_samples=1_000_000) as (client, ada, bo):
        try:
            runs = [client.post("/api/runs", json=LIVE, headers=ada) for _ in range(2)]
            assert [r.status_code for r in runs] == [201, 201], [r.text for r in runs]
            third = client.post("/api/runs", json=LIVE, headers=ada)
            assert third.status_code == 429
            detail = third.json()["detail"]
            assert "max_live_runs_per_student = 2" in detail and "PM1R_MAX_LIVE_RUNS_PER_STUDENT" in detail
            assert "you have 2" in detail and "stop one" in detail
            assert client.post("/api/runs", json=LIVE, headers=bo).status_code == 201  # another's first

            # the 41-day run: refused whatever the student has running (it can never be accepted)
            days = {**LIVE, "realtime_factor": 0.001, "overrides": {"duration": 3600.0, "ts": 0.004}}  # 900,000 samples
            r = client.post("/api/runs", json=days, headers=bo)
            assert r.status_code == 422
            detail = r.json()["detail"]
            assert "3.6e+06 s" in detail and "41.7 days" in detail and "1800 s" in detail
            assert "max_live_wall_s" in detail and "PM1R_MAX_LIVE_WALL_S" in detail

            # a change of pace or of duration that would take the run beyond a bound
            run_id = runs[0].json()["id"]
            slow = client.patch(f"/api/runs/{run_id}", json={"realtime_factor": 0.01}, headers=ada)
            assert slow.status_code == 422 and "PM1R_MAX_LIVE_WALL_S" in slow.json()["detail"]
            assert "/ 0.01 =" in slow.json()["detail"]
            longer = client.patch(f"/api/runs/{run_id}", json={"overrides": {"duration": 400.0}}, headers=ada)
            assert longer.status_code == 422
            detail = longer.json()["detail"]
            assert "3 x 400000" in detail and "1200000" in detail and "allowed <= 1000000" in detail
            assert "live run" in detail and "PM1R_MAX_STUDENT_LIVE_LANE_SAMPLES" in detail
            assert client.get(f"/api/runs/{run_id}", headers=ada).json()["realtime_factor"] == 1.0
            ok = client.patch(f"/api/runs/{run_id}", json={"realtime_factor": 2.0}, headers=ada)
            assert ok.status_code == 200, ok.text

            # the teacher: no share, no bound
            teacher = client.post("/api/runs", json=days, headers=TEACHER)
            assert teacher.status_code == 201, teacher.text
        finally:
            stop_all(client)


def test_a_students_huge_run_is_refused_and_the_teachers_is_not(client_with: ClientWith, until_status: Poll) -> None:
    with a_class(client_with, max_student_lane_samples=50_000) as (client, ada, _):
        body = {"preset": "demo", "overrides": {"duration": 20.0}}  # 3 lanes x 20,000 samples
        r = client.post("/api/runs", json=body, headers=ada)
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert "3 x 20000" in detail and "= 60000" in detail and "allowed <= 50000" in detail
        assert "max_student_lane_samples" in detail and "PM1R_MAX_STUDENT_LANE_SAMPLES" in detail
        small = client.post("/api/runs", json={"preset": "demo", "overrides": {"duration": 10.0}}, headers=ada)
        assert small.status_code == 201, small.text
        teacher = client.post("/api/runs", json=body, headers=TEACHER)
        assert teacher.status_code == 201, teacher.text
        until_status(client, teacher.json()["id"], ("completed",), headers=TEACHER)
        until_status(client, small.json()["id"], ("completed",), headers=ada)


def test_idle_live_runs_of_students_end_and_a_teachers_pause_is_not_idleness(
        client_with: ClientWith, until_status: Poll, poll: Poll) -> None:
    with a_class(client_with, idle_end_s=1.0, idle_check_s=0.05, max_live_runs_per_student=4) as (client, ada, _):
        try:
            unwatched = client.post("/api/runs", json=LIVE, headers=ada).json()["id"]
            held = client.post("/api/runs", json=LIVE, headers=ada).json()["id"]
            # watched while it starts (a subscriber of its frames, as a stream is; added on the loop), then paused
            # by the teacher and no longer watched
            publisher = client.app.state.manager.active[held].publisher  # type: ignore[attr-defined]
            watcher = client.portal.call(publisher.subscribe)  # type: ignore[union-attr]
            until_status(client, held, ("running",), headers=ada)
            r = client.post(f"/api/runs/{held}/pause", headers=TEACHER)
            assert r.status_code == 200 and r.json()["status"] == "paused", r.text
            client.portal.call(publisher.unsubscribe, watcher)  # type: ignore[union-attr]
            ended = until_status(client, unwatched, ("stopped",), headers=ada)
            assert "ended after 1 s unwatched (idle_end_s = 1 s, PM1R_IDLE_END_S)" in ended["message"]

            # paused by the student: idle even while a stream watches it
            own = client.post("/api/runs", json=LIVE, headers=ada).json()["id"]
            with client.websocket_connect(f"/api/runs/{own}/stream", headers=ada) as ws:
                assert ws.receive_json()["type"] == "hello"
                until_status(client, own, ("running",), headers=ada)
                assert client.post(f"/api/runs/{own}/pause", headers=ada).json()["status"] == "paused"
                ended = until_status(client, own, ("stopped",), headers=ada)
            assert "ended after 1 s paused (idle_end_s = 1 s, PM1R_IDLE_END_S)" in ended["message"]
            # more than idle_end_s after the teacher's pause and its stream's close, it waits for the teacher
            assert client.get(f"/api/runs/{held}", headers=ada).json()["status"] == "paused"
            # resumed, unwatched: idle again, ended
            assert client.post(f"/api/runs/{held}/resume", headers=TEACHER).status_code == 200
            ended = until_status(client, held, ("stopped",), headers=ada)
            assert "unwatched" in ended["message"]
        finally:
            stop_all(client)


def sweep_body(runs: int, duration: float = 1.0, preset: str = "C1") -> dict[str, Any]:
    return {"preset": preset, "overrides": {"duration": duration}, "monte_carlo": ["plant.J=rel:0.2"],
            "samples": runs}


def test_sweeps_per_student_and_their_size(client_with: ClientWith, poll: Poll) -> None:
    with a_class(client_with, max_student_sweep_runs=3000) as (client, ada, bo):
        big = client.post("/api/sweeps", json=sweep_body(3001), headers=ada)
        assert big.status_code == 422
        detail = big.json()["detail"]
        assert "runs = 3001" in detail and "allowed <= 3000" in detail and "PM1R_MAX_STUDENT_SWEEP_RUNS" in detail
        first = client.post("/api/sweeps", json=sweep_body(3000, duration=5.0), headers=ada)
        assert first.status_code == 201, first.text
        second = client.post("/api/sweeps", json=sweep_body(3), headers=ada)
        assert second.status_code == 429
        detail = second.json()["detail"]
        assert "max_sweeps_per_student = 1" in detail and "PM1R_MAX_SWEEPS_PER_STUDENT" in detail
        assert "you have 1" in detail
        assert client.post("/api/sweeps", json=sweep_body(3), headers=bo).status_code == 201  # another's
        teacher = [client.post("/api/sweeps", json=sweep_body(3001), headers=TEACHER) for _ in range(2)]
        assert [r.status_code for r in teacher] == [201, 201]
        for sweep in (first, *teacher):
            client.post(f"/api/sweeps/{sweep.json()['id']}/cancel", headers=TEACHER)


def test_a_small_sweep_finishes_while_a_classmates_large_one_runs(client_with: ClientWith, poll: Poll) -> None:
    with a_class(client_with) as (client, ada, bo):
        large = client.post("/api/sweeps", json=sweep_body(8000, duration=5.0), headers=ada).json()["id"]
        poll(lambda: client.get(f"/api/sweeps/{large}", headers=ada).json()["done"] > 0, "the large sweep to run")
        small = client.post("/api/sweeps", json=sweep_body(3), headers=bo).json()["id"]
        done = poll(lambda: (s := client.get(f"/api/sweeps/{small}", headers=bo).json())["status"] in
                    ("completed", "failed") and s, "the small sweep to end")
        assert done["status"] == "completed" and done["done"] == 3
        still = client.get(f"/api/sweeps/{large}", headers=ada).json()
        assert still["status"] == "running" and 0 < still["done"] < still["total"], still
        r = client.post(f"/api/sweeps/{large}/cancel", headers=ada)
        assert r.json()["status"] == "cancelled", r.text


def test_an_analysis_waiting_is_superseded_by_the_students_newer_one(
        client_with: ClientWith, monkeypatch: pytest.MonkeyPatch, poll: Poll) -> None:
    gate = threading.Event()
    entered = threading.Event()
    computing = [0]
    most = [0]
    lock = threading.Lock()
    real = analysis.analyze

    def held(req: Any, limits: Any) -> Any:  # the first one computes until the test lets it go
        with lock:
            computing[0] += 1
            most[0] = max(most[0], computing[0])
        try:
            if not entered.is_set():
                entered.set()
                assert gate.wait(30)
            return real(req, limits)
        finally:
            with lock:
                computing[0] -= 1

    monkeypatch.setattr(analysis, "analyze", held)
    body = {"preset": "C1", "omega": [1.0, 10.0]}
    with a_class(client_with) as (client, ada, bo), ThreadPoolExecutor(3) as pool:
        first = pool.submit(client.post, "/api/analysis", json=body, headers=ada)
        assert entered.wait(30)
        in_flight: analysis.OneInFlight = client.app.state.analyses  # type: ignore[attr-defined]
        key = client.get("/api/me", headers=ada).json()["student"]["id"]
        second = pool.submit(client.post, "/api/analysis", json=body, headers=ada)
        poll(lambda: in_flight.waiting(f"student:{key}"), "the second analysis to wait")
        third = pool.submit(client.post, "/api/analysis", json=body, headers=ada)
        superseded = second.result(30)
        assert superseded.status_code == 409 and "superseded by a newer analysis of yours" in superseded.text
        other = client.post("/api/analysis", json=body, headers=bo)  # another student is not held up
        assert other.status_code == 200
        assert not third.done()
        gate.set()
        assert first.result(30).status_code == 200 and third.result(30).status_code == 200
        assert not in_flight.waiting(f"student:{key}")
    assert most[0] == 2  # Ada's one and Bo's: never two of Ada's at once


def test_solo_mode_and_its_user_have_no_share(client_with: ClientWith, until_status: Poll) -> None:
    tight = {"max_live_runs_per_student": 1, "max_live_wall_s": 1.0, "max_student_lane_samples": 1,
             "max_sweeps_per_student": 1, "max_student_sweep_runs": 1, "idle_end_s": 0.01, "idle_check_s": 0.01}
    with client_with(preload_analysis=False, sweep_inline_samples=10**12, **tight) as client:
        limits = client.get("/api/health").json()["limits"]
        assert {k: limits[k] for k in tight if k != "idle_check_s"} == {k: v for k, v in tight.items()
                                                                          if k != "idle_check_s"}
        runs = [client.post("/api/runs", json=LIVE) for _ in range(2)]
        assert [r.status_code for r in runs] == [201, 201]
        assert client.post("/api/runs", json={**LIVE, "realtime_factor": 0.01}).status_code == 201
        batch = client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.5}})
        assert batch.status_code == 201
        sweeps = [client.post("/api/sweeps", json=sweep_body(3)) for _ in range(2)]
        assert [r.status_code for r in sweeps] == [201, 201]
        until_status(client, batch.json()["id"], ("completed",))
        assert client.get(f"/api/runs/{runs[0].json()['id']}").json()["status"] in ("queued", "running")
        stop_all(client, {})
