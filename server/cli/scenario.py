"""The scenario a command line asks for: a preset, then --controller, then --set and --duration."""

from __future__ import annotations

import argparse
from typing import Any

import sim_core


def lane_overrides(preset: str, controllers: str) -> dict[str, Any]:
    """--controller as overrides: remove the preset's lanes not listed, add listed ones it lacks."""
    wanted = [c.strip() for c in controllers.split(",") if c.strip()]
    if not wanted:
        raise sim_core.ScenarioError(f"--controller {controllers!r}: list at least one lane, e.g. adrc,mfc")
    lanes = sim_core.preset(preset).lanes
    out: dict[str, Any] = {f"lanes.{name}": None for name in lanes if name not in wanted}
    out.update({f"lanes.{name}": {"controller": name} for name in wanted if name not in lanes})
    return out


def scenario_from(args: argparse.Namespace) -> sim_core.Scenario:
    """The preset; then --controller; then --set and --duration (which see the added lanes' defaults)."""
    lanes = lane_overrides(args.preset, args.controller) if args.controller is not None else None
    scenario = sim_core.preset(args.preset, overrides=lanes)
    overrides = dict(sim_core.parse_assignment(text) for text in args.sets)
    if args.duration is not None:
        overrides["duration"] = args.duration
    return sim_core.with_overrides(scenario, overrides) if overrides else scenario
