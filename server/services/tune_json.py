"""A tune's result as JSON: what ``pm1r tune --json`` prints and ``GET /api/tunes/{id}`` answers, one shape for
both."""

from __future__ import annotations

import math
from typing import Any

from sim_core.tune import QUANTITIES, TuneResult


def num(x: float) -> float | None:
    """A JSON-safe float: None for nan/inf."""
    return x if math.isfinite(x) else None


def result_json(result: TuneResult) -> dict[str, Any]:
    """The result as ``--json`` prints it (non-finite numbers as null)."""
    return {
        "lane": result.lane,
        "objective": result.objective,
        "constraints": [str(c) for c in result.constraints],
        "best": result.best,
        "metrics": {k: num(v) for k, v in result.metrics.items()},
        "units": {k: QUANTITIES[k] for k in result.metrics},
        "evaluations": result.evaluations,
        "budget": result.budget,
        "seed": result.seed,
        "feasible": result.feasible,
        "violation": num(result.violation),
        "at_bound": list(result.at_bound),
        "history": [{"evaluations": h.evaluations, "objective": num(h.objective), "violation": num(h.violation),
                     "feasible": h.feasible} for h in result.history],
    }


__all__ = ["num", "result_json"]
