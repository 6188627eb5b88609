"""The dashboard in class mode, in a real browser against a real ``pm1r serve`` with a teacher token: a student
joins with the class code and a name, sees the name on top, starts a run and finds it in the history, and is
remembered by the browser; the teacher's link signs the teacher in and leaves the address; a removed student is
sent back to the join screen with why; a quota refused is said with what to do. No token is ever in a URL."""

from __future__ import annotations

import json
import re
import secrets
from collections.abc import Iterator
from typing import Any
from urllib.parse import parse_qs, quote, urlparse

import httpx
import pytest
from support import DEADLINE_S, Served, free_port, served, wait_for
from test_accessibility import violations
from test_dashboard import start
from test_hardening import WATCH

Console = Any  # the conftest's fixture: the page's console

TEACHER = secrets.token_urlsafe(24)
SHORT_RUN = "#preset=C1&duration=1&pace=max"  # a run that is over in a moment


@pytest.fixture(scope="module")
def class_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """A class-mode server that also runs the bundled Rerun viewer (served from its own address at /rerun/)."""
    srv = served(tmp_path_factory.mktemp("class"), env={
        "PM1R_TEACHER_TOKEN": TEACHER, "PM1R_RERUN": "true", "PM1R_RERUN_PORT": str(free_port()),
        "PM1R_RERUN_WEB_PORT": str(free_port())})
    yield srv
    srv.stop()


def as_(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture(scope="module")
def a_class(class_server: Served) -> dict[str, Any]:
    """A class the teacher made by REST: its id, name and join code."""
    r = class_server.http.post("/api/classes", json={"name": "Physics 2B"}, headers=as_(TEACHER))
    assert r.status_code == 201, r.text
    made: dict[str, Any] = r.json()
    return made


def join(server: Served, code: str, name: str) -> dict[str, Any]:
    r = server.http.post("/api/join", json={"code": code, "name": name})
    assert r.status_code == 201, r.text
    joined: dict[str, Any] = r.json()
    return joined


def finished(server: Served, run_id: str, token: str = TEACHER) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        run: dict[str, Any] = server.http.get(f"/api/runs/{run_id}", headers=as_(token)).json()
        return run if run["status"] not in ("queued", "running", "paused") else None

    result: dict[str, Any] = wait_for(check, f"run {run_id} to finish")
    return result


class Watched:
    """A fresh browser context (its own localStorage) with every URL it asked for and every WebSocket it opened."""

    def __init__(self, browser: Any, console: Console) -> None:
        self.ctx = browser.new_context(viewport={"width": 1500, "height": 1000}, accept_downloads=True)
        self.ctx.set_default_timeout(DEADLINE_S * 1000)
        self.ctx.add_init_script(WATCH)  # the Content-Security-Policy's refusals, kept in window.__violations
        self.urls: list[str] = []
        self.page = self.ctx.new_page()
        self.page.on("request", lambda r: self.urls.append(r.url))
        self.page.on("websocket", lambda ws: self.urls.append(ws.url))
        self.page.on("console", lambda m: console.messages.append((m.type, m.text)))
        self.page.on("pageerror", lambda e: console.page_errors.append(str(e)))

    def open(self, url: str) -> Any:
        self.page.goto(url)
        self.page.wait_for_selector("body[data-ready='1']")
        return self.page

    def credential(self) -> dict[str, Any] | None:
        text = self.page.evaluate("() => localStorage.getItem('pm1r-credential')")
        return json.loads(text) if text else None

    def remember(self, credential: dict[str, Any]) -> None:
        """Put a credential in this context's localStorage before its pages' scripts run."""
        self.ctx.add_init_script(f"localStorage.setItem('pm1r-credential', {json.dumps(json.dumps(credential))})")


@pytest.fixture
def watched(browser: Any, console: Console) -> Iterator[Watched]:
    w = Watched(browser, console)
    yield w
    w.ctx.close()


def shows_join(page: Any) -> None:
    page.wait_for_selector("#join", state="visible")
    assert page.locator("main.layout").is_hidden() and page.locator(".run-controls").is_hidden()
    page.wait_for_function("() => document.activeElement && document.activeElement.id === 'join-code'")


def test_a_student_joins_with_the_code_runs_and_finds_the_run_in_the_history(
        watched: Watched, class_server: Served, a_class: dict[str, Any], console: Console) -> None:
    page = watched.open(class_server.base + "/" + SHORT_RUN)
    shows_join(page)
    assert violations(page) == []
    # typed as a student might: small letters, a dash in the middle
    code = a_class["code"]
    page.fill("#join-code", f"{code[:3].lower()}-{code[3:].lower()}")
    page.fill("#join-name", "Ana")
    page.click("#btn-join")
    page.wait_for_selector("#join", state="hidden")
    page.wait_for_function("() => document.querySelector('#who-name').textContent.includes('Ana')")
    assert "Physics 2B" in page.inner_text("#who-name") and page.inner_text("#btn-leave") == "Leave"
    page.wait_for_function("() => window.pm1r.presetName === 'C1'")  # the share state survived the join
    held = watched.credential()
    assert held is not None and held["role"] == "student" and held["student"]["name"] == "Ana"

    run_id = start(page)
    run = finished(class_server, run_id)
    assert run["status"] == "completed"
    assert run["owner"] == f"student:{held['student']['id']}" and run["owner_name"] == "Ana"
    row = page.wait_for_selector(f"#history-list tr[data-run='{run_id}']")
    assert row.query_selector(".owner") is None  # one's own run names no owner
    # (the stream sends what the charts can show: two points a pixel column, about 90 for this 1 s run)
    page.wait_for_function("() => window.pm1r.phase === 'finished' && window.pm1r.run.length > 50")
    # the token went as a header and a one-time ticket for the stream, never in a URL
    assert any("ticket=" in u for u in watched.urls if u.startswith("ws"))
    assert not [u for u in watched.urls if held["token"] in u or TEACHER in u]

    # remembered by this browser: a reload goes straight to the dashboard, the run still listed
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector(f"#history-list tr[data-run='{run_id}']")
    assert page.locator("#join").is_hidden() and "Ana" in page.inner_text("#who-name")
    # Leave forgets it: the join screen again, and a wrong code is said with what a code is
    page.click("#btn-leave")
    page.wait_for_selector("body[data-ready='1']")
    shows_join(page)
    assert watched.credential() is None
    page.fill("#join-code", "ABC")
    page.fill("#join-name", "Ana")
    page.click("#btn-join")
    page.wait_for_function("() => document.querySelector('#run-error').textContent.includes('has 3 characters')")
    assert page.get_attribute("#join-code", "aria-invalid") == "true"
    assert page.evaluate("() => window.__violations") == []  # the join screen, the run and the history: CSP-clean
    assert console.errors() == []


def test_open_in_rerun_shares_a_students_run_so_the_viewer_can_fetch_it(
        watched: Watched, class_server: Served, a_class: dict[str, Any]) -> None:
    """The viewer's own fetch carries no token: a student's "Open in Rerun" makes a share link of their run and
    opens the viewer (from this server's address) on it; the link fetches the recording without a token."""
    joined = join(class_server, a_class["code"], "Rosa")
    watched.remember({"role": "student", "token": joined["token"], "student": joined["student"]})
    watched.ctx.route(re.compile(r".*\.wasm(\?.*)?$"), lambda route: route.abort())  # (the viewer's compile)
    page = watched.open(class_server.base + "/" + SHORT_RUN)
    run_id = start(page)
    finished(class_server, run_id, joined["token"])
    recorded = f"{class_server.base}/api/runs/{run_id}/recording.rrd"
    page.wait_for_function("href => document.querySelector('#btn-rerun').href === href",
                           arg=class_server.base + "/rerun/?url=" + quote(recorded, safe=""))
    with page.expect_popup() as popup:
        page.click("#btn-rerun")
    viewer = popup.value
    viewer.wait_for_url(re.compile(r".*/rerun/\?url=.*api%2Fshared%2F.*"))
    shared = parse_qs(urlparse(viewer.url).query)["url"][0]
    assert shared.startswith(class_server.base + "/api/shared/") and joined["token"] not in viewer.url
    got = httpx.get(shared, timeout=30)  # no token: the link is the capability
    assert got.status_code == 200
    assert got.content == class_server.http.get(recorded, headers=as_(joined["token"])).content
    assert [s["run"] for s in class_server.http.get(f"/api/runs/{run_id}/shares",
                                                    headers=as_(joined["token"])).json()] == [run_id]
    viewer.close()


def test_the_teacher_link_signs_the_teacher_in_and_leaves_the_address(
        watched: Watched, class_server: Served, a_class: dict[str, Any], console: Console) -> None:
    ben = join(class_server, a_class["code"], "Ben")
    r = class_server.http.post("/api/runs", headers=as_(ben["token"]),
                               json={"preset": "C1", "mode": "batch", "overrides": {"duration": 0.5}})
    assert r.status_code == 201, r.text
    bens = finished(class_server, r.json()["id"])

    page = watched.open(class_server.base + "/#teacher=" + TEACHER)
    assert "teacher" not in page.url and TEACHER not in page.url  # (the share state the page writes is all it has)
    assert watched.credential() == {"role": "teacher", "token": TEACHER}
    page.wait_for_function("() => document.querySelector('#who-name').textContent === 'Teacher'")
    assert page.inner_text("#btn-leave") == "Sign out" and page.locator("#join").is_hidden()
    # the teacher sees the class's runs, each named by whose it is
    owner = page.wait_for_selector(f"#history-list tr[data-run='{r.json()['id']}'] .owner")
    assert owner.inner_text() == "by Ben"
    page.wait_for_function("() => window.pm1r.presetName === 'demo'")  # the fragment was no share state
    assert page.evaluate("() => window.pm1r.scenario.teacher") is None
    assert not [u for u in watched.urls if TEACHER in u and "#" not in u]  # the fragment never reached the server
    with page.expect_download() as got:  # a download carries the token (a link alone cannot)
        page.click(f"#history-list tr[data-run='{r.json()['id']}'] a[data-act=csv]")
    assert got.value.failure() is None and got.value.suggested_filename == f"{r.json()['id']}.csv"
    with open(got.value.path()) as saved:
        samples = round(bens["duration"] / bens["scenario"]["ts"]) * len(bens["lanes"])
        assert saved.readline().startswith("lane,t,") and len(saved.readlines()) == samples
    assert page.evaluate("() => window.__violations") == []
    assert console.errors() == []


def test_a_removed_student_is_sent_back_to_join_with_why(
        watched: Watched, class_server: Served, a_class: dict[str, Any]) -> None:
    cam = join(class_server, a_class["code"], "Cam")
    watched.remember({"role": "student", "token": cam["token"], "student": cam["student"]})
    page = watched.open(class_server.base + "/")
    page.wait_for_function("() => document.querySelector('#who-name').textContent.includes('Cam')")
    r = class_server.http.delete(f"/api/classes/{a_class['id']}/students/{cam['student']['id']}", headers=as_(TEACHER))
    assert r.status_code in (200, 204), r.text
    page.click("#btn-history")  # the next request the page makes is refused
    shows_join(page)
    said = page.inner_text("#run-error")
    assert "class token is no longer valid" in said and "join again" in said, said
    assert page.evaluate("() => localStorage.getItem('pm1r-credential')") is None


def test_wrong_codes_meet_the_back_off_which_says_when_to_try_again(
        watched: Watched, tmp_path_factory: pytest.TempPathFactory) -> None:
    """A code mistyped again and again counts towards the address's back-off (as a wrong token does): the 429
    is said with its Retry-After as a time, and the form is ready for the next try."""
    srv = served(tmp_path_factory.mktemp("backoff"), env={"PM1R_TEACHER_TOKEN": TEACHER,
                                                           "PM1R_AUTH_FAILURES_PER_MINUTE": "3"})
    try:
        page = watched.open(srv.base + "/")
        shows_join(page)
        page.fill("#join-name", "Eve")
        for _ in range(3):
            page.fill("#join-code", "AAAAAA")
            page.click("#btn-join")
            page.wait_for_function("() => document.querySelector('#run-error').textContent.includes('no class is open')"
                                   " && !document.querySelector('#btn-join').disabled")
            page.evaluate("() => { document.querySelector('#run-error').textContent = ''; }")
        page.click("#btn-join")
        page.wait_for_function("() => /\\(at \\d\\d:\\d\\d:\\d\\d\\)/"
                               ".test(document.querySelector('#run-error').textContent)")
        said = page.inner_text("#run-error")
        assert "auth_failures_per_minute = 3" in said and "try again in" in said, said
        assert page.get_attribute("#join-code", "aria-invalid") == "true" and page.locator("#btn-join").is_enabled()
    finally:
        srv.stop()


def test_a_live_run_over_the_quota_is_refused_in_words_with_what_to_do(
        watched: Watched, class_server: Served, a_class: dict[str, Any]) -> None:
    dee = join(class_server, a_class["code"], "Dee")
    going = []
    for _ in range(2):  # the classroom's default: two live runs per student
        r = class_server.http.post("/api/runs", headers=as_(dee["token"]), json={
            "preset": "C1", "mode": "live", "realtime_factor": 1, "overrides": {"duration": 60}})
        assert r.status_code == 201, r.text
        going.append(r.json()["id"])
    try:
        watched.remember({"role": "student", "token": dee["token"], "student": dee["student"]})
        page = watched.open(class_server.base + "/")
        page.wait_for_function("() => window.pm1r.presetName === 'demo'")
        page.click("#btn-start")
        page.wait_for_function("() => !document.querySelector('#run-error').hidden || window.pm1r.phase === 'running'")
        said = page.inner_text("#run-error")
        assert page.evaluate("() => window.pm1r.phase") == "idle"
        assert "max_live_runs_per_student = 2" in said and "stop one of them" in said, said
    finally:  # Dee's live runs (the page's too, if it was let through) stopped
        mine = class_server.http.get("/api/runs", params={"limit": 25}, headers=as_(dee["token"])).json()["items"]
        for run_id in {*going, *(r["id"] for r in mine if r["status"] in ("queued", "running", "paused"))}:
            class_server.http.post(f"/api/runs/{run_id}/stop", headers=as_(dee["token"]))


def test_solo_mode_shows_no_join_screen_and_no_name(page: Any, server: Served, console: Console) -> None:
    """The first minutes of a newcomer on a laptop: no class, nothing to join, nobody named on top."""
    assert httpx.get(server.base + "/api/me").json()["mode"] == "solo"
    assert page.locator("#join").is_hidden() and page.locator("#who").is_hidden()
    assert page.locator("main.layout").is_visible() and page.locator("#btn-start").is_enabled()
    assert console.errors() == []
