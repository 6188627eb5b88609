"""POST /api/analysis: the lanes' linearised loops, as sim_core.analysis computes them; bad requests are 422s
that name the field, the value and the range."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

import sim_core
from server.models import MAX_ANALYSIS_FREQUENCIES
from sim_core.analysis import analyze


def test_analysis_is_the_core_analysis(client: TestClient) -> None:
    omega = [1.0, 12.0, 100.0]
    r = client.post("/api/analysis", json={"preset": "C3", "overrides": {"lanes.adrc.n_ext": 2}, "omega": omega})
    assert r.status_code == 200, r.text
    data = r.json()
    core = analyze(sim_core.preset("C3", {"lanes.adrc.n_ext": 2}), omega)
    assert data["omega"] == omega and set(data["lanes"]) == {"adrc", "mfc"}
    for name, lane in core.lanes.items():
        out = data["lanes"][name]
        assert out["stable"] == lane.stable
        got = out["responses"]["output_disturbance"]["e"]
        np.testing.assert_allclose(got["magnitude"], lane.response("output_disturbance", "e").magnitude)
        np.testing.assert_allclose(got["phase_deg"], lane.response("output_disturbance", "e").phase_deg)
        assert set(out["responses"]) == {"reference", "output_disturbance", "input_disturbance", "load_torque",
                                         "noise"}
        assert out["margins"]["phase_margin_deg"] == pytest.approx(lane.margins.phase_margin_deg)
    # C3's disturbance: a sine at 12 rad/s added to the output, the markers of the plots
    assert data["disturbance_input"] == "output_disturbance"
    assert data["markers"] == [{"frequency_rad_s": 12.0, "where": "output", "input": "output_disturbance",
                                "amplitude": 0.05}]
    assert any("Coulomb" in n for n in data["neglected"])
    assert data["units"]["outputs"]["d_hat"] == "rad/s^2"


def test_defaults_and_a_selection(client: TestClient) -> None:
    r = client.post("/api/analysis", json={"inputs": ["noise"], "outputs": ["u"]})
    assert r.status_code == 200, r.text
    data = r.json()
    assert data["scenario"]["name"] == sim_core.DEFAULT_PRESET
    assert len(data["omega"]) == 200 and data["omega"][-1] < math.pi / data["ts"]
    for lane in data["lanes"].values():
        assert list(lane["responses"]) == ["noise"] and list(lane["responses"]["noise"]) == ["u"]


BAD: list[tuple[dict[str, Any], list[str]]] = [
    ({"preset": "C3", "omega": [1.0, 5000.0]}, ["omega = 5000", "pi/ts = 3141.59"]),
    ({"preset": "C3", "omega": [-1.0]}, ["omega = -1", "0 < omega"]),
    ({"preset": "C3", "omega": []}, ["omega", "at least 1"]),
    ({"preset": "C3", "omega": [1.0] * (MAX_ANALYSIS_FREQUENCIES + 1)}, ["omega", str(MAX_ANALYSIS_FREQUENCIES)]),
    ({"preset": "C3", "inputs": ["torque"]}, ["inputs", "torque"]),
    ({"preset": "C3", "overrides": {"lanes.adrc.omega": -3}}, ["lanes.adrc.omega = -3"]),
    ({"preset": "C9"}, ["C9", "C1"]),
    ({"preset": "C3", "overrides": {f"lanes.l{i}": {"controller": "pd"} for i in range(9)}}, ["lanes", "at most 8"]),
    ({"preset": "C3", "scenario": {}}, ["either preset or scenario"]),
    ({"preset": "C3", "frequencies": [1.0]}, ["frequencies"]),
    ({"preset": "C3", "observed": {"pd": {}}}, ["observed.pd: not a lane of the scenario; lanes: adrc, mfc"]),
    ({"preset": "C3", "observed": {"adrc": {"sat_frac": 2}}}, ["sat_frac", "2", "1"]),
]


@pytest.mark.parametrize(("body", "said"), BAD)
def test_bad_requests_are_422_naming_field_value_and_range(client: TestClient, body: dict[str, Any],
                                                           said: list[str]) -> None:
    r = client.post("/api/analysis", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    for text in said:
        assert text in detail, detail


def test_the_answer_says_where_a_run_must_stay(client: TestClient) -> None:
    """Each lane's linear range is the core's; a run of a soft PD loop that leaves it is the one the core judges
    not described, while ADRC and MFC, whose loops cross over far above gravity's slope, have no bound."""
    soft = {"lanes.pd.kp": 0.05, "lanes.pd.kd": 0.3}
    r = client.post("/api/analysis", json={"preset": "demo", "overrides": soft, "omega": [1.0]})
    assert r.status_code == 200, r.text
    got = {name: lane["linear_range"] for name, lane in r.json()["lanes"].items()}
    sc = sim_core.preset("demo", soft)
    core = analyze(sc, [1.0])
    for name, la in core.lanes.items():
        band = la.linear_range
        assert got[name]["q_low_rad"] == (None if band.q_low_rad is None else pytest.approx(band.q_low_rad))
        assert got[name]["q_high_rad"] == (None if band.q_high_rad is None else pytest.approx(band.q_high_rad))
        assert got[name]["crossover_rad_s"] == pytest.approx(la.margins.gain_crossover_rad_s)
    assert got["adrc"]["q_low_rad"] is None and got["mfc"]["q_high_rad"] is None
    assert all(lane["linear_view"] is None for lane in r.json()["lanes"].values())  # no run observed
    from server.services.linear_view import linear_view

    run = sim_core.simulate(sc)
    views = linear_view(core, run)
    q = run.lanes["pd"].signals["q"]
    outside = q.min() < got["pd"]["q_low_rad"] or q.max() > got["pd"]["q_high_rad"]
    assert outside and not views["pd"].holds and "outside" in views["pd"].reasons[0]
    assert views["adrc"].holds and views["mfc"].holds
    # the same verdicts from the answer, given what the run did
    observed = {name: {"sat_frac": lane.metrics["sat_frac"], "q_min_rad": float(lane.signals["q"].min()),
                       "q_max_rad": float(lane.signals["q"].max())} for name, lane in run.lanes.items()}
    r = client.post("/api/analysis", json={"preset": "demo", "overrides": soft, "omega": [1.0],
                                           "observed": observed})
    assert r.status_code == 200, r.text
    for name, lane in r.json()["lanes"].items():
        assert lane["linear_view"]["holds"] == views[name].holds
        assert lane["linear_view"]["reasons"] == list(views[name].reasons)
