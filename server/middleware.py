"""CORS from the settings the lifespan built: off (a pass-through) unless PM1R_CORS_ORIGINS names origins."""

from __future__ import annotations

from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Receive, Scope, Send


class SettingsCORS:
    """Starlette's CORSMiddleware, configured on the first request from ``app.state.settings``."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._inner: ASGIApp | None = None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if self._inner is None:
            origins = list(scope["app"].state.settings.cors_origins)
            self._inner = (CORSMiddleware(self.app, allow_origins=origins, allow_methods=["*"], allow_headers=["*"])
                           if origins else self.app)
        await self._inner(scope, receive, send)
