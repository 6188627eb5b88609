"""The dashboard checked by axe-core (the standard accessibility checker, a dev dependency from npm injected by
Playwright from its file, never served by ``pm1r serve``): the live view idle, running and finished, in the normal
and the large-font mode, the sweep page with its heat maps, and the lessons view. Any violation of impact serious or
critical fails, with what axe says about the first elements it names."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from support import Served

REPO = Path(__file__).resolve().parents[2]
AXE = REPO / "web" / "node_modules" / "axe-core" / "axe.min.js"
SERIOUS = ("serious", "critical")


def violations(page: Any) -> list[str]:
    """The serious and critical violations axe finds on the page as it is now, one line each."""
    if not AXE.exists():
        pytest.fail(f"axe-core is not installed at {AXE}: run `npm ci` in web/")
    if not page.evaluate("() => typeof window.axe === 'object'"):
        page.add_script_tag(path=str(AXE))
    found: list[dict[str, Any]] = page.evaluate("""async () => {
        const r = await window.axe.run(document, { resultTypes: ['violations'] });
        return r.violations.map(v => ({ id: v.id, impact: v.impact, help: v.help,
            nodes: v.nodes.map(n => n.target.join(' ') + ': ' + n.failureSummary.split('\\n').slice(1).join(' '))}));
    }""")
    return [f"{v['id']} ({v['impact']}, {len(v['nodes'])} elements): {v['help']}; " + " | ".join(v["nodes"][:3])
            for v in found if v["impact"] in SERIOUS]


def start(page: Any) -> None:
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.phase === 'running' && window.pm1r.run.length > 0")


def test_axe_passes_the_live_view_idle_running_and_finished(page: Any, server: Served) -> None:
    page.select_option("#preset", "C2")  # ADRC, MFC and PD side by side: every lane's colour in text
    page.wait_for_function("() => window.pm1r.presetName === 'C2'")
    page.evaluate("() => document.querySelectorAll('details').forEach(d => { d.open = true; })")
    assert violations(page) == []
    start(page)
    assert violations(page) == []
    page.keyboard.press("Escape")
    page.wait_for_function("() => window.pm1r.phase === 'finished' && !window.pm1r.dirty")
    page.wait_for_function("() => document.querySelectorAll('#metrics tbody tr[data-lane]').length > 0")
    assert violations(page) == []


def test_axe_passes_the_large_font_mode(page: Any, server: Served) -> None:
    page.select_option("#preset", "C2")
    page.wait_for_function("() => window.pm1r.presetName === 'C2'")
    page.click("#btn-big")
    page.wait_for_function("() => document.documentElement.classList.contains('big')")
    start(page)
    assert violations(page) == []


def test_axe_passes_the_lessons_view(page: Any, server: Served) -> None:
    page.click("#btn-lessons")
    page.wait_for_selector("#lesson .lesson-list li")
    assert violations(page) == []
    page.locator("#lesson .lesson-open").first.click()
    page.wait_for_function("() => document.body.dataset.lesson && window.pm1r.lesson")
    assert violations(page) == []


def test_axe_passes_the_sweep_page_with_its_heat_maps(browser: Any, server: Served) -> None:
    context = browser.new_context(viewport={"width": 1500, "height": 1000})
    try:
        page = context.new_page()
        page.set_default_timeout(20_000)
        page.goto(server.base + "/sweep.html")
        page.wait_for_selector("body[data-ready='1']")
        assert violations(page) == []
        page.select_option("#preset", "C3")
        page.fill("#duration", "1")
        while page.locator(".axis-row").count() > 2:
            page.locator(".axis-remove").last.click()
        for i, (path, values) in enumerate([("lanes.adrc.omega", "100:300:3"), ("lanes.adrc.n_ext", "1,2")]):
            page.locator(".axis-path").nth(i).fill(path)
            page.locator(".axis-values").nth(i).fill(values)
        page.click("#btn-run")
        page.wait_for_selector("#sweep-status[data-status='completed']", timeout=120_000)
        page.wait_for_selector("body[data-drawn]")
        assert violations(page) == []
    finally:
        context.close()
