"""The Lessons and Analysis views in a real browser: data holding markup is shown as text, never parsed; a view
destroyed leaves none of its listeners, intervals, timers or observers behind; and in class mode a student's
lesson progress follows the student to another browser (the server keeps it)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import pytest
from support import DEADLINE_S, Served, served, wait_for
from test_classroom import TEACHER, as_, join
from test_lessons_page import opened

from server import lessons

LESSON = "wrong-beta"  # one permitted control, lanes.adrc.beta_hat; 8 s
MARKUP = '<img src=x onerror="window.__ran = 1">'


def test_lesson_and_preset_text_with_markup_shows_as_text(page: Any, server: Served) -> None:
    """A lesson's title, steps and hints and a preset's name holding markup are the text on screen: no element is
    made of them and no handler of theirs runs."""

    def tainted(route: Any) -> None:
        data = route.fetch().json()
        for lesson in data.get("items", [data]):
            lesson["title"] = f"{MARKUP} title"
            lesson["teaches"] = f"{MARKUP} teaches"
            if "solution" in lesson:  # the lesson whole (the list gives counts of its steps and hints)
                for step in lesson["steps"]:
                    step["text"] = f"{MARKUP} {step['text']}"
                lesson["hints"] = [f"{MARKUP} {h}" for h in lesson["hints"]]
        route.fulfill(json=data)

    page.route("**/api/lessons", tainted)
    page.route(f"**/api/lessons/{LESSON}", tainted)
    page.click("#btn-lessons")
    first = page.locator("#lesson .lesson-open strong").first
    first.wait_for()
    assert first.inner_text() == f"{MARKUP} title"
    page.click(f'#lesson .lesson-open[data-id="{LESSON}"]')
    opened(page, LESSON)
    assert page.locator("#lesson-h").inner_text() == f"{MARKUP} title"
    assert page.locator("#lesson .lesson-steps li").first.inner_text().startswith(MARKUP)
    page.click("#lesson .lesson-hint")
    assert page.locator("#lesson .lesson-hints li").first.inner_text().startswith(MARKUP)
    # the Learn card, told of a preset of that name
    page.evaluate("""async (name) => {
        const learn = await import(new URL('learn.js', document.baseURI));
        learn.renderLearn(document.getElementById('learn'), name);
    }""", MARKUP)
    assert page.locator("#preset-note strong").inner_text() == f"{MARKUP}:"
    assert page.locator("#lesson img, #learn img").count() == 0
    assert page.evaluate("() => window.__ran") is None


# Every listener, interval, timeout and observer made while window.__counting is on, and what undid it.
COUNT = """(() => {
    const made = window.__made = { listeners: new Map(), intervals: new Set(), timeouts: new Set(),
        observers: new Set() };
    const capture = (options) => Boolean(typeof options === 'object' ? options?.capture : options);
    const key = (target, type, fn, options) => [target, type, fn, capture(options)];
    const same = (a, b) => a.every((v, i) => v === b[i]);
    const add = EventTarget.prototype.addEventListener;
    const remove = EventTarget.prototype.removeEventListener;
    EventTarget.prototype.addEventListener = function (type, fn, options) {
        if (window.__counting && fn) made.listeners.set(Symbol(type), key(this, type, fn, options));
        return add.call(this, type, fn, options);
    };
    EventTarget.prototype.removeEventListener = function (type, fn, options) {
        const k = key(this, type, fn, options);
        for (const [s, v] of made.listeners) if (same(v, k)) made.listeners.delete(s);
        return remove.call(this, type, fn, options);
    };
    const { setInterval: si, clearInterval: ci, setTimeout: st, clearTimeout: ct } = window;
    window.setInterval = (...a) => { const id = si(...a); if (window.__counting) made.intervals.add(id); return id; };
    window.clearInterval = (id) => { made.intervals.delete(id); ci(id); };
    window.setTimeout = (fn, ...a) => {
        const id = st((...b) => { made.timeouts.delete(id); if (typeof fn === 'function') fn(...b); }, ...a);
        if (window.__counting) made.timeouts.add(id);
        return id;
    };
    window.clearTimeout = (id) => { made.timeouts.delete(id); ct(id); };
    for (const name of ['ResizeObserver', 'MutationObserver', 'IntersectionObserver']) {
        const Base = window[name];
        window[name] = class extends Base {
            constructor(...a) { super(...a); if (window.__counting) made.observers.add(this); }
            disconnect() { made.observers.delete(this); return super.disconnect(); }
        };
    }
    window.__left = () => ({ listeners: [...made.listeners.values()].map(([t, type]) =>
        `${t.id || t.constructor.name}:${type}`), intervals: made.intervals.size, timeouts: made.timeouts.size,
        observers: made.observers.size });
})();"""

# Both views mounted afresh on their own cards and store, used (a lesson opened and its controls locked, the
# analysis asked and drawn, the run's phase changed), then destroyed.
MOUNT_USE_DESTROY = """async (lessonId) => {
    const at = (p) => import(new URL(p, document.baseURI));
    const [{ Store, initialState }, lessonsView, analysisView, { api }] =
        await Promise.all([at('store.js'), at('lessons.js'), at('analysis.js'), at('api.js')]);
    const store = new Store(initialState());
    const card = (id) => { const n = document.createElement('section'); n.id = id; document.body.append(n); return n; };
    const lessonRoot = card('lesson-copy');
    const button = document.createElement('button');
    document.body.append(button);
    const editor = { loadPreset: async () => {} };
    window.__counting = true;
    const l = lessonsView.mount(lessonRoot, store, { button, api, editor, onError: (e) => { throw e; } });
    const a = analysisView.mount(card('analysis-copy'), store);
    await l.showList();
    const opened = await l.start(lessonId);
    store.update('phase', { phase: 'running' });
    store.update('scenario', { scenario: window.pm1r.scenario });
    const until = Date.now() + 20000;
    while (!a.panel.drawn && Date.now() < until) await new Promise((r) => setTimeout(r, 50));
    const made = { ...window.__left(), drawn: a.panel.drawn, opened,
        locked: document.querySelectorAll('[data-lesson-locked]').length };
    l.destroy();
    a.destroy();
    window.__counting = false;
    await new Promise((r) => setTimeout(r, 1500)); // (a one-shot timer of the page's address pacer may be due)
    return { made, left: { ...window.__left(), locked: document.querySelectorAll('[data-lesson-locked]').length,
        said: document.querySelectorAll('#lesson-said').length } };
}"""


def test_destroyed_lesson_and_analysis_views_leave_nothing_behind(browser: Any, server: Served) -> None:
    ctx = browser.new_context(viewport={"width": 1400, "height": 900})
    ctx.set_default_timeout(DEADLINE_S * 1000)
    ctx.add_init_script(COUNT)
    try:
        page = ctx.new_page()
        page.goto(server.base + "/")
        page.wait_for_selector("body[data-ready='1']")
        out = page.evaluate(MOUNT_USE_DESTROY, LESSON)
    finally:
        ctx.close()
    made, left = out["made"], out["left"]
    # what was counted is real: the views made listeners (the store's and the panels'), the check's interval, the
    # lesson locked the page's controls and the analysis drew
    assert made["opened"] is True and made["drawn"] >= 1, made
    assert len(made["listeners"]) >= 4 and made["intervals"] == 1 and made["locked"] > 0, made
    assert left == {"listeners": [], "intervals": 0, "timeouts": 0, "observers": 0, "locked": 0, "said": 1}, left


@pytest.fixture(scope="module")
def progress_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("progress"), env={"PM1R_TEACHER_TOKEN": TEACHER})
    yield srv
    srv.stop()


def student_page(browser: Any, server: Served, credential: dict[str, Any], path: str) -> tuple[Any, Any]:
    """A fresh browser context (its own localStorage) holding `credential`, on `path`."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000})
    ctx.set_default_timeout(DEADLINE_S * 1000)
    ctx.add_init_script(f"localStorage.setItem('pm1r-credential', {json.dumps(json.dumps(credential))})")
    page = ctx.new_page()
    page.goto(server.base + path)
    page.wait_for_selector("body[data-ready='1']")
    return ctx, page


def test_a_students_progress_follows_them_to_another_browser(browser: Any, progress_server: Served) -> None:
    """A student passes a lesson on one machine at its second step; signed in elsewhere with the same join, the
    list shows it passed and the lesson opens at that step (the server's progress, merged in)."""
    srv = progress_server
    made = srv.http.post("/api/classes", json={"name": "Lab 4"}, headers=as_(TEACHER)).json()
    ana = join(srv, made["code"], "Ana")
    credential = {"role": "student", "token": ana["token"], "student": ana["student"]}
    lesson = lessons.load().lessons[LESSON]
    assert len(lesson.steps) >= 2
    first, page = student_page(browser, srv, credential, f"/?lesson={LESSON}")
    try:
        opened(page, LESSON)
        page.click("#lesson .lesson-next")
        assert page.locator("#lesson-step").inner_text() == f"Step 2 of {len(lesson.steps)}"
        (path, value), = lesson.solution.items()
        box = page.locator(f'[data-path="{path}"] input[type=number]')
        box.fill(str(value))
        box.press("Tab")
        page.wait_for_function("([p, v]) => window.pm1r.getPath(window.pm1r.scenario, p) === v", arg=[path, value])
        page.select_option("#pace", "max")
        page.click("#btn-start")
        page.wait_for_function("() => document.querySelector('#lesson-status')?.classList.contains('passed')")
    finally:
        first.close()
    kept = wait_for(lambda: next((p for p in srv.http.get("/api/me/progress", headers=as_(ana["token"])).json()
                                  if p["lesson"] == LESSON and p["passed"]), None), "the pass kept on the server")
    assert kept["step"] == 1  # the step the page showed (0: the first)
    other, page = student_page(browser, srv, credential, "/")
    try:
        assert page.evaluate("() => localStorage.getItem('pm1r-lessons')") is None  # nothing of the first machine
        page.click("#btn-lessons")
        page.wait_for_selector(f'#lesson li[data-lesson="{LESSON}"] .lesson-mark.passed')
        assert page.locator("#lesson .lesson-mark.passed").count() == 1
        assert page.locator("#lessons-passed").inner_text() == "1"
        page.click(f'#lesson .lesson-open[data-id="{LESSON}"]')
        opened(page, LESSON)
        assert page.locator("#lesson-step").inner_text() == f"Step 2 of {len(lesson.steps)}"
        current = page.locator("#lesson .lesson-steps li[aria-current=step]").inner_text()
        assert current.startswith(lesson.steps[1].text[:40])
    finally:
        other.close()
