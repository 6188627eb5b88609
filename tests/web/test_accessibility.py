"""The dashboard checked by axe-core (the standard accessibility checker, a dev dependency from npm injected by
Playwright from its file, never served by ``pm1r serve``): the live view idle, running and finished, in the normal
and the large-font mode, the sweep page with its heat maps, and the lessons view. Any violation of impact serious or
critical fails, with what axe says about the first elements it names."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from support import Served, define_sweep, run_sweep

REPO = Path(__file__).resolve().parents[2]
AXE = REPO / "web" / "node_modules" / "axe-core" / "axe.min.js"
SERIOUS = ("serious", "critical")


def violations(page: Any) -> list[str]:
    """The serious and critical violations axe finds on the page as it is now, one line each."""
    if not AXE.exists():
        pytest.fail(f"axe-core is not installed at {AXE}: run `npm ci` in web/")
    if not page.evaluate("() => typeof window.axe === 'object'"):
        page.evaluate(AXE.read_text())  # through the DevTools protocol: the page's CSP refuses a script tag of it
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


def test_axe_passes_the_sweep_page_with_its_heat_maps(sweep_page: Any) -> None:
    assert violations(sweep_page) == []
    define_sweep(sweep_page, [("lanes.adrc.omega", "100:300:3"), ("lanes.adrc.n_ext", "1,2")])
    run_sweep(sweep_page)
    assert violations(sweep_page) == []


SAID = """() => [...document.querySelectorAll('.field[data-path] input[type=range]')].map(r => {
    const row = r.closest('.field');
    return [row.dataset.path, r.getAttribute('aria-valuetext'), row.querySelector('input[type=number]').value,
            row.querySelector('.unit').textContent, r.value];
})"""


def test_every_slider_says_its_value_and_unit_and_follows_the_keyboard(page: Any, server: Served) -> None:
    page.select_option("#preset", "C2")
    page.wait_for_function("() => window.pm1r.presetName === 'C2'")
    sliders = page.evaluate(SAID)
    assert len(sliders) > 10
    for path, said, number, unit, _ in sliders:
        assert said == (f"{float(number):g} {unit}".strip() if number else "not set"), path
    # moved by the keyboard, the omega slider says the value its number field and the scenario now hold
    range_ = page.locator('[data-path="lanes.adrc.omega"] input[type=range]')
    before = range_.get_attribute("aria-valuetext")
    range_.focus()
    for _ in range(5):
        page.keyboard.press("ArrowRight")
    said = range_.get_attribute("aria-valuetext")
    omega = page.evaluate("() => window.pm1r.scenario.lanes.adrc.omega")
    assert said != before and said == f"{omega:g} rad/s"
    assert said.split()[0] != range_.input_value()  # the value, not the slider's 0..1000 position
    # the unit of a disturbance's amplitude follows where it enters, and the slider says it
    page.evaluate("() => document.querySelectorAll('details').forEach(d => { d.open = true; })")
    page.select_option("#f-disturbance-where", "input")
    amplitude = page.locator('[data-path="disturbance.amplitude"] input[type=range]')
    page.wait_for_function("el => el.getAttribute('aria-valuetext').endsWith(' V')", arg=amplitude.element_handle())


def test_a_field_error_is_tied_to_its_input_and_untied_when_fixed(page: Any, server: Served) -> None:
    page.select_option("#preset", "C1")
    page.wait_for_function("() => window.pm1r.presetName === 'C1'")
    box = page.locator('[data-path="lanes.adrc.omega"] input[type=number]')
    box.fill("2500")
    box.press("Tab")
    page.click("#btn-start")
    error = page.locator('[data-path="lanes.adrc.omega"] > .error')
    error.wait_for(state="visible")
    error_id = error.get_attribute("id")
    assert error_id
    for control in (box, page.locator('[data-path="lanes.adrc.omega"] input[type=range]')):
        assert control.get_attribute("aria-invalid") == "true"
        assert error_id in (control.get_attribute("aria-describedby") or "").split()
    # what a screen reader says for the field: its help and the error, found through the input itself
    described = page.evaluate("""el => el.getAttribute('aria-describedby').split(' ')
        .map(id => document.getElementById(id).textContent).join(' ')""", box.element_handle())
    assert "2500" in described and error.inner_text() in described
    # no other field is marked
    assert page.locator("[aria-invalid=true]").count() == 2
    box.fill("300")
    box.press("Tab")
    assert error.is_hidden()
    assert box.get_attribute("aria-invalid") is None
    assert error_id not in (box.get_attribute("aria-describedby") or "").split()
    assert page.locator("[aria-invalid=true]").count() == 0
