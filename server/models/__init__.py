"""The public models of the REST API: what requests carry and what responses say."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from server.models.rigs import RigRequest, RigSummaryOut
from sim_core.analysis import MAX_REQUEST_FREQUENCIES

MIN_REALTIME_FACTOR = 1e-3  # a simulated second per 17 minutes: slower is a paused run, not a pace


class RunCreate(BaseModel):
    """A new run: a preset (or a full scenario), dotted-path overrides on top, and how to run it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    preset: str | None = Field(None, description="preset to start from (GET /api/presets); default: demo")
    scenario: dict[str, Any] | None = Field(None, description="a full scenario instead of a preset")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, e.g. lanes.adrc.omega")
    mode: Literal["batch", "live"] = Field("batch", description="batch: as fast as possible; live: paced")
    # (strict: a JSON number, not a boolean or a string a lax float would take)
    realtime_factor: Annotated[float, Field(ge=MIN_REALTIME_FACTOR, strict=True)] = Field(
        1.0, description="live pace: simulated seconds per wall-clock second"
    )
    rig: RigRequest | None = Field(None, description="run one lane against a rig as well (live, realtime_factor 1)")


class RunPatch(BaseModel):
    """Changes to a live run, applied at its next sample."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, validated like a new run")
    realtime_factor: Annotated[float | None, Field(ge=MIN_REALTIME_FACTOR, strict=True)] = Field(
        None, description="a new live pace")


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


class WaitingOut(BaseModel):
    """Why a queued run has not started yet."""

    reason: str = Field(description="starting the engine, compiling the kernels, waiting for a free batch "
                        "worker, or starting the run")
    since: str = Field(description="when the wait began (UTC, ISO 8601)")
    seconds: float = Field(description="how long it has lasted so far [s]")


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
    saved: bool = Field(False, description="it is in the store with its signals and final state (after a crash "
                        "of the server, as of its last checkpoint): false while it runs, for a moment after it "
                        "ends, and while the data directory cannot be written")
    worker_pid: int | None = None
    waiting: WaitingOut | None = Field(None, description="while queued: why, and since when")
    lanes: dict[str, LaneOut] = Field(default_factory=dict)
    events: list[EventOut] = Field(default_factory=list)
    scenario: dict[str, Any] | None = None
    owner: str | None = Field(None, description='who made it: "teacher", "student:<id>", or none (solo mode)')
    owner_name: str | None = Field(None, description="the owner's name (a student's), or \"the teacher\"")
    links: dict[str, str] = Field(default_factory=dict)
    event: EventOut | None = Field(None, description="PATCH only: the change as applied")
    rig: RigSummaryOut | None = Field(None, description="a run with a lane against a rig: the exchange so far")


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
    auth: bool = Field(description="requests need a token (class mode)")
    mode: Literal["solo", "class"]
    limits: dict[str, float | int]
    workers: dict[str, Any] | None = Field(None, description="solo and the teacher only")
    store: dict[str, Any] | None = Field(None, description="solo and the teacher only")
    rerun: dict[str, Any] | None = None
    viewer: str | None = Field(None, description="the bundled Rerun web viewer on this server's address (/rerun/, "
                               "pm1r serve --rerun), for every caller")


class AxisSpec(BaseModel):
    """A grid axis given as data: listed ``values``, or ``start``, ``stop`` and ``num`` (linear or log)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)  # true is not a seed

    path: str = Field(min_length=1, description="dotted path of the field, e.g. lanes.adrc.omega")
    values: list[Any] | None = Field(None, min_length=1, description="the values, in order")
    start: float | None = Field(None, description="first value of a range")
    stop: float | None = Field(None, description="last value of a range (included)")
    num: Annotated[int | None, Field(ge=2)] = Field(None, description="values in the range")
    scale: Literal["linear", "log"] = Field("linear", description="range spacing")


class MonteCarloSpec(BaseModel):
    """A random spread of one real-valued field: uniform on +-spread or normal with standard deviation spread,
    relative to the base value (rel) or absolute (abs)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)  # true is not a seed

    path: str = Field(min_length=1, description="dotted path, e.g. plant.J")
    distribution: Literal["uniform", "normal"] = "uniform"
    mode: Literal["rel", "abs"] = "rel"
    spread: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(description="s: base (1 +- s) or base +- s")


class SweepCreate(BaseModel):
    """A sweep: a preset (or a full scenario) with overrides, grid axes and Monte Carlo spreads, as for
    ``pm1r sweep``; axes and spreads as the CLI's strings or as data."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)  # true is not a seed

    preset: str | None = Field(None, description="preset to start from (GET /api/presets); default: demo")
    scenario: dict[str, Any] | None = Field(None, description="a full scenario instead of a preset")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths applied to the base first")
    axes: list[str | AxisSpec] = Field(
        default_factory=list, description='e.g. "lanes.adrc.omega=50:600:12" or {"path": ..., "values": [...]}'
    )
    monte_carlo: list[str | MonteCarloSpec] = Field(
        default_factory=list, description='e.g. "plant.J=rel:0.3,plant.f_c=normal:rel:0.5" or structured'
    )
    samples: Annotated[int | None, Field(ge=1)] = Field(
        None, description="Monte Carlo draws per grid point (default 100 with monte_carlo, else 1)"
    )
    seed: Annotated[int, Field(ge=0)] = Field(0, description="Monte Carlo seed: the same seed, the same draws")


class SweepOut(BaseModel):
    """A sweep: its definition, its state and progress, and where its results are."""

    id: str
    status: str = Field(description="queued, running, completed, cancelled, failed, interrupted (cancelled and "
                                    "interrupted keep the results of the runs done, if any: see links)")
    preset: str | None
    name: str
    created: str
    started: str | None = None
    finished: str | None = None
    total: int = Field(description="runs in the sweep")
    done: int = Field(description="runs simulated so far (a cancelled sweep's table has these runs' results)")
    rate: float | None = Field(None, description="runs per second so far (or over the whole sweep)")
    eta: float | None = Field(None, description="seconds left at the current rate")
    elapsed: float | None = Field(None, description="wall-clock seconds spent simulating")
    backend: str = Field(description="where the chunks run")
    message: str = ""
    n_configs: int
    samples: int
    seed: int
    duration: float = Field(description="simulated horizon of each run [s]")
    axes: list[dict[str, Any]]
    monte_carlo: list[dict[str, Any]]
    lanes: dict[str, str] = Field(default_factory=dict, description="lane -> controller, once it has results")
    overrides: dict[str, Any] = Field(default_factory=dict)
    scenario: dict[str, Any] | None = Field(None, description="the base scenario (with the overrides)")
    owner: str | None = Field(None, description='who made it: "teacher", "student:<id>", or none (solo mode)')
    owner_name: str | None = Field(None, description="the owner's name (a student's), or \"the teacher\"")
    links: dict[str, str] = Field(default_factory=dict)


class SweepPage(BaseModel):
    items: list[SweepOut]
    total: int
    limit: int
    offset: int


class GridLane(BaseModel):
    controller: str
    z: Any = Field(description="mean of the metric over each configuration's samples, nested like the axes "
                               "(axis 0 outermost); null where the lane did not complete in every sample")
    low: Any = Field(description="its minimum over the samples, same shape")
    high: Any = Field(description="its maximum over the samples, same shape")
    failed: int = Field(description="configurations with null because the lane diverged, was absent or invalid "
                                    "in a sample")
    cancelled: int = Field(0, description="configurations with null because the sweep was cancelled before "
                                          "running all their samples")


class SweepGrid(BaseModel):
    """What a heat map (two axes) or a line plot (one axis) of one metric needs."""

    metric: str
    unit: str
    samples: int
    axes: list[dict[str, Any]] = Field(description="path, values and kind of each axis, in grid order")
    shape: list[int]
    lanes: dict[str, GridLane]


class LessonSummary(BaseModel):
    id: str
    title: str
    teaches: str = Field(description="what it teaches, in one sentence")
    preset: str
    source: Literal["shipped", "teacher"] = Field(description="shipped with pm1r, or from PM1R_LESSONS_DIR")
    steps: int
    conditions: list[str] = Field(description="the goal, one condition each")


class RefusedLesson(BaseModel):
    file: str
    error: str = Field(description="the file's name, the field and the reason")


class LessonPage(BaseModel):
    items: list[LessonSummary]
    refused: list[RefusedLesson] = Field(description="lesson files that were not loaded, and why")


class LessonOut(BaseModel):
    """A whole lesson, with the full scenario it starts from (``scenario``) and its source."""

    model_config = ConfigDict(extra="allow")

    id: str
    title: str
    teaches: str
    preset: str
    overrides: dict[str, Any]
    controls: list[str] = Field(description="dotted paths the student may move; the rest are locked")
    steps: list[dict[str, Any]]
    goal: dict[str, Any]
    hints: list[str]
    solution: dict[str, Any]
    solution_at: float | None
    closing: str
    source: Literal["shipped", "teacher"]
    scenario: dict[str, Any] = Field(description="the start: the preset with the lesson's overrides")


class LessonCheck(BaseModel):
    """Which run to check the lesson's goal on (and, from a student's page, the step they are on: their progress
    is kept on the server)."""

    model_config = ConfigDict(extra="forbid")

    run: str = Field(pattern=r"^[0-9a-f]{16}$", description="run id (16 hex digits)")
    step: int | None = Field(None, ge=0, le=100, description="the step of the lesson the page shows (0: the first)")


class ConditionOut(BaseModel):
    text: str = Field(description="as the lesson writes it, e.g. 'adrc.iae < 0.1'")
    lane: str
    quantity: str = Field(description="a metric or 'status'")
    op: str
    unit: str
    value: float | str | None = Field(description="the run's value so far (null: none yet, or not finite)")
    target: float | str | None
    met: bool


class SetupDifference(BaseModel):
    path: str
    lesson: Any = Field(description="the lesson's value at the start")
    run: Any = Field(description="the run's value")


class LessonCheckOut(BaseModel):
    """The goal on a run: each condition with its value, target and verdict; ``passed`` once the run is over."""

    lesson: str
    run: str
    status: str = Field(description="the run's status")
    t: float = Field(description="simulated time the run reached [s]")
    t0: float | None = Field(description="the goal's window start [s] (null: the run's start)")
    t1: float = Field(description="the goal's window end [s]: the run must reach it")
    final: bool = Field(description="the run has ended: the values no longer change")
    met: bool = Field(description="every condition holds on the values so far")
    passed: bool = Field(description="final, past t1, the lesson's setup, and every condition met")
    conditions: list[ConditionOut]
    setup: list[SetupDifference] = Field(description="fields the run changed that the lesson locks")
    message: str
# ------------------------------------------------------------------------------------------- analysis

MAX_ANALYSIS_FREQUENCIES = MAX_REQUEST_FREQUENCIES


class ObservedRun(BaseModel):
    """What one lane's run of the scenario did, for the verdict whether the linear view describes it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    sat_frac: Annotated[float, Field(ge=0.0, le=1.0)] = Field(0.0, description="fraction of the samples at the "
                                                                                 "voltage limit (metrics.sat_frac)")
    q_min_rad: Annotated[float, Field(ge=-1e6, le=1e6)] | None = Field(None, description="lowest true output q")
    q_max_rad: Annotated[float, Field(ge=-1e6, le=1e6)] | None = Field(None, description="highest true output q")


class AnalysisRequest(BaseModel):
    """The linearised loops of a scenario's lanes: a preset (or a scenario), overrides, frequencies."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    preset: str | None = Field(None, description="preset to start from (GET /api/presets); default: demo")
    scenario: dict[str, Any] | None = Field(None, description="a full scenario instead of a preset")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths, e.g. lanes.adrc.omega")
    omega: Annotated[list[float], Field(min_length=1, max_length=MAX_ANALYSIS_FREQUENCIES)] | None = Field(
        None, description="frequencies [rad/s], each in (0, pi/ts); default 200 log-spaced from 0.1 rad/s to "
                          "0.9 pi/ts")
    # at most as many names as there are: each one named (again) is computed (again) at every frequency
    inputs: Annotated[list[Literal["reference", "output_disturbance", "input_disturbance", "load_torque", "noise"]],
                      Field(max_length=5)] | None = Field(
        None, description="inputs of the closed-loop responses (at most the 5 there are); default all")
    outputs: Annotated[list[Literal["y", "e", "u", "d_hat"]], Field(max_length=4)] | None = Field(
        None, description="outputs (at most the 4 there are); default all")
    q_rest: Annotated[float, Field(ge=-1e4, le=1e4)] | None = Field(
        None, description="the controlled output's rest angle to linearise about [rad]; default the start")
    observed: dict[str, ObservedRun] | None = Field(
        None, description="per lane, what a run did: each such lane's answer then says in linear_view whether the "
                          "linear view describes it")


class BodeOut(BaseModel):
    magnitude: list[float | None] = Field(description="|H| at each omega (output unit per input unit)")
    phase_deg: list[float | None] = Field(description="phase [deg], unwrapped along omega")


class MarginsOut(BaseModel):
    gain_margin: float | None = Field(description="1/|L| at the phase crossover [1]")
    gain_margin_db: float | None
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None


class LinearRangeOut(BaseModel):
    """Where a run must stay for the lane's linear view to describe it (sim_core.analysis.LinearRange)."""

    q_rest_rad: float = Field(description="the rest point of the controlled output [rad]")
    q_low_rad: float | None = Field(description="lowest output [rad] (null: no bound) within which gravity's slope "
                                                "changes the plant at the crossover by at most plant_change_limit")
    q_high_rad: float | None = Field(description="highest such output [rad] (null: no bound)")
    crossover_rad_s: float | None = Field(description="where the plant's change is weighed: the loop's gain "
                                                      "crossover (null: not finite, gains beyond any sense)")
    plant_change_limit: float = Field(description="the relative change of the plant allowed [1]")
    sat_frac_limit: float = Field(description="the fraction of samples the voltage may spend at its limit [1]")


class LinearViewOut(BaseModel):
    """Whether the linear view describes the observed run (server.services.linear_view.judge)."""

    holds: bool
    reasons: list[str] = Field(description="why not, in words")
    plant_change: float | None = Field(description="largest relative change of the plant at the crossover over "
                                                   "the run's excursion [1]")


class LaneAnalysisOut(BaseModel):
    controller: str
    stable: bool = Field(description="every closed-loop pole inside the unit circle")
    spectral_radius: float | None = Field(description="largest |pole| (null: too many poles to list)")
    open_loop_unstable: int | None = Field(description="loop-gain poles outside the unit circle: with any, the "
                                                       "margins alone do not decide stability")
    poles: list[list[float]] | None = Field(description="closed-loop poles in z as [re, im]")
    margins: MarginsOut
    linear_range: LinearRangeOut
    linear_view: LinearViewOut | None = Field(None, description="the verdict on the observed run (null: none given)")
    loop_gain: BodeOut = Field(description="L at the plant input [V/V]")
    responses: dict[str, dict[str, BodeOut]] = Field(description="responses[input][output]")
    estimation: dict[str, BodeOut] = Field(description="D_hat / D per input (ADRC, MFC)")


class DisturbanceMarker(BaseModel):
    frequency_rad_s: float
    where: str
    input: str = Field(description="the analysis input the term enters at")
    amplitude: float


class AnalysisOut(BaseModel):
    """Every lane's linearised loop at the frequencies asked for."""

    scenario: dict[str, Any]
    ts: float
    omega: list[float]
    units: dict[str, dict[str, str]] = Field(description="units of the inputs and outputs")
    operating_point: dict[str, float | None] = Field(description="the rest point (units in the names)")
    neglected: list[str] = Field(description="what the linear view leaves out")
    disturbance_input: str | None = Field(description="the input where the scenario's disturbance enters")
    markers: list[DisturbanceMarker] = Field(description="the scenario's sine disturbance terms")
    lanes: dict[str, LaneAnalysisOut]


class StreamTicketOut(BaseModel):
    """A one-time ticket for one stream: ``?ticket=`` on ``WS /api/runs/{id}/stream`` within its life."""

    ticket: str = Field(description="random, 192 bits; accepted once")
    expires: datetime = Field(description="when it is no longer accepted (UTC)")


# ------------------------------------------------------------------------------------------- identification
