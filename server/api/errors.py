"""The one place where errors become HTTP statuses: ``{"detail": message}`` with the status below.

Request validation (a body, query or path that does not fit its model) is a 422 like a bad scenario, and its
message is one sentence too: each bad field by its path, the value given and what is allowed.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request, WebSocket
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError, WebSocketRequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

import sim_core
from server.errors import (
    Conflict,
    Forbidden,
    LimitReached,
    NotFound,
    OutOfBounds,
    ServerError,
    TooLarge,
    Unauthorized,
    Unavailable,
)
from server.models import ErrorOut
from sim_core import shown

STATUS: tuple[tuple[type[Exception], int], ...] = (
    (NotFound, 404),
    (Conflict, 409),
    (LimitReached, 429),
    (TooLarge, 413),
    (Unauthorized, 401),
    (Forbidden, 403),
    (OutOfBounds, 422),
    (Unavailable, 503),  # includes StorageError: the data directory cannot be written
    (sim_core.ScenarioError, 422),  # includes UnknownPresetError when a run names an unknown preset
    (sim_core.RunStateError, 409),
)

_MEANING = {
    400: "the body is not JSON text (UTF-8)",
    401: "class mode: a valid token is needed (a student's, from POST /api/join, or the teacher's)",
    403: "another's run or sweep, or what only the teacher may do: the message says whose it is and who may",
    404: "no such run or preset",
    409: "the request does not fit the run's state (e.g. a change to a run that has ended)",
    413: "the request body is larger than the server's limit (PM1R_MAX_BODY_BYTES)",
    422: "the request or scenario is not valid, or beyond a bound of class mode (it can never be accepted): the "
         "message names the field, its value and the allowed range",
    429: "a limit on runs at once or a student's quota is reached, or too many wrong tokens came from this address "
         "(Retry-After): the message names it and its setting",
    503: "the service cannot take the request now (workers cannot start, the data directory cannot be written)",
}


def documented(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` for these error statuses, each an ``ErrorOut``."""
    return {code: {"model": ErrorOut, "description": _MEANING[code]} for code in codes}


def status_of(exc: Exception) -> int:
    return next((code for cls, code in STATUS if isinstance(exc, cls)), 500)


def error_response(exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, status_code=status_of(exc))


def describe(errors: Sequence[Any]) -> str:
    """pydantic's errors of a request as one sentence: ``realtime_factor = nan: Input should be ...; ...``."""
    lines = []
    for err in errors:
        loc = [str(p) for p in err.get("loc", ())]
        where, rest = (loc[0], loc[1:]) if loc else ("body", [])
        if where == "body":
            path = ".".join(rest) or "body"
        else:  # query, path, header, cookie
            path = f"{where} parameter {'.'.join(rest)}"
        kind = err.get("type", "")
        msg = str(err.get("msg", "not valid")).removeprefix("Value error, ")
        if kind == "json_invalid":
            reason = (err.get("ctx") or {}).get("error", "")
            lines.append(f"body: not valid JSON at character {rest[0] if rest else '?'}" + (f" ({reason})"
                                                                                            if reason else ""))
        elif kind == "missing":
            lines.append(f"{path}: required")
        elif kind == "extra_forbidden":
            lines.append(f"{path} = {shown(err.get('input'))}: unknown field")
        else:
            lines.append(f"{path} = {shown(err.get('input'))}: {msg}")
    return "; ".join(lines) or "the request is not valid"


async def _handle(request: Request, exc: Exception) -> JSONResponse:
    return error_response(exc)


async def _invalid_request(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    return JSONResponse({"detail": describe(exc.errors())}, status_code=422)


def parse_failure(exc: BaseException | None) -> str | None:
    """Why a body that FastAPI could not read failed, in words; None if it is not a reason we know."""
    if isinstance(exc, RecursionError):
        return (f"body: nested too deeply to parse (JSON arrays and objects more than about "
                f"{sys.getrecursionlimit()} levels deep); the API's bodies are a few levels deep")
    if isinstance(exc, UnicodeDecodeError):
        return f"body: not UTF-8 text: byte {exc.start} (0x{exc.object[exc.start]:02x}) is not valid UTF-8"
    return None


async def _http_error(request: Request, exc: Exception) -> Response:
    """FastAPI's answer to an HTTPException, except that a body it could not parse says why (FastAPI's own
    400 says only "There was an error parsing the body")."""
    assert isinstance(exc, StarletteHTTPException)
    why = parse_failure(exc.__cause__) if exc.status_code == 400 else None
    if why is not None:
        return JSONResponse({"detail": why}, status_code=400)
    return await http_exception_handler(request, exc)


async def _invalid_stream(ws: WebSocket, exc: Exception) -> None:
    assert isinstance(exc, WebSocketRequestValidationError)
    await ws.close(code=1008, reason=describe(exc.errors())[:120])  # a close reason has room for 123 bytes


def install(app: FastAPI) -> None:
    for cls in (ServerError, sim_core.Pm1rError):
        app.add_exception_handler(cls, _handle)
    app.add_exception_handler(RequestValidationError, _invalid_request)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(WebSocketRequestValidationError, _invalid_stream)
