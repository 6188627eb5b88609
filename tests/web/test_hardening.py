"""The pages under the server's Content-Security-Policy, in a real browser: the dashboard and the sweep page
break none of it while they run, stream and export; Swagger UI (/docs) and ReDoc (/redoc) render with every
request that is not to the server blocked, as in an offline classroom."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from support import DEADLINE_S, define_sweep, run_sweep
from test_dashboard import load_preset, reached, set_number, start

Served = Console = Any  # the conftest's fixtures: pm1r serve in a subprocess, the page's console

# kept by the page from its first script on: the policy's refusals (the console says them too, in words)
WATCH = """window.__violations = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__violations.push(`${e.violatedDirective} ${e.blockedURI} ${e.sourceFile}:${e.lineNumber}`));"""


@pytest.fixture
def offline(browser: Any, server: Served) -> Iterator[tuple[Any, list[str]]]:
    """A context whose requests go to the server only; every other is aborted and kept."""
    ctx = browser.new_context(viewport={"width": 1500, "height": 1000}, accept_downloads=True)
    ctx.set_default_timeout(DEADLINE_S * 1000)
    ctx.add_init_script(WATCH)
    elsewhere: list[str] = []

    def route(r: Any) -> None:
        if r.request.url.startswith(server.base + "/"):
            r.continue_()
        else:
            elsewhere.append(r.request.url)
            r.abort()

    ctx.route("**/*", route)
    yield ctx, elsewhere
    ctx.close()


def watched(ctx: Any, console: Console, url: str) -> Any:
    pg = ctx.new_page()
    pg.on("console", lambda m: console.messages.append((m.type, m.text)))
    pg.on("pageerror", lambda e: console.page_errors.append(str(e)))
    pg.goto(url)
    return pg


def test_swagger_ui_lists_the_operations_offline(offline: tuple[Any, list[str]], server: Served,
                                                 console: Console) -> None:
    ctx, elsewhere = offline
    pg = watched(ctx, console, server.base + "/docs")
    pg.wait_for_selector(".opblock")
    paths = pg.locator(".opblock-summary-path").all_inner_texts()
    assert "/api/runs" in paths and "/api/runs/{run_id}" in paths and "/api/health" in paths, paths
    pg.locator(".opblock-summary", has_text="/api/health").first.click()  # an operation opens, its schema drawn
    pg.wait_for_selector(".opblock.is-open .responses-wrapper")
    assert pg.evaluate("() => window.__violations") == []
    assert elsewhere == [] and console.errors() == [], (elsewhere, console.errors())


def test_redoc_renders_offline(offline: tuple[Any, list[str]], server: Served, console: Console) -> None:
    ctx, elsewhere = offline
    pg = watched(ctx, console, server.base + "/redoc")
    pg.wait_for_selector("[data-section-id]")
    assert "pm1r" in pg.locator("h1").first.inner_text()
    assert pg.locator("[data-section-id^='tag/runs']").count() >= 1
    # the one thing refused: ReDoc's "powered by" logo from its CDN (an image; nothing leaves the machine)
    logo = "https://cdn.redoc.ly/redoc/logo-mini.svg"
    assert all(v.startswith(f"img-src {logo} ") for v in pg.evaluate("() => window.__violations"))
    assert elsewhere == [] and [e for e in console.errors() if logo not in e] == [], (elsewhere, console.errors())


def test_the_dashboard_runs_streams_and_exports_within_its_policy(offline: tuple[Any, list[str]], server: Served,
                                                                 console: Console, tmp_path: Any) -> None:
    ctx, elsewhere = offline
    pg = watched(ctx, console, server.base + "/")
    pg.wait_for_selector("body[data-ready='1']")
    load_preset(pg, "C2")
    set_number(pg, "duration", 0.6)
    start(pg)  # a live run: its frames come over the stream (ws: of this origin)
    reached(pg, 0.3)
    pg.wait_for_function("() => window.pm1r.run.finished")
    pg.locator("#history-list tr[data-run]").first.wait_for()
    pg.locator(".lane-card").first.wait_for()
    with pg.expect_download() as png:
        pg.click("#btn-png")
    png.value.save_as(tmp_path / "charts.png")
    assert (tmp_path / "charts.png").read_bytes()[:4] == b"\x89PNG"
    # the lane colours set through the CSSOM, not a style attribute the policy would have refused
    assert pg.evaluate("() => getComputedStyle(document.querySelector('.lane-card')).getPropertyValue('--lane')")
    assert pg.evaluate("() => window.__violations") == []
    assert elsewhere == [] and console.errors() == [], (elsewhere, console.errors())


def test_the_sweep_page_draws_within_its_policy(offline: tuple[Any, list[str]], server: Served,
                                               console: Console) -> None:
    ctx, elsewhere = offline
    pg = watched(ctx, console, server.base + "/sweep.html")
    pg.wait_for_selector("body[data-ready='1']")
    define_sweep(pg, [("lanes.adrc.omega", "100:300:3"), ("lanes.adrc.n_ext", "1,2")], duration="0.5")
    run_sweep(pg)  # a heat map: its colour ramp and cells' text colours are set from the script
    ramp = pg.locator(".ramp").first
    assert "linear-gradient" in ramp.evaluate("e => getComputedStyle(e).backgroundImage")
    assert pg.evaluate("() => window.__violations") == []
    assert elsewhere == [] and console.errors() == [], (elsewhere, console.errors())
