"""The API's route class: a large body is parsed and validated, and an answer validated and encoded, in a thread.

FastAPI does both on the event loop: ``json.loads`` of the body, pydantic's validation of it against the route's
model, and, for an ``async def`` route, the validation of its answer against ``response_model`` and the encoding
to JSON. A megabyte of body, or an answer of thousands of items, holds the loop for tens of milliseconds while
every other client waits. ``OffLoopRoute`` does the same steps with FastAPI's own objects (the route's body field
and response field, with its options), in a thread, so the answers and the errors are the ones FastAPI gives.

It does so through what FastAPI lets a route class change (its documented ``get_route_handler`` and a ``Request`` of
its own) and the route's public fields, never through a private attribute of FastAPI or Starlette: the route hands
FastAPI a ``Request`` whose ``json()`` is the body already parsed and validated.
"""

from __future__ import annotations

import asyncio
import email.message
import functools
import inspect
import json
from collections.abc import AsyncGenerator, Callable, Coroutine
from typing import Any

from fastapi import HTTPException, Request, Response, params
from fastapi.datastructures import DefaultPlaceholder
from fastapi.exceptions import RequestValidationError, ResponseValidationError
from fastapi.routing import APIRoute
from starlette.types import Receive, Scope, Send

BODY_IN_THREAD = 64 * 1024  # bytes: a smaller body is parsed and validated on the loop (well under a millisecond)


class OffLoopRoute(APIRoute):
    """An ``APIRoute`` whose large JSON body is parsed and validated in a thread, and whose answer (an ``async
    def`` route's, with a ``response_model``) is validated and encoded in a thread."""

    def __init__(self, path: str, endpoint: Callable[..., Any], **kwargs: Any) -> None:
        if inspect.iscoroutinefunction(endpoint):
            endpoint = self._answered_in_thread(endpoint)
        super().__init__(path, endpoint, **kwargs)

    def _answered_in_thread(self, endpoint: Callable[..., Coroutine[Any, Any, Any]]
                            ) -> Callable[..., Coroutine[Any, Any, Any]]:
        @functools.wraps(endpoint)  # FastAPI reads the parameters and the name through __wrapped__
        async def answered(*args: Any, **kwargs: Any) -> Any:
            content = await endpoint(*args, **kwargs)
            field = self.response_field
            if isinstance(content, Response) or field is None or not isinstance(self.response_class,
                                                                                  DefaultPlaceholder):
                return content  # FastAPI's own way: a Response as it is, jsonable_encoder without a model
            body = await asyncio.to_thread(self._encode, content)
            # what FastAPI does with the answer of a route: its status code unless the route set one on the
            # Response it was given, whose headers (Location) it adds
            given = next((v for v in kwargs.values() if isinstance(v, Response)), None)
            status = given.status_code if given is not None and given.status_code else self.status_code
            response = Response(body, status_code=status or 200, media_type="application/json")
            if given is not None:
                response.headers.raw.extend(given.headers.raw)
            return response

        return answered

    def _encode(self, content: Any) -> bytes:
        """The answer validated against the route's response model and encoded as FastAPI would (its fast path:
        pydantic's ``dump_json``)."""
        field = self.response_field
        assert field is not None
        value, errors = field.validate(content, {}, loc=("response",))
        if errors:
            raise ResponseValidationError(errors=errors, body=content)
        body: bytes = field.serialize_json(
            value, include=self.response_model_include, exclude=self.response_model_exclude,
            by_alias=self.response_model_by_alias, exclude_unset=self.response_model_exclude_unset,
            exclude_defaults=self.response_model_exclude_defaults, exclude_none=self.response_model_exclude_none)
        return body

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        if not _whole_body(self):
            return handler

        async def route(request: Request) -> Response:
            body = await request.body()  # (read whole by BodyLimit; a Request keeps it)
            if len(body) > BODY_IN_THREAD and _is_json(request):
                # FastAPI then takes the body as parsed and validates the model instance again: pydantic returns
                # an instance of the model as it is, at once
                request = Parsed(request, body, await asyncio.to_thread(self._parse, body))
            return await handler(request)

        return route

    def _parse(self, body: bytes) -> Any:
        """The body parsed and validated with the route's body field, or the errors FastAPI would raise."""
        field = self.body_field
        assert field is not None
        try:
            data = json.loads(body)
        except json.JSONDecodeError as exc:  # as FastAPI words it
            raise RequestValidationError([{"type": "json_invalid", "loc": ("body", exc.pos), "msg":
                                           "JSON decode error", "input": {}, "ctx": {"error": exc.msg}}],
                                         body=exc.doc) from exc
        except Exception as exc:  # RecursionError, UnicodeDecodeError: server.api.errors says which
            raise HTTPException(status_code=400, detail="There was an error parsing the body") from exc
        value, errors = field.validate(data, {}, loc=("body",))
        if errors:
            raise RequestValidationError(errors, body=data)
        return value


class Parsed(Request):
    """A request whose body has been read and parsed already: FastAPI's ``await request.body()`` and ``await
    request.json()`` get those (a ``Request`` of its own, as FastAPI's guide to custom route classes does; it has no
    send channel, which only an HTTP/2 server push would use)."""

    def __init__(self, request: Request, body: bytes, parsed: Any) -> None:
        super().__init__(request.scope, request.receive)
        self.parsed_body = body
        self.parsed_json = parsed

    async def stream(self) -> AsyncGenerator[bytes, None]:
        yield self.parsed_body
        yield b""

    async def body(self) -> bytes:
        return self.parsed_body

    async def json(self) -> Any:
        return self.parsed_json


def _whole_body(route: APIRoute) -> bool:
    """Whether the route's JSON body is its one body parameter, whole: FastAPI's body field is then that parameter's
    own field, and FastAPI validates the whole body with it (else it is a model of several parameters, or of one
    embedded under its name, whose fields FastAPI takes one by one out of the body)."""
    field = route.body_field
    return (field is not None and not isinstance(field.field_info, params.Form)
            and any(p is field for p in route.dependant.body_params))


class Pieces(Response):
    """An answer already encoded in pieces, sent one after another under the Content-Length of them all: the loop
    hands the server one piece at a time, and nothing copies the whole answer (tens of megabytes) into one."""

    def __init__(self, pieces: list[bytes], status_code: int = 200, headers: dict[str, str] | None = None,
                 media_type: str | None = None) -> None:
        self.pieces = pieces
        super().__init__(b"", status_code, headers, media_type)
        self.headers["content-length"] = str(sum(len(p) for p in pieces))

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await send({"type": "http.response.start", "status": self.status_code, "headers": self.raw_headers})
        last = len(self.pieces) - 1
        for k, piece in enumerate(self.pieces):
            await send({"type": "http.response.body", "body": piece, "more_body": k < last})
        if not self.pieces:
            await send({"type": "http.response.body", "body": b"", "more_body": False})
        if self.background is not None:
            await self.background()


def _is_json(request: Request) -> bool:
    """Whether FastAPI parses this body as JSON: a content type ``application/json`` or ``application/*+json``
    (without one, FastAPI's strict content type leaves the body as bytes)."""
    declared = request.headers.get("content-type")
    if not declared:
        return False
    message = email.message.Message()
    message["content-type"] = declared
    subtype = message.get_content_subtype()
    return message.get_content_maintype() == "application" and (subtype == "json" or subtype.endswith("+json"))
