"""A candidate's linearised loop in figures a constraint can name (``constraints.LOOP_QUANTITIES``), from
``sim_core.analysis.analyze`` at DEFAULT_POINTS frequencies (several times the cost of a run)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..analysis import analyze, default_omega
from ..exceptions import ScenarioError
from ..scenario import Scenario

HF_DECADE = 0.1  # noise_u_hf: the top decade of the frequencies, omega >= 0.1 x the highest


@dataclass(frozen=True)
class LoopFigures:
    """One lane's linearised loop: margins, modulus margin, high-frequency noise-to-voltage gain, stability.

    ``growth_1_s`` is the fastest closed-loop pole's growth rate ln(max |z|) / T_s [1/s] (< 0: stable); NaN
    figures when the loop could not be analysed (singular at a frequency)."""

    gain_margin_db: float  # [dB], inf without a phase crossover
    phase_margin_deg: float  # [deg], inf without a gain crossover
    modulus_margin: float  # [1]
    noise_u_hf: float  # [V/rad]
    stable: bool
    growth_1_s: float

    def as_dict(self) -> dict[str, float]:
        return {"gain_margin_db": self.gain_margin_db, "phase_margin_deg": self.phase_margin_deg,
                "modulus_margin": self.modulus_margin, "noise_u_hf": self.noise_u_hf}


NOT_ANALYSED = LoopFigures(math.nan, math.nan, math.nan, math.nan, False, math.nan)


def loop_figures(scenario: Scenario, lane: str) -> LoopFigures:
    """The figures of ``lane``'s loop in ``scenario`` (linearised about where the plant starts)."""
    omega = default_omega(scenario.ts)
    only = scenario.model_copy(update={"lanes": {lane: scenario.lanes[lane]}})
    try:
        la = analyze(only, omega, inputs=("noise",), outputs=("u",)).lanes[lane]
    except ScenarioError:
        return NOT_ANALYSED
    m = la.margins
    gm = math.inf if m.gain_margin_db is None else m.gain_margin_db
    pm = math.inf if m.phase_margin_deg is None else m.phase_margin_deg
    mod = float(np.min(np.abs(1.0 + la.loop_gain.response)))
    nu = la.response("noise", "u").magnitude
    hf = float(np.max(nu[omega >= HF_DECADE * omega[-1]]))
    radius = la.spectral_radius
    growth = math.nan if radius is None else (math.log(radius) / scenario.ts if radius > 0 else -math.inf)
    return LoopFigures(float(gm), float(pm), mod, hf, la.stable, growth)
