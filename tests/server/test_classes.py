"""Class mode: the teacher's classes and join codes, students with tokens of their own, and every run and sweep
its owner's (a student reads and changes their own, reads the teacher's, and is refused the rest)."""

from __future__ import annotations

import hashlib
import sqlite3
from collections.abc import Callable
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from support import wait_for

from server.services.classes import CODE_ALPHABET, CODE_LENGTH, normal_code
from server.store.classes import TEACHER_TOKEN_FILE

ClientWith = Callable[..., AbstractContextManager[TestClient]]
TEACHER = "the-teachers-token"
T = {"Authorization": f"Bearer {TEACHER}"}
BODY = {"preset": "C1", "overrides": {"duration": 0.05}}
LIVE = {"preset": "C1", "mode": "live", "realtime_factor": 0.2, "overrides": {"duration": 30}}


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


def a_class(client: TestClient, name: str = "Control 2B") -> dict[str, Any]:
    r = client.post("/api/classes", json={"name": name}, headers=T)
    assert r.status_code == 201, r.text
    data: dict[str, Any] = r.json()
    return data


def join(client: TestClient, code: str, name: str) -> dict[str, str]:
    r = client.post("/api/join", json={"code": code, "name": name})
    assert r.status_code == 201, r.text
    return bearer(r.json()["token"])


def test_a_class_code_is_short_and_has_no_look_alikes(client_with: ClientWith) -> None:
    assert not set("0O1IL2Z5S8BDQ") & set(CODE_ALPHABET)
    with client_with(teacher_token=TEACHER) as client:
        codes = {a_class(client, f"class {i}")["code"] for i in range(20)}
        assert len(codes) == 20
        assert all(len(c) == CODE_LENGTH and set(c) <= set(CODE_ALPHABET) for c in codes)
        code = next(iter(codes))
        assert normal_code(f" {code[:3].lower()}-{code[3:]} ") == code  # as typed from the board


def test_the_teacher_makes_classes_and_a_student_joins_with_the_code(client_with: ClientWith) -> None:
    with client_with(teacher_token=TEACHER) as client:
        assert client.get("/api/me").json() == {"mode": "class", "role": "anonymous", "student": None, "class": None}
        assert client.get("/api/me", headers=T).json()["role"] == "teacher"
        assert client.post("/api/classes", json={"name": "x"}).status_code == 401
        klass = a_class(client)
        assert set(klass) >= {"id", "name", "code"} and klass["name"] == "Control 2B"
        r = client.post("/api/join", json={"code": klass["code"].lower(), "name": "  Ada   Lovelace "})
        assert r.status_code == 201
        joined = r.json()
        assert joined["student"]["name"] == "Ada Lovelace" and joined["student"]["class_id"] == klass["id"]
        ada = bearer(joined["token"])
        assert len(joined["token"]) >= 22  # 128 bits and more
        me = client.get("/api/me", headers=ada).json()
        assert me["role"] == "student" and me["student"]["id"] == joined["student"]["id"]
        assert me["class"]["name"] == "Control 2B"
        # a student may not do the teacher's part
        for method, path in (("POST", "/api/classes"), ("GET", "/api/classes"),
                             ("GET", f"/api/classes/{klass['id']}"), ("POST", f"/api/classes/{klass['id']}/code")):
            r = client.request(method, path, json={"name": "mine"}, headers=ada)
            assert r.status_code == 403 and "only the teacher" in r.json()["detail"], (method, path)
        # the same name twice in a class: refused, saying what to do
        r = client.post("/api/join", json={"code": klass["code"], "name": "ada lovelace"})
        assert r.status_code == 409 and "already has it" in r.json()["detail"]
        roster = client.get(f"/api/classes/{klass['id']}", headers=T).json()
        assert [s["name"] for s in roster["students"]] == ["Ada Lovelace"]
        assert client.get("/api/classes", headers=T).json()[0]["id"] == klass["id"]


def test_a_rotated_or_closed_code_admits_no_one_and_a_removed_student_is_out(client_with: ClientWith) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        rotated = client.post(f"/api/classes/{klass['id']}/code", headers=T).json()
        assert rotated["code"] != klass["code"]
        r = client.post("/api/join", json={"code": klass["code"], "name": "Bob"})
        assert r.status_code == 404 and "no class is open to join" in r.json()["detail"]
        bob = join(client, rotated["code"], "Bob")
        closed = client.delete(f"/api/classes/{klass['id']}/code", headers=T).json()
        assert closed["code"] is None
        assert client.post("/api/join", json={"code": rotated["code"], "name": "Cy"}).status_code == 404
        assert client.get("/api/runs", headers=ada).status_code == 200  # those in the class stay
        ada_id = client.get("/api/me", headers=ada).json()["student"]["id"]
        assert client.delete(f"/api/classes/{klass['id']}/students/{ada_id}", headers=T).status_code == 204
        r = client.get("/api/runs", headers=ada)
        assert r.status_code == 401 and "join the class again" in r.json()["detail"]
        assert client.get("/api/runs", headers=bob).status_code == 200


def test_wrong_join_codes_count_towards_the_back_off(client_with: ClientWith) -> None:
    with client_with(teacher_token=TEACHER, auth_failures_per_minute=3) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        for _ in range(3):
            assert client.post("/api/join", json={"code": "AAAAAA", "name": "Eve"}).status_code == 404
        r = client.post("/api/join", json={"code": klass["code"], "name": "Eve"})
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert "too many failed join codes" in r.json()["detail"]
        # a count of its own: the tokens of the teacher and of those who joined still work from that address
        assert client.get("/api/runs", headers=T).status_code == 200
        assert client.get("/api/runs", headers=ada).status_code == 200


def test_a_student_cannot_touch_a_classmates_run(client_with: ClientWith,
                                                 until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada, bob = join(client, klass["code"], "Ada"), join(client, klass["code"], "Bob")
        live = client.post("/api/runs", json=LIVE, headers=ada).json()
        assert live["owner"].startswith("student:") and live["owner_name"] == "Ada"
        url = f"/api/runs/{live['id']}"
        until_status(client, live["id"], ("running",), headers=ada)
        for method, path, body in (("PATCH", url, {"overrides": {"lanes.adrc.omega": 1}}),
                                   ("POST", f"{url}/pause", None), ("POST", f"{url}/resume", None),
                                   ("POST", f"{url}/stop", None), ("DELETE", url, None), ("GET", url, None),
                                   ("GET", f"{url}/signals", None), ("GET", f"{url}/recording.rrd", None)):
            r = client.request(method, path, json=body, headers=bob)
            assert r.status_code == 403, (method, path, r.text)
            assert "belongs to Ada" in r.json()["detail"] and "or the teacher" in r.json()["detail"]
        r = client.post("/api/lessons/wrong-beta/check", json={"run": live["id"]}, headers=bob)
        assert r.status_code == 403
        ticket = client.post("/api/stream-tickets", headers=bob).json()["ticket"]
        with pytest.raises(WebSocketDisconnect) as info, client.websocket_connect(f"{url}/stream?ticket={ticket}"):
            pass
        assert info.value.code == 1008 and "belongs to Ada" in info.value.reason
        with pytest.raises(WebSocketDisconnect), client.websocket_connect(f"{url}/stream", headers=bob):
            pass
        # still running, unchanged: nothing Bob asked for happened
        assert client.get(url, headers=ada).json()["status"] == "running"
        assert client.get(url, headers=ada).json()["events"] == []
        assert client.patch(url, json={"overrides": {"lanes.adrc.omega": 150}}, headers=ada).status_code == 200
        assert client.post(f"{url}/pause", headers=T).status_code == 200  # the teacher may do everything
        assert client.post(f"{url}/stop", headers=T).status_code == 200
        until_status(client, live["id"], ("stopped",), headers=ada)
        ticket = client.post("/api/stream-tickets", headers=ada).json()["ticket"]
        with client.websocket_connect(f"{url}/stream?ticket={ticket}") as ws:  # her own: streamed
            assert ws.receive_json()["type"] == "hello"
            assert ws.receive_json()["type"] == "end"
        assert client.delete(url, headers=ada).status_code == 204


def test_the_wipe_loop_deletes_only_the_callers_runs_and_sweeps(client_with: ClientWith,
                                                                until_status: Callable[..., dict[str, Any]]) -> None:
    sweep = {"preset": "C1", "overrides": {"duration": 0.05}, "axes": ["lanes.adrc.omega=100:200:2"]}
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada, bob = join(client, klass["code"], "Ada"), join(client, klass["code"], "Bob")
        owned: dict[str, list[str]] = {}
        for who, headers in (("ada", ada), ("bob", bob), ("teacher", T)):
            runs = [client.post("/api/runs", json=BODY, headers=headers).json()["id"] for _ in range(2)]
            for run_id in runs:
                until_status(client, run_id, ("completed",), headers=headers)
            owned[who] = runs
            r = client.post("/api/sweeps", json=sweep, headers=headers)
            assert r.status_code == 201, r.text
            owned[who + "-sweep"] = [r.json()["id"]]
            url = f"/api/sweeps/{r.json()['id']}"
            wait_for(lambda url=url, headers=headers: client.get(url, headers=headers).json()["status"] == "completed",
                     "the sweep to complete")
        # Bob lists what he may see (his and the teacher's), then stops and deletes all of it
        seen = {r["id"] for r in client.get("/api/runs", headers=bob).json()["items"]}
        assert seen == {*owned["bob"], *owned["teacher"]}
        seen_sweeps = {s["id"] for s in client.get("/api/sweeps", headers=bob).json()["items"]}
        assert seen_sweeps == {*owned["bob-sweep"], *owned["teacher-sweep"]}
        answers = [client.delete(f"/api/runs/{run_id}", headers=bob).status_code for run_id in seen]
        answers += [client.delete(f"/api/sweeps/{sweep_id}", headers=bob).status_code for sweep_id in seen_sweeps]
        assert sorted(answers) == [204, 204, 204, 403, 403, 403]
        assert {s["id"] for s in client.get("/api/sweeps", headers=T).json()["items"]} == \
            {*owned["ada-sweep"], *owned["teacher-sweep"]}
        everything = {r["id"] for r in client.get("/api/runs", headers=T).json()["items"]}
        assert everything == {*owned["ada"], *owned["teacher"]}
        assert client.get("/api/runs", headers=T).json()["total"] == 4
        assert {r["owner_name"] for r in client.get("/api/runs", headers=T).json()["items"]} == {"Ada", "the teacher"}


def test_anonymous_in_class_mode_sees_the_pages_and_nothing_of_the_class(client_with: ClientWith,
                                                                         tmp_path: Path) -> None:
    folder = tmp_path / "lessons"
    folder.mkdir()
    (folder / "typo.yaml").write_text("id: typo\n")
    with client_with(teacher_token=TEACHER, lessons_dir=folder) as client:
        run = client.post("/api/runs", json=BODY, headers=T).json()
        health = client.get("/api/health").json()
        assert health["status"] == "ok" and health["mode"] == "class"
        assert not {"workers", "store", "rerun"} & set(health)
        assert str(tmp_path) not in client.get("/api/health").text
        assert "workers" in client.get("/api/health", headers=T).json()
        lessons = client.get("/api/lessons")
        assert lessons.status_code == 200 and lessons.json()["refused"] == [] and str(folder) not in lessons.text
        assert client.get("/api/lessons", headers=T).json()["refused"] != []
        assert client.get("/api/presets").status_code == 200
        assert client.get("/").status_code == 200
        for method, path in (("GET", "/api/runs"), ("GET", f"/api/runs/{run['id']}"),
                             ("GET", f"/api/runs/{run['id']}/signals"), ("GET", "/api/sweeps"),
                             ("POST", "/api/analysis"), ("POST", "/api/stream-tickets"), ("POST", "/api/runs")):
            r = client.request(method, path, json={})
            assert r.status_code == 401, (method, path, r.status_code)


def test_classes_students_and_owners_outlive_a_restart(client_with: ClientWith,
                                                       until_status: Callable[..., dict[str, Any]]) -> None:
    with client_with(teacher_token=TEACHER) as client:
        klass = a_class(client)
        ada = join(client, klass["code"], "Ada")
        run_id = client.post("/api/runs", json=BODY, headers=ada).json()["id"]
        until_status(client, run_id, ("completed",), headers=ada)
        client.get(f"/api/runs/{run_id}", headers=ada)
    with client_with(teacher_token=TEACHER) as client:
        mine = client.get("/api/runs", headers=ada).json()
        assert [r["id"] for r in mine["items"]] == [run_id] and mine["items"][0]["owner_name"] == "Ada"
        assert client.get(f"/api/classes/{klass['id']}", headers=T).json()["code"] == klass["code"]
        bob = join(client, klass["code"], "Bob")
        assert client.get(f"/api/runs/{run_id}", headers=bob).status_code == 403


def test_class_mode_without_a_token_makes_one_keeps_its_hash_and_says_it_once(tmp_path: Path) -> None:
    from server.config import Settings
    from server.main import create_app

    said: list[str] = []
    settings = Settings(data_dir=tmp_path / "data", workers=1, warm_workers=False, mode="class")
    with TestClient(create_app(settings, say=said.append)) as client:
        assert len(said) == 1 and "#teacher=" in said[0]
        token = said[0].split("#teacher=", 1)[1].split()[0]
        assert len(token) >= 22
        assert client.get("/api/me", headers=bearer(token)).json()["role"] == "teacher"
        kept = (tmp_path / "data" / TEACHER_TOKEN_FILE).read_text().strip()
        assert kept == hashlib.sha256(token.encode()).hexdigest()
        assert oct((tmp_path / "data" / TEACHER_TOKEN_FILE).stat().st_mode & 0o777) == "0o600"
        student = client.post("/api/join", json={"code": a_class_with(client, token), "name": "Ada"}).json()
    with TestClient(create_app(settings, say=said.append)) as client:
        assert len(said) == 2 and token not in said[1] and "first start" in said[1]
        assert client.get("/api/me", headers=bearer(token)).json()["role"] == "teacher"
    index = sqlite3.connect(tmp_path / "data" / "index.sqlite3")
    stored = b"".join(bytes(r[0]) for r in index.execute("SELECT token_sha256 FROM students"))
    assert student["token"].encode() not in stored and hashlib.sha256(student["token"].encode()).digest() == stored
    assert token.encode() not in (tmp_path / "data" / "index.sqlite3").read_bytes()


def a_class_with(client: TestClient, token: str) -> str:
    r = client.post("/api/classes", json={"name": "c"}, headers=bearer(token))
    assert r.status_code == 201
    code: str = r.json()["code"]
    return code


def test_solo_mode_has_no_classes_and_owns_nothing(client: TestClient,
                                                   until_status: Callable[..., dict[str, Any]]) -> None:
    assert client.get("/api/me").json()["mode"] == "solo" and client.get("/api/me").json()["role"] == "solo"
    r = client.post("/api/classes", json={"name": "x"})
    assert r.status_code == 409 and "solo mode" in r.json()["detail"]
    assert client.post("/api/join", json={"code": "AAAAAA", "name": "x"}).status_code == 409
    run = client.post("/api/runs", json=BODY).json()
    assert run["owner"] is None and run["owner_name"] is None
    until_status(client, run["id"], ("completed",))
    assert client.delete(f"/api/runs/{run['id']}").status_code == 204
