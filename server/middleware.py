"""The app's middleware, configured on the first request from ``app.state.settings`` (the lifespan builds it):
CORS, off (a pass-through) unless PM1R_CORS_ORIGINS names origins, and the request body limit."""

from __future__ import annotations

from starlette.middleware.cors import CORSMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.api.errors import error_response
from server.errors import TooLarge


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
        limit: int = scope["app"].state.settings.max_body_bytes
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
                                   f"max_body_bytes = {limit} (PM1R_MAX_BODY_BYTES)")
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
                await self._refuse(scope, receive, send, f"request body: more than max_body_bytes = {limit} bytes "
                                   "(PM1R_MAX_BODY_BYTES)")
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
