"""One pace for every bulk byte the server sends, so that a class opening the Rerun viewer at once does not starve
the live runs' streams and changes.

The bulk sends are the viewer's files (``/rerun/``: 14 MB of compressed WebAssembly per student on a first visit)
and the recordings, whole or followed as they are written (a run's own route and its share links). They share one
token bucket of ``bulk_mb_per_s`` (``PM1R_BULK_MB_PER_S``), served in turn, a piece at a time: each of ``n``
senders gets ``1/n`` of it, and the event loop never spends more than that rate's share of its time on them. The
live streams and the REST calls do not pass through it."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncGenerator
from pathlib import Path

from fastapi.responses import StreamingResponse
from starlette.types import Receive, Scope, Send

PIECE = 1 << 18  # bytes read and sent at a time (a turn at the bucket)
BURST = 1 << 20  # what an idle bucket lets through at once


class BulkResponse(StreamingResponse):
    """A streamed answer whose pieces' generator is closed when the answer ends, however it ends (sent, or its
    client gone): Starlette leaves a generator it stopped reading to the collector, and with it the file it reads
    from, open until then."""

    body_iterator: AsyncGenerator[bytes, None]

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            await self.body_iterator.aclose()


class BulkPacer:
    """A token bucket of ``rate`` bytes per second shared by the server's bulk senders (``math.inf``: no pace).

    Each ``take`` books the next slot of the bucket at once and sleeps until it comes (the generic cell rate
    algorithm: one "theoretical arrival time"), so senders are served in the order they asked, a piece each in
    turn, and many of them wake in one turn of the event loop: the rate is not bounded by how fast the loop
    turns, as it would be by a lock handed from sender to sender."""

    def __init__(self, rate: float, burst: int = BURST) -> None:
        if not rate > 0:
            raise ValueError(f"rate: {rate!r}, must be > 0 bytes/s (math.inf: no pace)")
        self.rate = rate
        self.burst = burst
        self.sent = 0  # bytes let through, in all
        self.waited_s = 0.0  # time the senders waited for their turn, in all (senders at once count each)
        self._tat = -math.inf  # when the bucket would be empty again, were nothing more booked [loop time, s]

    async def take(self, n: int) -> None:
        """Wait until ``n`` more bytes may be sent."""
        self.sent += n
        if math.isinf(self.rate):
            return
        now = asyncio.get_running_loop().time()
        self._tat = max(self._tat, now)
        wait = self._tat - now - self.burst / self.rate  # (up to a burst's worth may go ahead of the pace)
        self._tat += n / self.rate
        if wait > 0:
            self.waited_s += wait
            await asyncio.sleep(wait)

    async def paced(self, pieces: AsyncGenerator[bytes, None]) -> AsyncGenerator[bytes, None]:
        """``pieces`` let through at the pace, each cut to ``PIECE`` bytes at most."""
        try:
            async for data in pieces:
                for i in range(0, len(data), PIECE):
                    piece = data[i:i + PIECE]
                    await self.take(len(piece))
                    yield piece
        finally:
            await pieces.aclose()

    def file(self, path: Path, media_type: str, headers: dict[str, str] | None = None,
             filename: str | None = None) -> BulkResponse:
        """The whole file at ``path`` as an answer sent at the pace (its length said first, its bytes read a piece
        at a time in a thread: no copy in memory)."""
        f = path.open("rb")  # (opened now: a file removed meanwhile is still sent whole)
        size = path.stat().st_size

        async def pieces() -> AsyncGenerator[bytes, None]:
            try:
                while data := await asyncio.to_thread(f.read, PIECE):
                    yield data
            finally:
                f.close()

        extra = {"Content-Length": str(size), **(headers or {})}
        if filename is not None:
            extra["Content-Disposition"] = f'attachment; filename="{filename}"'
        return BulkResponse(self.paced(pieces()), media_type=media_type, headers=extra)


__all__ = ["BURST", "PIECE", "BulkPacer", "BulkResponse"]
