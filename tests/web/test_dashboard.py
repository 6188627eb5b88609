"""The dashboard in a real browser (headless Chromium) against a real ``pm1r serve``: loading, live runs, mid-run
changes, the disturbance switch, lanes switched while a run goes, a diverged lane, the extra terms of a preset,
history and downloads, the Rerun viewer, errors in words; and the JavaScript unit tests."""

from __future__ import annotations

import csv
import io
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from urllib.parse import quote

import pytest
from rerun.chunk import RrdReader
from support import wait_for

REPO = Path(__file__).resolve().parents[2]
DEADLINE_S = 60.0
Served = Console = Any  # the conftest's fixtures: pm1r serve in a subprocess, the page's console


PRESETS = {"C1", "C2", "C3", "C1-motor", "C2-motor", "C3-motor", "demo"}


def address_with(page: Any, *parts: str) -> str:
    """The page's address once it holds every one of ``parts`` (it is written at a paced rate: within a second)."""
    page.wait_for_function("parts => parts.every(p => location.href.includes(p))", arg=list(parts))
    href: str = page.evaluate("() => location.href")
    return href


def load_preset(page: Any, name: str) -> None:
    page.select_option("#preset", name)
    page.wait_for_function("n => window.pm1r.presetName === n && window.pm1r.base.name === n", arg=name)


def set_number(page: Any, path: str, value: float | str) -> None:
    """Type into the number field of a control and commit it, as a user does."""
    box = page.locator(f'[data-path="{path}"] input[type=number]')
    page.evaluate("p => { const d = document.querySelector(`[data-path='${p}']`).closest('details');"
                  " if (d) d.open = true; }", path)
    box.fill(str(value))
    box.press("Tab")


def key(page: Any, name: str) -> None:
    """A shortcut pressed with nothing focused, as after a click on the page's background."""
    page.evaluate("() => document.activeElement && document.activeElement.blur()")
    page.keyboard.press(name)


def start(page: Any) -> str:
    """Press Start and wait for the new run to have started: running, or already over (a short run at the
    fastest pace can finish between two of the browser's polls)."""
    before = page.evaluate("() => window.pm1r.run?.id ?? null")
    page.click("#btn-start")
    page.wait_for_function("""before => window.pm1r.run && window.pm1r.run.id && window.pm1r.run.id !== before
        && ['running', 'paused', 'finished'].includes(window.pm1r.phase)""", arg=before)
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    return run_id


def reached(page: Any, t: float) -> None:
    page.wait_for_function("t => window.pm1r.run.length > 0 && window.pm1r.run.tReached >= t", arg=t)


def finished(server: Served, run_id: str) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        run = server.run(run_id)
        return run if run["status"] not in ("queued", "running", "paused") else None

    result: dict[str, Any] = wait_for(check, f"run {run_id} to finish")
    return result


def labels(page: Any, chart: int = 0) -> list[str]:
    """The series a chart draws (its legend), the time axis left out."""
    names: list[str] = page.evaluate("i => window.pm1r.plots()[i].series.slice(1).map(s => s.label)", chart)
    return names


def shown_lanes(page: Any) -> dict[str, list[str]]:
    """Which lanes each part of the page shows: the arms and the rows of the metrics table."""
    found: dict[str, list[str]] = page.evaluate("""() => ({
        arms: [...document.querySelectorAll('#arms figure.arm')].map(f => f.dataset.lane),
        metrics: [...document.querySelectorAll('#metrics tbody tr[data-lane]')].map(r => r.dataset.lane)})""")
    return found


# Pixels of a chart's canvas in a colour, in a column 5 px wide at time t (the marks are drawn on the canvas).
MARK_PIXELS = """([i, t, rgb]) => {
    const u = window.pm1r.plots()[i];
    const x = Math.round(u.valToPos(t, 'x', true));
    const px = u.ctx.getImageData(x - 2, u.bbox.top, 5, u.bbox.height).data;
    let n = 0;
    for (let k = 0; k < px.length; k += 4) {
        if ([0, 1, 2].every(c => Math.abs(px[k + c] - rgb[c]) < 40)) n++;
    }
    return n;
}"""
EVENT_RGB = (0x8E, 0x44, 0xAD)  # the colour of the changes marked on the charts


def count_flights(page: Any, name: str, method: str, path: str) -> None:
    """Count the page's ``method`` requests to a URL holding ``path``, as ``window[name]``: in flight now, the
    most at once, sent; one aborted leaves the flight at its abort."""
    page.evaluate("""([name, method, path]) => {
        const flights = window[name] = { now: 0, most: 0, sent: 0, aborted: 0 };
        const real = window.fetch;
        window.fetch = (url, init = {}) => {
            if ((init.method ?? 'GET') !== method || !String(url).includes(path)) return real(url, init);
            let open = true;
            const done = () => { if (open) { open = false; flights.now -= 1; } };
            flights.now += 1; flights.sent += 1;
            flights.most = Math.max(flights.most, flights.now);
            init.signal?.addEventListener('abort', () => { flights.aborted += 1; done(); });
            return real(url, init).finally(done);
        };
    }""", [name, method, path])


def step_slider(page: Any, path: str, steps: int, gap_ms: int, key: str = "ArrowRight") -> float:
    """``steps`` presses of ``key`` on ``path``'s slider, ``gap_ms`` apart; the value it shows then."""
    page.locator(f'[data-path="{path}"] input[type=range]').focus()
    for _ in range(steps):
        page.keyboard.press(key)
        page.wait_for_timeout(gap_ms)
    return float(page.locator(f'[data-path="{path}"] input[type=number]').input_value())


def shows(page: Any, selector: str, text: str) -> None:
    """Wait for ``selector``'s text to include ``text``: the page draws what it has got at its next animation
    frame, which comes late on a loaded machine."""
    page.wait_for_function("([sel, text]) => (document.querySelector(sel)?.innerText ?? '').includes(text)",
                           arg=[selector, text])


def ended(page: Any) -> None:
    """The page has the run's end and has drawn it (it draws at the next animation frame, when it is dirty)."""
    page.wait_for_function("() => window.pm1r.phase === 'finished' && !window.pm1r.dirty")


def stop(page: Any, server: Served, run_id: str) -> dict[str, Any]:
    key(page, "Escape")  # (Esc in a field is the field's)
    run = finished(server, run_id)
    ended(page)
    return run


def test_page_loads_without_console_errors(page: Any, console: Console, server: Served) -> None:
    options = set(page.eval_on_selector_all("#preset option", "els => els.map(e => e.value)"))
    assert PRESETS <= options
    assert page.input_value("#preset") == "demo"
    assert page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value() == "60"
    assert page.locator("#dist-switch").is_checked()
    page.wait_for_selector("#charts .uplot")
    assert page.locator("#charts figure.chart").count() == 4
    assert "rad/s" in page.locator('[data-path="lanes.adrc.omega"]').inner_text()
    assert page.locator("#banner").is_hidden()
    assert page.locator("#btn-rerun").is_hidden()  # this server runs no Rerun viewer
    assert console.errors() == []


def test_the_pages_expose_exactly_the_declared_test_api(page: Any, server: Served) -> None:
    """``window.pm1r`` and ``window.pm1rSweep`` (web/testapi.js) hold what these tests read, read-only."""
    sources = "".join(p.read_text() for p in Path(__file__).parent.glob("test_*.py"))
    for name, url in (("pm1r", "/"), ("pm1rSweep", "/sweep.html")):
        read = set(re.findall(rf"window\.{name}\.(\w+)", sources))
        page.goto(server.base + url)
        page.wait_for_selector("body[data-ready='1']")
        exposed = set(page.evaluate(f"() => Object.keys(window.{name})"))
        assert exposed == read, (name, exposed ^ read)
        key = sorted(read)[0]
        assert page.evaluate(f"""() => {{ 'use strict';
            try {{ window.{name}.{key} = 'changed'; }} catch (e) {{ return e instanceof TypeError; }}
            return false; }}""")


def test_c2_start_shows_both_lanes_in_the_charts(page: Any, server: Served, console: Console) -> None:
    load_preset(page, "C2")
    set_number(page, "duration", 2)
    page.select_option("#pace", "5")
    run_id = start(page)
    page.wait_for_function("""() => {
        const run = window.pm1r.run;
        const plots = window.pm1r.plots();
        return run.length > 20 && ['adrc', 'mfc'].every(l => run.data[l].y.some(v => v !== null))
            && plots.every(p => p.data[0].length > 20
                && p.data.slice(1).every(s => s.length === p.data[0].length));
    }""")
    labels = page.evaluate("() => window.pm1r.plots()[0].series.map(s => s.label)")
    assert {"ADRC y", "MFC y", "q_ref"} <= set(labels)
    colours = page.evaluate("() => window.pm1r.plots()[1].series.slice(1).map(s => s.stroke())")
    assert colours == ["#1f77b4", "#ff7f0e"]
    run = finished(server, run_id)
    assert run["status"] == "completed" and set(run["lanes"]) == {"adrc", "mfc"}
    ended(page)
    iae = page.locator('#metrics tr[data-lane="adrc"] td[data-key="iae"]').inner_text()
    assert float(iae) == pytest.approx(run["lanes"]["adrc"]["metrics"]["iae"], rel=1e-3)
    assert console.errors() == []


def test_a_slider_moved_mid_run_is_applied_and_marked(page: Any, server: Served) -> None:
    # The demo at 5x: retune ADRC after the load step at t = 4 s and let the run go on into the swinging load
    # (a long horizon, so it still runs when the window is checked, however slow the machine).
    set_number(page, "duration", 60)
    page.select_option("#pace", "5")
    run_id = start(page)
    reached(page, 4.5)
    page.locator('[data-path="lanes.adrc.omega"] input[type=range]').fill("800")
    omega = float(page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value())
    assert omega != 60

    def patched() -> list[dict[str, Any]]:
        return [e for e in server.run(run_id)["events"] if "lanes.adrc.omega" in e["overrides"]]

    events = wait_for(patched, "the run's events to show the new omega")
    assert events[-1]["overrides"]["lanes.adrc.omega"] == pytest.approx(omega)
    assert events[-1]["t"] >= 4.5
    page.wait_for_selector('#charts[data-events="1"]')
    assert "ADRC ω" in page.locator("#event-list").inner_text()
    page.wait_for_function("() => window.pm1r.run.events.length === 1")
    # The mark is drawn on the charts at the change's time, and nowhere else.
    # (waited for: the canvas redraws on the page's next animation frame, late on a loaded machine)
    page.wait_for_function(f"a => ({MARK_PIXELS})(a) > 20", arg=[0, events[-1]["t"], EVENT_RGB])
    assert page.evaluate(MARK_PIXELS, [0, events[-1]["t"] - 1.0, EVENT_RGB]) == 0
    assert server.run(run_id)["scenario"]["lanes"]["adrc"]["omega"] == pytest.approx(omega)
    reached(page, events[-1]["t"] + 6)  # the change still in the window, 4 s from its left edge
    screenshot(page, "dashboard.png")
    # While it runs the charts show the last 10 s, on every chart alike; when it is over, the whole run.
    x_min, x_max = page.evaluate("() => [window.pm1r.plots()[0].scales.x.min,"
                                 " window.pm1r.plots()[0].scales.x.max]")
    assert x_max - x_min == pytest.approx(10.0) and x_min > 0
    assert page.evaluate("() => new Set(window.pm1r.plots().map(p => p.scales.x.min)).size") == 1
    page.fill("#window-s", "4")
    page.press("#window-s", "Tab")
    page.wait_for_function("() => window.pm1r.plots().every(p => Math.abs(p.scales.x.max"
                           " - p.scales.x.min - 4) < 1e-9)")
    run = stop(page, server, run_id)
    page.wait_for_function("t => window.pm1r.plots().every(p => p.scales.x.min === 0"
                           " && Math.abs(p.scales.x.max - t) < 0.01)", arg=run["t"])


def test_the_disturbance_switch_hits_the_running_system(page: Any, server: Served) -> None:
    load_preset(page, "C2")
    set_number(page, "duration", 30)
    run_id = start(page)
    reached(page, 0.3)
    page.click('label[for="dist-switch"]')
    assert page.locator('[data-path="disturbance.enabled"] .state').inner_text().lower() == "off"

    def switched() -> dict[str, Any] | None:
        events = [e for e in server.run(run_id)["events"] if e["overrides"].get("disturbance.enabled") is False]
        return events[0] if events else None

    event = wait_for(switched, "the run's events to show the disturbance switched off")
    page.wait_for_function("t => window.pm1r.run.tReached > t + 0.2", arg=event["t"])
    run = stop(page, server, run_id)
    assert run["scenario"]["disturbance"]["enabled"] is False
    # C2 adds 10 rad to the sensor: before the switch y - q = 10, from the switch on the sensor is the link.
    table = server.http.get(f"/api/runs/{run_id}/signals", params={"lanes": "adrc"}).json()["lanes"]["adrc"]
    offset = [y - q for t, y, q in zip(table["t"], table["y"], table["q"], strict=True)]
    before = [d for t, d in zip(table["t"], offset, strict=True) if t < event["t"] - 1e-9]
    after = [d for t, d in zip(table["t"], offset, strict=True) if t >= event["t"] + 1e-9]
    assert before and after
    assert all(d == pytest.approx(10.0) for d in before)
    assert all(abs(d) < 1e-9 for d in after)
    assert "disturbance off" in page.locator("#event-list").inner_text()


def test_a_finished_run_is_in_history_with_its_csv_and_zooms(page: Any, server: Served, tmp_path: Path) -> None:
    load_preset(page, "C1")
    set_number(page, "duration", 1.5)
    page.select_option("#pace", "max")
    run_id = start(page)
    run = finished(server, run_id)
    row = page.locator(f'#history-list tr[data-run="{run_id}"]')
    row.wait_for()
    assert "completed" in row.inner_text()
    # the charts' text alternative ranks the lanes as the server's metrics do
    # (the metrics may come just after the run's end: the line is rewritten once more within a second)
    names = [lane.upper() for lane in run["lanes"]]
    page.wait_for_function("names => { const t = document.querySelector('#charts-summary').textContent; "
                           "return t.startsWith('Run completed') && names.every((n) => t.includes(n)); }", arg=names)
    summary = page.locator("#charts-summary").inner_text()
    assert page.locator("#charts").get_attribute("aria-describedby") == "charts-summary"
    by_iae = sorted(run["lanes"], key=lambda lane: run["lanes"][lane]["metrics"]["iae"])
    assert [summary.index(lane.upper()) for lane in by_iae] == sorted(summary.index(lane.upper()) for lane in by_iae)
    with page.expect_download() as info:
        row.locator("a[data-act=csv]").click()
    path = tmp_path / "run.csv"
    info.value.save_as(path)
    rows = list(csv.DictReader(io.StringIO(path.read_text())))
    samples = round(run["duration"] / run["scenario"]["ts"])
    assert len(rows) == samples * len(run["lanes"])
    assert {r["lane"] for r in rows} == set(run["lanes"])
    assert {"t", "q_ref", "y", "u", "d_hat", "d_true"} <= set(rows[0])
    # The run just finished also offers its Rerun recording, complete now that the run has ended.
    rrd = page.locator("#downloads a[data-act=rrd]")
    rrd.wait_for()
    with page.expect_download() as recording:
        rrd.click()
    recording.value.save_as(tmp_path / "run.rrd")
    assert {r.recording_id for r in RrdReader(tmp_path / "run.rrd").recordings()} == {run_id}
    # Opening it from the history draws the whole run.
    row.locator("button[data-act=open]").click()
    page.wait_for_function("id => window.pm1r.run.id === id && window.pm1r.run.finished", arg=run_id)
    page.wait_for_function("() => document.querySelector('#viewing').textContent.startsWith('Viewing run')")
    x_max = page.evaluate("() => window.pm1r.plots()[0].scales.x.max")
    assert x_max == pytest.approx(1.5, abs=0.01)
    with page.expect_download() as png:
        page.click("#btn-png")
    image = tmp_path / "charts.png"
    png.value.save_as(image)
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and image.stat().st_size > 10_000
    # A drag on one chart zooms all of them alike; a double click shows the whole run again.
    plot = page.locator(".chart-error .u-over")
    plot.scroll_into_view_if_needed()
    box = plot.bounding_box()
    y = box["y"] + box["height"] / 2
    page.mouse.move(box["x"] + box["width"] * 0.25, y)
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] * 0.5, y, steps=5)
    page.mouse.up()
    ranges = page.evaluate("() => window.pm1r.plots().map(p => [p.scales.x.min, p.scales.x.max])")
    assert len({tuple(r) for r in ranges}) == 1, "every chart shows the same span"
    x0, x1 = ranges[0]
    assert 0.25 < x0 < 0.5 and 0.6 < x1 < 0.9, ranges  # a quarter to a half of the 1.5 s run
    assert not page.locator("#follow").is_checked()
    page.locator(".chart-output .u-over").dblclick()
    page.wait_for_function("() => window.pm1r.plots().every(p => p.scales.x.min === 0"
                           " && p.scales.x.max > 1.49)")


def test_a_diverged_lane_is_named_at_its_lane_while_the_others_carry_on(page: Any, server: Served) -> None:
    # Without the voltage limit a huge MFC gain drives its state to infinity; ADRC on the same plant is fine.
    page.goto(server.base + "/#preset=C1&duration=60&pace=2&plant.u_max=null&lanes.mfc.kp=1e8&lanes.mfc.kd=1e5")
    page.wait_for_function("() => window.pm1r.presetName === 'C1' && window.pm1r.scenario.duration === 60")
    run_id = start(page)
    status = page.locator(".lane-card.lane-mfc .lane-status")
    status.wait_for(state="visible")
    assert page.evaluate("() => window.pm1r.phase") == "running"
    at = wait_for(lambda: server.run(run_id)["lanes"].get("mfc", {}).get("diverged_at"),
                  "the server to report the divergence")
    assert server.run(run_id)["status"] == "running" and server.run(run_id)["lanes"]["adrc"]["status"] != "diverged"
    text = status.inner_text()
    assert f"MFC diverged at t = {at:.3g} s" in text and "ADRC carries on" in text, text
    assert "bad" in (status.get_attribute("class") or "")
    assert page.locator(".lane-card.lane-adrc .lane-status").is_hidden()
    # ADRC goes on being drawn after MFC's divergence, on a y range of its own samples, not of MFC's blow-up.
    reached(page, at + 1.0)
    drawn = page.evaluate("""() => {
        const run = window.pm1r.run, y = window.pm1r.plots()[0].scales.y;
        return {adrc: run.latest('adrc', 'y'), mfc: run.data.mfc.y[run.length - 1], yMax: y.max, yMin: y.min};
    }""")
    assert drawn["adrc"] is not None and drawn["mfc"] is None
    assert -5 < drawn["yMin"] < drawn["yMax"] < 5, drawn
    assert "diverged" in page.locator('#metrics tr[data-lane="mfc"] th').inner_text()
    assert page.locator('#arms figure[data-lane="mfc"] .angle').inner_text() == "diverged"
    run = stop(page, server, run_id)
    assert run["lanes"]["mfc"]["status"] == "diverged" and run["lanes"]["adrc"]["status"] != "diverged"
    assert run["t"] > at + 1.0
    assert f"MFC diverged at t = {at:.3g} s" in status.inner_text()
    # The whole run on the charts: the error chart marks where MFC diverged, in its colour.
    page.wait_for_function("() => window.pm1r.plots().every(p => p.scales.x.min === 0)")
    mfc_rgb = (0xFF, 0x7F, 0x0E)
    page.wait_for_function(f"a => ({MARK_PIXELS})(a) > 20", arg=[2, at, mfc_rgb])


def test_the_demo_edited_in_its_terms_and_lanes_is_shared_and_steered_while_it_runs(page: Any, server: Served
                                                                                     ) -> None:
    # The demo's reference is 0.5 sin(t - pi/2) plus a constant 0.5; its load adds a sine from t = 10 s.
    def value(pg: Any, path: str) -> str:
        text: str = pg.locator(f'[data-path="{path}"] input[type=number], [data-path="{path}"] select').input_value()
        return text

    assert value(page, "reference.extra.0.kind") == "constant" and value(page, "reference.extra.0.amplitude") == "0.5"
    assert [value(page, f"disturbance.extra.0.{k}") for k in ("kind", "where", "amplitude", "frequency", "t0")] == [
        "sine", "load", "1.5", "3", "10"]
    assert page.locator('[data-path="disturbance.extra.0.amplitude"] .unit').inner_text() == "Nm"
    set_number(page, "reference.extra.0.amplitude", 0.7)
    page.click('[data-term="disturbance.extra.0"] .remove-term')
    page.wait_for_function("() => !document.querySelector('[data-term=\"disturbance.extra.0\"]')")
    page.click('label[for="lane-pd"]')  # and without its PD baseline
    link = address_with(page, "reference.extra.0.amplitude=0.7", "disturbance.extra=%5B%5D", "lanes.pd=null")
    # The link reproduces the edits on a fresh page, and its run gets them.
    fresh = page.context.new_page()
    fresh.goto(link.replace("preset=demo", "preset=demo&duration=60&pace=2"))
    fresh.wait_for_selector("body[data-ready='1']")
    fresh.wait_for_function("() => window.pm1r.scenario && window.pm1r.scenario.duration === 60")
    assert value(fresh, "reference.extra.0.amplitude") == "0.7" and not fresh.is_checked("#lane-pd")
    assert fresh.locator('#disturbance-fields fieldset.term').count() == 0
    page.close()
    page = fresh
    run_id = start(page)
    scenario = server.run(run_id)["scenario"]
    assert scenario["reference"]["extra"][0]["amplitude"] == 0.7 and scenario["disturbance"]["extra"] == []
    assert set(scenario["lanes"]) == {"adrc", "mfc"}
    reached(page, 0.3)
    assert {"ADRC y", "MFC y"} <= set(labels(page)) and shown_lanes(page)["arms"] == ["adrc", "mfc"]
    # A lane switched off leaves the charts, the arms and the table at once; the run goes on with both lanes.
    page.click('label[for="lane-mfc"]')
    page.wait_for_function("() => !window.pm1r.plots()[0].series.some(s => s.label.startsWith('MFC'))")
    assert not [name for chart in range(4) for name in labels(page, chart) if name.startswith("MFC")]
    page.wait_for_function("() => !document.querySelector('#metrics tr[data-lane=mfc]')")
    assert shown_lanes(page) == {"arms": ["adrc"], "metrics": ["adrc"]}
    assert "Hidden" in page.locator(".lane-card.lane-mfc .lane-status").inner_text()
    live = server.run(run_id)
    assert live["status"] == "running" and set(live["scenario"]["lanes"]) == {"adrc", "mfc"}
    # A hidden lane is still computed, so its gains still reach the run: it is right when shown again.
    set_number(page, "lanes.mfc.kp", 20)
    wait_for(lambda: server.run(run_id)["scenario"]["lanes"]["mfc"]["kp"] == 20, "the hidden lane's new gain")
    # On again: back at once, with every sample it had all along.
    page.click('label[for="lane-mfc"]')
    page.wait_for_function("() => document.querySelector('#metrics tr[data-lane=mfc]')")
    assert {"ADRC y", "MFC y"} <= set(labels(page)) and shown_lanes(page)["arms"] == ["adrc", "mfc"]
    assert page.evaluate("""() => { const p = window.pm1r.plots()[0];
        const count = (label) => p.data[p.series.findIndex(s => s.label === label)].filter(v => v !== null).length;
        return count('MFC y') === count('ADRC y') && count('MFC y') > 10; }""")
    assert page.locator(".lane-card.lane-mfc .lane-status").is_hidden()
    # A lane the run lacks cannot join it: its card says so, and the next start (R, or the link) has it.
    page.click('label[for="lane-pd"]')
    note = page.locator(".lane-card.lane-pd .lane-status")
    note.wait_for(state="visible")
    assert "cannot add a lane" in note.inner_text() and "Restart" in note.inner_text()
    assert not any(name.startswith("PD") for name in labels(page))
    page.wait_for_function("() => !location.hash.includes('lanes.pd')")  # the demo's own three lanes again
    set_number(page, "lanes.pd.kp", 12)  # kept for that start, not sent to a run without PD
    address_with(page, "lanes.pd.kp=12")
    assert page.locator('[data-path="lanes.pd.kp"] > .error').is_hidden()
    # A term retuned while the run goes is applied from that sample on, like any gain.
    set_number(page, "reference.extra.0.amplitude", 0.2)

    def patched() -> list[dict[str, Any]]:
        return [e for e in server.run(run_id)["events"] if "reference.extra.0.amplitude" in e["overrides"]]

    event = wait_for(patched, "the run's events to show the new term")[0]
    page.wait_for_function("() => window.pm1r.run.events.length === 2")
    shows(page, "#event-list", "ref term 2 amplitude 0.2")
    page.wait_for_function("t => window.pm1r.run.tReached > t + 0.2", arg=event["t"])
    run = stop(page, server, run_id)
    assert [list(e["overrides"]) for e in run["events"]] == [["lanes.mfc.kp"], ["reference.extra.0.amplitude"]]
    assert set(run["scenario"]["lanes"]) == {"adrc", "mfc"} and note.is_hidden()
    table = server.http.get(f"/api/runs/{run_id}/signals", params={"lanes": "adrc"}).json()["lanes"]["adrc"]
    for t, q_ref in zip(table["t"], table["q_ref"], strict=True):
        constant = 0.7 if t < event["t"] - 1e-9 else 0.2
        assert q_ref == pytest.approx(0.5 * math.sin(t - math.pi / 2) + constant, abs=1e-9), (t, event)


def test_open_in_rerun_when_the_server_runs_the_viewer(browser: Any, rerun_server: Served, console: Console,
                                                       tmp_path: Path) -> None:
    viewer = rerun_server.http.get("/api/health").json()["rerun"]["viewer"]
    assert viewer.startswith("http://127.0.0.1:")
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    context.set_default_timeout(DEADLINE_S * 1000)
    # The viewer's page asks the internet for fonts: the machine has none, so answer those requests at once; and
    # its WebAssembly (the viewer itself, a heavy compile) is not needed to see that the link opens the viewer.
    context.route(re.compile(r"^https?://(?!127\.0\.0\.1[:/]).*"), lambda route: route.abort())
    wasm = re.compile(r".*\.wasm(\?.*)?$")
    context.route(wasm, lambda route: route.abort())
    try:
        page = context.new_page()
        page.on("console", lambda m: console.messages.append((m.type, m.text)))
        page.goto(rerun_server.base + "/#preset=C1&duration=60&pace=2")
        page.wait_for_selector("body[data-ready='1']")
        button = page.locator("#btn-rerun")
        assert button.is_visible() and button.get_attribute("href") == viewer
        run_id = start(page)
        running = rerun_server.run(run_id)
        assert running["links"]["viewer"] == viewer
        # a live run: the viewer on this server's address, following the run's recording as it is written
        follow = f"{rerun_server.base}/api/runs/{run_id}/recording.rrd?follow=true"
        live_href = rerun_server.base + "/rerun/?url=" + quote(follow, safe="")
        page.wait_for_function("href => document.querySelector('#btn-rerun').href === href", arg=live_href)
        with page.expect_popup() as popup:
            button.click()
        opened = popup.value
        opened.wait_for_load_state("domcontentloaded")
        assert opened.url == live_href and opened.title() == "Rerun Viewer"
        opened.close()
        reached(page, 0.3)  # samples to record (a run stopped before its first one has no recording)
        stop(page, rerun_server, run_id)
        assert button.is_visible()
        # Finished, the run's recording is what "Open in Rerun" opens: the viewer from this server's own address
        # (/rerun/), its page naming the recording in its url parameter.
        page.locator("#downloads a[data-act=rrd]").wait_for()
        health = rerun_server.http.get("/api/health").json()
        assert health["rerun"]["web"] == health["viewer"] == "/rerun/"
        rrd = rerun_server.base + rerun_server.run(run_id)["links"]["recording"]
        href = button.get_attribute("href")
        assert href == rerun_server.base + "/rerun/?url=" + quote(rrd, safe="")
        assert "recording" in (button.get_attribute("title") or "")
        # the loopback viewer itself (another origin) may read it too
        origin = health["rerun"]["direct"].rstrip("/")
        got = rerun_server.http.get(rrd, headers={"Origin": origin})
        assert got.status_code == 200 and got.headers["access-control-allow-origin"] == origin
        (tmp_path / "viewer.rrd").write_bytes(got.content)
        assert {r.recording_id for r in RrdReader(tmp_path / "viewer.rrd").recordings()} == {run_id}
        # and on another machine (a browser context of its own), that link loads the viewer from this server,
        # its WebAssembly let through now, and the viewer fetches the recording from here
        other = browser.new_context()
        other.set_default_timeout(2 * DEADLINE_S * 1000)
        other.route(re.compile(r"^https?://(?!127\.0\.0\.1[:/]).*"), lambda route: route.abort())
        try:
            viewer_page = other.new_page()
            with viewer_page.expect_response(lambda r: r.url == rrd) as fetched:
                viewer_page.goto(href)
            assert viewer_page.title() == "Rerun Viewer" and viewer_page.url.startswith(rerun_server.base + "/rerun/")
            assert fetched.value.status == 200
        finally:
            other.close()
        assert console.errors() == []
    finally:
        context.close()


def test_a_server_with_a_token_takes_the_teacher_link_and_streams_with_a_ticket(browser: Any, token_server: Served
                                                                                  ) -> None:
    """PM1R_API_TOKEN (the teacher token's old name) makes a class: the teacher's link signs the page in, and the
    stream takes a one-time ticket (tests/web/test_classroom.py tests class mode itself)."""
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    context.set_default_timeout(DEADLINE_S * 1000)
    token_server.auth = {"Authorization": "Bearer class-of-2026"}
    try:
        page = context.new_page()
        asked: list[str] = []
        page.on("dialog", lambda dialog: (asked.append(dialog.message), dialog.dismiss()))
        sockets: list[str] = []
        page.on("websocket", lambda ws: sockets.append(ws.url))
        page.goto(token_server.base + "/#preset=C1&duration=1&pace=max&teacher=class-of-2026")
        page.wait_for_selector("body[data-ready='1']")
        run_id = start(page)
        assert asked == [] and "class-of-2026" not in page.url
        run = finished(token_server, run_id)
        assert run["status"] == "completed" and run["owner"] == "teacher"
        page.wait_for_function("() => window.pm1r.phase === 'finished' && window.pm1r.run.length > 100")
        # the stream took a one-time ticket: the token is in no URL
        assert sockets and all("ticket=" in url and "token" not in url and "class-of-2026" not in url
                               for url in sockets), sockets
    finally:
        context.close()


def test_the_learn_panel_explains_the_preset_with_both_diagrams(page: Any, server: Served) -> None:
    load_preset(page, "C3")
    page.click("#btn-learn")
    learn = page.locator("#learn")
    learn.wait_for()
    assert page.get_attribute("#btn-learn", "aria-expanded") == "true"
    assert learn.locator("svg[role=img]").count() == 2
    text = learn.inner_text()
    assert "ESO extra states" in text and "(24)" in text and "(8)" in text
    assert "C3" in page.locator("#preset-note").inner_text()
    load_preset(page, "C2-motor")
    assert "motor angle" in page.locator("#preset-note").inner_text()


def test_a_validation_error_is_shown_in_words_at_its_control(page: Any, server: Served) -> None:
    load_preset(page, "C1")
    set_number(page, "lanes.adrc.omega", 2500)
    runs_before = server.http.get("/api/runs").json()["total"]
    page.click("#btn-start")
    error = page.locator('[data-path="lanes.adrc.omega"] > .error')
    error.wait_for(state="visible")
    text = error.inner_text()
    assert "lanes.adrc.omega = 2500" in text and "unstable" in text
    assert page.locator('[data-path="lanes.adrc.omega"]').get_attribute("class") == "field invalid"
    assert server.http.get("/api/runs").json()["total"] == runs_before
    assert page.evaluate("() => window.pm1r.phase") == "idle"
    # Fixing the value clears the message.
    set_number(page, "lanes.adrc.omega", 300)
    assert error.is_hidden()
    # A run needs a lane: with every lane off, Start says so at the controllers.
    for lane in ("adrc", "mfc"):
        page.click(f'label[for="lane-{lane}"]')
    page.click("#btn-start")
    none = page.locator("#lanes > .error")
    none.wait_for(state="visible")
    assert "at least one controller" in none.inner_text()
    page.click('label[for="lane-mfc"]')
    assert none.is_hidden()
    assert server.http.get("/api/runs").json()["total"] == runs_before


def test_keys_pause_resume_and_restart_a_live_run_that_takes_pace_and_refuses_bad_gains(page: Any, server: Served
                                                                                      ) -> None:
    load_preset(page, "C1")
    set_number(page, "duration", 120)  # at pace 5 still 24 s: R comes before its end
    key(page, "Space")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.phase === 'running'")
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    reached(page, 0.2)
    key(page, "Space")
    wait_for(lambda: server.run(run_id)["status"] == "paused", "the run to pause")
    page.wait_for_function("() => document.querySelector('#run-status').textContent.startsWith('paused')")
    key(page, "Space")
    wait_for(lambda: server.run(run_id)["status"] == "running", "the run to resume")
    page.select_option("#pace", "5")
    wait_for(lambda: server.run(run_id)["realtime_factor"] == 5.0, "the new pace to reach the run")
    # C1's observer is forward Euler: 2500 rad/s would make it unstable, and the live run refuses it in words.
    set_number(page, "lanes.adrc.omega", 2500)
    error = page.locator('[data-path="lanes.adrc.omega"] > .error')
    error.wait_for(state="visible")
    assert "unstable" in error.inner_text()
    assert server.run(run_id)["scenario"]["lanes"]["adrc"]["omega"] == 300
    # R: stop this run and start a new one with the settings as they are now.
    set_number(page, "lanes.adrc.omega", 400)
    set_number(page, "lanes.mfc.kp", 9)
    key(page, "r")
    page.wait_for_function("id => window.pm1r.run.id !== id && window.pm1r.phase === 'running'", arg=run_id)
    second: str = page.evaluate("() => window.pm1r.run.id")
    assert server.run(run_id)["status"] == "stopped"
    assert server.run(second)["scenario"]["lanes"]["mfc"]["kp"] == 9
    assert server.run(second)["scenario"]["lanes"]["adrc"]["omega"] == 400
    assert server.run(second)["events"] == []
    stop(page, server, second)


# Times (performance.now, ms) of every history.replaceState and every PATCH the page makes, from before it loads.
COUNT_WRITES = """(() => {
    window.writes = { replace: [], patch: [] };
    const replace = history.replaceState.bind(history);
    history.replaceState = (...args) => { window.writes.replace.push(performance.now()); return replace(...args); };
    const fetch0 = window.fetch.bind(window);
    window.fetch = (url, init) => {
        if (init && init.method === 'PATCH') window.writes.patch.push(performance.now());
        return fetch0(url, init);
    };
})()"""


def test_a_long_drag_retunes_the_run_with_paced_address_writes_and_patches(page: Any, server: Served) -> None:
    page.add_init_script(COUNT_WRITES)
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    set_number(page, "duration", 120)
    run_id = start(page)
    reached(page, 0.2)
    slider = page.locator('[data-path="lanes.adrc.omega"] input[type=range]')
    # the mouse reaches only what is on the screen, and the page may still move while the run starts (the
    # analysis panel drawn, a notice)
    # press where the slider is now, once the point is on it; and again if the page moved between the two
    for _ in range(20):
        for _ in range(100):
            slider.scroll_into_view_if_needed()
            box = slider.bounding_box()
            y = box["y"] + box["height"] / 2
            if page.evaluate("([x, y, el]) => document.elementFromPoint(x, y) === el",
                             [box["x"] + 4, y, slider.element_handle()]):
                break
            page.wait_for_timeout(50)
        page.evaluate("() => { window.writes.replace = []; window.writes.patch = []; }")
        page.mouse.move(box["x"] + 4, y)
        page.mouse.down()
        if page.evaluate("el => document.activeElement === el", slider.element_handle()):
            break  # (a press on a range input focuses it)
        page.mouse.up()
        page.wait_for_timeout(100)
    for i in range(125):  # an input event about every 16 ms for two seconds (longer on a loaded machine)
        page.mouse.move(box["x"] + 4 + i * 0.6 * box["width"] / 124, y)
        page.wait_for_timeout(16)
    page.mouse.up()
    shown = page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value()
    omega = float(shown)
    assert omega > 100
    page.wait_for_function("v => new URLSearchParams(location.hash.slice(1)).get('lanes.adrc.omega') === v",
                           arg=shown)  # on release, at once
    wait_for(lambda: server.run(run_id)["scenario"]["lanes"]["adrc"]["omega"] == omega, "the value to reach the run")
    writes = page.evaluate("() => window.writes")
    gaps = [b - a for a, b in zip(writes["replace"], writes["replace"][1:], strict=False)]
    assert len(writes["replace"]) >= 2 and all(g >= 245 for g in gaps[:-1]), gaps  # the last: the release
    patch_gaps = [b - a for a, b in zip(writes["patch"], writes["patch"][1:], strict=False)]
    assert len(writes["patch"]) >= 2 and all(g >= 115 for g in patch_gaps), patch_gaps
    stop(page, server, run_id)


WATCH_TOPS = """() => {
    // the positions the header's bottom, the scenario panel and the controllers' card take, in turn, at each frame
    window.tops = { header: [], scenario: [], lanes: [] };
    const keep = (key, y) => { const seen = window.tops[key]; if (seen[seen.length - 1] !== y) seen.push(y); };
    const look = () => {
        keep('header', Math.round(document.querySelector('header.top').getBoundingClientRect().bottom));
        for (const id of ['scenario', 'lanes']) {
            keep(id, Math.round(document.getElementById(id).getBoundingClientRect().top));
        }
        window.watching = requestAnimationFrame(look);
    };
    look();
}"""


def test_starting_a_run_moves_none_of_the_controls(browser: Any, server: Served) -> None:
    """While a run starts the scenario panel stays where it is: a waiting status line may not wrap the bar (at 1,400
    px it did, for a moment). The controllers' card, under the analysis, moves at most once, when the analysis
    says the linear view does not describe the run: it judges no saturation from the run's first instants (its
    notice came and went, and moved the card under a pointer about to press a slider)."""
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    context.set_default_timeout(DEADLINE_S * 1000)
    try:
        page = context.new_page()
        page.goto(server.base + "/")
        page.wait_for_selector("body[data-ready='1']")
        page.wait_for_function("() => window.pm1r.analysis.drawn > 0")
        drawn = page.evaluate("() => window.pm1r.analysis.drawn")
        page.select_option("#pace", "5")  # (the whole demo in a few seconds; the analysis asked again)
        page.wait_for_function("n => window.pm1r.analysis.drawn > n && "
                               "window.pm1r.analysis.seq === window.pm1r.analysis.answered", arg=drawn)
        page.evaluate(WATCH_TOPS)
        start(page)
        reached(page, 1.5)
        tops = page.evaluate("() => { cancelAnimationFrame(window.watching); "
                             "return window.tops; }")
        assert len(tops["header"]) == len(tops["scenario"]) == 1, f"moved while the run started: {tops}"
        assert len(tops["lanes"]) <= 2, f"moved more than once while the run started: {tops}"
        # once the run has ended its final figures decide, whatever was said while it ran: the demo's MFC lane
        # touches its voltage limit under the load for 2 of 16,000 samples, below the 1 % that says "saturated"
        page.wait_for_function("() => window.pm1r.phase === 'finished'")
        final = page.evaluate("() => window.pm1r.run.metrics.mfc.sat_frac")
        assert 0 < final < 0.01, final
        page.locator("#analysis .analysis-notice").wait_for(state="hidden", timeout=10_000)
    finally:
        context.close()


def test_the_status_live_region_speaks_only_when_the_status_changes(page: Any, server: Served) -> None:
    page.evaluate("""() => {
        window.spoken = [];
        window.shown = 0;
        const box = document.querySelector('#run-status');
        const live = box.querySelector('[aria-live]');
        new MutationObserver(() => window.spoken.push(live.textContent))
            .observe(live, { childList: true, characterData: true, subtree: true });
        new MutationObserver(() => { window.shown += 1; })
            .observe(box.querySelector('.text'), { childList: true, characterData: true, subtree: true });
    }""")
    load_preset(page, "C1")
    set_number(page, "duration", 1.5)
    run_id = start(page)
    finished(server, run_id)
    ended(page)
    spoken: list[str] = page.evaluate("() => window.spoken")
    assert spoken == [s for i, s in enumerate(spoken) if i == 0 or s != spoken[i - 1]], spoken
    assert set(spoken) <= {"starting", "queued", "running", "completed"} and spoken[-1] == "completed", spoken
    assert page.evaluate("() => window.shown") > len(spoken)  # the time shown counts on meanwhile
    # the region is the status word alone: the status line around it is not live
    lives = "() => document.querySelectorAll('#run-status[aria-live], #run-status [aria-live]').length"
    assert page.evaluate(lives) == 1
    assert page.get_attribute("#run-status", "aria-live") is None


def test_a_shared_link_reproduces_the_setup(page: Any, server: Served) -> None:
    load_preset(page, "C3-motor")
    set_number(page, "lanes.adrc.n_ext", 3)
    page.select_option("#pace", "2")
    link = address_with(page, "preset=C3-motor", "lanes.adrc.n_ext=3")
    fresh = page.context.new_page()
    fresh.goto(link)
    fresh.wait_for_selector("body[data-ready='1']")
    fresh.wait_for_function("() => window.pm1r.presetName === 'C3-motor'")
    assert fresh.locator('[data-path="lanes.adrc.n_ext"] input[type=number]').input_value() == "3"
    assert fresh.input_value("#pace") == "2"
    fresh.close()


def test_a_lost_stream_shows_a_banner_and_resumes(page: Any, server: Served) -> None:
    cut: dict[str, int] = {"streams": 0}

    def flaky(ws: Any) -> None:
        # The first stream is cut after a few frames, as a dropped connection would; the next one passes through.
        cut["streams"] += 1
        upstream = ws.connect_to_server()
        if cut["streams"] > 1:
            return
        frames = {"n": 0}

        def forward(message: str | bytes) -> None:
            frames["n"] += 1
            if frames["n"] <= 4:
                ws.send(message)
            elif frames["n"] == 5:
                ws.close(code=1011, reason="cut by the test")
                upstream.close()

        upstream.on_message(forward)

    page.route_web_socket(re.compile(r".*/api/runs/[0-9a-f]+/stream.*"), flaky)
    load_preset(page, "C2")
    set_number(page, "duration", 30)
    # The banner may be shown for less than a poll of Playwright's on a loaded machine (the stream comes back within
    # a second): what it showed is recorded by the page as it happens, and read afterwards.
    page.evaluate("""() => {
        const banner = document.getElementById('banner');
        window.shownBanners = [];
        new MutationObserver(() => { if (!banner.hidden) window.shownBanners.push(banner.textContent); })
            .observe(banner, { attributes: true, childList: true, characterData: true, subtree: true });
    }""")
    run_id = start(page)
    page.wait_for_function("() => window.shownBanners.some(text => text.includes('Reconnecting'))")
    page.locator("#banner").wait_for(state="hidden")
    reached(page, 1.0)
    assert cut["streams"] == 2
    times = page.evaluate("() => window.pm1r.run.t")
    assert times[0] == 0 and all(b > a for a, b in zip(times, times[1:], strict=False))
    stop(page, server, run_id)


def test_two_runs_overlay_and_large_font(page: Any, server: Served) -> None:
    ids = [server.http.post("/api/runs", json={"preset": "C3-motor", "overrides": {"duration": 1, **o}}).json()["id"]
           for o in ({}, {"lanes.adrc.n_ext": 3})]
    for run_id in ids:
        finished(server, run_id)
    page.click("#btn-history")
    first = page.locator(f'#history-list tr[data-run="{ids[0]}"]')
    first.wait_for()
    first.locator("button[data-act=open]").click()
    page.wait_for_function("id => window.pm1r.run && window.pm1r.run.id === id", arg=ids[0])
    page.locator(f'#history-list tr[data-run="{ids[1]}"] button[data-act=overlay]').click()
    page.wait_for_function("id => window.pm1r.compare && window.pm1r.compare.id === id", arg=ids[1])
    labels = page.evaluate("() => window.pm1r.plots()[0].series.map(s => s.label)")
    assert {"A ADRC y", "B ADRC y", "A MFC y", "B MFC y"} <= set(labels)
    page.wait_for_function("() => document.querySelectorAll('#metrics tbody tr').length === 4")
    assert "Comparing" in page.locator("#viewing").inner_text()
    size = page.evaluate("() => parseFloat(getComputedStyle(document.documentElement).fontSize)")
    page.keyboard.press("l")
    page.wait_for_function("s => parseFloat(getComputedStyle(document.documentElement).fontSize) > s", arg=size)
    assert page.get_attribute("#btn-big", "aria-pressed") == "true"
    assert page.evaluate("() => document.documentElement.scrollWidth <= window.innerWidth")


def test_every_control_is_labelled_and_reachable_by_keyboard(page: Any, server: Served) -> None:
    unlabelled = page.evaluate("""() => [...document.querySelectorAll('input, select, button')]
        .filter(el => el.offsetParent !== null || el.closest('.switch'))
        .filter(el => !(el.labels && el.labels.length) && !el.getAttribute('aria-label') && !el.textContent.trim())
        .map(el => el.outerHTML.slice(0, 80))""")
    assert unlabelled == []
    page.focus('[data-path="lanes.adrc.kp"] input[type=number]')
    page.keyboard.press("Shift+Tab")
    assert page.evaluate("() => document.activeElement.type") == "range"


def test_without_npm_packages_the_page_says_what_to_do(page: Any, server: Served) -> None:
    page.route("**/vendor/uplot/**", lambda route: route.fulfill(status=404, body="not found"))
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    message = page.locator("#charts .missing")
    message.wait_for()
    assert "npm install" in message.inner_text()
    assert page.locator("#preset option").count() >= 7  # the rest of the page still works


def screenshot(page: Any, name: str) -> None:
    """Into the test's output; also to $PM1R_SCREENSHOTS/<name> when set (docs/ is refreshed that way)."""
    target = os.environ.get("PM1R_SCREENSHOTS")
    if not target:
        return
    Path(target).mkdir(parents=True, exist_ok=True)
    # Tall enough for the charts, the controllers and the arms: the page as a class sees it on a big screen.
    page.set_viewport_size({"width": 1600, "height": 1760})
    page.evaluate("() => { document.activeElement && document.activeElement.blur(); window.scrollTo(0, 0); }")
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    page.screenshot(path=str(Path(target) / name), full_page=False)
    page.set_viewport_size({"width": 1600, "height": 1000})


def test_javascript_units() -> None:
    node = shutil.which("node")
    if node is None:
        pytest.fail("Node.js is not installed (make test needs it for the dashboard's npm packages too)")
    # (binary.test.js makes its fixture with the server's encoder, in this Python)
    done = subprocess.run([node, "--test", "web/tests/"], cwd=REPO, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PM1R_PYTHON": sys.executable})
    assert done.returncode == 0, done.stdout + done.stderr


def test_on_a_slow_network_40_s_of_slider_moves_end_with_the_run_at_the_slider_s_value(page: Any, server: Served
                                                                                       ) -> None:
    """Chromium's network at 300 ms of latency and 1.5 Mbit/s (a classroom's Wi-Fi), 40 s of keyboard steps of the
    ADRC omega slider, 40 ms apart, back and forth, while a run goes: one PATCH at a time, the changes meanwhile
    merged into the next, so the run ends up with the slider's last value soon after the last step (the PATCHes
    used to trickle in one by one, the run 11 rad/s behind the slider 6 s later)."""
    set_number(page, "duration", 120)
    run_id = start(page)
    reached(page, 0.2)
    cdp = page.context.new_cdp_session(page)
    cdp.send("Network.enable")
    cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 300,
                                                  "downloadThroughput": 1.5e6 / 8, "uploadThroughput": 1.5e6 / 8})
    count_flights(page, "patches", "PATCH", "/api/runs/")
    try:
        began = time.monotonic()
        shown = None
        while time.monotonic() - began < 40:  # 25 steps up, 15 down: 1.6 s a round, net 10 steps up
            step_slider(page, "lanes.adrc.omega", 25, 40)
            shown = step_slider(page, "lanes.adrc.omega", 15, 40, "ArrowLeft")
        wait_for(lambda: server.run(run_id)["scenario"]["lanes"]["adrc"]["omega"] == shown,
                 "the slider's last value to reach the run", 10)
        events = [e["overrides"]["lanes.adrc.omega"] for e in server.run(run_id)["events"]
                  if "lanes.adrc.omega" in e["overrides"]]
        assert events[-1] == shown and len(set(events)) > 5, events  # the moves arrived, the last one last
        patches = page.evaluate("() => window.patches")
        assert patches["most"] == 1 and patches["sent"] == len(events), patches  # one at a time, each applied
    finally:
        cdp.send("Network.emulateNetworkConditions", {"offline": False, "latency": 0,
                                                      "downloadThroughput": -1, "uploadThroughput": -1})
        cdp.detach()
        page.keyboard.press("Escape")


def test_esc_in_a_field_or_the_help_does_not_stop_the_run_and_stops_it_elsewhere(page: Any, server: Served) -> None:
    set_number(page, "duration", 60)
    run_id = start(page)
    reached(page, 0.2)
    field = page.locator('[data-path="lanes.adrc.omega"] input[type=number]')
    field.focus()
    page.keyboard.press("Escape")  # the field's
    key(page, "?")
    page.wait_for_function("() => document.getElementById('shortcuts').open")
    page.keyboard.press("Escape")  # the dialog's: it closes
    page.wait_for_function("() => !document.getElementById('shortcuts').open")
    t = page.evaluate("() => window.pm1r.run.tReached")
    reached(page, t + 0.3)  # the run goes on
    assert server.run(run_id)["status"] == "running" and page.evaluate("() => window.pm1r.phase") == "running"
    run = stop(page, server, run_id)  # Esc on the page stops it
    assert run["status"] == "stopped"
