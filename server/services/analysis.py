"""The linearised loops of a scenario's lanes (``sim_core.analysis``), as the API and the CLI ask for them."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.errors import Conflict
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


T = TypeVar("T")
SUPERSEDED = ("superseded by a newer analysis of yours: a student has one analysis computed at a time, and of "
              "those sent meanwhile only the newest waits for it")


@dataclass(eq=False)
class _Client:
    waiter: asyncio.Future[None] | None = None  # the one request waiting for this client's analysis to end


class OneInFlight:
    """At most one analysis computing per client (a student, in class mode) and one waiting for it: a newer
    request supersedes the one waiting, which is answered 409 (``SUPERSEDED``). A computation in a thread cannot
    be interrupted, so the newest waits for it, once, and then computes. On the event loop only."""

    def __init__(self, superseded: str = SUPERSEDED) -> None:
        self._busy: dict[str, _Client] = {}  # key -> the client whose analysis is computing
        self._superseded = superseded  # what a superseded request is answered

    def waiting(self, key: str) -> bool:
        client = self._busy.get(key)
        return client is not None and client.waiter is not None

    async def run(self, key: str, compute: Callable[[], T], offload: Callable[[Callable[[], T]], Any]) -> T:
        """``compute`` (through ``offload``, e.g. to a thread) once this client's turn comes; Conflict if a newer
        request of the same client supersedes this one while it waits."""
        client = self._busy.get(key)
        if client is None:
            client = self._busy[key] = _Client()
        else:
            if client.waiter is not None and not client.waiter.done():
                client.waiter.set_exception(Conflict(self._superseded))
            turn: asyncio.Future[None] = asyncio.get_running_loop().create_future()
            client.waiter = turn
            try:
                await turn  # its result: this request's turn (handed over by the one computing, see _done)
            except asyncio.CancelledError:
                if client.waiter is turn:
                    client.waiter = None
                if turn.done() and not turn.cancelled() and turn.exception() is None:
                    self._done(key, client)  # it had been handed the turn: hand it on
                raise
        try:
            result: T = await offload(compute)
            return result
        finally:
            self._done(key, client)

    def _done(self, key: str, client: _Client) -> None:
        waiter, client.waiter = client.waiter, None
        if waiter is not None and not waiter.done():
            waiter.set_result(None)  # the slot goes straight to it: no request in between can take it
        else:
            self._busy.pop(key, None)
