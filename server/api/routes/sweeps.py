"""/api/sweeps: start, list, follow, cancel and delete parameter sweeps, and read their tables and grids."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from fastapi import APIRouter, Query, Response, status
from fastapi.responses import StreamingResponse

from server.api.deps import CallerDep, SweepsDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.api.ownership import ChangesSweep, ReadsSweep, SweepId
from server.models import SweepCreate, SweepGrid, SweepOut, SweepPage
from server.services.sweeps import MEDIA
from server.store import SWEEP_STATUSES

router = APIRouter(prefix="/sweeps", tags=["sweeps"], route_class=OffLoopRoute)
StatusName = Literal["queued", "running", "completed", "cancelled", "failed", "interrupted"]
assert set(get_args(StatusName)) == set(SWEEP_STATUSES)


@router.post("", status_code=status.HTTP_201_CREATED, response_model=SweepOut,
             responses=documented(401, 409, 429, 503))
async def create_sweep(body: SweepCreate, sweeps: SweepsDep, caller: CallerDep, response: Response
                       ) -> dict[str, Any]:
    """Queue a sweep: a preset (or a full scenario) with overrides, grid axes and Monte Carlo spreads; the caller
    owns it."""
    sweep = await sweeps.create(body, caller)
    response.headers["Location"] = sweep["links"]["self"]
    return sweep


@router.get("", response_model=SweepPage, responses=documented(401))
async def list_sweeps(
    sweeps: SweepsDep,
    caller: CallerDep,
    status: StatusName | None = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,  # SQLite's INTEGER
) -> dict[str, Any]:
    """The sweeps the caller may see (a student: their own and the teacher's), newest first, optionally of one
    status."""
    items, total = await sweeps.list(status, limit, offset, caller.visible_owners())
    return {"items": items, "total": total, "limit": limit, "offset": offset}


@router.get("/{sweep_id}", response_model=SweepOut, dependencies=[ReadsSweep], responses=documented(401, 403, 404))
async def get_sweep(sweep_id: SweepId, sweeps: SweepsDep) -> dict[str, Any]:
    """A sweep's definition, status and progress (done/total, rate, ETA)."""
    return await sweeps.get(sweep_id)


@router.post("/{sweep_id}/cancel", response_model=SweepOut, dependencies=[ChangesSweep],
             responses=documented(401, 403, 404, 409))
async def cancel_sweep(sweep_id: SweepId, sweeps: SweepsDep) -> dict[str, Any]:
    """Cancel a queued or running sweep (its partial results are not kept)."""
    return await sweeps.cancel(sweep_id)


@router.delete("/{sweep_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[ChangesSweep],
               responses=documented(401, 403, 404, 409))
async def delete_sweep(sweep_id: SweepId, sweeps: SweepsDep) -> Response:
    """Remove a finished sweep and its table."""
    await sweeps.delete(sweep_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{sweep_id}/results", response_model=None, responses={200: {"content": {
    "application/json": {}, "text/csv": {}, "application/vnd.apache.parquet": {}}}, **documented(401, 403, 404, 409)},
    dependencies=[ReadsSweep])
async def get_results(
    sweep_id: SweepId,
    sweeps: SweepsDep,
    format: Literal["json", "csv", "parquet"] = "json",
    limit: Annotated[int | None, Query(ge=1, le=1_000_000, description="JSON: rows of this page (all)")] = None,
    offset: Annotated[int, Query(ge=0, le=2**63 - 1, description="JSON: the page's first row")] = 0,
) -> Response:
    """The table of a completed sweep, or of the runs a cancelled one had done (the others with status
    ``cancelled``): one row per run, the values used and every metric of every lane. JSON pages with ``limit``
    and ``offset`` (``total`` is every row); CSV and Parquet are the whole table."""
    pieces = await sweeps.results(sweep_id, format, limit, offset)
    headers = {} if format == "json" else {"Content-Disposition": f'attachment; filename="sweep-{sweep_id}.{format}"'}
    return StreamingResponse(pieces, media_type=MEDIA[format], headers=headers)


@router.get("/{sweep_id}/grid", response_model=SweepGrid, dependencies=[ReadsSweep],
            responses=documented(401, 403, 404, 409))
async def get_grid(
    sweep_id: SweepId,
    sweeps: SweepsDep,
    lane: Annotated[str | None, Query(description="one lane (default: every lane)")] = None,
    metric: Annotated[str, Query(description="iae, ise, ... (GET /api/presets lists the units)")] = "iae",
) -> dict[str, Any]:
    """One metric per configuration (mean over its samples), shaped like the axes: a heat map or a line."""
    return await sweeps.grid(sweep_id, lane, metric)
