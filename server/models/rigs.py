"""The REST models of rigs: a run's lane against one, its summary and extras, and the rigs a server may drive."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class RigRequest(BaseModel):
    """Run lane ``lane`` of a live run against the rig at ``address`` as well (``<lane>_rig``, beside its twin)."""

    model_config = ConfigDict(extra="forbid", strict=True)

    lane: str = Field(min_length=1, description="the lane whose controller drives the rig (not MFC's exact)")
    address: str = Field(min_length=1, description="udp://HOST:PORT or serial:PATH, one of PM1R_RIGS (GET /api/rigs)")


class RttOut(BaseModel):
    median: float | None = Field(None, description="[s]")
    p99: float | None = Field(None, description="[s]")
    max: float | None = Field(None, description="[s]")


class RigSummaryOut(BaseModel):
    """A rig run's exchange so far: periods the rig reported, deadline misses, losses and round trips."""

    lane: str = Field(description="the simulated lane (its twin); the rig's lane is <lane>_rig")
    address: str
    samples: int = Field(description="periods the rig has reported")
    misses: int = Field(description="periods whose voltage missed the deadline (the rig's watchdog applied 0 V)")
    lost: int = Field(description="samples the rig sent that never arrived")
    garbage: int = Field(description="datagrams or lines that were not the rig protocol")
    rtt_s: RttOut = Field(description="round trip, sample taken to voltage in effect, on the rig's clock [s]")


class RigRowsOut(BaseModel):
    """A page of a rig run's extras per sample (NaN as null), from sample ``k0``; ``next``: the ``since`` of the
    next page (equal to ``n`` when there is no more yet)."""

    k0: int
    next: int
    n: int = Field(description="samples of extras the server has so far")
    lane: str = Field(description="the rig's lane")
    address: str
    t: list[float | None] = Field(description="sample time [s]")
    rtt: list[float | None] = Field(description="round trip of the sample's voltage [s]; null: none came in time")
    flags: list[int | None] = Field(description="the rig's flags for the period (1: watchdog, 2: clamped, 4: overrun)")
    residual: list[float | None] = Field(description="y_rig - y_twin, the rig's angle less the simulated lane's [rad]")
    u_rig: list[float | None] = Field(description="the voltage the rig applied over the period [V]")
    summary: RigSummaryOut


class RigOut(BaseModel):
    address: str
    busy: bool = Field(description="a live run holds it")
    run: str | None = Field(None, description="the run that holds it")


class RigList(BaseModel):
    """The rigs this server may drive (PM1R_RIGS), and which are in use."""

    items: list[RigOut]
