"""The teacher's console in a real browser against a real ``pm1r serve`` in class mode, with four browser contexts:
the teacher makes a class on the console, three students join and start live runs, the console shows their three
tiles with their live status and, on the class stream, moving sparklines; a student's lesson passed shows on
their tile within seconds; the projector view shows the
spotlighted run with names hidden; pause all pauses every live run of the class's students and only those (the
teacher's own stays running); a push makes a student's next Start use the pushed scenario, and their locked
controls say so."""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from typing import Any

import pytest
from support import Served, served, wait_for
from test_accessibility import violations
from test_classroom import Watched, as_, join
from test_dashboard import start
from test_lessons_page import screenshot

from server import lessons

Console = Any  # the conftest's fixture: the pages' console

TEACHER = secrets.token_urlsafe(24)
LIVE = {"preset": "C1", "mode": "live", "realtime_factor": 1, "overrides": {"duration": 120}}
OMEGA = 123.0  # the pushed scenario's mark: no preset has it
LIBRARY = lessons.load()
PASSED = "euler-limit"  # a lesson whose solution passes in a batch run of 3 s


@pytest.fixture(scope="module")
def class_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("console"), env={"PM1R_TEACHER_TOKEN": TEACHER})
    yield srv
    srv.stop()


def status(server: Served, run_id: str) -> str:
    s: str = server.http.get(f"/api/runs/{run_id}", headers=as_(TEACHER)).json()["status"]
    return s


def test_the_console_watches_spotlights_pauses_and_pushes_to_a_class(
        browser: Any, class_server: Served, console: Console) -> None:
    contexts: list[Watched] = []
    going: list[str] = []
    try:
        teacher = Watched(browser, console)
        contexts.append(teacher)
        teacher.remember({"role": "teacher", "token": TEACHER})
        # the teacher's dashboard holds the scenario to push; then the console, with no class yet: one is made
        page = teacher.open(class_server.base + f"/#preset=C2&duration=120&lanes.adrc.omega={OMEGA:g}")
        page.wait_for_function("() => window.pm1r.presetName === 'C2'")
        page.evaluate("() => { location.hash = '#/class'; }")
        page.wait_for_selector("#console-new-name")
        assert page.locator("main.layout").is_hidden()
        page.fill("#console-new-name", "Control 2B")
        page.click("#console-new button[type=submit]")
        page.wait_for_function("() => /^#\\/class\\/[0-9a-f]{8}$/.test(location.hash)")
        class_id = page.evaluate("() => location.hash.split('/')[2]")
        made = class_server.http.get(f"/api/classes/{class_id}", headers=as_(TEACHER)).json()
        assert made["name"] == "Control 2B" and made["code"]
        # (the code is shown once the console has read the class: until then it says "reading…")
        page.wait_for_function("(code) => document.querySelector('#console-code')?.textContent === code",
                               arg=made["code"])
        code = made["code"]

        # three students join and start (their pages loaded side by side); the teacher has a live run of their own
        names = ["Ana", "Ben", "Cam"]
        students: dict[str, tuple[Watched, Any, str]] = {}
        cam_joined: dict[str, Any] = {}
        for name in names:
            joined = join(class_server, code, name)
            if name == "Cam":
                cam_joined = joined
            w = Watched(browser, console)
            contexts.append(w)
            w.remember({"role": "student", "token": joined["token"], "student": joined["student"]})
            w.page.goto(class_server.base + "/#preset=C1&duration=120", wait_until="commit")
        for w in contexts[1:]:
            w.page.wait_for_selector("body[data-ready='1']")
            w.page.wait_for_function("() => window.pm1r.presetName === 'C1'")
            w.page.click("#btn-start")
        for name, w in zip(names, contexts[1:], strict=True):
            w.page.wait_for_function("() => window.pm1r.run?.id && window.pm1r.phase === 'running'")
            run_id = w.page.evaluate("() => window.pm1r.run.id")
            going.append(run_id)
            students[name] = (w, w.page, run_id)
        r = class_server.http.post("/api/runs", headers=as_(TEACHER), json=LIVE)
        assert r.status_code == 201, r.text
        own = r.json()["id"]
        going.append(own)

        # three tiles, each with its student's live run going and connected
        page.wait_for_function("""names => {
            const tiles = [...document.querySelectorAll('#console-tiles li.tile')];
            return tiles.length === 3 && tiles.every(t => t.dataset.status === 'running' && t.dataset.connected === '1')
              && tiles.map(t => t.querySelector('.tile-name').textContent).join() === names.join();
        }""", arg=names)
        assert "running t = " in page.inner_text("#console-tiles li.tile >> nth=0")
        page.evaluate("() => document.activeElement?.blur()")
        page.keyboard.press("Space")  # the dashboard's Start key: on the console there is no run to start
        assert violations(page) == []

        # the class stream (WS .../watch): the console follows it, and the live runs' samples move each sparkline
        page.wait_for_function("() => document.querySelector('#console').dataset.feed === 'stream'")
        ana_run = students["Ana"][2]
        roster = class_server.http.get(f"/api/classes/{class_id}", headers=as_(TEACHER)).json()
        ana_id = next(s["id"] for s in roster["students"] if s["name"] == "Ana")
        line = f"#console-tiles li[data-student='{ana_id}'] .spark polyline[data-lane=adrc][data-signal=e]"
        page.wait_for_selector(line)
        first = page.get_attribute(line, "points")
        page.wait_for_function("([sel, was]) => document.querySelector(sel)?.getAttribute('points') !== was",
                               arg=[line, first])
        assert ana_run in [r["id"] for s in roster["students"] for r in s["live"]]

        # Cam passes a lesson (checked with Cam's own token): the console shows the pass within seconds
        lesson = LIBRARY.lessons[PASSED]
        cam_token = cam_joined["token"]
        run = class_server.http.post("/api/runs", headers=as_(cam_token), json={
            "preset": lesson.preset, "overrides": {**lesson.overrides, **lesson.solution}}).json()
        wait_for(lambda: status(class_server, run["id"]) == "completed", "Cam's lesson run")
        checked = class_server.http.post(f"/api/lessons/{PASSED}/check", headers=as_(cam_token),
                                         json={"run": run["id"], "step": 1}).json()
        assert checked["passed"], checked
        cam_id = cam_joined["student"]["id"]
        page.wait_for_function("([sel, id]) => (document.querySelector(sel)?.textContent ?? '').includes(id)",
                               arg=[f"#console-tiles li[data-student='{cam_id}'] .tile-passed", PASSED])
        screenshot(page, "console.png")

        # the spotlight on Ben's run, names hidden: the projector view follows it and names no one
        ben_run = students["Ben"][2]
        page.check("#spot-hide")
        page.click(f"#console-tiles button[data-act=spotlight][data-run='{ben_run}']")
        page.wait_for_function("() => document.querySelector('#console-state').textContent.includes('names hidden')")
        projector = teacher.ctx.new_page()
        projector.goto(class_server.base + f"/#/spotlight/{class_id}")
        projector.wait_for_selector(f"#spotlight[data-run='{ben_run}'][data-hide-names='1']")
        projector.wait_for_function("""() => [...document.querySelectorAll('#spotlight polyline[data-signal=e]')]
            .some(l => l.getAttribute('points').split(' ').length > 20)""")
        screenshot(projector, "spotlight.png")
        shown = projector.inner_text("#spotlight")
        assert "A student's run" in shown and not any(n in shown for n in names), shown
        assert projector.locator("main.layout").is_hidden()

        # pause all: every live run of the class's students, and only those
        page.click("#btn-pause-all")
        students_runs = [students[n][2] for n in names]
        wait_for(lambda: all(status(class_server, i) == "paused" for i in students_runs), "the class's runs paused")
        assert status(class_server, own) == "running"
        page.wait_for_function("() => [...document.querySelectorAll('#console-tiles li.tile')]"
                               ".every(t => t.dataset.status === 'paused')")

        # push the dashboard's scenario, locked: Ben's next Start uses it; his controls say they are locked
        page.check("#push-lock")
        page.select_option("#push-what", "scenario")
        page.click("#btn-push")
        page.wait_for_function("() => document.querySelector('#console-state').textContent.includes('the preset C2')")
        _, ben, _ = students["Ben"]
        ben.click("#btn-stop")
        ben.wait_for_function("() => window.pm1r.phase === 'finished'")
        pushed = start(ben)
        going.append(pushed)
        run = class_server.http.get(f"/api/runs/{pushed}", headers=as_(TEACHER)).json()
        assert run["preset"] == "C2" and run["scenario"]["lanes"]["adrc"]["omega"] == OMEGA, run
        assert run["owner_name"] == "Ben"
        ben.wait_for_selector("#class-lock", state="visible")
        assert "locked" in ben.inner_text("#class-lock")
        assert ben.locator("#preset").is_disabled()
        # a student who opens the console is told whose it is, and sees no one's name
        cam = students["Cam"][1]
        cam.evaluate("() => { location.hash = '#/class'; }")
        said = cam.wait_for_selector("#console .console-refused").inner_text()
        assert "the teacher's" in said and not any(n in cam.inner_text("#console") for n in names), said
        teachers = class_server.http.get("/api/runs", params={"limit": 50}, headers=as_(TEACHER)).json()["items"]
        assert [r["id"] for r in teachers if r["owner"] == "teacher"] == [own]
        for w in contexts:
            assert w.page.evaluate("() => window.__violations") == []
        assert console.errors() == []
    finally:
        for run_id in going:
            class_server.http.post(f"/api/runs/{run_id}/stop", headers=as_(TEACHER))
        for w in contexts:
            w.ctx.close()
