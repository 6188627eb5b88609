"""The Analysis panel in a real browser against a real ``pm1r serve``: it draws the lanes' linearised loops with
markers at the disturbance's frequencies and a readout that is the core analysis's, redraws after a gain is
moved, and says when a run saturates that the linear view does not describe it."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest
from test_dashboard import count_flights, load_preset, set_number, step_slider

import sim_core
from server.services.linear_view import linear_view
from sim_core.analysis import analyze

Served = Any  # the conftest's fixture: pm1r serve in a subprocess


def drawn(page: Any) -> int:
    return int(page.evaluate("() => window.pm1r.analysis.drawn"))


def wait_drawn(page: Any, after: int) -> None:
    page.wait_for_function("n => window.pm1r.analysis.drawn > n", arg=after)


def wait_scenario(page: Any, name: str) -> None:
    """Until the panel shows the analysis of the preset ``name`` (an earlier answer may come in first)."""
    page.wait_for_function("n => window.pm1r.analysis.data?.scenario?.name === n && "
                           "window.pm1r.analysis.seq === window.pm1r.analysis.answered", arg=name)


def readout(page: Any) -> dict[str, float]:
    """'At 12 rad/s: ADRC 1.0, MFC 0.20 of ... stays in e.' as {lane title: value}."""
    text = page.locator("#analysis .analysis-readout").inner_text()
    assert text.startswith("At 12.0 rad/s:"), text
    return {name: float(v) for name, v in re.findall(r"(ADRC|MFC|PD) ([0-9.e+-]+)", text)}


def core_e(overrides: dict[str, Any]) -> dict[str, float]:
    a = analyze(sim_core.preset("C3", overrides), [12.0], inputs=["output_disturbance"], outputs=["e"])
    return {lane.upper(): float(la.response("output_disturbance", "e").magnitude[0]) for lane, la in a.lanes.items()}


def test_the_panel_draws_markers_and_the_core_readout_and_redraws_after_a_slider(page: Any) -> None:
    load_preset(page, "C3")
    wait_scenario(page, "C3")
    panel = page.locator("#analysis")
    assert panel.locator("svg.analysis-plot").count() == 3
    for plot in ("e-dist", "u-noise", "loop-gain"):
        curves = panel.locator(f'svg[data-plot="{plot}"] path.curve')
        assert sorted(curves.evaluate_all("ps => ps.map(p => p.dataset.lane)")) == ["adrc", "mfc"]
        marker = panel.locator(f'svg[data-plot="{plot}"] line.marker')
        assert marker.count() == 1 and float(marker.get_attribute("data-frequency") or "nan") == 12.0
    got = readout(page)
    want = core_e({})
    assert set(got) == {"ADRC", "MFC"}
    for name, value in want.items():  # two significant figures, read off 160 points in log-log
        assert got[name] == pytest.approx(value, rel=0.06), (name, got, want)
    assert got["MFC"] < got["ADRC"]  # why MFC wins C3: it leaves less of the 12 rad/s sine in e
    assert "ADRC: stable" in panel.locator(".analysis-margins").inner_text()
    # a five-state ESO: the panel redraws, and ADRC now leaves far less of the sine
    before = drawn(page)
    page.evaluate("() => { const d = document.querySelector('[data-path=\"lanes.adrc.n_ext\"]').closest('details');"
                  " if (d) d.open = true; }")
    set_number(page, "lanes.adrc.n_ext", 3)
    wait_drawn(page, before)
    wait_scenario(page, "C3")
    assert page.evaluate("() => window.pm1r.analysis.data.scenario.lanes.adrc.n_ext") == 3
    got = readout(page)
    assert got["ADRC"] == pytest.approx(core_e({"lanes.adrc.n_ext": 3})["ADRC"], rel=0.06)
    assert got["ADRC"] < got["MFC"]


def test_a_saturating_run_is_said_not_to_be_described(page: Any, server: Served) -> None:
    load_preset(page, "C3")  # as printed, C3's voltage sits at its limit most of the time
    page.select_option("#pace", "max")
    page.click("#btn-start")
    notice = page.locator("#analysis .analysis-notice")
    notice.wait_for(state="visible")
    assert "linear view does not describe this run" in notice.inner_text()
    run_id = page.evaluate("() => window.pm1r.run.id")
    sat = {lane: m["metrics"]["sat_frac"] for lane, m in server.run(run_id)["lanes"].items()}
    assert max(sat.values()) > 0.01
    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    # the demo does not saturate: no notice for its run
    load_preset(page, "demo")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    assert notice.is_hidden()
    assert np.isfinite(drawn(page))


def test_a_run_far_from_the_rest_point_is_said_not_to_be_described(page: Any, server: Served) -> None:
    """A soft PD loop (k_p = 0.05, k_d = 0.3) on the demo swings the arm past the band its answer gives, where
    gravity's slope changes the plant at its slow crossover by more than 10%: the panel names PD, far from the
    rest point, and not ADRC or MFC (their fast loops have no such band), as sim_core's linear_view does."""
    soft = {"lanes.pd.kp": 0.05, "lanes.pd.kd": 0.3}
    page.goto(server.base + "/#preset=demo&" + "&".join(f"{k}={v}" for k, v in soft.items()))
    page.wait_for_function("() => window.pm1r.presetName === 'demo' && "
                           "window.pm1r.scenario.lanes.pd.kp === 0.05")
    page.wait_for_function("() => window.pm1r.analysis.data?.scenario?.lanes?.pd?.kp === 0.05")
    page.select_option("#pace", "max")
    page.click("#btn-start")
    page.wait_for_function("() => window.pm1r.phase === 'finished'")
    notice = page.locator("#analysis .analysis-notice")
    notice.wait_for(state="visible")
    text = notice.inner_text()
    assert "linear view does not describe this run for PD (far from the rest point" in text, text
    assert "% of the time" not in text and "ADRC" not in text and "MFC" not in text, text
    sc = sim_core.preset("demo", soft)
    views = linear_view(analyze(sc, [1.0]), sim_core.simulate(sc))
    assert page.evaluate("() => document.querySelector('#analysis .analysis-notice').dataset.lanes") == " ".join(
        name for name, v in views.items() if not v.holds)


def test_the_plots_are_explained_beside_them_and_in_learn(page: Any) -> None:
    """One reading guide (web/learn.js) in the panel and on the Learn card: a note per plot, each with its
    paper case: C3's 12 rad/s, the short derivative window under noise, the Euler ESO at a high omega."""
    for where in ("#analysis .analysis-learn", "#learn .learn-analysis"):
        notes = page.locator(f"{where} p[data-plot]")
        assert notes.evaluate_all("ps => ps.map(p => p.dataset.plot)") == ["e-dist", "u-noise", "loop-gain"]
        texts = notes.evaluate_all("ps => ps.map(p => p.textContent)")  # folded away or hidden: not rendered
        assert "12 rad/s" in texts[0] and "window" in texts[1] and "Euler ESO" in texts[2], texts


def test_one_analysis_is_in_flight_at_a_time_and_the_last_setup_is_drawn(page: Any) -> None:
    """40 keyboard steps of a slider, 40 ms apart (beyond the panel's 15 ms pause: each asks for the analysis
    again): a newer request aborts the one on its way, so the page never has two in flight, and the setup drawn at
    the end is the slider's last."""
    load_preset(page, "C3")
    wait_scenario(page, "C3")
    count_flights(page, "flights", "POST", "/api/analysis")
    value = step_slider(page, "lanes.adrc.omega", 40, 40)
    page.wait_for_function("v => window.pm1r.analysis.data?.scenario?.lanes?.adrc?.omega === v "
                           "&& window.flights.now === 0", arg=value)
    flights = page.evaluate("() => window.flights")
    assert flights["most"] == 1 and flights["sent"] >= 2, flights
    assert page.evaluate("() => window.pm1r.analysis.answered === window.pm1r.analysis.seq")
