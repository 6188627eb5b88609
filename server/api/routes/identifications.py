"""POST /api/identifications: the plant fitted to an uploaded record."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from server.api.deps import CallerDep, SettingsDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.models.lab import IdentificationOut, IdentificationRequest
from server.services import identifications
from server.services.analysis import OneInFlight

router = APIRouter(prefix="/identifications", tags=["identifications"], route_class=OffLoopRoute)


@router.post("", response_model=IdentificationOut, name="create_identification", responses=documented(401, 409))
async def create(body: IdentificationRequest, settings: SettingsDep, caller: CallerDep,
                 request: Request) -> IdentificationOut:
    """Fit the plant to a record of applied voltage and measured angle (CSV): its parameters with 95 % intervals,
    the fit on held-out data, the gains it implies and the overrides that apply it. A student has one computed
    at a time: a newer one waits for it, and supersedes (409) one that was waiting."""
    limits = settings.limits
    if not caller.limited:  # the solo user and the teacher: as many at once as they send
        return await run_in_threadpool(identifications.identify_upload, body, limits)
    in_flight: OneInFlight = request.app.state.identifications
    return await in_flight.run(caller.key, lambda: identifications.identify_upload(body, limits), run_in_threadpool)
