"""The bulk pace: what it lets through, how long that takes at least, and in what turns."""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import AsyncGenerator
from pathlib import Path

import pytest
from support import run_async

from server.services.bulk import PIECE, BulkPacer


async def _pieces(n: int, size: int) -> AsyncGenerator[bytes, None]:
    for i in range(n):
        yield bytes([i % 256]) * size


def test_the_pace_holds_the_bytes_to_its_rate_beyond_its_burst() -> None:
    rate, burst = 4e6, 1 << 16

    async def go() -> float:
        pacer = BulkPacer(rate, burst)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        got = b"".join([p async for p in pacer.paced(_pieces(10, 100_000))])
        assert len(got) == 1_000_000 and pacer.sent == 1_000_000
        return loop.time() - t0

    elapsed = run_async(go())
    # (what the burst lets through at once aside, the rest comes at the rate at most: never sooner; the last
    # piece's own time is not waited for, since nothing comes after it)
    assert elapsed >= (1_000_000 - burst - 100_000) / rate * 0.95


def test_senders_take_turns_a_piece_each() -> None:
    async def go() -> list[str]:
        pacer = BulkPacer(2e7, burst=PIECE)
        order: list[str] = []

        async def sender(name: str) -> None:
            async for _ in pacer.paced(_pieces(6, PIECE)):
                order.append(name)

        await asyncio.gather(sender("a"), sender("b"), sender("c"))
        return order

    order = run_async(go())
    assert sorted(order) == ["a"] * 6 + ["b"] * 6 + ["c"] * 6
    # each gets a piece in turn: none is served more than its burst's worth while another waits (a sender that
    # came first, or a loop late enough to refill the bucket, may take what the burst allows: 3 pieces at most)
    runs = [len(list(group)) for _, group in itertools.groupby(order)]
    assert max(runs) <= 3, order


def test_a_file_is_sent_whole_with_its_length_and_without_a_pace_when_none(tmp_path: Path) -> None:
    data = bytes(range(256)) * 1000
    (tmp_path / "f.rrd").write_bytes(data)

    async def go() -> tuple[bytes, dict[str, str]]:
        answer = BulkPacer(math.inf).file(tmp_path / "f.rrd", "application/octet-stream", {"X-A": "1"}, "f.rrd")
        body = b"".join([p async for p in answer.body_iterator])  # type: ignore[misc]
        return body, dict(answer.headers)

    body, headers = run_async(go())
    assert body == data and headers["content-length"] == str(len(data)) and headers["x-a"] == "1"
    assert headers["content-disposition"] == 'attachment; filename="f.rrd"'


@pytest.mark.parametrize("rate", [0.0, -1.0, math.nan])
def test_a_pace_must_be_positive(rate: float) -> None:
    with pytest.raises(ValueError, match="rate"):
        BulkPacer(rate)
