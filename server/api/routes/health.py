"""GET /api/health: version, worker pool, store and limits."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request

import sim_core
from server.api.deps import ManagerDep, SettingsDep, TokenDep
from server.models import Health

router = APIRouter(prefix="/health", tags=["health"])


@router.get("", response_model=Health)
async def health(manager: ManagerDep, settings: SettingsDep, token: TokenDep, request: Request) -> Health:
    """Version, worker pool state, store state, the configured limits and the Rerun viewer, if any."""
    viewer = getattr(request.app.state, "viewer", None)
    rerun = viewer.state() if viewer is not None else ({"grpc": settings.rerun_url} if settings.rerun_url else None)
    return Health(status="ok", version=sim_core.__version__, uptime_s=time.monotonic() - manager.started_at,
                  auth=token.required, workers=manager.health(), store=dict(manager.store.state()),
                  limits=settings.limits_data(), rerun=rerun)
