"""/api/runs/{id}/shares and /api/shared/{secret}: a run's recording shared by a link that needs no token, until
it expires (``PM1R_SHARE_LIFETIME_S``, a week by default) or is revoked (``server.services.shares``)."""

from __future__ import annotations

import asyncio
import pathlib
from typing import Annotated
from urllib.parse import quote

from fastapi import APIRouter, HTTPException, Path, Request, Response, status
from fastapi.responses import FileResponse

from server.api.credentials import BackOff
from server.api.deps import CallerDep, ManagerDep, SettingsDep, client_address
from server.api.errors import documented
from server.api.ownership import ChangesRun, RunId
from server.models.classes import ShareOut
from server.services.bulk import BulkResponse
from server.services.shares import Shares
from server.store import ShareRow

router = APIRouter(tags=["shares"])
ShareId = Annotated[str, Path(pattern=r"^[0-9a-f]{8}$", description="share id: 8 hex digits")]
Secret = Annotated[str, Path(min_length=16, max_length=64, pattern=r"^[A-Za-z0-9_-]+$",
                             description="the link's secret")]


def shares_of(request: Request) -> Shares:
    found: Shares = request.app.state.shares
    return found


def share_out(row: ShareRow, request: Request, secret: str | None = None) -> ShareOut:
    """A link as its maker sees it: with its URLs once, when it is made (the server keeps only the digest)."""
    url = viewer_url = None
    if secret is not None:
        url = str(request.url_for("shared_recording", secret=secret))
        if getattr(request.app.state, "viewer", None) is not None:  # the viewer through this server (/rerun/)
            viewer_url = f"{str(request.base_url).rstrip('/')}/rerun/?url={quote(url, safe='')}"
    return ShareOut(id=row.id, run=row.run_id, created=row.created, expires=row.expires, revoked=row.revoked,
                    working=shares_of(request).working(row), url=url, viewer_url=viewer_url)


@router.post("/runs/{run_id}/shares", status_code=status.HTTP_201_CREATED, response_model=ShareOut,
             dependencies=[ChangesRun], responses=documented(401, 403, 404, 429))
async def create_share(run_id: RunId, request: Request, manager: ManagerDep, settings: SettingsDep,
                       caller: CallerDep) -> ShareOut:
    """A link to the run's recording that anyone may open without a token until it expires or is revoked (the
    run's owner or the teacher); a running run's link follows its recording as it is written, until it ends.
    ``url`` (and ``viewer_url``, with the bundled viewer) are given this once."""
    manager.has_recording(run_id)  # 404 saying why there is none (a running run's: followed by the link)
    row, secret = await asyncio.to_thread(shares_of(request).create, run_id, caller.owner, settings.share_lifetime_s,
                                          settings.max_shares_per_run)
    return share_out(row, request, secret)


@router.get("/runs/{run_id}/shares", response_model=list[ShareOut], dependencies=[ChangesRun],
            responses=documented(401, 403, 404))
async def list_shares(run_id: RunId, request: Request, manager: ManagerDep) -> list[ShareOut]:
    """The run's share links, working or not (their URLs are not kept: only their digests)."""
    manager.lanes_of(run_id)  # 404 for no such run
    return [share_out(r, request) for r in shares_of(request).of_run(run_id)]


@router.delete("/runs/{run_id}/shares/{share_id}", status_code=status.HTTP_204_NO_CONTENT,
               dependencies=[ChangesRun], responses=documented(401, 403, 404))
async def revoke_share(run_id: RunId, share_id: ShareId, request: Request) -> Response:
    """The link stops working at once."""
    await asyncio.to_thread(shares_of(request).revoke, run_id, share_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/shared/{secret}/recording.rrd", name="shared_recording", response_class=FileResponse,
            response_model=None, responses={200: {"content": {"application/octet-stream": {}},
                             "description": "the shared run's Rerun recording"}, **documented(404, 429)})
async def shared_recording(secret: Secret, request: Request, manager: ManagerDep) -> Response:
    """The recording a share link opens (anyone with the link, no token; any origin may read it, so any Rerun
    viewer can open it); 404 saying whether the link is unknown, revoked or expired. Links that open nothing count
    towards the address's back-off, as wrong tokens do (then 429)."""
    backoff: BackOff = request.app.state.share_backoff
    address = client_address(request)
    wait = backoff.retry_after(address)
    if wait is not None:
        raise HTTPException(429, backoff.refusal(address, wait), headers={"Retry-After": str(wait)})
    found = shares_of(request).opened(secret)
    if isinstance(found, str):
        backoff.failed(address)
        raise HTTPException(404, found)
    headers = {"Access-Control-Allow-Origin": "*", "Cache-Control": "private, no-store"}
    recording = manager.recording_or_tail(found.run_id)  # a running run's followed until it ends
    if isinstance(recording, pathlib.Path):
        return manager.bulk.file(recording, "application/octet-stream", headers, filename=f"pm1r-{found.run_id}.rrd")
    return BulkResponse(recording, media_type="application/octet-stream", headers=headers)
