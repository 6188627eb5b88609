"""A scenario: one validated, serialisable description of a simulation.

Plant, sampling time, solver, horizon, reference, disturbance, measurement and one or more controller *lanes*
simulated in lockstep on identical plants with identical disturbances and noise, as in the paper's figures.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, field_validator, model_validator

from ._errors import scenario_error
from ._model import Model
from ._overrides import apply_overrides
from .controllers import ADRC, MFC, PD, Lane
from .controllers.adrc import euler_omega_limit
from .disturbances import Disturbance, Measurement
from .exceptions import ScenarioError
from .plant import Plant
from .references import Reference

LANE_NAME = re.compile(r"^[a-z][a-z0-9_-]{0,31}$")
SolverName = Literal["ode1", "ode2", "ode3", "ode4", "ode5"]


@dataclass(frozen=True)
class Limits:
    """Bounds the caller may tighten (the server does, from its settings)."""

    max_duration: float = 3600.0
    max_samples: int = 10_000_000
    max_lanes: int = 8


DEFAULT_LIMITS = Limits()


def _default_lanes() -> dict[str, ADRC | MFC | PD]:
    return {"adrc": ADRC(), "mfc": MFC()}


class Scenario(Model):
    """Everything a run needs; every field has a unit and a default."""

    name: Annotated[str, Field(max_length=64)] = Field("custom", description="label")
    description: Annotated[str, Field(max_length=2000)] = Field("", description="what this scenario shows")
    duration: Annotated[float, Field(gt=0.0, le=1e6)] = Field(10.0, description="simulated horizon [s]")
    ts: Annotated[float, Field(gt=0.0, le=10.0)] = Field(0.001, description="sampling time T_s [s]")
    solver: SolverName = Field("ode5", description="fixed-step solver (Simulink names)")
    substeps: Annotated[int, Field(ge=1, le=1000)] = Field(1, description="solver steps per sample")
    settle: Annotated[float, Field(ge=0.0, le=1e6)] = Field(
        1.0, description="max-error metrics ignore t < settle [s]"
    )
    plant: Plant = Field(default_factory=Plant)
    reference: Reference = Field(default_factory=Reference)
    disturbance: Disturbance = Field(default_factory=Disturbance)
    measurement: Measurement = Field(default_factory=Measurement)
    lanes: dict[str, Lane] = Field(
        default_factory=_default_lanes,
        description="controller lanes by name, simulated side by side",
    )

    @field_validator("lanes")
    @classmethod
    def _lane_names(cls, lanes: dict[str, Any]) -> dict[str, Any]:
        if not lanes:
            raise ValueError("at least one lane is needed, e.g. {'adrc': {'controller': 'adrc'}}")
        for name in lanes:
            if not LANE_NAME.match(name):
                raise ValueError(f"lane name {name!r} must match {LANE_NAME.pattern}")
        return lanes

    @model_validator(mode="after")
    def _consistent(self) -> Scenario:
        if self.ts > self.duration:
            raise ValueError(
                f"ts = {self.ts} s is longer than duration = {self.duration} s; allowed: 0 < ts <= duration")
        for name, lane in self.lanes.items():
            if isinstance(lane, ADRC) and lane.discretization == "euler":
                limit = euler_omega_limit(self.ts)
                if lane.omega >= limit:
                    raise ValueError(
                        f"lanes.{name}.omega = {lane.omega} rad/s with ts = {self.ts} s: the forward-Euler "
                        f"ESO is unstable for omega*ts >= 2; the largest stable omega is below {limit:g} "
                        f"rad/s (or use discretization 'zoh')"
                    )
        return self

    @property
    def n_samples(self) -> int:
        """Samples in the horizon: t_n = n ts for n = 0 .. n_samples - 1."""
        return max(1, math.ceil(self.duration / self.ts - 1e-9))

    def to_data(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


def validate(data: Mapping[str, Any] | Scenario, limits: Limits = DEFAULT_LIMITS) -> Scenario:
    """A Scenario from plain data, or ScenarioError naming every bad field, its value and its range."""
    lanes = data.get("lanes") if not isinstance(data, Scenario) else None
    if isinstance(lanes, Mapping) and len(lanes) > limits.max_lanes:  # counted before thousands are validated
        raise ScenarioError(f"lanes: {len(lanes)} lanes, at most {limits.max_lanes} per run")
    try:
        scenario = data if isinstance(data, Scenario) else Scenario.model_validate(dict(data))
    except ValidationError as exc:
        raise scenario_error(exc, Scenario) from None
    if scenario.duration > limits.max_duration:
        raise ScenarioError(
            f"duration = {scenario.duration}: allowed 0 < duration <= {limits.max_duration} s (server limit)"
        )
    if scenario.n_samples > limits.max_samples:
        raise ScenarioError(
            f"duration / ts = {scenario.n_samples} samples: at most {limits.max_samples} samples per run; "
            "raise ts or shorten duration"
        )
    if len(scenario.lanes) > limits.max_lanes:
        raise ScenarioError(f"lanes: {len(scenario.lanes)} lanes, at most {limits.max_lanes} per run")
    return scenario


def with_overrides(
    scenario: Scenario | Mapping[str, Any], overrides: Mapping[str, Any], limits: Limits = DEFAULT_LIMITS
) -> Scenario:
    """The scenario with dotted-path overrides applied, validated again."""
    # the base may exceed the limits the overrides bring it within: only the result must respect them
    base = scenario if isinstance(scenario, Scenario) else validate(scenario)
    return validate(apply_overrides(base.to_data(), overrides), limits)
