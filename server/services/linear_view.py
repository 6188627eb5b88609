"""Whether the linear view of a lane (``sim_core.analysis``) describes a run of it, and why not in words: the
verdict the Analysis panel and the REST answer give beside the loops.

A run is described while its voltage stays off the limit (at most ``LinearRange.sat_frac_limit`` of its
samples) and its controlled output stays within the lane's ``LinearRange``, where gravity's changed slope
alters the plant at the loop's crossover by at most ``LinearRange.plant_change_limit``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_core import Result
from sim_core.analysis import Analysis, plant_change


@dataclass(frozen=True)
class LinearView:
    """Whether the linear view describes one lane's run, and why not in words."""

    lane: str
    holds: bool
    reasons: tuple[str, ...]
    sat_frac: float  # fraction of the samples at the voltage limit [1]
    q_min_rad: float | None  # the run's true controlled output, lowest and highest [rad]
    q_max_rad: float | None
    plant_change: float  # the largest relative change of the plant at the crossover over the run's excursion [1]


def judge(analysis: Analysis, lane: str, sat_frac: float, q_min: float | None = None,
          q_max: float | None = None) -> LinearView:
    """Whether a run of ``lane`` that saturated ``sat_frac`` of its samples and whose true controlled output
    stayed within [``q_min``, ``q_max``] [rad] is described by the linear view (see ``LinearRange``)."""
    band = analysis.lanes[lane].linear_range
    reasons = []
    if sat_frac > band.sat_frac_limit:
        reasons.append(f"the voltage was at its limit {100 * sat_frac:.0f}% of the time (the linear view leaves "
                       "the limit out)")
    change = 0.0
    if q_min is not None and q_max is not None:
        p = analysis.scenario.plant
        theta = np.linspace(q_min, q_max, 201) * p.eta / p.out_gain
        change = float(np.max(plant_change(analysis.scenario, analysis.operating_point, band.crossover_rad_s,
                                           theta)))
    below = q_min is not None and band.q_low_rad is not None and q_min < band.q_low_rad
    above = q_max is not None and band.q_high_rad is not None and q_max > band.q_high_rad
    if below or above:
        low, high = (f"{v:.3g}" if v is not None else "none" for v in (band.q_low_rad, band.q_high_rad))
        reasons.append(f"the output went to {q_min if below else q_max:.3g} rad, outside {low} .. {high} rad "
                       "about the rest point: gravity's slope there changes the plant "
                       f"at the loop's crossover ({band.crossover_rad_s:.3g} rad/s) by {100 * change:.0f}%, more "
                       f"than the {100 * band.plant_change_limit:.0f}% the view allows")
    return LinearView(lane, not reasons, tuple(reasons), sat_frac, q_min, q_max, change)


def linear_view(analysis: Analysis, result: Result) -> dict[str, LinearView]:
    """For each lane of a simulation ``result`` of the analysed scenario (a :class:`sim_core.Result`: metrics,
    and signals for the excursion), whether the analysis describes its run."""
    out = {}
    for name, lane in result.lanes.items():
        q = None if lane.signals is None else np.asarray(lane.signals["q"])
        q = q[np.isfinite(q)] if q is not None else None
        q_min, q_max = (None, None) if q is None or q.size == 0 else (float(q.min()), float(q.max()))
        out[name] = judge(analysis, name, float(lane.metrics["sat_frac"]), q_min, q_max)
    return out
