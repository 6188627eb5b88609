"""The dashboard: the static files of ``web/`` at ``/`` and uPlot from ``web/node_modules`` at ``/vendor/uplot``.

Mounted after the API routes, so ``/api/...``, ``/docs`` and ``/openapi.json`` win; a path under ``/api`` that no
route knows stays a JSON 404 of the API, whatever its method. A missing ``web/node_modules`` (no ``npm install``
yet) answers 404 for the vendor files, and the page says so in words.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

WEB_DIR = Path(__file__).resolve().parent.parent / "web"


class _Dashboard(StaticFiles):
    """StaticFiles that leaves ``/api`` to the API: 404 there, never a file or a 405."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        if path == "/api" or path.startswith("/api/"):
            raise HTTPException(status_code=404)
        await super().__call__(scope, receive, send)


def mount(app: FastAPI, web_dir: Path = WEB_DIR) -> None:
    """Serve the dashboard from ``web_dir`` (index.html at ``/``) and uPlot under ``/vendor/uplot``."""
    uplot = web_dir / "node_modules" / "uplot" / "dist"
    app.mount("/vendor/uplot", StaticFiles(directory=uplot, check_dir=False), name="uplot")
    app.mount("/", _Dashboard(directory=web_dir, html=True, check_dir=False), name="web")
