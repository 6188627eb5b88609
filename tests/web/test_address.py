"""The page's address: written through one pacer (at most one ``history.replaceState`` a second, the last state
always landing), however fast a slider moves; and two tabs of one browser on the same run do not fight over it
or over what the page keeps in localStorage."""

from __future__ import annotations

import time
from typing import Any

from support import Served

# Times (performance.now, ms) of every history.replaceState and localStorage.setItem of the page, from before it loads.
COUNT_WRITES = """(() => {
    window.writes = { replace: [], stored: [] };
    const replace = history.replaceState.bind(history);
    history.replaceState = (...args) => { window.writes.replace.push(performance.now()); return replace(...args); };
    const setItem = Storage.prototype.setItem;
    Storage.prototype.setItem = function (key, value) {
        window.writes.stored.push(key);
        return setItem.call(this, key, value);
    };
})()"""
OMEGA = '[data-path="lanes.adrc.omega"]'
HELD_S = 6.0  # the pacing is the same over 30 s: the node tests hold a key that long on a fake clock


def counted(page: Any) -> None:
    page.add_init_script(COUNT_WRITES)
    page.reload()
    page.wait_for_selector("body[data-ready='1']")


def omega_in_address(page: Any) -> str | None:
    value: str | None = page.evaluate("() => new URLSearchParams(location.hash.slice(1)).get('lanes.adrc.omega')")
    return value


def test_a_key_held_on_a_slider_writes_the_address_at_most_once_a_second(page: Any) -> None:
    counted(page)
    page.locator(f"{OMEGA} input[type=range]").focus()
    page.evaluate("() => { window.writes.replace = []; }")
    t0 = page.evaluate("() => performance.now()")
    end = time.monotonic() + HELD_S
    steps = 0
    while time.monotonic() < end:  # a held key's auto-repeat: a step about every 30 ms
        page.keyboard.press("ArrowLeft" if steps % 200 >= 100 else "ArrowRight")
        page.wait_for_timeout(30)
        steps += 1
    shown = page.locator(f"{OMEGA} input[type=number]").input_value()
    page.wait_for_function("v => new URLSearchParams(location.hash.slice(1)).get('lanes.adrc.omega') === v",
                           arg=shown, timeout=3000)  # the last step lands
    writes = page.evaluate("() => window.writes.replace")
    span_s = (page.evaluate("() => performance.now()") - t0) / 1000
    gaps = [b - a for a, b in zip(writes, writes[1:], strict=False)]
    assert steps > 5 * HELD_S, steps
    assert 2 <= len(writes) <= span_s + 1, (len(writes), span_s)
    assert all(g >= 990 for g in gaps), gaps


def test_two_tabs_of_one_browser_on_one_run_do_not_fight(page: Any, server: Served) -> None:
    counted(page)
    page.locator(f"{OMEGA} input[type=number]").fill("150")
    page.locator(f"{OMEGA} input[type=number]").press("Tab")
    page.wait_for_function("() => new URLSearchParams(location.hash.slice(1)).get('lanes.adrc.omega') === '150'")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'running' && window.pm1r.run.length > 0")
    run_id = page.evaluate("() => window.pm1r.run.id")
    other = page.context.new_page()  # the same browser's second tab, opened on the first one's link
    other.add_init_script(COUNT_WRITES)
    other.goto(page.url)
    other.wait_for_selector("body[data-ready='1']")
    assert other.locator(f"{OMEGA} input[type=number]").input_value() == "150"
    # left alone, neither writes its address or its storage again: nothing goes back and forth between them
    tabs = (page, other)
    for tab in tabs:
        tab.evaluate("() => { window.writes.replace = []; window.writes.stored = []; }")
    page.wait_for_timeout(2500)
    assert [tab.evaluate("() => window.writes") for tab in tabs] == [{"replace": [], "stored": []}] * 2
    # each works on its own: the second retunes its settings, the first's address and run are its own
    other.locator(f"{OMEGA} input[type=number]").fill("90")
    other.locator(f"{OMEGA} input[type=number]").press("Tab")
    other.wait_for_function("() => new URLSearchParams(location.hash.slice(1)).get('lanes.adrc.omega') === '90'")
    length = page.evaluate("() => window.pm1r.run.length")
    page.wait_for_function("n => window.pm1r.run.length > n", arg=length)
    assert omega_in_address(page) == "150" and page.evaluate("() => window.pm1r.run.id") == run_id
    other.click("#btn-large" if other.locator("#btn-large").count() else "#btn-big")  # a setting kept in storage
    assert other.evaluate("() => window.writes.stored") == ["pm1r-big"]
    page.wait_for_timeout(500)
    assert page.evaluate("() => window.writes") == {"replace": [], "stored": []}
    other.click("#btn-start")  # both tabs run at once
    other.wait_for_function("id => window.pm1r.phase === 'running' && window.pm1r.run.id !== id", arg=run_id)
    assert page.evaluate("() => window.pm1r.phase") == "running"
    for tab in tabs:
        tab.click("#btn-stop")
        tab.wait_for_selector("#run-status[data-status='stopped']")
    other.close()
