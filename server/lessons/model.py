"""A lesson as data: where it starts, what the student may move, the steps, the goal, hints and a solution.

A lesson file (YAML or JSON) is validated by ``Lesson``; every check that needs the scenario (the controls
exist in it, the goal names its lanes and real metrics, the solution moves only the controls and makes a valid
scenario) runs here, so that a lesson the server lists can be started, checked and solved.

Goal conditions are written as one line each, e.g. ``adrc.iae < 0.1``, ``adrc.sat_frac == 0``,
``adrc.iae < mfc.iae`` or ``mfc.status == completed``: a lane of the lesson's scenario, a metric of
``sim_core.METRICS`` (or ``status``), a comparison and a number (or another lane's metric, or a status).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, PrivateAttr, field_validator, model_validator

import sim_core
from sim_core import apply_overrides, lookup
from sim_core.metrics import METRIC_NAMES
from sim_core.scenario import DEFAULT_LIMITS

LESSON_ID = re.compile(r"^[a-z0-9][a-z0-9-]{0,63}$")
OPS = ("<=", ">=", "==", "!=", "<", ">")
STATUSES = ("completed", "diverged")
CHARTS = ("output", "voltage", "error", "disturbance", "metrics", "arm")
_CONDITION = re.compile(
    r"^\s*(?P<lane>[a-z][a-z0-9_-]*)\.(?P<quantity>[a-z_]+)\s*(?P<op><=|>=|==|!=|<|>)\s*(?P<rhs>\S+)\s*$")
_REF = re.compile(r"^(?P<lane>[a-z][a-z0-9_-]*)\.(?P<quantity>[a-z_]+)$")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Condition(_Strict):
    """One comparison the run's results must satisfy: ``lane.quantity op target``."""

    text: str = Field(description="as written, e.g. 'adrc.iae < 0.1'")
    lane: str = Field(description="a lane of the lesson's scenario")
    quantity: str = Field(description="a metric name of sim_core.METRICS, or 'status'")
    op: Literal["<", "<=", ">", ">=", "==", "!="]
    target: float | str = Field(description="a number, a status (completed, diverged) or another lane's "
                                            "metric as 'lane.metric'")

    @property
    def other(self) -> tuple[str, str] | None:
        """(lane, metric) when the target is another lane's metric."""
        if isinstance(self.target, str) and (m := _REF.match(self.target)):
            return m["lane"], m["quantity"]
        return None

    @property
    def unit(self) -> str:
        return sim_core.UNITS.get(self.quantity, "")

    @classmethod
    def parse(cls, text: str) -> Condition:
        """A condition from its one-line form; ValueError saying what is wrong and what is allowed."""
        m = _CONDITION.match(text)
        if m is None:
            raise ValueError(f"{text!r} is not a condition like 'adrc.iae < 0.1' (lane.metric, one of "
                             f"{' '.join(OPS)}, a number or lane.metric)")
        quantity, op, rhs = m["quantity"], m["op"], m["rhs"]
        if quantity != "status" and quantity not in METRIC_NAMES:
            raise ValueError(f"{text!r}: unknown metric {quantity!r}; known: status, {', '.join(METRIC_NAMES)}")
        target: float | str
        if quantity == "status":
            if op not in ("==", "!="):
                raise ValueError(f"{text!r}: a status is compared with == or !=, not {op}")
            if rhs not in STATUSES:
                raise ValueError(f"{text!r}: unknown status {rhs!r}; known: {', '.join(STATUSES)}")
            target = rhs
        elif (ref := _REF.match(rhs)) is not None:
            if ref["quantity"] not in METRIC_NAMES:
                raise ValueError(f"{text!r}: unknown metric {ref['quantity']!r} on the right; known: "
                                 f"{', '.join(METRIC_NAMES)}")
            target = rhs
        else:
            try:
                target = float(rhs)
            except ValueError:
                raise ValueError(f"{text!r}: {rhs!r} is neither a number nor lane.metric") from None
            if not math.isfinite(target):
                raise ValueError(f"{text!r}: the target must be a finite number")
        return cls(text=text.strip(), lane=m["lane"], quantity=quantity, op=op, target=target)


def _condition(value: Any) -> Any:
    return Condition.parse(value) if isinstance(value, str) else value


class Goal(_Strict):
    """What the run must reach: every condition, on the metrics over t0 <= t < t1 (default: the whole run)."""

    conditions: list[Annotated[Condition, BeforeValidator(_condition)]] = Field(
        min_length=1, max_length=16, description="all must hold, e.g. 'adrc.iae < 0.1'")
    t0: Annotated[float, Field(ge=0.0)] | None = Field(None, description="window start [s]; none: the whole run")
    t1: Annotated[float, Field(gt=0.0)] | None = Field(None, description="window end [s]; none: the run's end")

    @model_validator(mode="after")
    def _window(self) -> Goal:
        if self.t0 is not None and self.t1 is not None and self.t1 <= self.t0:
            raise ValueError(f"t1 = {self.t1} s must be after t0 = {self.t0} s")
        return self

    @property
    def windowed(self) -> bool:
        return self.t0 is not None or self.t1 is not None


class Step(_Strict):
    """One short thing to do: what, which chart to watch, which equation of the paper it shows."""

    text: Annotated[str, Field(min_length=1, max_length=1000)]
    chart: Literal["output", "voltage", "error", "disturbance", "metrics", "arm", "analysis"] | None = Field(
        None, description="the dashboard's chart (or table, or arm, or the Analysis panel) to look at")
    equation: Annotated[str, Field(max_length=200)] | None = Field(
        None, description="the paper's equation it illustrates, e.g. '(23): L = [3ω, 3ω², ω³]'")


class Lesson(_Strict):
    """A guided, checked exercise (the README's Lessons section and docs/lessons.md)."""

    id: str = Field(description="short name in URLs: lowercase letters, digits and dashes")
    title: Annotated[str, Field(min_length=1, max_length=120)]
    teaches: Annotated[str, Field(min_length=1, max_length=400)] = Field(description="what it teaches, one sentence")
    preset: str = Field(description="the preset it starts from (pm1r presets)")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths applied to the preset")
    controls: list[str] = Field(min_length=1, max_length=16,
                                description="dotted paths the student may move; every other control is locked")
    steps: list[Step] = Field(min_length=1, max_length=20)
    goal: Goal
    hints: list[Annotated[str, Field(min_length=1, max_length=1000)]] = Field(
        default_factory=list, max_length=10, description="shown one by one, on request")
    solution: dict[str, Any] = Field(min_length=1, description="overrides of the controls that meet the goal")
    solution_at: Annotated[float, Field(gt=0.0)] | None = Field(
        None, description="apply the solution to the running system at this time [s] (a live retune); none: "
        "from the start")
    closing: Annotated[str, Field(min_length=1, max_length=3000)] = Field(description="what was learned")
    _start: sim_core.Scenario | None = PrivateAttr(None)  # validated once, when the lesson loads

    @field_validator("id")
    @classmethod
    def _id(cls, value: str) -> str:
        if not LESSON_ID.match(value):
            raise ValueError(f"{value!r} must match {LESSON_ID.pattern} (lowercase letters, digits, dashes)")
        return value

    @field_validator("preset")
    @classmethod
    def _preset(cls, value: str) -> str:
        if value not in sim_core.PRESETS:
            raise ValueError(f"unknown preset {value!r}; available: {', '.join(sim_core.PRESETS)}")
        return value

    @model_validator(mode="after")
    def _fits_scenario(self) -> Lesson:
        start = self._start = _scenario(self.preset, self.overrides, "overrides")
        data = start.to_data()
        for path in self.controls:
            _leaf(data, path)
        for path in self.solution:
            if not self.allows(path):
                raise ValueError(f"solution: {path!r} is not one of the controls ({', '.join(self.controls)})")
        _scenario(self.preset, {**self.overrides, **self.solution}, "solution")
        lanes = list(start.lanes)
        for cond in self.goal.conditions:
            for lane in (cond.lane, *((cond.other[0],) if cond.other else ())):
                if lane not in lanes:
                    raise ValueError(f"goal: {cond.text!r} names lane {lane!r}, which the scenario lacks; "
                                     f"lanes: {', '.join(lanes)}")
        for name, t in (("t0", self.goal.t0), ("t1", self.goal.t1)):
            if t is not None and t > start.duration:
                raise ValueError(f"goal.{name} = {t} s is after the scenario's end, duration = {start.duration} s")
        if self.solution_at is not None and self.solution_at >= start.duration:
            raise ValueError(f"solution_at = {self.solution_at} s is not before the end, duration = "
                             f"{start.duration} s")
        return self

    def start(self, limits: sim_core.Limits = DEFAULT_LIMITS) -> sim_core.Scenario:
        """The scenario the student starts from."""
        if self._start is not None and limits == DEFAULT_LIMITS:
            return self._start
        return sim_core.preset(self.preset, self.overrides, limits)

    def solved(self) -> sim_core.Scenario:
        """The scenario with the solution applied from the start."""
        return sim_core.preset(self.preset, {**self.overrides, **self.solution})

    def allows(self, path: str) -> bool:
        """Whether the student may change the field at ``path`` (a control, or a field inside one)."""
        return any(path == c or path.startswith(c + ".") for c in self.controls)

    def locked_changes(self, data: Mapping[str, Any]) -> list[tuple[str, Any, Any]]:
        """(path, lesson's value, run's value) of every field of a scenario's ``data`` that differs from the
        lesson's start where the lesson locks it: a run of another setup does not pass the lesson."""
        start = self.start().to_data()
        return [(p, a, b) for p, a, b in _differences(start, dict(data), "")
                if p not in ("name", "description") and not self.allows(p)]


def _scenario(preset: str, overrides: Mapping[str, Any], field: str) -> sim_core.Scenario:
    try:
        return sim_core.preset(preset, overrides)
    except sim_core.ScenarioError as exc:
        raise ValueError(f"{field}: {exc}") from None


def _differences(a: Any, b: Any, prefix: str) -> list[tuple[str, Any, Any]]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in list(a) + [k for k in b if k not in a]:
            path = f"{prefix}.{key}" if prefix else str(key)
            out += _differences(a.get(key), b.get(key), path)
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True)) for d in _differences(x, y, f"{prefix}.{i}")]
    return [] if a == b else [(prefix, a, b)]


def _leaf(data: Mapping[str, Any], path: str) -> None:
    """That ``path`` names a field of the scenario's data (setting it to its own value is a valid override)."""
    try:
        node = lookup(data, path)
    except sim_core.ScenarioError:
        raise ValueError(f"controls: {path!r} is not a field of the lesson's scenario") from None
    apply_overrides(data, {path: node})
