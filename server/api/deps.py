"""What routes depend on: the settings, the store, the run and sweep managers (all on ``app.state``) and the
token.

Every dependency is ``async def``: FastAPI runs a plain ``def`` dependency in its thread pool, a hop to a thread and
back (and a wait for the GIL, which an export in another thread may hold) for each dependency of each request,
``GET /api/health`` included, to read an attribute."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket
from starlette.requests import HTTPConnection

from server.api.credentials import BackOff, Tickets, Token
from server.config import Settings
from server.lessons import Library
from server.services.runs import RunManager
from server.services.sweeps import SweepManager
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


async def get_lessons(request: Request) -> Library:
    lessons: Library = request.app.state.lessons
    return lessons


async def get_tickets(request: Request) -> Tickets:
    tickets: Tickets = request.app.state.tickets
    return tickets


async def get_token(request: Request) -> Token:
    token: Token = request.app.state.token
    return token


def bearer(header: str | None) -> str | None:
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


def client_address(conn: HTTPConnection) -> str:
    return conn.client.host if conn.client is not None else "unknown"


def checked(conn: HTTPConnection, presented: str | None) -> tuple[int, str, dict[str, str]] | None:
    """Why a request presenting ``presented`` is refused, as (status, message, headers), or None: 429 while its
    address is backed off, 401 for a missing or wrong token (a wrong one counts as a failure of the address)."""
    token: Token = conn.app.state.token
    backoff: BackOff = conn.app.state.backoff
    address = client_address(conn)
    wait = backoff.retry_after(address) if token.required else None
    if wait is not None:
        return 429, backoff.refusal(address, wait), {"Retry-After": str(wait)}
    if token.accepts(presented):
        return None
    if presented is not None:
        backoff.failed(address)
    return 401, "this request needs Authorization: Bearer <PM1R_API_TOKEN>", {"WWW-Authenticate": "Bearer"}


async def require_token(request: Request) -> None:
    """With PM1R_API_TOKEN set, a mutating request needs ``Authorization: Bearer <token>``."""
    refused = checked(request, bearer(request.headers.get("authorization")))
    if refused is not None:
        status, message, headers = refused
        raise HTTPException(status, message, headers=headers)


# (a close reason has room for 123 bytes)
TOKEN_IN_URL = ("?token= is refused (a URL ends up in logs): send Authorization: Bearer, or ?ticket= of "
                "POST /api/stream-tickets")
STREAM_NEEDS = "this stream needs Authorization: Bearer <PM1R_API_TOKEN> or ?ticket= of POST /api/stream-tickets"


def ws_refusal(ws: WebSocket) -> tuple[int, str, dict[str, str]] | None:
    """A stream's credential: the Authorization header (a script's), or a one-time ``ticket`` of
    ``POST /api/stream-tickets`` (the browser's); never the token in the URL."""
    token: Token = ws.app.state.token
    ticket = ws.query_params.get("ticket")
    if not token.required:
        return None
    if "token" in ws.query_params:
        return 401, TOKEN_IN_URL, {}
    if ticket is None:
        refused = checked(ws, bearer(ws.headers.get("authorization")))
        return (401, STREAM_NEEDS, {}) if refused is not None and refused[0] == 401 else refused
    refused = checked(ws, None)  # backed off: 429 before the ticket is looked at
    if refused is not None and refused[0] == 429:
        return refused
    tickets: Tickets = ws.app.state.tickets
    if tickets.redeem(ticket):
        return None
    backoff: BackOff = ws.app.state.backoff
    backoff.failed(client_address(ws))
    return 401, "this stream's ticket is unknown, used or expired: get another (POST /api/stream-tickets)", {}


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
ManagerDep = Annotated[RunManager, Depends(get_manager)]
SweepsDep = Annotated[SweepManager, Depends(get_sweeps)]
LessonsDep = Annotated[Library, Depends(get_lessons)]
TokenDep = Annotated[Token, Depends(get_token)]
TicketsDep = Annotated[Tickets, Depends(get_tickets)]
Authorized = Depends(require_token)
