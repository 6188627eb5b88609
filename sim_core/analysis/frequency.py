"""``analyze``: every lane of a scenario linearised, at the caller's frequencies."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from ..controllers import ADRC, MFC, PD
from ..exceptions import ScenarioError
from ..scenario import Scenario
from .linear_range import _linear_range
from .loops import _build_z, _exogenous, _Loop, _loop_gain, _lumped, _solve
from .margins import MARGIN_GRID, _margins
from .plant import _Plant, _plant, neglected, operating_point
from .poles import UNSTABLE_RATE, _poles
from .types import (
    INPUT_UNITS,
    INPUTS,
    OUTPUT_UNITS,
    OUTPUTS,
    Analysis,
    Array,
    CArray,
    FrequencyResponse,
    LaneAnalysis,
    OperatingPoint,
)

MAX_FREQUENCIES: Final = 10_000


def _check_omega(omega: ArrayLike, ts: float) -> Array:
    w = np.asarray(omega, dtype=np.float64).ravel()
    nyq = math.pi / ts
    if w.size == 0 or w.size > MAX_FREQUENCIES:
        raise ScenarioError(f"omega: {w.size} frequencies; allowed 1 .. {MAX_FREQUENCIES}")
    bad = w[~((w > 0.0) & (w < nyq))] if np.all(np.isfinite(w)) else w[~np.isfinite(w)]
    if bad.size:
        raise ScenarioError(f"omega = {float(bad[0]):g} rad/s: allowed 0 < omega < pi/ts = {nyq:g} rad/s "
                            "(the Nyquist frequency of the samples)")
    return w


def _check_names(names: Sequence[str], allowed: Sequence[str], what: str) -> tuple[str, ...]:
    for n in names:
        if n not in allowed:
            raise ScenarioError(f"{what} = {n!r}: unknown; allowed: {', '.join(allowed)}")
    return tuple(names)



def preload() -> None:
    """Import the linear-systems library (python-control, with SciPy's signal and stats) ahead of the first
    analysis: a few seconds of imports that a service would rather spend at start-up than in a first request."""
    import control  # noqa: F401


DEFAULT_POINTS = 200
MAX_REQUEST_FREQUENCIES: Final = 2000  # in one request: what the REST API and the CLI accept


def default_omega(ts: float, n: int = DEFAULT_POINTS) -> Array:
    """n log-spaced frequencies from 0.1 rad/s to 0.9 of the Nyquist frequency pi/ts [rad/s]."""
    return np.geomspace(0.1, 0.9 * math.pi / ts, n)



def analyze(scenario: Scenario, omega: ArrayLike | None = None, inputs: Sequence[str] = INPUTS,
            outputs: Sequence[str] = OUTPUTS, q_rest: float | None = None) -> Analysis:
    """The linearised sampled-data loop of every lane of ``scenario`` at the frequencies ``omega``.

    Parameters
    ----------
    scenario : a validated scenario; its lanes, plant, T_s and measurement are used.
    omega : frequencies [rad/s], shape (nw,), each in (0, pi / ts); default :func:`default_omega`.
    inputs, outputs : names from :data:`INPUTS` and :data:`OUTPUTS` (``d_hat`` is skipped for PD lanes).
    q_rest : the controlled output's rest angle [rad] to linearise about (default: the plant's start).

    Returns
    -------
    Analysis : per lane, ``responses[input][output]`` (complex, output unit per input unit), the loop gain at
    the plant input with its margins, the closed-loop poles in z and whether the loop is stable, and D_hat/D.
    """
    w = _check_omega(default_omega(scenario.ts) if omega is None else omega, scenario.ts)
    ins = _check_names(inputs, INPUTS, "inputs")
    outs = _check_names(outputs, OUTPUTS, "outputs")
    op = operating_point(scenario, q_rest)
    pl = _plant(scenario, op)
    ts = scenario.ts
    z = np.exp(1j * w * ts)
    lanes: dict[str, LaneAnalysis] = {}
    nyq = math.pi / ts
    grid = np.geomspace(nyq * 1e-6, nyq * 0.9999, MARGIN_GRID)
    exo = [_exogenous(inp, w, z, pl) for inp in ins]
    wx = np.stack([e[0] for e in exo], axis=2)  # (nw, NEXO, n_inputs)
    force = np.stack([e[1] for e in exo], axis=2)  # (nw, 2, n_inputs)
    z_all = np.concatenate([z, np.exp(1j * grid * ts)])
    for name, lane in scenario.lanes.items():
        try:
            lanes[name] = _lane(scenario, op, name, lane, pl, w, z_all, grid, wx, force, ins, outs)
        except np.linalg.LinAlgError:
            raise ScenarioError(f"lanes.{name}: the linearised loop is singular at one of the frequencies (a "
                                "closed-loop pole on the unit circle there); move the frequencies or the gains"
                                ) from None
    return Analysis(scenario, ts, w, op, lanes, neglected(scenario))


def _lane(scenario: Scenario, op: OperatingPoint, name: str, lane: ADRC | MFC | PD, pl: _Plant, w: Array,
          z_all: CArray, grid: Array, wx: CArray, force: CArray, ins: tuple[str, ...],
          outs: tuple[str, ...]) -> LaneAnalysis:
    """One lane: its closed loop at the caller's frequencies, its loop gain there and on ``grid``, its poles."""
    ts = scenario.ts
    nw = w.shape[0]
    both = _build_z(lane, pl, ts, z_all)
    L_all = _loop_gain(both)
    loop = _Loop(both.M[:nw], both.X[:nw], {k: r[:nw] for k, r in both.out.items()}, both.neg)
    v, sol = _solve(loop, wx, force)
    responses: dict[str, dict[str, FrequencyResponse]] = {}
    estimation: dict[str, FrequencyResponse] = {}
    d_true = _lumped(v, lane, pl, wx) if "d_hat" in sol else None
    for j, inp in enumerate(ins):
        responses[inp] = {
            o: FrequencyResponse(inp, o, f"{OUTPUT_UNITS[o]}/{INPUT_UNITS[inp]}", w, sol[o][:, j])
            for o in outs if o in sol
        }
        if d_true is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = sol["d_hat"][:, j] / d_true[:, j]
            estimation[inp] = FrequencyResponse(inp, "d_hat/d", "1", w, ratio)
    (poles, radius, stable), (open_poles, _, _) = _poles(lane, pl, ts)
    n_open = None if open_poles is None else int(np.sum(np.abs(open_poles) > math.exp(UNSTABLE_RATE * ts)))
    margins = _margins(grid, L_all[nw:])
    return LaneAnalysis(
        name, lane.controller, w, responses,
        FrequencyResponse("plant_input", "loop_gain", "V/V", w, L_all[:nw]),
        margins, poles, radius, stable, n_open, _linear_range(scenario, op, lane, margins), estimation)

