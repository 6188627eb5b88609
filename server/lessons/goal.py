"""A lesson's goal checked on a run's results: pure functions of the lanes' statuses and metrics.

The metrics are sim_core's, over the whole run or, for a goal with a window, recomputed from the signals over
t0 <= t < t1 by ``sim_core.lane_metrics`` (the same sums; over [0, duration) they equal the run's own).
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core

from .model import Condition, Goal

Array = NDArray[np.float64]
COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge, "==": operator.eq, "!=": operator.ne,
}


@dataclass(frozen=True)
class LaneFacts:
    """What a goal can see of one lane: its status (running, completed, diverged) and its metrics."""

    status: str
    metrics: Mapping[str, float | None]


@dataclass(frozen=True)
class Checked:
    """One condition with the value the run gave, the target it was held to and whether it holds."""

    condition: Condition
    value: float | str | None
    target: float | str | None
    met: bool

    def to_data(self) -> dict[str, Any]:
        c = self.condition
        return {"text": c.text, "lane": c.lane, "quantity": c.quantity, "op": c.op, "unit": c.unit,
                "value": self.value, "target": self.target, "met": self.met}


def _number(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None


def _value(lanes: Mapping[str, LaneFacts], lane: str, quantity: str) -> float | str | None:
    facts = lanes.get(lane)
    if facts is None:
        return None
    if quantity == "status":
        return facts.status
    return _number(facts.metrics.get(quantity))


def check(cond: Condition, lanes: Mapping[str, LaneFacts]) -> Checked:
    """The condition on these lanes; a missing or non-finite value (a lane that diverged) never meets it."""
    value = _value(lanes, cond.lane, cond.quantity)
    other = cond.other
    target: float | str | None = _value(lanes, *other) if other is not None else cond.target
    met = value is not None and target is not None and COMPARE[cond.op](value, target)
    return Checked(cond, value, target, bool(met))


def evaluate(goal: Goal, lanes: Mapping[str, LaneFacts]) -> list[Checked]:
    return [check(c, lanes) for c in goal.conditions]


WINDOW_SIGNALS = ("t", "q_ref", "y", "q", "u", "u_cmd", "energy")  # what window_metrics reads of a lane


def window_metrics(signals: Mapping[str, Array], ts: float, settle: float, t0: float | None,
                   t1: float | None) -> dict[str, float]:
    """sim_core's metrics of one lane over t0 <= t < t1, from its recorded signals."""
    energy = signals["energy"]
    return sim_core.lane_metrics(signals["t"], signals["q_ref"], signals["y"], signals["q"], signals["u"],
                                 signals["u_cmd"], energy, ts, settle=settle, t0=t0, t1=t1,
                                 energy_end=float(energy[-1]) if energy.size else None)


def lane_facts(goal: Goal, status: Mapping[str, str], metrics: Mapping[str, Mapping[str, float | None]],
               signals: Mapping[str, Mapping[str, Array]] | None, ts: float, settle: float
               ) -> dict[str, LaneFacts]:
    """The facts the goal needs: the run's metrics, or those over the goal's window from ``signals``."""
    out: dict[str, LaneFacts] = {}
    for lane, st in status.items():
        if goal.windowed:
            sig = (signals or {}).get(lane) or {}
            t = sig.get("t")
            # nothing yet before the window starts: the sums over no sample would read as a perfect score
            started = t is not None and t.size > 0 and t[-1] >= (goal.t0 or 0.0) - 1e-12
            m: Mapping[str, float | None] = window_metrics(sig, ts, settle, goal.t0, goal.t1) if started else {}
        else:
            m = metrics.get(lane, {})
        out[lane] = LaneFacts(st, m)
    return out


def result_facts(goal: Goal, result: sim_core.Result) -> dict[str, LaneFacts]:
    """The facts of a finished simulation (``sim_core.simulate``)."""
    sc = result.scenario
    signals = {n: lane.signals for n, lane in result.lanes.items() if lane.signals is not None}
    return lane_facts(goal, {n: lane.status for n, lane in result.lanes.items()},
                      {n: lane.metrics for n, lane in result.lanes.items()}, signals, sc.ts, sc.settle)
