"""The dashboard's "Tune a lane": the search started from the page, its progress drawn as it converges, its best
applied to the sliders; a limit it cannot read is refused in words."""

from __future__ import annotations

from typing import Any

import pytest
from support import Served


def test_a_lane_is_tuned_from_the_page_and_its_best_lands_on_the_sliders(page: Any, server: Served) -> None:
    page.locator("#tune summary").click()
    page.select_option("#tune-lane", "adrc")
    page.select_option("#tune-objective", "iae")
    page.fill("#tune-limits", "tv_u<1000")
    page.fill("#tune-budget", "60")
    page.click("#tune-start")
    assert "Tuning ADRC" in page.locator("#tune-status").inner_text() or page.locator("#tune-apply").is_visible()
    page.locator("#tune-apply").wait_for()
    assert "60 of 60 runs" in page.locator("#tune-progress").inner_text()
    assert page.locator("#tune-progress svg polyline").count() == 1  # the best so far, batch after batch
    # what the page shows is the server's tune: the newest of GET /api/tunes, completed, its best
    tune = server.http.get("/api/tunes").json()["items"][0]
    assert tune["status"] == "completed" and tune["lane"] == "adrc" and tune["budget"] == 60
    best = tune["result"]["best"]
    assert set(best) == {"lanes.adrc.omega", "lanes.adrc.kp", "lanes.adrc.kd"}
    for path, value in best.items():
        row = page.locator("#tune-result tr", has=page.locator("th", has_text=path))
        assert float(row.locator("td").inner_text()) == pytest.approx(value, rel=1e-3)
    page.click("#tune-apply")
    assert "Applied: " in page.locator("#tune-status").inner_text()
    shown = float(page.locator('[data-path="lanes.adrc.omega"] input[type=number]').input_value())
    assert shown == pytest.approx(best["lanes.adrc.omega"], rel=1e-2)


def test_a_limit_it_cannot_read_is_refused_in_words(page: Any) -> None:
    page.locator("#tune summary").click()
    page.fill("#tune-limits", "tv_u=4")
    page.click("#tune-start")
    status = page.locator("#tune-status.error")
    status.wait_for()
    assert "constraints[0]" in status.inner_text() and "tv_u=4" in status.inner_text()
    assert page.locator("#tune-apply").is_hidden() and page.locator("#tune-start").is_enabled()
