"""The first Start after an install, in a real browser: the server's worker compiles the kernels (numba's cache is
empty), the page says so and for how long instead of "running t = 0.00", a change made meanwhile is applied from
the run's first sample, then the run goes."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import pytest
from support import Served, served, wait_for

import sim_core

DURATION = 2.0
OMEGA = 90.0


@pytest.fixture(scope="module")
def cold_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """A server on an empty numba cache and without warm workers: the first live run waits for a worker that
    compiles the kernels, as after a fresh install."""
    root = tmp_path_factory.mktemp("cold")
    srv = served(root, env={"NUMBA_CACHE_DIR": str(root / "numba-cache"), "PM1R_WARM_WORKERS": "false"})
    yield srv
    srv.stop()


@pytest.fixture
def cold_page(browser: Any, cold_server: Served) -> Iterator[Any]:
    context = browser.new_context(viewport={"width": 1600, "height": 1000})
    context.set_default_timeout(180_000)  # compiling the kernels on a loaded machine
    pg = context.new_page()
    pg.goto(cold_server.base + "/")
    pg.wait_for_selector("body[data-ready='1']")
    # every text the status line shows, in order
    pg.evaluate("""() => {
        window.statusTexts = [];
        const text = document.querySelector('#run-status .text');
        new MutationObserver(() => window.statusTexts.push([document.querySelector('#run-status').dataset.status,
                                                             text.textContent]))
            .observe(text, { childList: true, characterData: true, subtree: true });
    }""")
    yield pg
    context.close()


def test_the_first_start_says_why_it_waits_and_keeps_a_change_made_meanwhile(cold_page: Any, cold_server: Served
                                                                             ) -> None:
    page = cold_page
    box = page.locator('[data-path="duration"] input[type=number]')
    box.fill(str(DURATION))
    box.press("Tab")
    page.select_option("#pace", "5")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.run && window.pm1r.phase === 'running'")
    run_id: str = page.evaluate("() => window.pm1r.run.id")
    # first the worker process starts (imports), then it finds no compiled kernels and says it compiles them
    assert cold_server.run(run_id)["waiting"]["reason"].startswith(("starting the engine", "compiling the kernels"))
    wait_for(lambda: cold_server.run(run_id)["waiting"]["reason"].startswith("compiling the kernels"),
             "the server to say the worker compiles the kernels")
    # the page says what the server says, and counts the seconds
    page.wait_for_function("() => /^compiling the kernels.*: [1-9]\\d* s$/.test("
                           "document.querySelector('#run-status .text').textContent)")
    assert page.locator("#run-status").get_attribute("data-status") == "queued"
    assert page.locator("#btn-pause").is_disabled()

    omega = page.locator('[data-path="lanes.adrc.omega"] input[type=number]')
    omega.fill(str(OMEGA))
    omega.press("Tab")
    run = wait_for(lambda: (r := cold_server.run(run_id))["events"] and r, "the change to reach the run")
    assert run["status"] == "queued"  # made while it waited: the worker was still compiling
    assert run["events"] == [{"t": 0.0, "sample": 0, "overrides": {"lanes.adrc.omega": OMEGA}}]

    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    final = cold_server.run(run_id)
    assert final["status"] == "completed" and final["events"] == run["events"]
    assert final["scenario"]["lanes"]["adrc"]["omega"] == OMEGA
    texts: list[tuple[str, str]] = page.evaluate("() => window.statusTexts")
    texts = [(state, text) for state, text in texts if state != "starting"]  # the Start request on its way
    states = [state for state, _ in texts]
    assert states[0] == "queued" and "running" in states
    first_running = states.index("running")
    reasons = ("starting the engine", "compiling the kernels", "starting the run")
    assert all(state == "queued" and text.startswith(reasons) for state, text in texts[:first_running]
               if text != "queued")
    assert "queued" not in states[first_running:]  # never back to waiting, never "running" while queued
    events = page.locator("#event-list").inner_text()
    assert "ADRC" in events and "t = 0.000 s" in events

    # applied from the first sample: the run is the one created with the change
    signals = httpx.get(f"{cold_server.base}/api/runs/{run_id}/signals", params={"lanes": "adrc"}).json()
    expected = sim_core.simulate(sim_core.preset("demo", overrides={"duration": DURATION,
                                                                    "lanes.adrc.omega": OMEGA}))
    got = expected.lanes["adrc"].signals
    assert got is not None
    np.testing.assert_allclose(signals["lanes"]["adrc"]["y"], got["y"], rtol=1e-12, atol=1e-12)
