"""POST /api/analysis: the lanes' linearised loops in the frequency domain."""

from __future__ import annotations

from fastapi import APIRouter, Request
from starlette.concurrency import run_in_threadpool

from server.api.deps import CallerDep, SettingsDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.models import AnalysisOut, AnalysisRequest
from server.services import analysis

router = APIRouter(prefix="/analysis", tags=["analysis"], route_class=OffLoopRoute)


@router.post("", response_model=AnalysisOut, name="compute_analysis", responses=documented(401, 409))
async def analyze(body: AnalysisRequest, settings: SettingsDep, caller: CallerDep, request: Request) -> AnalysisOut:
    """Closed-loop responses, loop gain, margins and poles of every lane, linearised about a rest point. A
    student has one computed at a time: a newer one waits for it, and supersedes (409) one that was waiting."""
    limits = settings.limits
    if not caller.limited:  # the solo user and the teacher: as many at once as they send
        return await run_in_threadpool(analysis.analyze, body, limits)
    in_flight: analysis.OneInFlight = request.app.state.analyses
    return await in_flight.run(caller.key, lambda: analysis.analyze(body, limits), run_in_threadpool)
