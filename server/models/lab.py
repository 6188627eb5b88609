"""The public models of the lab's part of the REST API: tunes of a lane (``POST /api/tunes``) and the plant
identified from a record (``POST /api/identifications``)."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field


class TuneCreate(BaseModel):
    """A tune of one lane, as for ``pm1r tune``: a preset with overrides, the searched fields and their ranges, the
    objective, the constraints, the budget and the seed."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    preset: str | None = Field(None, description="preset to start from (GET /api/presets); default: demo")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths applied to the preset first")
    lane: str = Field(description="the lane to tune, e.g. adrc")
    params: dict[str, Annotated[list[float], Field(min_length=2, max_length=2)]] = Field(
        description='searched field -> [lo, hi], e.g. {"lanes.adrc.omega": [50, 1500]}; log scale where a range '
        "spans a decade, integer fields take integers")
    objective: str = Field("iae", description="run metric to minimise (iae, ise, itae, tv_u, max_e, ...)")
    constraints: list[str] = Field(default_factory=list, max_length=32,
                                   description='limits, e.g. "tv_u<40", "phase_margin_deg>45"')
    budget: Annotated[int, Field(ge=1)] = Field(500, description="candidate runs in all (<= max_tune_budget)")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="the search's seed: the same seed, the same best")


class TuneBest(BaseModel):
    objective: float | None = Field(description="the best candidate's objective so far")
    violation: float | None = Field(description="its total relative violation of the constraints (0: feasible)")
    feasible: bool


class TuneProgress(BaseModel):
    evaluations: int = Field(description="candidate runs made so far")
    budget: int
    best: TuneBest | None = Field(description="the best so far (none before the first batch)")


class TuneOut(BaseModel):
    """A tune: its request, its state and progress, and its result once completed (``pm1r tune --json``'s)."""

    id: str
    status: str = Field(description="queued, running, completed, failed, cancelled")
    message: str = ""
    created: str
    started: str | None = None
    finished: str | None = None
    elapsed: float | None = Field(None, description="wall-clock seconds spent tuning")
    preset: str | None
    overrides: dict[str, Any]
    lane: str
    params: dict[str, list[float]]
    objective: str
    constraints: list[str]
    budget: int
    seed: int
    progress: TuneProgress
    history: list[dict[str, Any]] = Field(description="the best so far after each batch")
    result: dict[str, Any] | None = Field(None, description="once completed: as pm1r tune --json prints it")
    owner: str | None = None
    owner_name: str | None = None
    links: dict[str, str] = Field(default_factory=dict)


class TunePage(BaseModel):
    items: list[TuneOut]


MAX_IDENTIFICATION_CSV = 64 << 20  # characters; the body limit (PM1R_MAX_BODY_BYTES) is the one that binds


class IdentificationRequest(BaseModel):
    """A record to fit the plant to (CSV text), and the scenario whose structure and starting values to fit."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    csv: Annotated[str, Field(min_length=1, max_length=MAX_IDENTIFICATION_CSV)] = Field(
        description="the record: a header row naming t (or time) [s], u (or v, voltage) [V, applied] and y (or q) "
                    "[rad, measured], one row a sample, evenly spaced; a lane column if it holds several lanes "
                    "(what pm1r run --csv writes)")
    lane: str | None = Field(None, max_length=32, description="the lane of a record with several; default the only")
    preset: str | None = Field(None, description="preset for the structure and starting values; default: demo")
    scenario: dict[str, Any] | None = Field(None, description="a full scenario instead of a preset")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, e.g. plant.output")
    fix: Annotated[dict[str, Annotated[float, Field(ge=-1e6, le=1e6)]], Field(max_length=10)] = Field(
        default_factory=dict, description="plant parameters held, e.g. {\"plant.R\": 2.23}; the fit gives the others")
    holdout: Annotated[float, Field(ge=0.0, le=0.5)] = Field(
        0.3, description="fraction of the record, at its end, kept out of the fit to test it")
    segment_s: Annotated[float, Field(ge=0.01, le=1000.0)] = Field(
        1.0, description="length of the segments fitted each from its own initial state [s]")


class EstimateOut(BaseModel):
    value: float | None = Field(description="the estimate (null if not finite)")
    ci95: list[float | None] = Field(description="its 95 % interval [low, high]")
    unit: str
    held: bool = Field(description="held (by fix), not fitted")


class IdentificationOut(BaseModel):
    """The plant fitted to a record: what ``pm1r identify --json`` prints."""

    parameters: dict[str, EstimateOut] = Field(description="the plant parameters the fitted groups give (plant.J, ...)")
    groups: dict[str, EstimateOut] = Field(description="gain, viscous, coulomb and gravity: what the record tells")
    fixed: dict[str, float] = Field(description="the plant parameters held")
    fit: dict[str, Any] = Field(description="NRMSE fitted and held out, rms residual, samples, segments, ...")
    suggested: dict[str, float | None] = Field(description="the input-gain estimates of the scenario's lanes it "
                                                           "implies")
    overrides: dict[str, float | None] = Field(description="dotted paths that apply the fitted plant and gains to "
                                                           "the scenario (POST /api/runs's overrides)")
