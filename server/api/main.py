"""Every router of the API under /api, and the operation ids of its schema."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.routing import APIRoute

from server.api.errors import documented
from server.api.routes import (
    analysis,
    classes,
    health,
    identifications,
    lessons,
    presets,
    rigs,
    runs,
    shares,
    stream,
    sweeps,
    tickets,
    tunes,
)

VERBS = {"GET": "get", "POST": "create", "PUT": "replace", "PATCH": "update", "DELETE": "delete"}


def operation_id(route: APIRoute) -> str:
    """``<resource>-<verb>``, what a client generated from the schema names its functions after: the route's tag
    and the words of its name other than the resource (``create_run`` under ``runs``: ``runs-create``,
    ``get_signals``: ``runs-get-signals``); a name that is the resource alone takes its method's verb
    (``health``: ``health-get``)."""
    tag = str(route.tags[0])
    nouns = {tag, tag.removesuffix("s")}
    words = [w for w in route.name.split("_") if w not in nouns] or [VERBS[m] for m in sorted(route.methods or ())]
    return "-".join([tag, *words])


api_router = APIRouter(prefix="/api", responses=documented(400, 413, 422),  # body and validation: any route
                       generate_unique_id_function=operation_id)
api_router.include_router(analysis.router)
api_router.include_router(classes.router)
api_router.include_router(health.router)
api_router.include_router(identifications.router)
api_router.include_router(lessons.router)
api_router.include_router(presets.router)
api_router.include_router(rigs.router)
api_router.include_router(runs.router)
api_router.include_router(shares.router)
api_router.include_router(stream.router)
api_router.include_router(sweeps.router)
api_router.include_router(tickets.router)
api_router.include_router(tunes.router)
