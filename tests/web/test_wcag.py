"""WCAG 2.1 AA where axe does not look. Contrast computed from the live computed styles (WCAG's relative
luminance): the focus ring of every control the keyboard reaches and the edges of the inputs, each against the
colour it sits on (the first opaque background up the ancestors, semi-transparent ones composited over it), 3:1 or
more (1.4.11, 2.4.7), on the dashboard, its lessons view and the sweep page; every number of the sweep page's heat
maps against its cell, 4.5:1 or more (1.4.3), and the focused cell's outline against the cell. The keyboard: the
one-letter shortcuts switched off in the help do nothing (2.1.4); Start, Stop and a rebuilt lesson panel keep the
focus off <body> (2.4.3); a heat map is one tab stop whose cells the arrow keys walk (2.1.1)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from conftest import Console, opened
from support import Served, wait_for

NON_TEXT = 3.0  # WCAG 1.4.11
TEXT = 4.5  # WCAG 1.4.3, text under 18 pt

# the colour helpers, defined once in the page: parse a computed colour, composite, luminance, ratio, background
HELPERS = """() => {
  if (window.__contrast) return;
  const parse = (c) => {
    const m = /rgba?\\(([^)]+)\\)/.exec(c);
    if (!m) throw new Error(`a colour the test cannot read: ${c}`);
    const [r, g, b, a = 1] = m[1].split(/[ ,\\/]+/).filter(Boolean).map(Number);
    return [r, g, b, a];
  };
  const over = ([r, g, b, a], [R, G, B]) => [r * a + R * (1 - a), g * a + G * (1 - a), b * a + B * (1 - a), 1];
  const lum = ([r, g, b]) => {
    const lin = (c) => { const s = c / 255; return s <= 0.04045 ? s / 12.92 : ((s + 0.055) / 1.055) ** 2.4; };
    const [x, y, z] = [r, g, b].map(lin);
    return 0.2126 * x + 0.7152 * y + 0.0722 * z;
  };
  const ratio = (a, b) => {
    const [hi, lo] = [lum(a), lum(b)].sort((p, q) => q - p);
    return (hi + 0.05) / (lo + 0.05);
  };
  // the colour behind `node`: its background and its ancestors', composited from the first opaque one (white if none)
  const background = (node) => {
    const layers = [];
    for (let n = node; n && n.nodeType === 1; n = n.parentElement) {
      const c = parse(getComputedStyle(n).backgroundColor);
      if (c[3] > 0) layers.push(c);
      if (c[3] >= 1) break;
    }
    return layers.reverse().reduce((below, top) => over(top, below), [255, 255, 255, 1]);
  };
  const name = (n) => {
    if (n.id) return `#${n.id}`;
    const classes = typeof n.className === 'string' ? n.className.trim().split(/\\s+/).filter(Boolean) : [];
    const cls = classes.map((c) => `.${c}`).join('');
    const path = n.getAttribute('data-path') ? `[${n.getAttribute('data-path')}]` : '';
    return `${n.tagName.toLowerCase()}${cls}${path}`;
  };
  window.__contrast = { parse, over, ratio, background, name };
}"""

# every control the keyboard reaches, focused in turn after a Tab (so that :focus-visible applies to a script's
# focus too): the ring's colour against what is behind it (the ring is drawn outside the control)
FOCUS_RINGS = """() => {
  const { parse, over, ratio, background, name } = window.__contrast;
  const out = [];
  const nodes = [...document.querySelectorAll('a[href], button, input, select, textarea, summary, [tabindex]')]
    .filter((n) => !n.disabled && n.tabIndex >= 0 && !(n instanceof SVGElement))
    .filter((n) => n.checkVisibility({ visibilityProperty: true }))
    .filter((n) => !n.closest('dialog:not([open])'));
  for (const n of nodes) {
    n.focus();
    if (document.activeElement !== n) continue; // (a control inside a closed details, say)
    // a switch's checkbox is hidden: its track draws the ring
    const ringed = n.matches('.switch input') ? n.nextElementSibling : n;
    const s = getComputedStyle(ringed);
    const behind = background(ringed.parentElement);
    const drawn = s.outlineStyle !== 'none' && parseFloat(s.outlineWidth) >= 2;
    const r = drawn ? ratio(over(parse(s.outlineColor), behind), behind) : 0;
    out.push({ what: name(n), ratio: Math.round(r * 100) / 100, visible: n.matches(':focus-visible') });
  }
  document.activeElement?.blur();
  return out;
}"""

# the inputs' edges: against the colour outside them and against their own fill
BORDERS = """() => {
  const { parse, over, ratio, background, name } = window.__contrast;
  const nodes = [...document.querySelectorAll('input, select, textarea')]
    .filter((n) => !['range', 'checkbox', 'radio', 'hidden'].includes(n.type) && n.checkVisibility());
  return nodes.map((n) => {
    const s = getComputedStyle(n);
    const outside = background(n.parentElement);
    const inside = over(parse(s.backgroundColor), outside);
    const edge = over(parse(s.borderTopColor), outside);
    const width = parseFloat(s.borderTopWidth);
    const r = width > 0 && s.borderTopStyle !== 'none' ? Math.min(ratio(edge, outside), ratio(edge, inside)) : 0;
    return { what: name(n), ratio: Math.round(r * 100) / 100 };
  });
}"""

# every number drawn in a heat map against its cell, and the focused cell's outline against its fill
HEAT_TEXT = """() => {
  const { parse, ratio } = window.__contrast;
  const out = [];
  for (const map of document.querySelectorAll('svg.heat')) {
    const cells = [...map.querySelectorAll('rect.cell')];
    for (const t of map.querySelectorAll('text.value')) {
      const x = Number(t.getAttribute('x'));
      const y = Number(t.getAttribute('y'));
      const inside = (b) => x > b.x && x < b.x + b.width && y > b.y && y < b.y + b.height;
      const cell = cells.find((c) => inside(c.getBBox()));
      const [ink, fill] = [t, cell].map((n) => parse(getComputedStyle(n).fill));
      out.push({ text: t.textContent, ratio: ratio(ink, fill) });
    }
  }
  return out;
}"""

CELL_RINGS = """() => {
  const { parse, ratio } = window.__contrast;
  return [...document.querySelectorAll('svg.heat rect.cell:not(.failed)')].map((c) => {
    c.focus();
    const s = getComputedStyle(c);
    return { cell: `${c.closest('svg').dataset.lane} ${c.dataset.i},${c.dataset.j}`,
      visible: c.matches(':focus-visible'), width: parseFloat(s.strokeWidth),
      ratio: ratio(parse(s.stroke), parse(s.fill)) };
  });
}"""


def focus_rings(page: Any) -> list[dict[str, Any]]:
    page.evaluate(HELPERS)
    page.keyboard.press("Tab")  # the keyboard's modality: a script's focus now shows the ring as a Tab would
    rings: list[dict[str, Any]] = page.evaluate(FOCUS_RINGS)
    assert len(rings) > 5, rings
    return rings


def low(found: list[dict[str, Any]], bound: float) -> list[dict[str, Any]]:
    return [f for f in found if f["ratio"] < bound]


def test_the_focus_ring_and_the_input_edges_stand_out_on_the_dashboard(page: Any) -> None:
    page.select_option("#preset", "C2")  # three lanes: every lane card's fields
    page.wait_for_function("() => window.pm1r.presetName === 'C2'")
    page.evaluate("() => document.querySelectorAll('details').forEach(d => { d.open = true; })")
    rings = focus_rings(page)
    whats = {r["what"] for r in rings}
    assert {"#btn-start", "#btn-lessons", "#preset", "#window-s"} <= whats  # the header, a card, a select, an input
    assert [r for r in rings if not r["visible"]] == []
    assert low(rings, NON_TEXT) == []
    borders = page.evaluate(BORDERS)
    assert len(borders) > 10 and low(borders, NON_TEXT) == []


def test_the_focus_ring_and_the_input_edges_stand_out_in_a_lesson(page: Any) -> None:
    page.click("#btn-lessons")
    page.wait_for_selector("#lesson .lesson-list li")
    assert low(focus_rings(page), NON_TEXT) == []
    page.locator("#lesson .lesson-open").first.click()
    page.wait_for_function("() => document.body.dataset.lesson && window.pm1r.lesson")
    rings = focus_rings(page)
    assert any(r["what"].startswith("button.lesson-") for r in rings)
    assert low(rings, NON_TEXT) == []
    page.evaluate(HELPERS)
    assert low(page.evaluate(BORDERS), NON_TEXT) == []


@pytest.fixture(scope="module")
def sweep_id(server: Served) -> str:
    """A finished 4 × 3 sweep of C3 (0.5 s each), made once through the API for the tests of this file."""
    made = server.http.post("/api/sweeps", json={
        "preset": "C3", "overrides": {"duration": 0.5},
        "axes": ["lanes.adrc.omega=100:400:4", "lanes.adrc.n_ext=1,2,3"]})
    assert made.status_code in (200, 201, 202), made.text
    sid: str = made.json()["id"]
    wait_for(lambda: server.http.get(f"/api/sweeps/{sid}").json()["status"] == "completed", "the sweep to complete",
             timeout=120)
    return sid


@pytest.fixture
def sweep_shown(browser: Any, server: Served, console: Console, sweep_id: str) -> Iterator[Any]:
    """The sweep page with that sweep open and its heat maps drawn."""
    for pg in opened(browser, console, f"{server.base}/sweep.html#sweep={sweep_id}", 30.0,
                     viewport={"width": 1500, "height": 1000}):
        pg.wait_for_selector("body[data-drawn] svg.heat rect.cell")
        yield pg


def test_the_focus_ring_and_the_input_edges_stand_out_on_the_sweep_page(sweep_shown: Any) -> None:
    page = sweep_shown
    page.evaluate("() => document.querySelectorAll('details').forEach(d => { d.open = true; })")
    rings = focus_rings(page)
    assert {"#btn-add-axis", "#metric"} <= {r["what"] for r in rings}
    assert low(rings, NON_TEXT) == []
    borders = page.evaluate(BORDERS)
    assert {"#duration", "#samples"} <= {b["what"] for b in borders}
    assert low(borders, NON_TEXT) == []


def test_every_heat_map_number_and_focused_cell_stands_out_on_its_cell(sweep_shown: Any) -> None:
    page = sweep_shown
    page.evaluate(HELPERS)
    texts = page.evaluate(HEAT_TEXT)
    assert len(texts) >= 12  # ADRC's twelve cells at least (each wide enough for its number)
    assert [t for t in texts if t["ratio"] < TEXT] == []
    page.keyboard.press("Tab")
    rings = page.evaluate(CELL_RINGS)
    assert len(rings) >= 12
    assert [r for r in rings if not r["visible"] or r["width"] < 2 or r["ratio"] < TEXT] == []


# ---- the keyboard --------------------------------------------------------------------------------------------------

ACTIVE = "() => { const a = document.activeElement; return a && a !== document.body ? (a.id || a.className) : null; }"


def finished_run(page: Any) -> str:
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'running' && window.pm1r.run.length > 0")
    page.click("#btn-stop")
    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    return run_id


def test_the_one_letter_keys_switched_off_in_the_help_do_nothing(page: Any) -> None:
    run_id = finished_run(page)
    page.keyboard.press("?")
    page.wait_for_selector("#shortcuts[open]")
    page.uncheck("#single-keys")
    page.keyboard.press("Escape")
    page.wait_for_function("() => !document.getElementById('shortcuts').open")
    page.locator("#charts-h").click()  # the focus out of the dialog, on the page
    # the handler runs on keydown: a restart would have left 'finished' before press() returns
    page.keyboard.press("r")
    assert page.evaluate("() => [window.pm1r.phase, window.pm1r.run.id]") == ["finished", run_id]
    for key in ("l", "?"):
        page.keyboard.press(key)
    assert page.evaluate("() => document.documentElement.classList.contains('big')") is False
    assert page.locator("#shortcuts[open]").count() == 0
    # kept in this browser: after a reload still off, and the help still opens from its button
    page.reload()
    page.wait_for_selector("body[data-ready='1']")
    page.locator("#charts-h").click()
    page.keyboard.press("l")
    assert page.evaluate("() => document.documentElement.classList.contains('big')") is False
    page.click("#btn-keys")
    page.wait_for_selector("#shortcuts[open]")
    assert page.is_checked("#single-keys") is False
    page.check("#single-keys")  # on again, the same key restarts
    page.keyboard.press("Escape")
    page.locator("#charts-h").click()
    page.keyboard.press("l")
    assert page.evaluate("() => document.documentElement.classList.contains('big')") is True


def test_start_and_stop_hand_the_focus_on_when_they_disable_themselves(page: Any) -> None:
    page.focus("#btn-start")
    page.keyboard.press("Enter")
    page.wait_for_function("() => window.pm1r.phase === 'running'")
    assert page.evaluate(ACTIVE) in ("btn-pause", "btn-stop")
    page.focus("#btn-stop")
    page.keyboard.press("Enter")
    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    assert page.evaluate(ACTIVE) == "btn-start"


def test_a_rebuilt_lesson_panel_keeps_the_focus(page: Any) -> None:
    page.click("#btn-lessons")
    page.wait_for_selector("#lesson .lesson-list li")
    page.locator("#lesson .lesson-open").first.click()
    page.wait_for_function("() => document.body.dataset.lesson && window.pm1r.lesson")
    hints = page.evaluate("() => window.pm1r.lesson.hints.length")
    assert hints >= 2
    page.focus("#lesson .lesson-hint")
    for shown in range(1, hints + 1):
        page.keyboard.press("Enter")  # a hint shown: the panel is rebuilt
        page.wait_for_function(f"() => document.querySelectorAll('#lesson .lesson-hints li').length === {shown}")
        # the same button (its next hint), or the solution's once the hints are all shown
        want = "lesson-hint" if shown < hints else "lesson-show-solution"
        assert page.evaluate(ACTIVE) == want
    page.keyboard.press("Enter")  # the solution shown: no button left there, the heading has the focus
    page.wait_for_selector("#lesson .lesson-solution")
    assert page.evaluate(ACTIVE) == "lesson-h"


CELL = """() => {
    const a = document.activeElement;
    return a.matches('rect.cell') ? [a.closest('svg').dataset.lane, +a.dataset.i, +a.dataset.j] : null;
}"""


def test_a_heat_map_is_one_tab_stop_walked_by_the_arrows(sweep_shown: Any) -> None:
    page = sweep_shown
    maps = page.locator("svg.heat")
    assert maps.count() >= 1  # (ADRC's: the axes touch no other lane)
    for k in range(maps.count()):
        assert maps.nth(k).locator("rect.cell[tabindex='0']").count() == 1
    page.locator("svg.heat[data-lane='adrc'] rect.cell[tabindex='0']").focus()
    assert page.evaluate(CELL) == ["adrc", 0, 0]
    # 4 omega values across, 3 n_ext upwards; the edges do not wrap
    walk = [("ArrowRight", (1, 0)), ("ArrowUp", (1, 1)), ("ArrowLeft", (0, 1)), ("End", (3, 1)),
            ("ArrowRight", (3, 1)), ("ArrowUp", (3, 2)), ("ArrowUp", (3, 2)), ("ArrowDown", (3, 1)),
            ("ArrowDown", (3, 0)), ("ArrowDown", (3, 0)), ("Home", (0, 0)), ("ArrowLeft", (0, 0)),
            ("ArrowRight", (1, 0)), ("ArrowUp", (1, 1))]
    for key, (i, j) in walk:
        page.keyboard.press(key)
        assert page.evaluate(CELL) == ["adrc", i, j], key
    assert page.locator("svg.heat[data-lane='adrc'] rect.cell[tabindex='0']").count() == 1
    # Tab leaves the map (one stop), Shift+Tab comes back to the cell left
    page.keyboard.press("Tab")
    after = page.evaluate(CELL)
    assert after is None or after[0] != "adrc"
    page.keyboard.press("Shift+Tab")
    assert page.evaluate(CELL) == ["adrc", 1, 1]
    page.keyboard.press("Enter")  # what a click does: that configuration in the live view
    page.wait_for_url("**/#*")
    page.wait_for_function("() => window.pm1r && window.pm1r.presetName === 'C3'")
    adrc = page.evaluate("() => window.pm1r.scenario.lanes.adrc")
    assert (adrc["omega"], adrc["n_ext"]) == (200, 2)
