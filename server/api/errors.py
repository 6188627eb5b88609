"""The one place where errors become HTTP statuses: ``{"detail": message}`` with the status below."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

import sim_core
from server.errors import Conflict, LimitReached, NotFound, ServerError, Unauthorized, Unavailable

STATUS: tuple[tuple[type[Exception], int], ...] = (
    (NotFound, 404),
    (Conflict, 409),
    (LimitReached, 429),
    (Unauthorized, 401),
    (Unavailable, 503),
    (sim_core.ScenarioError, 422),  # includes UnknownPresetError when a run names an unknown preset
    (sim_core.RunStateError, 409),
)


def status_of(exc: Exception) -> int:
    return next((code for cls, code in STATUS if isinstance(exc, cls)), 500)


async def _handle(request: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=status_of(exc))


def install(app: FastAPI) -> None:
    for cls in (ServerError, sim_core.Pm1rError):
        app.add_exception_handler(cls, _handle)
