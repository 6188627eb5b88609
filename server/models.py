"""The public models of the REST API: what requests carry and what responses say."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field


class RunCreate(BaseModel):
    """A new run: a preset (or a full scenario), dotted-path overrides on top, and how to run it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    preset: str | None = Field(None, description="preset to start from (GET /api/presets); default: demo")
    scenario: dict[str, Any] | None = Field(None, description="a full scenario instead of a preset")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, e.g. lanes.adrc.omega")
    mode: Literal["batch", "live"] = Field("batch", description="batch: as fast as possible; live: paced")
    realtime_factor: Annotated[float, Field(gt=0)] = Field(
        1.0, description="live pace: simulated seconds per wall-clock second"
    )


class RunPatch(BaseModel):
    """Changes to a live run, applied at its next sample."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, validated like a new run")
    realtime_factor: Annotated[float | None, Field(gt=0)] = Field(None, description="a new live pace")


class ErrorOut(BaseModel):
    """Every error: one sentence naming what is wrong (the field, its value and the allowed range)."""

    detail: str


class LaneOut(BaseModel):
    controller: str
    status: str = Field(description="running, completed or diverged")
    diverged_at: float | None = Field(None, description="simulated time the state went non-finite [s]")
    metrics: dict[str, float | None] = Field(description="IAE, ISE, ... over the samples so far (units: metrics)")


class EventOut(BaseModel):
    model_config = ConfigDict(extra="allow")

    t: float = Field(description="simulated time the change took effect [s]")
    sample: int = Field(description="index of the first sample simulated with the change")
    # a warning (something that went wrong without failing the run, e.g. a Rerun viewer that is down) comes as
    # an event with a "warning" text and no overrides
    overrides: dict[str, Any] = Field(default_factory=dict, description="the change; none for a warning")


class RunOut(BaseModel):
    """A run: its state, the simulated time reached, per-lane metrics and the changes applied."""

    id: str
    status: str = Field(description="queued, running, paused, completed, stopped, failed, diverged, interrupted")
    mode: str
    preset: str | None
    name: str
    created: str
    started: str | None = None
    finished: str | None = None
    realtime_factor: float | None = None
    t: float = Field(description="simulated time reached [s]")
    duration: float = Field(description="simulated horizon [s]")
    message: str = ""
    worker_pid: int | None = None
    lanes: dict[str, LaneOut] = Field(default_factory=dict)
    events: list[EventOut] = Field(default_factory=list)
    scenario: dict[str, Any] | None = None
    links: dict[str, str] = Field(default_factory=dict)
    event: EventOut | None = Field(None, description="PATCH only: the change as applied")


class RunPage(BaseModel):
    items: list[RunOut]
    total: int
    limit: int
    offset: int


class PresetSummary(BaseModel):
    name: str
    description: str
    default: bool
    duration: float
    lanes: list[str]


class Health(BaseModel):
    status: str
    version: str
    uptime_s: float
    auth: bool
    workers: dict[str, Any]
    store: dict[str, Any]
    limits: dict[str, float | int]
    rerun: dict[str, Any] | None = None
