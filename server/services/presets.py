"""The preset scenarios, as the API lists them."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import sim_core
from server.errors import NotFound
from server.models import PresetSummary


def summaries() -> list[PresetSummary]:
    out = []
    for name in sim_core.PRESETS:
        sc = sim_core.preset(name)
        out.append(PresetSummary(name=name, description=sc.description, default=name == sim_core.DEFAULT_PRESET,
                                 duration=sc.duration, lanes=list(sc.lanes)))
    return out


def scenario(name: str) -> dict[str, Any]:
    try:
        return sim_core.preset(name).to_data()
    except sim_core.UnknownPresetError as exc:
        raise NotFound(str(exc)) from None


def requested(preset: str | None, scenario: Mapping[str, Any] | None, overrides: Mapping[str, Any],
              limits: sim_core.Limits) -> sim_core.Scenario:
    """What a request asks to simulate: a preset (the default one if neither is given) or a full scenario, then
    its overrides; the server's limits apply to the result only (so overrides may bring a preset within them,
    e.g. a shorter duration)."""
    if scenario is not None and preset is not None:
        raise sim_core.ScenarioError("give either preset or scenario, not both")
    base = (sim_core.validate(scenario) if scenario is not None
            else sim_core.preset(sim_core.DEFAULT_PRESET if preset is None else preset))
    return sim_core.with_overrides(base, overrides, limits)
