"""POST /api/analysis: the lanes' linearised loops in the frequency domain."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from server.api.deps import Authorized, SettingsDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.models import AnalysisOut, AnalysisRequest
from server.services import analysis

router = APIRouter(prefix="/analysis", tags=["analysis"], route_class=OffLoopRoute)


@router.post("", response_model=AnalysisOut, name="compute_analysis", dependencies=[Authorized],
             responses=documented(401))
async def analyze(body: AnalysisRequest, settings: SettingsDep) -> AnalysisOut:
    """Closed-loop responses, loop gain, margins and poles of every lane, linearised about a rest point."""
    return await run_in_threadpool(analysis.analyze, body, settings.limits)
