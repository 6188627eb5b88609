"""The sweep page in a real browser (headless Chromium) against a real ``pm1r serve``: define a sweep, see its
progress reach the total, the heat maps of ADRC and MFC with one cell per configuration, a click on a cell that
opens that configuration in the live view; a line plot for one axis; the server's 422 in the form."""

from __future__ import annotations

from typing import Any

import pytest
from support import define_sweep

Served = Console = Any  # the conftest's fixtures: pm1r serve in a subprocess, the page's console


def run_to_the_end(page: Any, total: int) -> str:
    page.click("#btn-run")
    page.wait_for_selector("#sweep-status[data-status='completed']", timeout=120_000)
    assert page.inner_text("#done") == page.inner_text("#total") == str(total)
    assert page.eval_on_selector("#bar", "b => b.value === b.max")
    page.wait_for_selector("body[data-drawn]")
    sweep_id: str = page.evaluate("() => window.pm1rSweep.sweep.id")
    return sweep_id


def test_a_two_axis_sweep_draws_heat_maps_and_a_cell_opens_the_live_view(
        sweep_page: Any, server: Served, console: Console) -> None:
    page = sweep_page
    define_sweep(page, [("lanes.adrc.omega", "100:300:3"), ("lanes.adrc.n_ext", "1,2")])
    assert "6 configuration(s) × 1 sample(s) = 6 runs" in page.inner_text("#runs-count")
    sweep_id = run_to_the_end(page, 6)
    assert server.http.get(f"/api/sweeps/{sweep_id}").json()["status"] == "completed"
    grid = server.http.get(f"/api/sweeps/{sweep_id}/grid").json()
    cells = page.locator("svg.heat[data-lane='adrc'] rect.cell")
    assert cells.count() == 6 and page.locator("svg.heat[data-lane='adrc'] rect.cell.failed").count() == 0
    # the cell of omega = 300, n_ext = 2 says the server's number
    title = page.locator("svg.heat[data-lane='adrc'] rect[data-i='2'][data-j='1'] title").text_content()
    assert title.startswith("lanes.adrc.omega = 300, lanes.adrc.n_ext = 2: iae ")
    assert float(title.split("iae ")[1].split()[0]) == pytest.approx(grid["lanes"]["adrc"]["z"][2][1], rel=2e-3)
    assert page.locator("svg.heat[data-lane='adrc'] text.value").count() == 6  # large cells: every number
    # no axis touches MFC: said so, with its one value, not drawn as a flat map
    assert page.locator("svg.heat[data-lane='mfc']").count() == 0
    mfc = grid["lanes"]["mfc"]["z"]
    assert len({v for row in mfc for v in row}) == 1
    said = page.locator("figure.plot[data-lane='mfc'] .unchanged").inner_text()
    assert said.startswith("Unchanged: no axis of this sweep touches MFC; iae = ")
    assert float(said.split("iae = ")[1].split()[0]) == pytest.approx(mfc[0][0], rel=2e-3)
    assert page.locator("figure.plot figcaption").all_inner_texts() == ["ADRC", "MFC"]
    assert page.locator("#sweep-list tr[data-id]").first.get_attribute("data-id") == sweep_id

    page.click("svg.heat[data-lane='adrc'] rect[data-i='2'][data-j='1']")
    page.wait_for_url("**/#*")
    page.wait_for_selector("body[data-ready='1']")
    page.wait_for_function("() => window.pm1r && window.pm1r.presetName === 'C3'")
    assert page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value() == "300"
    assert page.locator('[data-path="lanes.adrc.n_ext"] input[type=number]').input_value() == "2"
    assert page.locator('[data-path="duration"] input[type=number]').input_value() == "1"
    assert page.evaluate("() => window.pm1r.scenario.lanes.adrc.omega") == 300
    # back on the sweep, the keyboard opens a cell too: the map's tab stop, an arrow to the cell, Enter opens it
    page.go_back()
    cell = page.locator("svg.heat[data-lane='adrc'] rect[data-i='1'][data-j='0']")
    cell.wait_for()
    assert cell.get_attribute("role") == "button"
    assert cell.get_attribute("aria-label").startswith("lanes.adrc.omega = 200, lanes.adrc.n_ext = 1: iae ")
    page.locator("svg.heat[data-lane='adrc'] rect[tabindex='0']").focus()
    page.keyboard.press("ArrowRight")
    assert cell.evaluate("c => c === document.activeElement")
    page.keyboard.press("Enter")
    page.wait_for_url("**/#*")
    page.wait_for_function("() => window.pm1r && window.pm1r.presetName === 'C3'")
    adrc = page.evaluate("() => window.pm1r.scenario.lanes.adrc")
    assert (adrc["omega"], adrc["n_ext"]) == (200, 1)
    assert console.errors() == []


def detached_plots(page: Any) -> int:
    """uPlot roots no longer in the page that something still holds (counted on the heap, after a collection):
    a plot replaced without being destroyed keeps its window listeners, and so its root."""
    cdp = page.context.new_cdp_session(page)
    cdp.send("HeapProfiler.enable")
    cdp.send("HeapProfiler.collectGarbage")
    proto = cdp.send("Runtime.evaluate", {"expression": "HTMLDivElement.prototype"})["result"]["objectId"]
    divs = cdp.send("Runtime.queryObjects", {"prototypeObjectId": proto})["objects"]["objectId"]
    count_them = "function () { return this.filter(d => d.classList.contains('uplot') && !d.isConnected).length; }"
    found = cdp.send("Runtime.callFunctionOn",
                     {"objectId": divs, "returnByValue": True, "functionDeclaration": count_them})
    cdp.detach()
    count: int = found["result"]["value"]
    return count


def test_one_axis_draws_lines_and_a_point_opens_its_configuration(sweep_page: Any, console: Console) -> None:
    page = sweep_page
    define_sweep(page, [("lanes.adrc.omega", "100,200,400")])
    run_to_the_end(page, 3)
    page.wait_for_selector(".line-plot[data-points='3']")
    assert page.locator(".line-plot .uplot").count() == 1  # ADRC's; MFC is not touched by the axis
    # Another metric draws new plots: the old ones are destroyed, not left behind.
    for metric in ["ise", "energy", "max_e", "sat_frac", "iae"]:
        drawn = page.evaluate("() => Number(document.body.dataset.drawn)")
        page.select_option("#metric", metric)
        # (a boolean, not the element: a handle the test holds would keep the old root alive by itself)
        page.wait_for_function("n => Number(document.body.dataset.drawn) > n"
                               " && Boolean(document.querySelector(\".line-plot[data-points='3'] .uplot\"))", arg=drawn)
    assert page.locator(".line-plot .uplot").count() == 1
    assert detached_plots(page) == 0
    assert "Unchanged" in page.locator("figure.plot[data-lane='mfc'] .unchanged").inner_text()
    over = page.locator("figure.plot[data-lane='adrc'] .u-over")
    box = over.bounding_box()
    page.mouse.move(box["x"] + 2, box["y"] + box["height"] / 2)  # the cursor snaps to the first point
    page.mouse.click(box["x"] + 2, box["y"] + box["height"] / 2)
    page.wait_for_url("**/#*")
    page.wait_for_function("() => window.pm1r && window.pm1r.presetName === 'C3'")
    assert page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value() == "100"
    assert console.errors() == []


def test_a_cancelled_sweep_shows_the_configurations_it_finished(sweep_page: Any, server: Served,
                                                                  console: Console) -> None:
    page = sweep_page
    # 120 configurations x 100 samples of 20 s: seconds of work, cancelled at the first progress
    define_sweep(page, [("lanes.adrc.omega", "100:600:40"), ("lanes.adrc.n_ext", "1,2,3")], duration="20")
    page.click("#mc-box summary")  # the Monte Carlo fields are folded away
    page.fill("#monte-carlo", "plant.J=rel:0.2")
    page.fill("#samples", "100")
    page.click("#btn-run")
    page.wait_for_function("() => Number(document.querySelector('#done').textContent) > 0", timeout=120_000)
    page.click("#btn-cancel")
    page.wait_for_selector("#sweep-status[data-status='cancelled']", timeout=60_000)
    page.wait_for_selector("body[data-drawn]")
    sweep_id = page.evaluate("() => window.pm1rSweep.sweep.id")
    sweep = server.http.get(f"/api/sweeps/{sweep_id}").json()
    assert 0 < sweep["done"] < 12_000 and page.inner_text("#done") == str(sweep["done"])
    grid = server.http.get(f"/api/sweeps/{sweep_id}/grid").json()["lanes"]
    for lane, title in (("adrc", "ADRC"), ("mfc", "MFC")):
        not_run = grid[lane]["cancelled"]
        assert grid[lane]["failed"] == 0 and 0 < not_run < 120
        assert page.locator(f"svg.heat[data-lane='{lane}'] rect.cell").count() == 120
        assert page.locator(f"svg.heat[data-lane='{lane}'] rect.cell.failed").count() == not_run
        caption = page.locator(f"figure.plot[data-lane='{lane}'] figcaption").inner_text()
        assert caption == f"{title} · {not_run} not run (cancelled) (grey)"
    # 40 x 3 cells: labels thinned to those that fit side by side, no number squeezed into a narrow cell
    boxes = page.eval_on_selector_all("svg.heat[data-lane='adrc'] > text:not(.value)", """els => els
        .filter(e => e.getAttribute('text-anchor') === 'middle' && !e.getAttribute('transform'))
        .map(e => e.getBBox()).map(b => [b.x, b.y, b.width, b.height])""")
    ticks = sorted(b for b in boxes if b[1] == max(x[1] for x in boxes[:-1]))  # the row under the map
    assert 2 <= len(ticks) < 40
    assert all(a[0] + a[2] <= b[0] for a, b in zip(ticks, ticks[1:], strict=False))  # none overlaps the next
    assert page.locator("svg.heat[data-lane='adrc'] text.value").count() == 0
    # the table of the runs done can be downloaded
    assert page.locator("#downloads a").all_inner_texts() == ["CSV", "PARQUET", "JSON"]
    assert console.errors() == []


def test_a_bad_axis_is_shown_in_the_form(sweep_page: Any, console: Console) -> None:
    page = sweep_page
    define_sweep(page, [("lanes.adrc.omega", "50:600")])
    page.click("#btn-run")
    page.wait_for_selector("#form-error:not([hidden])")
    assert "axis lanes.adrc.omega = '50:600': not a range" in page.inner_text("#form-error")
    assert page.locator(".axis-row.invalid").count() == 1
    assert page.is_enabled("#btn-run")
    # the 422 is the only console message (the browser logs the failed request), nothing thrown
    assert console.page_errors == []
    assert all("422" in text for text in console.errors())
