"""/api/runs: create, list, read, change, pause/resume/stop and delete runs, and read their signals."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, get_args

from fastapi import APIRouter, HTTPException, Query, Request, Response, status
from fastapi.responses import FileResponse, StreamingResponse

from server.api.deps import CallerDep, ManagerDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.api.ownership import ChangesRun, ControlsUnlocked, ReadsRun, RunId
from server.models import RunCreate, RunOut, RunPage, RunPatch
from server.models.rigs import RigRowsOut
from server.services import signal_export as sig
from server.services.bulk import BulkResponse
from server.store import STATUSES

router = APIRouter(prefix="/runs", tags=["runs"], route_class=OffLoopRoute)
CHANGE = documented(401, 403, 404, 409, 503)
READ = documented(401, 403, 404)  # 503: the data directory cannot be written
StatusName = Literal["queued", "running", "paused", "completed", "stopped", "failed", "diverged", "interrupted"]
assert set(get_args(StatusName)) == set(STATUSES)


@router.post("", status_code=status.HTTP_201_CREATED, response_model=RunOut,
             responses=documented(401, 403, 409, 422, 429, 503))
async def create_run(body: RunCreate, manager: ManagerDep, caller: CallerDep, response: Response) -> RunOut:
    """Start a run from a preset (or a full scenario) with overrides, in batch or live mode; the caller owns it."""
    run = await manager.create(body, caller)
    response.headers["Location"] = run.links["self"]
    return run


@router.get("", response_model=RunPage, responses=documented(401))
async def list_runs(
    manager: ManagerDep,
    caller: CallerDep,
    status: StatusName | None = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    offset: Annotated[int, Query(ge=0, le=2**63 - 1)] = 0,  # SQLite's INTEGER
) -> RunPage:
    """The runs the caller may see (a student: their own and the teacher's), newest first, optionally of one
    status."""
    items, total = await manager.list(status, limit, offset, caller.visible_owners())
    return RunPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{run_id}", response_model=RunOut, dependencies=[ReadsRun], responses=READ)
async def get_run(run_id: RunId, manager: ManagerDep) -> RunOut:
    """A run's status, scenario, simulated time reached, per-lane metrics and events."""
    return manager.get(run_id)


@router.patch("/{run_id}", response_model=RunOut, dependencies=[ChangesRun, ControlsUnlocked], responses=CHANGE)
async def patch_run(run_id: RunId, body: RunPatch, manager: ManagerDep) -> RunOut:
    """Change a live run (dotted-path overrides, realtime_factor) from its next sample on."""
    return await manager.patch(run_id, body)


@router.post("/{run_id}/pause", response_model=RunOut, dependencies=[ChangesRun], responses=CHANGE)
async def pause_run(run_id: RunId, manager: ManagerDep, caller: CallerDep) -> RunOut:
    """Pause a live run (a student's, paused by the teacher, waits for them: it is not idle)."""
    return await manager.set_paused(run_id, paused=True, caller=caller)


@router.post("/{run_id}/resume", response_model=RunOut, dependencies=[ChangesRun], responses=CHANGE)
async def resume_run(run_id: RunId, manager: ManagerDep, caller: CallerDep) -> RunOut:
    """Resume a paused live run."""
    return await manager.set_paused(run_id, paused=False, caller=caller)


@router.post("/{run_id}/stop", response_model=RunOut, dependencies=[ChangesRun], responses=CHANGE)
async def stop_run(run_id: RunId, manager: ManagerDep) -> RunOut:
    """Stop a queued or running run; it keeps what it recorded."""
    return await manager.stop(run_id)


@router.delete("/{run_id}", status_code=status.HTTP_204_NO_CONTENT, dependencies=[ChangesRun],
                responses=CHANGE)
async def delete_run(run_id: RunId, manager: ManagerDep) -> Response:
    """Remove a finished run and its files."""
    await manager.delete(run_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/{run_id}/signals", response_model=None, responses={200: {"content": {
    "application/json": {}, "text/csv": {}, "application/vnd.apache.parquet": {}}}, **READ, **documented(429)},
    dependencies=[ReadsRun])
async def get_signals(
    run_id: RunId,
    manager: ManagerDep,
    format: Literal["json", "csv", "parquet"] = "json",
    lanes: Annotated[str | None, Query(description="comma-separated lanes (default: all)")] = None,
    every: Annotated[int, Query(ge=1, le=1_000_000, description="keep samples k with k % every == 0")] = 1,
    t0: Annotated[float | None, Query(description="from this time [s]")] = None,
    t1: Annotated[float | None, Query(description="to this time [s]")] = None,
) -> Response:
    """The recorded signals (the columns of `pm1r run --csv`), for finished and for running runs."""
    recorded = manager.lanes_of(run_id)
    wanted = [x.strip() for x in lanes.split(",") if x.strip()] if lanes else None
    unknown = sorted(set(wanted or ()) - set(recorded))
    if unknown:
        raise HTTPException(422, f"lanes = {','.join(unknown)}: not a lane of this run; lanes: {', '.join(recorded)}")
    # encoded as it is sent, a piece at a time in a thread: a run of any length
    # costs the server a few pieces of memory, and at most max_concurrent_exports are sent at once (else 429)
    export = await manager.export(run_id, format, wanted, every, t0, t1)
    headers = {} if format == "json" else {"Content-Disposition": f'attachment; filename="{run_id}.{format}"'}
    return StreamingResponse(export.sent(), media_type=sig.MEDIA[format], headers=headers)


@router.get("/{run_id}/rig", response_model=RigRowsOut, dependencies=[ReadsRun], responses=READ)
async def get_rig(
    run_id: RunId,
    manager: ManagerDep,
    since: Annotated[int, Query(ge=0, le=2**63 - 1, description="the first sample of the page")] = 0,
) -> RigRowsOut:
    """A rig run's extras per sample from ``since`` (round trip, flags, residual y_rig - y_twin, the rig's
    voltage), at most 5000 samples a page (``next``: where the next one starts), and its summary."""
    return RigRowsOut.model_validate(await manager.rig_rows(run_id, since))


@router.get("/{run_id}/recording.rrd", response_class=FileResponse, dependencies=[ReadsRun], responses={
    200: {"content": {"application/octet-stream": {}}, "description": "the run's Rerun recording"},
    **READ, **documented(429)})
async def get_recording(run_id: RunId, manager: ManagerDep, request: Request,
                        follow: Annotated[bool, Query(description="a running run's recording as it is written, "
                                                                  "until the run ends")] = False) -> Response:
    """The run's Rerun recording (every lane, the arm, a default layout), once the run has ended; with
    ``follow=true``, a running run's too: what is written so far and then the rest as it comes, ending with the
    run (a Rerun viewer shows the run as it goes, that run alone). With the bundled viewer (``pm1r serve --rerun``),
    ``/rerun/?url=<this URL>`` opens it."""
    viewer = getattr(request.app.state, "viewer", None)
    headers = {"Access-Control-Allow-Origin": viewer.web_origin} if viewer is not None else {}
    found = manager.recording_or_tail(run_id) if follow else manager.recording(run_id)
    if isinstance(found, Path):
        return manager.bulk.file(found, "application/octet-stream", headers, filename=f"pm1r-{run_id}.rrd")
    return BulkResponse(found, media_type="application/octet-stream",
                             headers={**headers, "Cache-Control": "no-store"})
