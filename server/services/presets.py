"""The preset scenarios, as the API lists them."""

from __future__ import annotations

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
