"""The linearised loops of a scenario's lanes (``sim_core.analysis``), as the API and the CLI ask for them."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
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
    Analysis,
    FrequencyResponse,
)
from sim_core.analysis import analyze as analyze_loops

from .disturbance_markers import disturbance_input, disturbance_markers
from .linear_view import LinearView, judge


def _finite(values: NDArray[Any]) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def _num(value: float | None) -> float | None:
    """A number JSON can carry: non-finite ones (an overflowed margin) become null."""
    return None if value is None or not math.isfinite(value) else float(value)


def _bode(fr: FrequencyResponse) -> dict[str, list[float | None]]:
    return {"magnitude": _finite(fr.magnitude), "phase_deg": _finite(fr.phase_deg)}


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
        "disturbance_input": disturbance_input(a.scenario), "markers": disturbance_markers(a.scenario), "lanes": lanes,
    }


def analyze(req: AnalysisRequest, limits: sim_core.Limits) -> AnalysisOut:
    """The request's scenario analysed (CPU-bound: the route calls it off the event loop)."""
    sc = presets.requested(req.preset, req.scenario, req.overrides, limits)
    a = analyze_loops(sc, req.omega, req.inputs or INPUTS, req.outputs or OUTPUTS, req.q_rest)
    return AnalysisOut.model_validate(to_data(a, verdicts(a, req.observed or {})))
