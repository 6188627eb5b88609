"""Lessons in the dashboard (headless Chromium against a real ``pm1r serve``): the list, a lesson opened by a
link, its locked and permitted controls, the goal checked live and passed with the solution's value, and the
progress kept across a reload."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from support import Served

from server import lessons

LIBRARY = lessons.load()
LESSON = "wrong-beta"  # one permitted control, lanes.adrc.beta_hat; 8 s


def opened(page: Any, lesson_id: str) -> None:
    """The lesson is open and drawn (the page marks its body once the lesson's view is rendered)."""
    page.wait_for_function("id => document.body.dataset.lesson === id && window.pm1r.lesson?.id === id",
                           arg=lesson_id)


def open_lesson(page: Any, server: Served, lesson_id: str) -> None:
    page.goto(f"{server.base}/?lesson={lesson_id}")
    page.wait_for_selector("body[data-ready='1']")
    opened(page, lesson_id)


def number(page: Any, path: str) -> Any:
    return page.locator(f'[data-path="{path}"] input[type=number]')


def test_the_list_shows_every_lesson_and_opens_one(page: Any, server: Served) -> None:
    page.click("#btn-lessons")
    page.wait_for_selector("#lesson .lesson-list li")
    ids = page.eval_on_selector_all("#lesson .lesson-list li", "els => els.map(e => e.dataset.lesson)")
    assert ids == list(LIBRARY.lessons)
    page.click(f'#lesson .lesson-open[data-id="{LESSON}"]')
    opened(page, LESSON)
    lesson = LIBRARY.lessons[LESSON]
    assert page.locator("#lesson-h").inner_text() == lesson.title
    assert page.locator("#lesson .lesson-steps li").count() == len(lesson.steps)
    # the page's address opens this lesson again (written as soon as the address's pacing allows)
    page.wait_for_function("() => new URLSearchParams(location.search).get('lesson') === 'wrong-beta'")
    # the controls show the lesson's start: ADRC alone, beta_hat = 1 on the demo
    assert page.input_value("#preset") == "demo"
    assert float(number(page, "lanes.adrc.beta_hat").input_value()) == 1.0
    assert page.evaluate("() => Object.keys(window.pm1r.scenario.lanes)") == ["adrc"]


def test_the_routes_open_a_lesson_and_a_shared_setup(page: Any, server: Served) -> None:
    """``#/lessons/ID`` opens that lesson, at load and when the address changes; a share link loads its preset."""
    page.goto(f"{server.base}/#/lessons/{LESSON}")
    page.wait_for_selector("body[data-ready='1']")
    opened(page, LESSON)
    page.wait_for_function("() => location.search.includes('lesson=')")  # (the address's pacing: within a second)
    page.goto(f"{server.base}/#preset=C2&lanes.adrc.kp=11")
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_function("() => window.pm1r.presetName === 'C2' && window.pm1r.scenario.lanes.adrc.kp === 11")
    other = next(i for i in LIBRARY.lessons if i != LESSON)
    page.evaluate("id => { location.hash = `#/lessons/${id}`; }", other)
    opened(page, other)


def test_locked_controls_are_shown_but_cannot_be_moved(page: Any, server: Served) -> None:
    open_lesson(page, server, LESSON)
    free = page.locator('[data-path="lanes.adrc.beta_hat"]')
    assert free.locator("input[type=number]").is_enabled() and free.locator("input[type=range]").is_enabled()
    for path in ("lanes.adrc.omega", "lanes.adrc.kp", "disturbance.amplitude", "duration", "lanes.mfc.alpha_hat"):
        row = page.locator(f'[data-path="{path}"]')
        assert row.is_visible() or path.startswith("disturbance")  # shown (the disturbance's details may be shut)
        assert "locked" in (row.get_attribute("class") or "")
        assert row.locator("input[type=number]").is_disabled() and not row.locator("input[type=number]").is_editable()
    for selector in ("#preset", "#dist-switch", "#lane-mfc", "#lane-pd", "#lane-adrc"):
        assert page.locator(selector).is_disabled(), selector
    assert page.locator("#pace").is_enabled()  # the pace is not part of the lesson
    # the keyboard shortcut for the disturbance does not reach a locked switch
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.keyboard.press("d")
    assert page.locator("#dist-switch").is_checked()
    assert page.evaluate("() => window.pm1r.scenario.disturbance.enabled") is True
    # leaving the lesson frees them all again
    page.click("#lesson .lesson-leave")
    page.wait_for_function("() => !window.pm1r.lesson")
    assert number(page, "lanes.adrc.omega").is_enabled() and page.locator("#preset").is_enabled()
    page.wait_for_function("() => !location.search.includes('lesson=')")


def test_the_solution_value_passes_the_goal_live_and_the_progress_survives_a_reload(
        page: Any, server: Served) -> None:
    lesson = LIBRARY.lessons[LESSON]
    open_lesson(page, server, LESSON)
    assert page.locator("#lesson-status").inner_text().startswith("Press Start")
    (path, value), = lesson.solution.items()
    box = number(page, path)
    box.fill(str(value))
    box.press("Tab")
    page.wait_for_function("([p, v]) => window.pm1r.getPath(window.pm1r.scenario, p) === v", arg=[path, value])
    page.select_option("#pace", "5")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'running'")
    run_id = page.evaluate("() => window.pm1r.run.id")
    # while it runs: each condition with its value so far
    page.wait_for_function("""() => document.querySelector('#lesson-status')?.classList.contains('running')
        && [...document.querySelectorAll('#lesson-goal tr[data-condition] td.value')]
            .every(e => e.innerText !== '–')""")
    assert page.locator("#lesson-goal tr[data-condition]").count() == len(lesson.goal.conditions)
    assert page.locator("#lesson-status").inner_text().startswith("Running: the values so far (t = ")
    # at the end: passed, with the closing paragraph, and the server's verdict on the same run agrees
    page.wait_for_function("() => document.querySelector('#lesson-status')?.classList.contains('passed')")
    assert page.locator("#lesson-status").inner_text() == "Passed! The run meets the goal."
    assert page.locator("#lesson .lesson-closing").inner_text() == lesson.closing
    # the run has ended and the page re-enabled its run controls: the lesson's locks hold
    assert page.locator("#preset").is_disabled() and number(page, "lanes.adrc.omega").is_disabled()
    assert number(page, path).is_enabled()
    verdict = server.http.post(f"/api/lessons/{LESSON}/check", json={"run": run_id}).json()
    assert verdict["passed"] is True
    shown = page.eval_on_selector_all("#lesson-goal tr[data-condition]", "els => els.map(e => e.className)")
    assert shown == ["met"] * len(lesson.goal.conditions)
    screenshot(page, "lesson.png")
    # the progress is this browser's: after a reload the list marks the lesson passed
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.click("#lesson .lesson-back")
    page.wait_for_selector(f'#lesson li[data-lesson="{LESSON}"] .lesson-mark.passed')
    assert page.locator("#lesson .lesson-mark.passed").count() == 1  # the one passed, no other


def test_the_start_as_it_is_does_not_pass(page: Any, server: Served) -> None:
    open_lesson(page, server, "euler-limit")  # 3 s
    page.select_option("#pace", "5")
    page.click("#btn-start")
    page.wait_for_function("() => document.querySelector('#lesson-status')?.classList.contains('failed')")
    assert page.locator("#lesson-status").inner_text().startswith("Not passed yet. not passed: 2 of 3 conditions")
    assert page.locator("#lesson .lesson-closing").is_hidden()
    rows = page.eval_on_selector_all("#lesson-goal tr[data-condition]", "els => els.map(e => e.className)")
    assert rows == ["met", "unmet", "unmet"]
    # hints unlock one by one
    lesson = LIBRARY.lessons["euler-limit"]
    page.click("#lesson .lesson-hint")
    assert page.locator("#lesson .lesson-hints li").all_inner_texts() == lesson.hints[:1]
    page.click("#lesson .lesson-hint")
    assert page.locator("#lesson .lesson-hints li").all_inner_texts() == lesson.hints[:2]
    page.click("#lesson .lesson-show-solution")
    assert "zoh" in page.locator("#lesson .lesson-solution").inner_text()


def test_every_lessons_controls_are_on_the_dashboard(page: Any, server: Served) -> None:
    for lesson_id, lesson in LIBRARY.lessons.items():
        open_lesson(page, server, lesson_id)
        for path in lesson.controls:
            row = page.locator(f'.field[data-path="{path}"]')
            assert row.count() == 1, f"{lesson_id}: no control for {path}"
            assert row.locator("input, select").first.is_enabled(), f"{lesson_id}: {path} is locked"


def screenshot(page: Any, name: str) -> None:
    """To $PM1R_SCREENSHOTS/<name> when set (docs/ is refreshed that way)."""
    target = os.environ.get("PM1R_SCREENSHOTS")
    if not target:
        return
    Path(target).mkdir(parents=True, exist_ok=True)
    page.set_viewport_size({"width": 1600, "height": 1200})
    page.evaluate("() => { document.activeElement && document.activeElement.blur(); window.scrollTo(0, 0); }")
    page.screenshot(path=str(Path(target) / name), full_page=False)
