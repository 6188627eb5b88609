"""WS /api/runs/{id}/stream: batched frames of a run's signals (format in server.services.websocket_stream)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, WebSocket

from server.api.deps import ws_token_ok
from server.errors import NotFound
from server.services import websocket_stream
from server.services.frame_codec import Format
from server.services.runs import RunManager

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
) -> None:
    """Frames of the run as it goes; ``history=true`` first sends everything from t = 0; ``format=binary``
    sends chunks as binary messages."""
    manager: RunManager = ws.app.state.manager
    if not ws_token_ok(ws):
        await ws.close(code=1008, reason="this stream needs the API token (?token=... or Authorization: Bearer)")
        return
    try:
        opts = websocket_stream.options(manager.lanes_of(run_id), history, every, lanes, signals, format)
    except (NotFound, ValueError) as exc:
        await ws.close(code=1008, reason=str(exc)[:120])  # a close reason has room for 123 bytes
        return
    await ws.accept()
    await websocket_stream.serve(ws, manager, run_id, opts)
