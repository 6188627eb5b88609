"""WS /api/runs/{id}/stream: batched frames of a run's signals (format in server.services.websocket_stream)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, WebSocket

from server.api.deps import refuse_ws, ws_caller
from server.api.ownership import check_run
from server.errors import Forbidden, NotFound
from server.services import websocket_stream
from server.services.frame_codec import Format
from server.services.runs import RunManager
from server.services.stream_view import ViewError

router = APIRouter(prefix="/runs", tags=["runs"])


@router.websocket("/{run_id}/stream")
async def stream_run(
    ws: WebSocket,
    run_id: str,
    history: bool = False,
    every: Annotated[int, Query(ge=1, le=1_000_000)] = 1,
    lanes: str | None = None,
    signals: str | None = None,
    format: Format = "json",
    px: int | None = None,
    window: float | None = None,
) -> None:
    """Frames of the run as it goes; ``history=true`` first sends everything from t = 0; ``format=binary``
    sends chunks as binary messages; ``px`` and ``window`` (binary): what a chart that wide showing that many
    seconds can show, min and max per pixel column."""
    manager: RunManager = ws.app.state.manager
    found = ws_caller(ws)
    if isinstance(found, tuple):
        await refuse_ws(ws, *found)
        return
    try:
        check_run(ws, found, run_id, change=False)  # (a student: their own runs and the teacher's)
        opts = websocket_stream.options(manager.lanes_of(run_id), history, every, lanes, signals, format, px,
                                        window)
    except ViewError as exc:  # a bad value of the new options: a 422 where the server can answer with one
        await refuse_ws(ws, 422, str(exc), deny=(422,))
        return
    except (NotFound, Forbidden, ValueError) as exc:
        await ws.close(code=1008, reason=str(exc)[:120])  # a close reason has room for 123 bytes
        return
    await ws.accept()
    await websocket_stream.serve(ws, manager, run_id, opts)
