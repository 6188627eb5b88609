"""The dashboard heals: a server stopped and started again under a live page, and a stream the server refuses,
end with the page showing what the server says of the run, and with Start working, all without a reload."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import Console, opened
from support import DEADLINE_S, Served, served

BACK_S = 5.0  # the page shows the truth this soon after the server answers again


@pytest.fixture
def own_server(tmp_path: Path) -> Iterator[Served]:
    """A server of this test's own, to stop and start again."""
    srv = served(tmp_path)
    yield srv
    srv.stop()


@pytest.fixture
def own_page(browser: Any, console: Console, own_server: Served) -> Iterator[Any]:
    yield from opened(browser, console, own_server.base + "/", DEADLINE_S, viewport={"width": 1400, "height": 900})


def live_run(page: Any) -> str:
    """Start a run and wait for its first samples on the page."""
    before = page.evaluate("() => window.pm1r.run?.id ?? null")
    page.click("#btn-start")
    page.wait_for_function("""before => window.pm1r.run && window.pm1r.run.id !== before
        && window.pm1r.phase === 'running' && window.pm1r.run.length > 0""", arg=before)
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    return run_id


def test_a_server_restarted_under_a_live_page_is_noticed_and_the_page_works_again(
        own_page: Any, console: Console, own_server: Served) -> None:
    page = own_page
    run_id = live_run(page)
    port = own_server.port
    own_server.stop()
    page.wait_for_selector("#banner:not([hidden])")  # the page knows the server is away
    own_server.start(port=port)
    back = time.monotonic()
    truth = own_server.run(run_id)
    assert truth["status"] == "interrupted", truth  # a live run dies with its server
    page.wait_for_selector("#run-status[data-status='interrupted']", timeout=BACK_S * 1000)
    page.wait_for_function("() => !document.querySelector('#btn-start').disabled", timeout=BACK_S * 1000)
    page.wait_for_selector("#banner[hidden]", state="attached", timeout=BACK_S * 1000)
    page.wait_for_selector(f"#history tr[data-run='{run_id}']", timeout=BACK_S * 1000)  # the run list, refreshed
    assert time.monotonic() - back < BACK_S
    assert "interrupted" in page.locator("#run-error").inner_text()
    assert "interrupted" in page.locator(f"#history tr[data-run='{run_id}']").inner_text()
    # and it works: a new run streams
    new_id = live_run(page)
    assert new_id != run_id and own_server.run(new_id)["status"] in ("running", "completed")
    page.click("#btn-stop")
    page.wait_for_selector("#run-status[data-status='stopped']")
    # (while the server is away the browser logs each refused connection; nothing else may go wrong)
    refused = ("net::ERR_CONNECTION_REFUSED", "WebSocket connection to")
    assert [e for e in console.errors() if not any(r in e for r in refused)] == []


def test_a_refused_stream_shows_the_run_as_the_server_has_it(page: Any, server: Served) -> None:
    held: list[Any] = []  # the page's stream, held by the test instead of the server
    page.route_web_socket("**/api/runs/*/stream*", lambda ws: held.append(ws))
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'running' && window.pm1r.run?.id")
    run_id = page.evaluate("() => window.pm1r.run.id")
    assert server.http.post(f"/api/runs/{run_id}/stop").status_code == 200
    server.until(run_id, ("stopped",))
    page.wait_for_function("() => true")  # (a round trip: the route's handler has run)
    assert held and page.evaluate("() => window.pm1r.phase") == "running"  # the page could not know
    held[0].close(code=1008, reason="refused for this test")
    page.wait_for_selector("#run-status[data-status='stopped']", timeout=BACK_S * 1000)
    assert not page.locator("#btn-start").is_disabled()
    assert len(held) == 1, "a run that has ended is not streamed again"
