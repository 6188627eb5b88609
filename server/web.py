"""The dashboard: the static files of the web directory at ``/`` and uPlot from its ``node_modules`` at
``/vendor/uplot``; the API's documentation, Swagger UI at ``/docs`` and ReDoc at ``/redoc``, from the same
``node_modules`` (``swagger-ui-dist``, ``redoc``) and two small pages of the web directory, never from a CDN: an
offline classroom has them too, and the pages carry no inline script (the Content-Security-Policy allows none).

The web directory is the setting ``web_dir`` (``PM1R_WEB_DIR``; by default the source checkout's ``web/``, which
an installed wheel does not contain), read from ``app.state.settings`` on the first request because the settings
are built in the lifespan. Mounted after the API routes, so ``/api/...``, ``/docs`` and ``/openapi.json`` win; a
path under ``/api`` that no route knows stays a JSON 404 of the API, whatever its method. A missing web directory
or ``node_modules`` (no ``npm ci`` yet) answers 404 for its files, and the page says so in words.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

from server.api.web_proxy import viewer_file, viewer_root

UPLOT = Path("node_modules") / "uplot" / "dist"
SWAGGER_UI = Path("node_modules") / "swagger-ui-dist"
REDOC = Path("node_modules") / "redoc" / "bundles"
DOC_PAGES = {"/docs": "api-docs.html", "/redoc": "api-redoc.html"}


def dashboard_missing(web_dir: Path) -> str | None:
    """What of the dashboard is missing under ``web_dir``, in words; None if it is all there."""
    if not (web_dir / "index.html").is_file():
        return f"no dashboard at {web_dir} (index.html missing): set PM1R_WEB_DIR to the web/ folder"
    if not (web_dir / UPLOT).is_dir():
        return f"the dashboard at {web_dir} has no {UPLOT}: run `npm ci` in {web_dir}"
    return None


class _SettingsFiles(StaticFiles):
    """StaticFiles under ``settings.web_dir / sub``; a directory that is not there serves nothing (404)."""

    def __init__(self, sub: Path | None = None, html: bool = False) -> None:
        super().__init__(html=html, check_dir=False)
        self._sub = sub
        self._resolved = False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not self._resolved:
            root: Path = scope["app"].state.settings.web_dir
            directory = root / self._sub if self._sub is not None else root
            if directory.is_dir():
                self.directory = directory
                self.all_directories = [directory]
            self._resolved = True
        await super().__call__(scope, receive, send)


class _Dashboard(_SettingsFiles):
    """The web directory at ``/``, leaving ``/api`` to the API: 404 there, never a file or a 405."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        if path == "/api" or path.startswith("/api/"):
            raise HTTPException(status_code=404)
        await super().__call__(scope, receive, send)


async def doc_page(request: Request) -> FileResponse:
    """Swagger UI (``/docs``) or ReDoc (``/redoc``): the web directory's page that loads it from vendor/."""
    web_dir: Path = request.app.state.settings.web_dir
    page = web_dir / DOC_PAGES[request.url.path]
    if not page.is_file():
        raise HTTPException(404, f"no {page.name} in the web directory {web_dir}: set PM1R_WEB_DIR to the web/ "
                            "folder; the schema itself is at /openapi.json")
    return FileResponse(page)


def mount(app: FastAPI) -> None:
    """Serve the dashboard (index.html at ``/``), uPlot under ``/vendor/uplot``, the API's documentation."""
    for path in DOC_PAGES:
        app.add_api_route(path, doc_page, methods=["GET"], include_in_schema=False)
    # the bundled Rerun viewer (pm1r serve --rerun) through this server, before the dashboard's files
    app.add_api_route("/rerun", viewer_root, methods=["GET"], include_in_schema=False)
    app.add_api_route("/rerun/{path:path}", viewer_file, methods=["GET"], include_in_schema=False)
    app.mount("/vendor/uplot", _SettingsFiles(UPLOT), name="uplot")
    app.mount("/vendor/swagger-ui", _SettingsFiles(SWAGGER_UI), name="swagger-ui")
    app.mount("/vendor/redoc", _SettingsFiles(REDOC), name="redoc")
    app.mount("/", _Dashboard(html=True), name="web")
