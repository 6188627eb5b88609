"""The dashboard's "Fit the plant to a record": a CSV of a run of a changed plant uploaded, the fitted plant shown
with its intervals, and applied to the scenario (the share link carries it); a record it cannot fit says why."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from server.cli.commands import main

J_TRUE = 0.1  # the demo link's J is 0.05 [kg m^2]: the record's plant is another


@pytest.fixture(scope="module")
def record(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """pm1r run's CSV of the demo's ADRC lane alone on a plant of J = 0.1 (the others switched off)."""
    path = tmp_path_factory.mktemp("identify") / "rig.csv"
    assert main(["run", "--preset", "demo", "--duration", "3", "--set", "disturbance.enabled=false",
                 "--set", f"plant.J={J_TRUE}", "--set", "measurement.noise_std=1e-4",
                 "--set", "reference.frequency=2.5", "--set", "reference.amplitude=0.05",
                 "--set", "lanes.mfc=null", "--set", "lanes.pd=null", "--csv", str(path)]) == 0
    return path


def test_a_record_fits_the_plant_and_applies_it_to_the_scenario(page: Any, record: Path) -> None:
    page.locator("#identify summary").click()
    page.set_input_files("#identify-file", str(record))
    # (the page says what it waits for, then shows the fit, or says why there is none)
    page.wait_for_function("() => document.querySelector('.identify-table, #identify-status.error')")
    assert page.locator(".identify-table").count() == 1, page.locator("#identify-status").inner_text()
    row = page.locator(".identify-table tr", has=page.locator("th", has_text="plant.J"))
    value = float(row.locator("td").first.inner_text())
    assert value == pytest.approx(J_TRUE, rel=0.05)  # (the page's start was the demo's J = 0.05)
    low, high = (float(x) for x in row.locator("td").nth(1).inner_text().split("…"))
    assert low < value < high
    assert "held-out" in page.locator("#identify-result").inner_text()
    page.click("#identify-apply")
    assert "Applied: " in page.locator("#identify-status").inner_text()
    # the scenario carries the fitted plant: the share link (the address, paced to one write a second) names it
    page.wait_for_function("() => new URLSearchParams(location.hash.slice(1)).has('plant.J')")
    shared = page.evaluate("() => Number(new URLSearchParams(location.hash.slice(1)).get('plant.J'))")
    assert shared == pytest.approx(value, rel=1e-3)


def test_a_record_without_a_voltage_column_says_so(page: Any, tmp_path: Path) -> None:
    bad = tmp_path / "no-u.csv"
    bad.write_text("t,y\n" + "".join(f"{k * 0.001},{k * 1e-4}\n" for k in range(2000)))
    page.locator("#identify summary").click()
    page.set_input_files("#identify-file", str(bad))
    status = page.locator("#identify-status.error")
    status.wait_for()
    text = status.inner_text()
    assert "no-u.csv" in text and "u" in text
    assert page.locator("#identify-apply").is_hidden()
