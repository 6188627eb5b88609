"""WS /api/runs/{id}/stream: batched frames of a run's signals (format in server.services.sessions)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, WebSocket

import sim_core
from server.api.deps import ws_token_ok
from server.services import sessions
from server.services.runs import RunManager
from server.store import RUN_ID

router = APIRouter(prefix="/runs", tags=["runs"])


@router.websocket("/{run_id}/stream")
async def stream_run(
    ws: WebSocket,
    run_id: str,
    history: bool = False,
    every: Annotated[int, Query(ge=1, le=1_000_000)] = 1,
    lanes: str | None = None,
    signals: str | None = None,
) -> None:
    """Frames of the run as it goes; ``history=true`` first sends everything from t = 0."""
    manager: RunManager = ws.app.state.manager
    if not ws_token_ok(ws):
        await ws.close(code=1008, reason="this stream needs the API token (?token=... or Authorization: Bearer)")
        return
    if not RUN_ID.match(run_id) or (run_id not in manager.active and manager.store.get(run_id) is None):
        await ws.close(code=1008, reason=f"no such run: {run_id[:40]!r}")
        return
    names = [s.strip() for s in signals.split(",") if s.strip()] if signals else None
    unknown = [n for n in names or [] if n not in sim_core.SIGNALS]
    if unknown:
        await ws.close(code=1008, reason=f"unknown signals {unknown}; known: {', '.join(sim_core.SIGNALS)}"[:120])
        return
    await ws.accept()
    opts = sessions.StreamOptions(history=history, every=every, signals=names,
                                  lanes=[s.strip() for s in lanes.split(",") if s.strip()] if lanes else None)
    await sessions.serve(ws, manager, run_id, opts)
