"""Where a scenario's disturbances enter and at which frequencies: the vertical markers and the default input of
the Bode plots (the Analysis panel, ``pm1r analyze``, the reproduction's figures)."""

from __future__ import annotations

from typing import Any

from sim_core import Scenario
from sim_core.analysis import WHERE_INPUT


def disturbance_markers(scenario: Scenario) -> list[dict[str, Any]]:
    """The scenario's sine disturbance terms (frequency [rad/s], where, input, amplitude): where Bode plots of
    the scenario get their vertical markers."""
    return [{"frequency_rad_s": t.frequency, "where": t.where, "input": WHERE_INPUT[t.where],
             "amplitude": t.amplitude}
            for t in scenario.disturbance.terms() if t.kind == "sine" and t.frequency > 0]


def disturbance_input(scenario: Scenario) -> str | None:
    """The input where the scenario's (first) disturbance term enters, or None without one."""
    terms = scenario.disturbance.terms()
    return WHERE_INPUT[terms[0].where] if terms else None

