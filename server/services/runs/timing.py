"""What an HTTP request waited for, by name, for its ``Server-Timing`` header (``server.middleware``).

``ServerTiming`` gives each request a dict in ``TIMINGS``; ``timed("worker")`` adds the time of its block to
it. A browser's developer tools show the header beside the request; ``benchmarks/bench_load.py`` reads it to
tell a PATCH's wait for the live worker from the server's own time.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar

TIMINGS: ContextVar[dict[str, float] | None] = ContextVar("pm1r_server_timing", default=None)


@contextmanager
def timed(name: str) -> Iterator[None]:
    """Add the block's wall time (ms) to the request's timing ``name`` (nothing outside a request)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        timings = TIMINGS.get()
        if timings is not None:
            timings[name] = timings.get(name, 0.0) + (time.perf_counter() - start) * 1000.0


__all__ = ["TIMINGS", "timed"]
