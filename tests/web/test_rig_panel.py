"""A run with a lane against a rig, from the dashboard: the run form's rig choice, the rig's lane in the charts'
legend beside its simulated twin, and the Rig panel with its round trips and deadline misses."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from conftest import Console, opened
from support import DEADLINE_S, Rig, Served, served, wait_for
from test_accessibility import violations


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    rig = Rig("--udp", "127.0.0.1:0", "--preset", "demo")  # real time, the rig's own clock
    yield rig
    rig.close()


@pytest.fixture(scope="module")
def rig_server(rig: Rig, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("rig"), env={"PM1R_RIGS": rig.address, "PM1R_WARM_WORKERS": "false",
                                                      "PM1R_RECORD": "false"})
    yield srv
    srv.stop()


@pytest.fixture
def rig_page(browser: Any, rig_server: Served, console: Console) -> Iterator[Any]:
    yield from opened(browser, console, rig_server.base + "/", DEADLINE_S, viewport={"width": 1600, "height": 1000})


def test_a_run_against_a_rig_shows_its_lane_beside_the_twin_and_the_rig_panel(
        rig_page: Any, rig_server: Served, rig: Rig, console: Console) -> None:
    page = rig_page
    choice = page.locator("#rig-choice")
    choice.wait_for()
    assert page.locator("#rig-address option").all_inner_texts() == [rig.address]
    page.focus("#rig-on")  # (by the keyboard, as the rest of the form)
    page.keyboard.press("Space")
    assert page.locator("#rig-on").is_checked() and page.locator("#rig-lane").is_enabled()
    page.select_option("#rig-lane", "adrc")
    assert page.locator("#rig").is_hidden()  # (no run with a rig on screen yet)
    page.click("#btn-start")
    panel = page.locator("#rig")
    panel.wait_for()
    # the rig's lane is in the charts' legends beside its twin, titled as the rig's
    page.locator(".u-legend .u-series", has_text="ADRC (rig) y").first.wait_for()
    assert page.locator(".u-legend .u-series", has_text="ADRC y").count() >= 1
    assert rig.address in page.locator("#rig-where").inner_text()

    def figures() -> dict[str, str] | None:
        items = page.locator("#rig-figures dd")
        got = {d.get_attribute("data-key"): d.inner_text() for d in items.all()}
        return got if got.get("round trip", "").startswith("median ") and "–" not in got["round trip"] else None

    shown = wait_for(figures, "the Rig panel's round trips", DEADLINE_S)
    assert int(shown["deadline misses"]) >= 0 and int(shown["periods"]) > 0
    assert page.locator("#rig-chart canvas").count() >= 1
    found = violations(page)
    assert found == [], found  # the choice and the panel, labelled
    assert page.locator("#btn-pause").is_disabled()  # the rig's clock cannot pause
    run_id = rig_server.http.get("/api/runs").json()["items"][0]["id"]
    assert rig_server.run(run_id)["rig"]["address"] == rig.address
    page.click("#btn-stop")
    ended = rig_server.until(run_id, ("stopped", "completed", "failed"))
    assert ended["status"] in ("stopped", "completed") and ended["lanes"].keys() >= {"adrc", "adrc_rig"}, ended
    assert not console.errors(), console.errors()
