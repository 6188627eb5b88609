"""No uPlot left behind: after the dashboard and the sweep page have switched what they show many times (presets,
lanes, the large font, a lesson, a finished run opened and another overlaid; the sweep's metrics), the DevTools
protocol finds no uPlot instance and no uPlot root outside the page on the heap, after a forced collection. A plot
replaced without ``destroy()`` keeps its window listeners, and with them its canvas, its DOM and its data."""

from __future__ import annotations

from typing import Any

from support import Served, define_sweep, run_sweep

# Run on the heap's objects: uPlot returns a plain object (no prototype of its own to query), known by its fields.
COUNT = """function () {
    const isPlot = (o) => o !== null && typeof o === 'object' && typeof o.setData === 'function'
        && typeof o.destroy === 'function' && o.root instanceof HTMLElement && o.root.classList.contains('uplot');
    const roots = this.filter(d => d instanceof HTMLDivElement && d.classList.contains('uplot'));
    const plots = this.filter(isPlot);
    return {
        detachedPlots: plots.filter(u => !u.root.isConnected).length,
        detachedRoots: roots.filter(d => !d.isConnected).length,
        plots: plots.filter(u => u.root.isConnected).length,
    };
}"""


def heap_plots(page: Any) -> dict[str, int]:
    """uPlot instances and roots on the page's heap after a garbage collection: those still in the page (``plots``)
    and those that have left it (``detachedPlots``, ``detachedRoots``), counted with ``Runtime.queryObjects``."""
    cdp = page.context.new_cdp_session(page)
    try:
        cdp.send("HeapProfiler.enable")
        cdp.send("HeapProfiler.collectGarbage")
        found: dict[str, int] = {}
        for proto in ("Object.prototype", "HTMLDivElement.prototype"):
            handle = cdp.send("Runtime.evaluate", {"expression": proto, "objectGroup": "count"})["result"]["objectId"]
            objects = cdp.send("Runtime.queryObjects", {"prototypeObjectId": handle, "objectGroup": "count"})
            counted = cdp.send("Runtime.callFunctionOn", {"objectId": objects["objects"]["objectId"],
                                                          "functionDeclaration": COUNT, "returnByValue": True})
            for key, n in counted["result"]["value"].items():
                found[key] = found.get(key, 0) + n
            cdp.send("Runtime.releaseObjectGroup", {"objectGroup": "count"})
        return found
    finally:
        cdp.detach()


def switched(page: Any, what: str) -> None:
    """Wait until the charts are drawn again after `what` (four plots in the page)."""
    page.wait_for_function("() => window.pm1r.plots().length === 4"
                           " && window.pm1r.plots().every(p => p.root.isConnected)", timeout=20_000)


def test_the_dashboard_leaves_no_plot_behind(page: Any, server: Served) -> None:
    for preset in ("C2", "C3", "C1"):
        page.select_option("#preset", preset)
        page.wait_for_function("p => window.pm1r.presetName === p", arg=preset)
        switched(page, preset)
    page.goto(server.base + "/#preset=C2&duration=0.5&pace=max")
    page.wait_for_function("() => window.pm1r.presetName === 'C2' && window.pm1r.scenario.duration === 0.5")
    for _ in range(2):
        page.click("#btn-start")
        page.wait_for_function("() => window.pm1r.run && window.pm1r.run.finished && window.pm1r.phase !== 'running'")
    page.click("#btn-history")
    page.wait_for_selector("table.history tr[data-run] >> nth=1")
    page.locator("table.history tr[data-run] >> nth=1").locator("[data-act=open]").click()
    page.wait_for_selector("table.history tr.open")
    page.locator("table.history tr[data-run] >> nth=0").locator("[data-act=overlay]").click()
    page.wait_for_selector("table.history tr.overlaid")
    switched(page, "a run opened and another overlaid")
    page.locator(".lane-card.lane-mfc .lane-toggle input").uncheck()
    page.locator(".lane-card.lane-mfc .lane-toggle input").check()
    for _ in range(2):
        page.click("#btn-big")
        switched(page, "the large font")
    page.goto(server.base + "/#/lessons/wrong-beta")
    page.wait_for_function("() => window.pm1r.lesson?.id === 'wrong-beta'")
    switched(page, "a lesson")
    page.click(".lesson-leave")
    page.goto(server.base + "/#preset=C3")
    page.wait_for_function("() => window.pm1r.presetName === 'C3'")
    switched(page, "back to the live view")
    counted = heap_plots(page)
    assert counted["plots"] == 4  # the query sees the charts on the page: it would see those left behind
    assert (counted["detachedPlots"], counted["detachedRoots"]) == (0, 0), counted


def test_the_sweep_page_leaves_no_plot_behind(sweep_page: Any) -> None:
    page = sweep_page
    page.set_default_timeout(60_000)
    define_sweep(page, [("lanes.adrc.omega", "100,300")], duration="0.5")
    run_sweep(page)
    for metric in ("ise", "energy", "max_e", "iae"):
        drawn = page.evaluate("() => Number(document.body.dataset.drawn)")
        page.select_option("#metric", metric)
        page.wait_for_function("n => Number(document.body.dataset.drawn) > n"
                               " && Boolean(document.querySelector('.line-plot .uplot'))", arg=drawn)
    counted = heap_plots(page)
    assert counted["plots"] == page.locator(".uplot").count() >= 1
    assert (counted["detachedPlots"], counted["detachedRoots"]) == (0, 0), counted
