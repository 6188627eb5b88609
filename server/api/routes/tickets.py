"""POST /api/stream-tickets: a one-time ticket for a stream, so that the browser never puts the token in a URL."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from fastapi import APIRouter, status

from server.api.deps import CallerDep, TicketsDep
from server.api.errors import documented
from server.models import StreamTicketOut

router = APIRouter(prefix="/stream-tickets", tags=["tickets"])


@router.post("", status_code=status.HTTP_201_CREATED, response_model=StreamTicketOut,
             responses=documented(401, 429))
async def create(tickets: TicketsDep, caller: CallerDep) -> StreamTicketOut:
    """A ticket for one stream (``?ticket=``) of the caller's, accepted once within its life; in class mode it
    needs the caller's token and opens only the streams the caller may see."""
    ticket = tickets.issue(caller)
    return StreamTicketOut(ticket=ticket, expires=datetime.now(UTC) + timedelta(seconds=tickets.ttl_s))
