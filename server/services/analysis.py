"""The linearised loops of a scenario's lanes (``sim_core.analysis``), as the API and the CLI ask for them."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.models import AnalysisOut, AnalysisRequest, ObservedRun
from server.services import presets
from sim_core.analysis import (
    INPUT_UNITS,
    INPUTS,
    OUTPUT_UNITS,
    OUTPUTS,
    WHERE_INPUT,
    Analysis,
    FrequencyResponse,
    LinearView,
    judge,
)
from sim_core.analysis import analyze as analyze_loops

DEFAULT_POINTS = 200


def default_omega(ts: float, n: int = DEFAULT_POINTS) -> NDArray[np.float64]:
    """n log-spaced frequencies from 0.1 rad/s to 0.9 of the Nyquist frequency pi/ts [rad/s]."""
    return np.geomspace(0.1, 0.9 * math.pi / ts, n)


def parse_omega(text: str, max_points: int) -> NDArray[np.float64]:
    """``a:b:n`` (n log-spaced from a to b) or a comma-separated list, in rad/s."""
    what = f"--omega = {text!r}"
    try:
        if ":" in text:
            a_s, b_s, n_s = text.split(":")  # a ValueError unless three parts
            a, b, n = float(a_s), float(b_s), int(n_s)
        else:
            values = np.array([float(v) for v in text.split(",") if v.strip()])
    except ValueError:
        raise sim_core.ScenarioError(f"{what}: give a:b:n (n log-spaced from a to b rad/s) or a list "
                                     "w1,w2,...") from None
    if ":" in text:
        if not (0 < a < b and math.isfinite(b) and 1 <= n <= max_points):
            raise sim_core.ScenarioError(f"{what}: needs 0 < a < b and 1 <= n <= {max_points}")
        return np.geomspace(a, b, n)
    if not 1 <= values.size <= max_points:
        raise sim_core.ScenarioError(f"{what}: {values.size} frequencies, allowed 1 .. {max_points}")
    return values


def run(scenario: sim_core.Scenario, omega: Sequence[float] | NDArray[np.float64] | None = None,
        inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
        q_rest: float | None = None) -> Analysis:
    w = default_omega(scenario.ts) if omega is None else omega
    return analyze_loops(scenario, w, inputs or INPUTS, outputs or OUTPUTS, q_rest)


def _finite(values: NDArray[Any]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def _num(value: float | None) -> float | None:
    """A number JSON can carry: non-finite ones (an overflowed margin) become null."""
    return None if value is None or not math.isfinite(value) else float(value)


def _bode(fr: FrequencyResponse) -> dict[str, list[float | None]]:
    return {"magnitude": _finite(fr.magnitude), "phase_deg": _finite(fr.phase_deg)}


def markers(scenario: sim_core.Scenario) -> list[dict[str, Any]]:
    """The scenario's sine disturbance terms: where the Bode plots get their vertical markers."""
    return [{"frequency_rad_s": t.frequency, "where": t.where, "input": WHERE_INPUT[t.where],
             "amplitude": t.amplitude}
            for t in scenario.disturbance.terms() if t.kind == "sine" and t.frequency > 0]


def disturbance_input(scenario: sim_core.Scenario) -> str | None:
    """The input where the scenario's (first) disturbance term enters, or None without one."""
    terms = scenario.disturbance.terms()
    return WHERE_INPUT[terms[0].where] if terms else None


def verdicts(a: Analysis, observed: Mapping[str, ObservedRun]) -> dict[str, LinearView]:
    """Whether the linear view describes each observed lane's run (an unknown lane is the caller's error)."""
    for lane in observed:
        if lane not in a.lanes:
            raise sim_core.ScenarioError(f"observed.{lane}: not a lane of the scenario; lanes: {', '.join(a.lanes)}")
    return {lane: judge(a, lane, o.sat_frac, o.q_min_rad, o.q_max_rad) for lane, o in observed.items()}


def to_data(a: Analysis, views: Mapping[str, LinearView] | None = None) -> dict[str, Any]:
    """The analysis as the API answers it (non-finite numbers as null), with the verdicts on observed runs."""
    lanes = {}
    views = views or {}
    for name, la in a.lanes.items():
        view = views.get(name)
        lanes[name] = {
            "controller": la.controller, "stable": la.stable, "spectral_radius": _num(la.spectral_radius),
            "open_loop_unstable": la.open_loop_unstable,
            "poles": None if la.poles is None or not np.all(np.isfinite(la.poles))
            else [[float(p.real), float(p.imag)] for p in la.poles],
            "margins": {k: _num(v) for k, v in dataclasses.asdict(la.margins).items()},
            "linear_range": {k: _num(v) for k, v in dataclasses.asdict(la.linear_range).items()},
            "linear_view": None if view is None else {"holds": view.holds, "reasons": list(view.reasons),
                                                      "plant_change": _num(view.plant_change)},
            "loop_gain": _bode(la.loop_gain),
            "responses": {i: {o: _bode(fr) for o, fr in outs.items()} for i, outs in la.responses.items()},
            "estimation": {i: _bode(fr) for i, fr in la.estimation.items()},
        }
    return {
        "scenario": a.scenario.to_data(), "ts": a.ts, "omega": [float(w) for w in a.omega_rad_s],
        "units": {"inputs": dict(INPUT_UNITS), "outputs": dict(OUTPUT_UNITS)},
        "operating_point": {k: _num(v) for k, v in dataclasses.asdict(a.operating_point).items()},
        "neglected": list(a.neglected),
        "disturbance_input": disturbance_input(a.scenario), "markers": markers(a.scenario), "lanes": lanes,
    }


def analyze(req: AnalysisRequest, limits: sim_core.Limits) -> AnalysisOut:
    """The request's scenario analysed (CPU-bound: the route calls it off the event loop)."""
    sc = presets.requested(req.preset, req.scenario, req.overrides, limits)
    a = run(sc, req.omega, req.inputs, req.outputs, req.q_rest)
    return AnalysisOut.model_validate(to_data(a, verdicts(a, req.observed or {})))
