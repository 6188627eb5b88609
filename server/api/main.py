"""Every router of the API under /api."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.errors import documented
from server.api.routes import analysis, health, lessons, presets, runs, stream, sweeps

api_router = APIRouter(prefix="/api", responses=documented(400, 413, 422))  # body and validation: any route
api_router.include_router(analysis.router)
api_router.include_router(health.router)
api_router.include_router(lessons.router)
api_router.include_router(presets.router)
api_router.include_router(runs.router)
api_router.include_router(stream.router)
api_router.include_router(sweeps.router)
