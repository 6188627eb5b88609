"""GET /api/rigs: the rigs this server may drive (PM1R_RIGS) and which are in use."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import CallerDep, ManagerDep
from server.api.errors import documented
from server.models.rigs import RigList, RigOut

router = APIRouter(prefix="/rigs", tags=["rigs"])


@router.get("", response_model=RigList, responses=documented(401))
async def list_rigs(manager: ManagerDep, caller: CallerDep) -> RigList:
    """The rigs a live run may run a lane against (anyone who may start a run), and the run holding each."""
    items = manager.rigs.listing(manager.settings.rigs)
    return RigList(items=[RigOut.model_validate(item) for item in items])
