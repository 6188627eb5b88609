"""What a sweep is, from its request to its ``Sweep`` and back: the axes and Monte Carlo fields of a
``SweepCreate``, the limits checked from its specification alone, and the spec the index keeps of it."""

from __future__ import annotations

import json
from typing import Any

import sim_core
from server.config import Settings
from server.errors import NotFound
from server.models import AxisSpec, MonteCarloSpec, SweepCreate
from server.services import presets
from server.store import RUN_ID
from sim_core.axes import Axis, axis_size, parse_axis, parse_axis_values, split_axis
from sim_core.monte_carlo import MonteCarloField, parse_monte_carlo, samples_for
from sim_core.sweep import Sweep, count_runs


def check_id(sweep_id: str) -> str:
    if not RUN_ID.match(sweep_id):
        raise NotFound(f"sweep {sweep_id!r}: not a sweep id (16 hex digits)")
    return sweep_id


def _axis(item: str | AxisSpec, i: int) -> Axis:
    if isinstance(item, str):
        return parse_axis(item)
    if item.values is not None:
        if any(x is not None for x in (item.start, item.stop, item.num)):
            raise sim_core.ScenarioError(f"axes[{i}] ({item.path}): give values, or start, stop and num; not both")
        return Axis(item.path, tuple(item.values), "list")
    if item.start is None or item.stop is None or item.num is None:
        raise sim_core.ScenarioError(f"axes[{i}] ({item.path}): give values, or start, stop and num")
    spec = f"{json.dumps(item.start)}:{json.dumps(item.stop)}:{item.num}" + (":log" if item.scale == "log" else "")
    return parse_axis_values(item.path, spec)


def _axis_size(item: str | AxisSpec) -> tuple[str, int]:
    """An axis's path and how many values it has, counted from its specification (nothing is built)."""
    if isinstance(item, str):
        path, spec = split_axis(item)
        return path, axis_size(path, spec)
    if item.values is not None:
        return item.path, len(item.values)
    return item.path, item.num or 0  # start, stop or num missing: _axis says so


def _mc_fields(items: list[str | MonteCarloSpec]) -> int:
    return sum(sum(1 for t in item.split(",") if t.strip()) if isinstance(item, str) else 1 for item in items)


def _monte_carlo(items: list[str | MonteCarloSpec]) -> tuple[MonteCarloField, ...]:
    out: list[MonteCarloField] = []
    for item in items:
        if isinstance(item, str):
            out.extend(parse_monte_carlo(item))
        else:
            out.append(MonteCarloField(item.path, item.distribution, item.mode, item.spread))
    return tuple(out)


def spec_data(sweep: Sweep, preset: str | None, overrides: dict[str, Any]) -> dict[str, Any]:
    """What the index keeps of a sweep: enough to make the same ``Sweep`` again (``sweep_from_spec``)."""
    return {
        "preset": preset, "overrides": overrides, "scenario": sweep.base.to_data(),
        "axes": [{"path": a.path, "values": list(a.values), "kind": a.kind} for a in sweep.axes],
        "monte_carlo": [{"path": m.path, "distribution": m.distribution, "mode": m.mode, "spread": m.spread}
                        for m in sweep.monte_carlo],
        "samples": sweep.samples, "seed": sweep.seed,
    }


def sweep_from_spec(spec: dict[str, Any]) -> Sweep:
    return Sweep(
        sim_core.validate(spec["scenario"]),
        tuple(Axis(a["path"], tuple(a["values"]), a["kind"]) for a in spec["axes"]),
        tuple(MonteCarloField(m["path"], m["distribution"], m["mode"], float(m["spread"]))
              for m in spec["monte_carlo"]),
        samples=int(spec["samples"]), seed=int(spec["seed"]),
    )


def check_size(req: SweepCreate, s: Settings) -> int:
    """Refuse a sweep over the limits from its specification alone, before any axis or draw is built: the
    fields, the runs (each axis's count times the samples) and the axis values (each is validated on its
    own when the sweep is built). Gives the runs counted."""
    n_mc = _mc_fields(req.monte_carlo)
    fields = len(req.axes) + n_mc
    if fields > s.max_sweep_fields:
        raise sim_core.ScenarioError(
            f"axes, monte_carlo: {fields} fields ({len(req.axes)} axes, {n_mc} Monte Carlo); allowed <= "
            f"{s.max_sweep_fields} (server limit max_sweep_fields, PM1R_MAX_SWEEP_FIELDS)")
    sizes = [_axis_size(item) for item in req.axes]
    n_runs = count_runs([n for _, n in sizes], samples_for(req.samples, n_mc), s.max_sweep_runs,
                        "server limit max_sweep_runs, PM1R_MAX_SWEEP_RUNS")
    values = sum(n for _, n in sizes)
    if values > s.max_axis_values:
        each = ", ".join(f"{path} {n}" for path, n in sizes)
        raise sim_core.ScenarioError(
            f"axes: {values} values ({each}): allowed <= {s.max_axis_values} over all the axes of a sweep "
            "(server limit max_axis_values, PM1R_MAX_AXIS_VALUES)")
    return n_runs


def build(req: SweepCreate, s: Settings) -> tuple[Sweep, str | None]:
    """(In a thread: every axis value is validated on its own, a quarter of a millisecond each.)"""
    base = presets.requested(req.preset, req.scenario, req.overrides, s.limits)
    preset = None if req.scenario is not None else (req.preset or sim_core.DEFAULT_PRESET)
    axes = tuple(_axis(item, i) for i, item in enumerate(req.axes))
    mc = _monte_carlo(req.monte_carlo)
    samples = samples_for(req.samples, len(mc))
    return Sweep(base, axes, mc, samples=samples, seed=req.seed, limits=s.limits), preset
