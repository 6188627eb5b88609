"""GET /api/health: version, worker pool, store and limits."""

from __future__ import annotations

import time

from fastapi import APIRouter, Request

import sim_core
from server.api.deps import AccessDep, ManagerDep, MaybeCallerDep, SettingsDep
from server.models import Health

router = APIRouter(prefix="/health", tags=["health"])


@router.get("", response_model=Health, response_model_exclude_none=True)
async def health(manager: ManagerDep, settings: SettingsDep, access: AccessDep, caller: MaybeCallerDep,
                 request: Request) -> Health:
    """Version, the configured limits, and (for the solo user and the teacher only: they name the data directory
    and the worker processes) worker pool state, store state and the Rerun viewer, if any."""
    uptime = time.monotonic() - manager.started_at
    viewer = getattr(request.app.state, "viewer", None)
    web = "/rerun/" if viewer is not None else None  # the viewer through this server: any browser reaches it
    if caller is None or caller.role == "student":
        return Health(status="ok", version=sim_core.__version__, uptime_s=uptime, auth=access.class_mode,
                      mode="class" if access.class_mode else "solo", limits=settings.limits_data(), viewer=web)
    rerun = {**viewer.state(), "web": web, "direct": viewer.web_origin + "/"} if viewer is not None else (
        {"grpc": settings.rerun_url} if settings.rerun_url else None)
    return Health(status="ok", version=sim_core.__version__, uptime_s=uptime, auth=access.class_mode,
                  mode="class" if access.class_mode else "solo", workers=manager.health(),
                  store=dict(manager.store.state()), limits=settings.limits_data(), rerun=rerun, viewer=web)
