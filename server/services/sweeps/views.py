"""What the REST answers show of a sweep: its state and progress, and its grids of one metric."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from typing import Any

import sim_core
from server.store import SweepRow
from sim_core.sweep import SweepResult


def _json_safe(value: Any) -> Any:
    """Nested lists of numbers with NaN as None."""
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def sweep_view(row: SweepRow, t0: float | None) -> dict[str, Any]:
    """A sweep as ``GET /api/sweeps/{id}`` shows it; ``t0``: the monotonic start of its simulation, if it is active
    and has started."""
    spec = row.spec
    scenario = spec["scenario"]
    elapsed = row.elapsed
    if t0 is not None and row.status == "running":
        elapsed = time.monotonic() - t0
    rate = row.done / elapsed if elapsed and row.done else None
    eta: float | None = None
    if row.status == "completed":
        eta = 0.0
    elif row.status == "running" and rate:
        eta = (row.total - row.done) / rate
    base = f"/api/sweeps/{row.id}"
    links = {"self": base, "cancel": f"{base}/cancel"}
    if row.results:  # completed, or cancelled after some runs
        links |= {"results": f"{base}/results", "grid": f"{base}/grid"}
    return {
        "id": row.id, "status": row.status, "preset": spec.get("preset"), "name": scenario.get("name", ""),
        "created": row.created, "started": row.started, "finished": row.finished, "total": row.total,
        "done": row.done, "rate": rate, "eta": eta, "elapsed": elapsed, "backend": row.backend,
        "message": row.message, "n_configs": math.prod(len(a["values"]) for a in spec["axes"]),
        "samples": spec["samples"], "seed": spec["seed"], "duration": scenario.get("duration", 0.0),
        "axes": spec["axes"], "monte_carlo": spec["monte_carlo"], "lanes": row.lanes,
        "overrides": spec.get("overrides", {}), "scenario": scenario, "links": links,
    }


def grid_view(row: SweepRow, result: SweepResult, lanes: Iterable[str], metric: str) -> dict[str, Any]:
    """The grids of ``metric`` of each of ``lanes``: the mean over the samples and its spread, per configuration."""
    out: dict[str, Any] = {}
    for name in lanes:
        mean, low, high = result.grid(name, metric)
        out[name] = {"controller": row.lanes[name], "z": _json_safe(mean.tolist()),
                     "low": _json_safe(low.tolist()), "high": _json_safe(high.tolist()),
                     "failed": result.failed_configs(name), "cancelled": result.cancelled_configs(name)}
    return {"metric": metric, "unit": sim_core.UNITS[metric], "samples": row.spec["samples"],
            "axes": row.spec["axes"], "shape": list(result.sweep.shape), "lanes": out}
