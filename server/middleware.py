"""The app's middleware, configured on the first request from ``app.state.settings`` (the lifespan builds it):
the browser's guards (security headers, the loopback ``Host``, a WebSocket's ``Origin``), CORS, off (a
pass-through) unless PM1R_CORS_ORIGINS names origins, the request body limit, and each answer's
``Server-Timing``."""

from __future__ import annotations

import time
from collections.abc import Callable

from fastapi.responses import JSONResponse
from starlette.datastructures import Headers, MutableHeaders
from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.access import is_loopback
from server.api.errors import error_response
from server.config import Settings
from server.errors import TooLarge
from server.services.runs.timing import TIMINGS

# self only: the pages load their modules, styles and uPlot from this server and carry no inline script or style
# (styles set from a script through the CSSOM are not inline markup); the charts' PNG export is a blob: and the
# icon a data: image; 'self' in connect-src covers the streams (ws:/wss: of this origin)
CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
       "connect-src 'self'; font-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'self'; "
       "form-action 'self'; frame-ancestors 'self'")
# ReDoc (styled-components) writes its styles as <style> elements: on its page alone, inline styles (never scripts)
CSP_REDOC = CSP.replace("style-src 'self'", "style-src 'self' 'unsafe-inline'")
SECURITY_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"no-referrer"),
    (b"x-frame-options", b"SAMEORIGIN"),  # frame-ancestors for browsers that predate it
)
DEFAULT_PORTS = {"http": "80", "https": "443"}


async def with_headers(app: ASGIApp, scope: Scope, receive: Receive, send: Send,
                       add: Callable[[MutableHeaders], None]) -> None:
    """Call ``app``, letting ``add`` put headers on its answer as it starts."""

    async def sending(message: Message) -> None:
        if message["type"] == "http.response.start":
            add(MutableHeaders(scope=message))
        await send(message)

    await app(scope, receive, sending)


class SecurityHeaders:
    """Every HTTP answer (API, pages, files, errors) carries the Content-Security-Policy, nosniff, the referrer
    policy and the frame guard; a header the app set itself is left as it is."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = (CSP_REDOC if scope.get("path") == "/redoc" else CSP).encode()

        def add(headers: MutableHeaders) -> None:
            for name, value in ((b"content-security-policy", csp), *SECURITY_HEADERS):
                if name.decode() not in headers:
                    headers.append(name.decode(), value.decode())

        await with_headers(self.app, scope, receive, send, add)


TIMING_DESC = {"app": "in the server", "worker": "the live worker's turn"}


class ServerTiming:
    """Every HTTP answer says, in ``Server-Timing``, how long the server took to start it (``app``) and what of
    that it waited for by name (``worker``: a live run's worker applying a command; see
    ``server.services.runs.timing``)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        timings: dict[str, float] = {}
        token = TIMINGS.set(timings)

        def add(headers: MutableHeaders) -> None:
            parts = {"app": (time.perf_counter() - start) * 1000.0, **timings}
            headers.append("server-timing", ", ".join(
                f'{name};dur={ms:.2f};desc="{TIMING_DESC.get(name, name)}"' for name, ms in parts.items()))

        try:
            await with_headers(self.app, scope, receive, send, add)
        finally:
            TIMINGS.reset(token)


def host_name(host_header: str) -> str:
    """The name of a ``Host`` header without its port: ``[::1]:8000`` -> ``[::1]``, ``a:80`` -> ``a``."""
    if host_header.startswith("["):
        return host_header[: host_header.find("]") + 1] if "]" in host_header else host_header
    return host_header.rsplit(":", 1)[0] if host_header.count(":") == 1 else host_header


def origin_of(scheme: str, netloc: str) -> str:
    """``scheme://netloc`` lower-cased, without the scheme's default port (as browsers send an Origin)."""
    scheme, netloc = scheme.lower(), netloc.lower()
    default = DEFAULT_PORTS.get(scheme)
    if default is not None and netloc.endswith(":" + default):
        netloc = netloc[: -len(default) - 1]
    return f"{scheme}://{netloc}"


def own_origins(scope: Scope, settings: Settings) -> set[str]:
    """The origins a page of this server has: the request's ``Host`` with its scheme, plus PM1R_CORS_ORIGINS."""
    host = Headers(scope=scope).get("host", "")
    secure = scope.get("scheme") in ("https", "wss")
    own = {origin_of("https" if secure else "http", host)} if host else set()
    own.update(origin_of(*o.split("://", 1)) if "://" in o else o.lower() for o in settings.cors_origins)
    return own


def misdirected(scope: Scope, settings: Settings) -> str | None:
    """Why a request's ``Host`` is refused, or None: a server on loopback answers loopback names only, so that a
    page elsewhere whose name resolves to 127.0.0.1 (DNS rebinding) cannot reach it."""
    server = scope.get("server")
    if not is_loopback(settings.host) or server is None or not is_loopback(str(server[0])):
        return None
    host = Headers(scope=scope).get("host")
    if host is not None and is_loopback(host_name(host)):
        return None
    return (f"Host {host!r} is not a loopback name: this server listens on {settings.host} (this machine only) and "
            "answers http://127.0.0.1, http://localhost or http://[::1] only (DNS rebinding guard); to share it, "
            "serve with --host")


def foreign_origin(scope: Scope, settings: Settings) -> str | None:
    """Why a WebSocket's ``Origin`` is refused, or None (no Origin, or one of the server's own)."""
    origin = Headers(scope=scope).get("origin")
    if origin is None:
        return None
    if "://" in origin and origin_of(*origin.split("://", 1)) in own_origins(scope, settings):
        return None
    return (f"Origin {origin!r} is not this server's own: a page elsewhere may not open its streams "
            "(PM1R_CORS_ORIGINS names other origins allowed)")


class BrowserGuard:
    """A server on loopback refuses a ``Host`` that is not a loopback name (421, or a refused WebSocket
    handshake); a WebSocket whose ``Origin`` is not the server's own (see ``own_origins``) is refused before it is
    accepted (the handshake answers 403). A WebSocket without an ``Origin`` (a script's) is judged by its token
    alone, further in."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        settings: Settings = scope["app"].state.settings
        status, refused = 421, misdirected(scope, settings)
        if refused is None and scope["type"] == "websocket":
            status, refused = 403, foreign_origin(scope, settings)
        if refused is None:
            await self.app(scope, receive, send)
            return
        response = JSONResponse({"detail": refused}, status_code=status)
        if scope["type"] == "http":
            await response(scope, receive, send)
        elif "websocket.http.response" in scope.get("extensions", {}):  # the handshake answered with the reason
            await send({"type": "websocket.http.response.start", "status": status,
                        "headers": response.raw_headers})
            await send({"type": "websocket.http.response.body", "body": response.body})
        else:  # refused before it is accepted: the handshake answers 403
            await send({"type": "websocket.close", "code": 1008, "reason": refused[:120]})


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


DRAIN_FACTOR = 8  # a refused body of up to 8 times the limit is read (and discarded) before the answer


class BodyLimit:
    """Refuse a request body over ``max_body_bytes`` with 413 before anything parses it: from its Content-Length,
    or, for a body without one (chunked), as soon as what arrived passes the limit; the body of such a request is
    read here first (it is small: at most the limit) and handed on whole.

    A refused body is read and thrown away, up to ``DRAIN_FACTOR`` times the limit, before the 413 is sent and the
    connection closed, as production servers do: a server that closes while a body is still arriving makes its
    kernel reset the connection, and a client that sends its whole body before it reads (Python's urllib) sees
    "connection reset" instead of the 413. A larger body is answered at once (its client may see the reset).
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        settings = scope["app"].state.settings
        # a record to identify the plant from is data, not a request: a larger limit of its own
        record = scope["path"].rstrip("/").endswith("/api/identifications")
        limit: int = settings.max_record_bytes if record else settings.max_body_bytes
        name = "max_record_bytes" if record else "max_body_bytes"
        drain = DRAIN_FACTOR * limit
        declared = next((v for k, v in scope["headers"] if k == b"content-length"), None)
        if declared is not None:
            if declared.isdigit() and int(declared) > limit:
                size = int(declared)
                # a client that waits for "100 Continue" has sent nothing yet (curl does, for large bodies):
                # reading would ask it for the body, so it is answered at once
                waits = any(k == b"expect" and v.lower() == b"100-continue" for k, v in scope["headers"])
                if size <= drain and not waits:
                    await _discard(receive, size)
                await self._refuse(scope, receive, send, f"request body of {size} bytes: larger than "
                                   f"{name} = {limit} (PM1R_{name.upper()})")
                return
            await self.app(scope, receive, send)
            return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client left: let the app see that
                await self.app(scope, _replay([message], receive), send)
                return
            chunk: bytes = message.get("body", b"")
            size += len(chunk)
            more = bool(message.get("more_body", False))
            if size > limit:
                chunks.clear()
                while more and size <= drain:  # the rest of it, thrown away as it comes
                    message = await receive()
                    if message["type"] != "http.request":
                        return  # the client left: nobody to answer
                    size += len(message.get("body", b""))
                    more = bool(message.get("more_body", False))
                await self._refuse(scope, receive, send, f"request body: more than {name} = {limit} bytes "
                                   f"(PM1R_{name.upper()})")
                return
            chunks.append(chunk)
            if not more:
                break
        whole_body: Message = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        await self.app(scope, _replay([whole_body], receive), send)

    @staticmethod
    async def _refuse(scope: Scope, receive: Receive, send: Send, message: str) -> None:
        response = error_response(TooLarge(message))
        response.headers["Connection"] = "close"  # what is left of the body (if any) is not read
        await response(scope, receive, send)


async def _discard(receive: Receive, size: int) -> None:
    """Read ``size`` bytes of body (or until it ends, or the client leaves) and throw them away."""
    got = 0
    while got < size:
        message = await receive()
        if message["type"] != "http.request":
            return
        got += len(message.get("body", b""))
        if not message.get("more_body", False):
            return


def _replay(messages: list[Message], receive: Receive) -> Receive:
    """``receive`` that first returns ``messages``, then whatever comes next (a disconnect)."""
    pending = list(messages)

    async def replay() -> Message:
        if pending:
            return pending.pop(0)
        return await receive()

    return replay
