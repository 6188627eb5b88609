"""What routes depend on: the settings, the store, the run and sweep managers (all on ``app.state``) and the
token.

Every dependency is ``async def``: FastAPI runs a plain ``def`` dependency in its thread pool, a hop to a thread and
back (and a wait for the GIL, which an export in another thread may hold) for each dependency of each request,
``GET /api/health`` included, to read an attribute."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, HTTPException, Request, WebSocket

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


def token_ok(settings: Settings, presented: str | None) -> bool:
    if settings.api_token is None:
        return True
    expected = settings.api_token.get_secret_value()
    return presented is not None and hmac.compare_digest(presented.encode(), expected.encode())


def bearer(header: str | None) -> str | None:
    if header and header[:7].lower() == "bearer ":
        return header[7:].strip()
    return None


async def require_token(request: Request) -> None:
    """With PM1R_API_TOKEN set, a mutating request needs ``Authorization: Bearer <token>``."""
    if not token_ok(settings_of(request), bearer(request.headers.get("authorization"))):
        raise HTTPException(401, "this request needs Authorization: Bearer <PM1R_API_TOKEN>",
                            headers={"WWW-Authenticate": "Bearer"})


def ws_token_ok(ws: WebSocket) -> bool:
    """A stream's token: the Authorization header or the ``token`` query parameter."""
    settings: Settings = ws.app.state.settings
    presented = bearer(ws.headers.get("authorization")) or ws.query_params.get("token")
    return token_ok(settings, presented)


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
ManagerDep = Annotated[RunManager, Depends(get_manager)]
SweepsDep = Annotated[SweepManager, Depends(get_sweeps)]
LessonsDep = Annotated[Library, Depends(get_lessons)]
Authorized = Depends(require_token)
