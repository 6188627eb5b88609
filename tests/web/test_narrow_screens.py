"""The dashboard on a phone (390 x 844) and a tablet (768 x 1024), in headless Chromium with touch and a mobile
viewport, against a real ``pm1r serve``: while a run goes nothing is wider than the screen, a chart and the
Start/Pause controls are in the first screen and not covered, every touch target is at least 44 px, a slider tapped
with a finger retunes the live run, and axe-core finds nothing serious at that size. The wide layout is what the
other browser tests see (1600 px)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from PIL import Image
from support import DEADLINE_S, FINISHED, Served, define_sweep, run_sweep, served, wait_for
from test_accessibility import violations

SCREENS = {"phone": (390, 844), "tablet": (768, 1024)}

# Elements that reach past the right edge of the screen, but for those clipped by a box that scrolls or hides
# what overflows it (the metrics table scrolls inside its own card when it must).
OVERFLOWING = """() => {
    const W = window.innerWidth;
    const clips = (a) => ['auto', 'scroll', 'hidden', 'clip'].includes(getComputedStyle(a).overflowX);
    const clipped = (el) => {
        for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) if (clips(a)) return true;
        return false;
    };
    return [...document.querySelectorAll('body *')].filter(el => {
        const r = el.getBoundingClientRect();
        return r.width > 0 && r.right > W + 0.5 && !clipped(el);
    }).map(el => el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') + '.' + el.className);
}"""

# Every control a finger may hit, as the box it is hit in (a checkbox's label), when smaller than 44 x 44 px.
SMALL_TARGETS = """() => [...document.querySelectorAll('button, select, input, summary, a[href]')]
    .filter(el => el.offsetParent !== null || el.closest('.switch'))
    .map(el => [el, (el.type === 'checkbox' && el.labels?.length) ? el.labels[0] : el])
    .map(([el, hit]) => [el, hit.getBoundingClientRect()])
    .filter(([el, r]) => r.width > 0 && r.right > 0 && (r.width < 44 || r.height < 44))
    .map(([el, r]) => `${el.outerHTML.slice(0, 70)} ${Math.round(r.width)}x${Math.round(r.height)}`)"""

# Whether the element's box is inside the screen and what is drawn at its centre is the element itself (for a
# chart's canvas: its chart, whose cursor layer lies over the canvas).
IN_FIRST_SCREEN = """el => {
    const r = el.getBoundingClientRect();
    const inside = r.top >= 0 && r.left >= 0 && r.bottom <= window.innerHeight && r.right <= window.innerWidth;
    const hit = document.elementFromPoint(r.left + r.width / 2, r.top + Math.min(r.height / 2, 40));
    return inside && window.scrollY === 0 && (el.closest('.uplot') ?? el).contains(hit);
}"""


def screenshot(page: Any, name: str) -> None:
    """The first screen to $PM1R_SCREENSHOTS/<name> when set (docs/ is refreshed that way), in 128 colours: small
    enough for the docs."""
    target = os.environ.get("PM1R_SCREENSHOTS")
    if not target:
        return
    Path(target).mkdir(parents=True, exist_ok=True)
    path = Path(target) / name
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    page.screenshot(path=str(path), full_page=False)
    with Image.open(path) as shot:
        small = shot.convert("RGB").quantize(colors=128)
    small.save(path, optimize=True)


# A classroom server's history, of every kind a phone must lay out: a name as long as a scenario's may be (64
# characters, no space to break at), a run stopped half-way, one whose MFC diverged, several lanes, several presets.
HISTORY: list[dict[str, Any]] = [
    {"preset": "C2", "overrides": {"name": "x" * 64}},
    {"preset": "C1", "overrides": {"plant.u_max": None, "lanes.mfc.kp": 1e8, "lanes.mfc.kd": 1e5}},
    {"preset": "demo", "overrides": {"name": "the demo with a long name, as a teacher types it"}},
    {"preset": "C3-motor", "overrides": {"duration": 1}},
]


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """A server of this module's own, with a history of every kind (``HISTORY`` and a live run stopped). The
    history's table is wider than a phone and scrolls in its card; the screen-reader text of its "actions" heading,
    absolutely placed, escaped that box and widened a phone's page (395 px on the suite's shared server, 882 px with
    a 64-character name), so these tests check the layouts with such a history."""
    srv = served(tmp_path_factory.mktemp("narrow"))
    ids = [srv.create(mode="batch", **body)["id"] for body in HISTORY]
    live = srv.create(preset="C2", mode="live", realtime_factor=1.0)["id"]
    wait_for(lambda: srv.run(live)["t"] > 0.2, "the live run to go")
    srv.http.post(f"/api/runs/{live}/stop")
    statuses = {srv.until(i, FINISHED)["status"] for i in [*ids, live]}
    assert {"completed", "stopped", "diverged"} <= statuses
    yield srv
    srv.stop()


@pytest.fixture(params=list(SCREENS))
def small_page(request: pytest.FixtureRequest, browser: Any, server: Served) -> Iterator[Any]:
    width, height = SCREENS[request.param]
    context = browser.new_context(viewport={"width": width, "height": height}, has_touch=True, is_mobile=True)
    context.set_default_timeout(DEADLINE_S * 1000)
    page = context.new_page()
    # C2 for 60 s: long enough to go on while it is checked (the scenario's fields are in a tab not shown)
    page.goto(server.base + "/#preset=C2&duration=60")
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_function("() => window.pm1r.presetName === 'C2' && window.pm1r.scenario.duration === 60")
    yield page
    context.close()


def run(page: Any) -> str:
    page.evaluate("() => window.scrollTo(0, 0)")
    page.tap("#btn-start")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.phase === 'running' && window.pm1r.run.length > 0")
    page.evaluate("() => window.scrollTo(0, 0)")
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    return run_id


def test_a_run_on_a_small_screen_has_its_chart_and_controls_in_view_and_nothing_sideways(small_page: Any) -> None:
    page = small_page
    width = page.viewport_size["width"]
    run(page)
    page.wait_for_function("() => window.pm1r.run.tReached >= 2")  # charts with something to show
    # a mobile viewport widens itself to content wider than the screen: it must stay the screen's width
    assert page.evaluate("() => [window.innerWidth, document.documentElement.scrollWidth]") == [width, width]
    assert page.evaluate(OVERFLOWING) == []
    canvas = page.locator("#charts canvas").first
    assert page.evaluate(IN_FIRST_SCREEN, canvas.element_handle())
    for button in ("#btn-start", "#btn-pause", "#btn-stop"):
        assert page.evaluate(IN_FIRST_SCREEN, page.locator(button).element_handle()), button
    screenshot(page, f"dashboard-{'phone' if width < 500 else 'tablet'}.png")
    # scrolled down to the controllers, Pause is still in view (the bar stays at the bottom of the screen)
    page.locator("#lanes").scroll_into_view_if_needed()
    pause = page.locator("#btn-pause").bounding_box()
    assert pause is not None and 0 <= pause["y"] and pause["y"] + pause["height"] <= page.viewport_size["height"]
    assert page.evaluate(SMALL_TARGETS) == []
    assert violations(page) == []


def test_a_slider_tapped_on_a_small_screen_retunes_the_live_run(small_page: Any, server: Served) -> None:
    page = small_page
    run_id = run(page)
    slider = page.locator('[data-path="lanes.adrc.omega"] input[type=range]')
    slider.scroll_into_view_if_needed()
    box = slider.bounding_box()
    assert box is not None
    before = page.evaluate("() => window.pm1r.scenario.lanes.adrc.omega")
    page.touchscreen.tap(box["x"] + 0.8 * box["width"], box["y"] + box["height"] / 2)
    page.wait_for_function("v => window.pm1r.scenario.lanes.adrc.omega !== v", arg=before)
    omega = float(page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value())

    def patched() -> list[dict[str, Any]]:
        return [e for e in server.run(run_id)["events"] if "lanes.adrc.omega" in e["overrides"]]

    events = wait_for(patched, "the run's events to show the tapped omega")
    assert events[-1]["overrides"]["lanes.adrc.omega"] == pytest.approx(omega)
    assert omega > before  # tapped at 80 % of the slider, right of where it was
    page.keyboard.press("Escape")


def test_the_wide_layout_keeps_the_scenario_beside_the_charts_and_the_controls_on_top(page: Any) -> None:
    """At 1600 px (the other browser tests' size) nothing of the narrow layout applies."""
    page.select_option("#preset", "C2")
    page.wait_for_function("() => window.pm1r.presetName === 'C2'")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.phase === 'running' && window.pm1r.run.tReached >= 2")
    scenario, charts, header, start = (page.locator(s).bounding_box()
                                       for s in ("#scenario", ".charts-card", "header.top", "#btn-start"))
    assert scenario["x"] + scenario["width"] <= charts["x"] and abs(scenario["y"] - charts["y"]) < 2
    assert header["y"] <= start["y"] and start["y"] + start["height"] <= header["y"] + header["height"]
    assert page.evaluate("() => getComputedStyle(document.querySelector('.run-controls')).position") == "static"
    assert page.evaluate("() => getComputedStyle(document.querySelector('#btn-start')).minHeight") in ("auto", "0px")
    # no tabs: the controllers and the scenario are both shown, as sections with their own headings
    assert not page.evaluate(SHOWN, ".panel-tabs")
    assert page.evaluate(SHOWN, "#lanes") and page.evaluate(SHOWN, "#scenario")
    assert page.get_attribute("#scenario", "role") is None
    assert page.get_attribute("#scenario", "aria-labelledby") == "scenario-h"
    screenshot(page, "dashboard-wide.png")
    page.keyboard.press("Escape")


def test_the_sweep_page_on_a_phone_fits_the_screen_with_its_plot(browser: Any, server: Served) -> None:
    width, height = SCREENS["phone"]
    context = browser.new_context(viewport={"width": width, "height": height}, has_touch=True, is_mobile=True)
    try:
        page = context.new_page()
        page.set_default_timeout(DEADLINE_S * 1000)
        page.goto(server.base + "/sweep.html")
        page.wait_for_selector("body[data-ready='1']")
        assert page.evaluate(SMALL_TARGETS) == []
        define_sweep(page, [("lanes.adrc.omega", "100,300")], press="tap")
        run_sweep(page, press="tap")
        assert page.evaluate("() => [window.innerWidth, document.documentElement.scrollWidth]") == [width, width]
        assert page.evaluate(OVERFLOWING) == []
        assert violations(page) == []
    finally:
        context.close()


def test_a_server_with_finished_runs_keeps_the_run_bar_on_a_small_screen(small_page: Any, server: Served) -> None:
    """The history's table of finished runs (a classroom server has many) is wider than a phone: it scrolls in its
    own card, so that it neither widens the layout viewport (which pushed the fixed run bar below the screen and
    under the charts) nor leaves its download links under 44 px."""
    import httpx

    for _ in range(2):
        httpx.post(server.base + "/api/runs", json={"preset": "C2", "mode": "batch"}, timeout=DEADLINE_S)
    page = small_page
    width = page.viewport_size["width"]
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_selector("table.history")
    assert page.evaluate("() => [window.innerWidth, document.documentElement.scrollWidth]") == [width, width]
    assert page.evaluate(SMALL_TARGETS) == []
    run(page)
    for button in ("#btn-start", "#btn-pause", "#btn-stop"):
        assert page.evaluate(IN_FIRST_SCREEN, page.locator(button).element_handle()), button


# Per chart: the cursor's sample index and the values its legend shows, with whether they are shown at all.
CURSORS = """() => window.pm1r.plots().map(u => ({
    idx: u.cursor.idx,
    data: u.series.slice(1).map((s, i) => s.show ? u.data[i + 1][u.cursor.idx] : null).filter(v => v !== null),
    values: [...u.root.querySelectorAll('.u-legend .u-series')].filter(r => r.style.display !== 'none')
        .slice(1).map(r => r.querySelector('.u-value').textContent),
    shown: [...u.root.querySelectorAll('.u-legend .u-value')].slice(1)
        .every(v => getComputedStyle(v).display !== 'none'),
}))"""


def test_a_finger_on_a_chart_moves_the_cursor_of_every_chart(small_page: Any) -> None:
    """uPlot follows the mouse only: a finger held on one chart and moved sideways moves the cursor, and the values
    under it in the legends, on all four charts (touch events sent as the browser sends them, through CDP)."""
    page = small_page
    run(page)
    page.wait_for_function("() => window.pm1r.run.tReached >= 2")
    page.tap("#btn-stop")
    page.wait_for_function("() => window.pm1r.phase !== 'running' && window.pm1r.run.finished")
    over = page.locator(".chart-output .u-over")
    over.scroll_into_view_if_needed()
    box = over.bounding_box()
    assert box is not None
    y = box["y"] + box["height"] / 2
    cdp = page.context.new_cdp_session(page)

    def touch(kind: str, fraction: float | None) -> list[dict[str, Any]]:
        points = [] if fraction is None else [{"x": box["x"] + fraction * box["width"], "y": y}]
        cdp.send("Input.dispatchTouchEvent", {"type": kind, "touchPoints": points})
        cursors: list[dict[str, Any]] = page.evaluate(CURSORS)
        return cursors

    first = touch("touchStart", 0.25)
    moved = touch("touchMove", 0.75)
    touch("touchEnd", None)
    assert len(first) == 4
    for a, b in zip(first, moved, strict=True):
        assert a["idx"] is not None and b["idx"] is not None
        assert b["idx"] > a["idx"]  # moved right, later in time, on every chart
        assert a["shown"] and b["shown"]  # the legends show the values under the cursor
        assert all(v not in ("", "–") for v in a["values"] + b["values"])
        # the legend shows the samples under the cursor: new values where the samples differ (a saturated voltage
        # is -12 V at both places)
        assert (a["values"] != b["values"]) == (a["data"] != b["data"]), (a, b)
    assert first[0]["data"] != moved[0]["data"]  # the output chart's samples at two times do differ
    assert len({c["idx"] for c in first}) == 1 and len({c["idx"] for c in moved}) == 1  # one time for all


SHOWN = "s => { const el = document.querySelector(s); return Boolean(el) && el.getClientRects().length > 0; }"


def test_the_controllers_and_the_scenario_are_two_tabs_on_a_small_screen(small_page: Any) -> None:
    page = small_page
    tabs = page.locator(".panel-tabs [role=tab]")
    assert tabs.all_inner_texts() == ["Controllers", "Scenario"]
    assert page.evaluate(SHOWN, "#lanes") and not page.evaluate(SHOWN, "#scenario")
    assert page.get_attribute("#lanes", "role") == "tabpanel"
    assert page.get_attribute("#lanes", "aria-labelledby") == "tab-lanes"
    # under the charts: the run comes first
    charts, strip = (page.locator(s).bounding_box() for s in (".charts-card", ".panel-tabs"))
    assert charts["y"] + charts["height"] <= strip["y"]
    page.tap("#tab-scenario")
    assert page.evaluate(SHOWN, "#scenario") and not page.evaluate(SHOWN, "#lanes")
    assert page.get_attribute("#tab-scenario", "aria-selected") == "true"
    assert page.get_attribute("#tab-lanes", "aria-selected") == "false"
    # by keyboard, as the WAI-ARIA tabs pattern has it: the arrows move between the tabs and select them
    page.focus("#tab-scenario")
    page.keyboard.press("ArrowLeft")
    assert page.evaluate("() => document.activeElement.id") == "tab-lanes"
    assert page.evaluate(SHOWN, "#lanes") and not page.evaluate(SHOWN, "#scenario")
    assert page.evaluate("() => document.activeElement.tabIndex") == 0
    assert page.get_attribute("#tab-scenario", "tabindex") == "-1"
    assert violations(page) == []


def test_a_field_marked_invalid_brings_its_tab_forward(small_page: Any) -> None:
    """A field of the tab not shown turns invalid (as controls.js marks a value the server refused): its tab comes
    forward by itself, so the error is seen where it is."""
    page = small_page
    assert not page.evaluate(SHOWN, "#scenario")
    page.evaluate("""() => document.querySelector('[data-path="duration"] input[type=number]')
        .setAttribute('aria-invalid', 'true')""")
    page.wait_for_function("() => document.querySelector('#tab-scenario').getAttribute('aria-selected') === 'true'")
    assert page.evaluate(SHOWN, "#scenario") and not page.evaluate(SHOWN, "#lanes")
    assert page.locator('[data-path="duration"] input[type=number]').is_visible()
