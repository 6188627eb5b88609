"""/api/tunes: start, list, follow and cancel tunes of one lane (``pm1r tune`` over REST)."""

from __future__ import annotations

from typing import Any, Literal

from fastapi import APIRouter, Response, status

from server.api.deps import CallerDep, TunesDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.api.ownership import OwnsTune, TuneId
from server.models.lab import TuneCreate, TuneOut, TunePage

router = APIRouter(prefix="/tunes", tags=["tunes"], route_class=OffLoopRoute)
StatusName = Literal["queued", "running", "completed", "failed", "cancelled"]


@router.post("", status_code=status.HTTP_201_CREATED, response_model=TuneOut, responses=documented(401, 409, 429))
async def create_tune(body: TuneCreate, tunes: TunesDep, caller: CallerDep, response: Response) -> dict[str, Any]:
    """Queue a tune of one lane: a preset with overrides, the searched ranges, the objective, the constraints,
    the budget and the seed; the caller owns it."""
    tune = await tunes.create(body, caller)
    response.headers["Location"] = tune["links"]["self"]
    return tune


@router.get("", response_model=TunePage, responses=documented(401))
async def list_tunes(tunes: TunesDep, caller: CallerDep, status: StatusName | None = None) -> dict[str, Any]:
    """The caller's tunes (the teacher's and the solo user's: every one), newest first."""
    return {"items": tunes.list(caller, status)}


@router.get("/{tune_id}", response_model=TuneOut, dependencies=[OwnsTune], responses=documented(401, 403, 404))
async def get_tune(tune_id: TuneId, tunes: TunesDep) -> dict[str, Any]:
    """A tune's request, status, progress (runs made of the budget, the best so far, its history) and result."""
    return await tunes.get(tune_id)


@router.post("/{tune_id}/cancel", response_model=TuneOut, dependencies=[OwnsTune],
             responses=documented(401, 403, 404, 409))
async def cancel_tune(tune_id: TuneId, tunes: TunesDep) -> dict[str, Any]:
    """Cancel a queued or running tune (after the batch it is running; its history is kept)."""
    return await tunes.cancel(tune_id)


@router.delete("/{tune_id}", response_model=TuneOut, dependencies=[OwnsTune],
               responses=documented(401, 403, 404, 409))
async def delete_tune(tune_id: TuneId, tunes: TunesDep) -> dict[str, Any]:
    """The same as ``POST .../cancel``."""
    return await tunes.cancel(tune_id)
