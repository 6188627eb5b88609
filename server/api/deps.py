"""What routes depend on: the settings, the store, the run and sweep managers (all on ``app.state``) and the
caller (who the request's token names, ``server.access.Caller``).

Every dependency is ``async def``: FastAPI runs a plain ``def`` dependency in its thread pool, a hop to a thread and
back (and a wait for the GIL, which an export in another thread may hold) for each dependency of each request,
``GET /api/health`` included, to read an attribute."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket
from fastapi.responses import JSONResponse
from starlette.requests import HTTPConnection

from server.access import SOLO, Caller
from server.api.credentials import Access, BackOff, Tickets
from server.config import Settings
from server.errors import Forbidden
from server.lessons import Library
from server.services.runs import RunManager
from server.services.sweeps import SweepManager
from server.services.tunes import TuneManager
from server.store import Store


def settings_of(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


async def get_settings(request: Request) -> Settings:
    return settings_of(request)


async def get_store(request: Request) -> Store:
    store: Store = request.app.state.store
    return store


async def get_manager(request: Request) -> RunManager:
    manager: RunManager = request.app.state.manager
    return manager


async def get_sweeps(request: Request) -> SweepManager:
    sweeps: SweepManager = request.app.state.sweeps
    return sweeps


async def get_tunes(request: Request) -> TuneManager:
    tunes: TuneManager = request.app.state.tunes
    return tunes


async def get_lessons(request: Request) -> Library:
    lessons: Library = request.app.state.lessons
    return lessons


async def get_tickets(request: Request) -> Tickets:
    tickets: Tickets = request.app.state.tickets
    return tickets


async def get_access(request: Request) -> Access:
    access: Access = request.app.state.access
    return access


def bearer(header: str | None) -> str | None:
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


def client_address(conn: HTTPConnection) -> str:
    return conn.client.host if conn.client is not None else "unknown"


Refusal = tuple[int, str, dict[str, str]]
NEEDS_TOKEN = ("this server is in class mode: send Authorization: Bearer <your token> (a student's comes from "
               "joining the class, POST /api/join; the teacher's is PM1R_TEACHER_TOKEN)")


def identified(conn: HTTPConnection, presented: str | None) -> Caller | Refusal:
    """Whom a request presenting ``presented`` comes from, or why it is refused as (status, message, headers):
    429 while its address is backed off, 401 for a missing or unknown token (an unknown one counts as a failure
    of the address). In solo mode, everyone is the solo user."""
    access: Access = conn.app.state.access
    if not access.class_mode:
        return SOLO
    backoff: BackOff = conn.app.state.backoff
    address = client_address(conn)
    wait = backoff.retry_after(address)
    if wait is not None:
        return 429, backoff.refusal(address, wait), {"Retry-After": str(wait)}
    caller = access.caller(presented)
    if caller is not None:
        return caller
    if presented is not None:
        backoff.failed(address)
        return 401, "this token is not the teacher's nor any student's (a removed student's no longer works): " \
            "join the class again (POST /api/join)", {"WWW-Authenticate": "Bearer"}
    return 401, NEEDS_TOKEN, {"WWW-Authenticate": "Bearer"}


async def current_caller(request: Request) -> Caller:
    """The caller of a request that needs one: in class mode, ``Authorization: Bearer <token>``."""
    found = identified(request, bearer(request.headers.get("authorization")))
    if isinstance(found, Caller):
        return found
    status, message, headers = found
    raise HTTPException(status, message, headers=headers)


async def maybe_caller(request: Request) -> Caller | None:
    """The caller of a request anyone may make (pages, health, presets, lessons): None when anonymous in class
    mode; a wrong token is refused as for any request (and counted)."""
    presented = bearer(request.headers.get("authorization"))
    access: Access = request.app.state.access
    if presented is None and access.class_mode:
        return None
    return await current_caller(request)


async def the_teacher(caller: Annotated[Caller, Depends(current_caller)]) -> Caller:
    if caller.role == "student":
        raise Forbidden("only the teacher may do this (classes, codes and students are the teacher's)")
    return caller


# (a close reason has room for 123 bytes)
TOKEN_IN_URL = ("?token= is refused (a URL ends up in logs): send Authorization: Bearer, or ?ticket= of "
                "POST /api/stream-tickets")
STREAM_NEEDS = "this stream needs Authorization: Bearer <token> or ?ticket= of POST /api/stream-tickets"


def ws_caller(ws: WebSocket) -> Caller | Refusal:
    """A stream's caller: by the Authorization header (a script's), or by a one-time ``ticket`` of
    ``POST /api/stream-tickets`` (the browser's); never by a token in the URL."""
    access: Access = ws.app.state.access
    if not access.class_mode:
        return SOLO
    if "token" in ws.query_params:
        return 401, TOKEN_IN_URL, {}
    ticket = ws.query_params.get("ticket")
    if ticket is None:
        found = identified(ws, bearer(ws.headers.get("authorization")))
        return (401, STREAM_NEEDS, {}) if isinstance(found, tuple) and found[0] == 401 else found
    backoff: BackOff = ws.app.state.backoff
    address = client_address(ws)
    wait = backoff.retry_after(address)  # backed off: 429 before the ticket is looked at
    if wait is not None:
        return 429, backoff.refusal(address, wait), {"Retry-After": str(wait)}
    tickets: Tickets = ws.app.state.tickets
    caller = tickets.redeem(ticket)
    if caller is not None:
        return caller
    backoff.failed(address)
    return 401, "this stream's ticket is unknown, used or expired: get another (POST /api/stream-tickets)", {}


async def refuse_ws(ws: WebSocket, status: int, message: str, headers: dict[str, str] | None = None,
                    deny: tuple[int, ...] = (429,)) -> None:
    """A stream refused before it is accepted: with an HTTP answer of ``status`` where the server can send one
    and ``status`` is one of ``deny`` (a 429's Retry-After, a 422 naming the field), else a 1008 close saying why
    (a close reason has room for 123 bytes)."""
    if status in deny and "websocket.http.response" in ws.scope.get("extensions", {}):
        await ws.send_denial_response(JSONResponse({"detail": message}, status, headers=headers))
    else:
        await ws.close(code=1008, reason=message[:120])


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
ManagerDep = Annotated[RunManager, Depends(get_manager)]
SweepsDep = Annotated[SweepManager, Depends(get_sweeps)]
TunesDep = Annotated[TuneManager, Depends(get_tunes)]
LessonsDep = Annotated[Library, Depends(get_lessons)]
AccessDep = Annotated[Access, Depends(get_access)]
TicketsDep = Annotated[Tickets, Depends(get_tickets)]
CallerDep = Annotated[Caller, Depends(current_caller)]
MaybeCallerDep = Annotated[Caller | None, Depends(maybe_caller)]
TeacherDep = Annotated[Caller, Depends(the_teacher)]
Authorized = Depends(current_caller)
