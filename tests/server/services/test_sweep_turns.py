"""The sweep queue's turns (``server/services/sweeps/turns.py``) on a clock the test moves: one owner's sweeps in
the order they came; across owners the one who has used least first, and a sweep holding the turn gives it up
between chunks to another owner who has used less."""

from __future__ import annotations

import asyncio
import threading

from support import run_async

from server.services.sweeps.turns import Turns


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


async def settle() -> None:
    for _ in range(5):  # (grants reach the loop through call_soon_threadsafe)
        await asyncio.sleep(0)


def test_one_owners_sweeps_run_in_the_order_they_came_each_to_its_end() -> None:
    async def main() -> list[str]:
        clock = Clock()
        turns = Turns(clock)
        order: list[str] = []

        async def sweep(name: str) -> None:
            assert await turns.acquire(name, "solo")
            order.append(name)
            clock.t += 10.0
            turns.between_chunks(name, lambda: False)  # no other owner: it keeps the turn, at once
            turns.release(name)

        await asyncio.gather(*(sweep(n) for n in ("a", "b", "c")))
        assert turns.holder() is None and turns.used == {}  # the busy period is over: forgotten
        return order

    assert run_async(main()) == ["a", "b", "c"]


def test_a_sweep_gives_its_turn_up_between_chunks_to_an_owner_who_used_less() -> None:
    async def main() -> None:
        clock = Clock()
        turns = Turns(clock)
        assert await turns.acquire("big", "student:a")
        clock.t = 100.0
        small = asyncio.ensure_future(turns.acquire("small", "student:b"))
        await settle()
        assert not small.done() and turns.waiting() == ["small"]
        # b came while a's sweep ran: level with a (100 s), so a gives way after its next chunk
        clock.t = 101.0
        back = threading.Event()
        chunk = threading.Thread(target=lambda: (turns.between_chunks("big", lambda: False), back.set()))
        chunk.start()
        assert await asyncio.wait_for(small, 5) is True
        assert turns.holder() == "small" and turns.waiting() == ["big"] and not back.is_set()
        assert turns.used == {"student:a": 101.0, "student:b": 100.0}
        clock.t = 103.0
        turns.release("small")  # done: the turn goes back to the big one, which goes on where it was
        chunk.join(5)
        assert back.is_set() and turns.holder() == "big"
        assert turns.used == {"student:a": 101.0, "student:b": 102.0}
        # a third owner who comes now starts level with the least-served of those here (a: 101 s), nothing
        # saved up; b, gone, does not count
        third = asyncio.ensure_future(turns.acquire("other", "teacher"))
        await settle()
        assert turns.used["teacher"] == 101.0 and not third.done()
        turns.between_chunks("big", lambda: False)  # no time since: a has not used more than the teacher
        assert turns.holder() == "big"
        turns.release("big")
        assert await asyncio.wait_for(third, 5) is True
        turns.release("other")

    run_async(main())


def test_a_sweep_waiting_for_its_turn_back_wakes_when_it_is_cancelled() -> None:
    async def main() -> None:
        clock = Clock()
        turns = Turns(clock)
        assert await turns.acquire("big", "student:a")
        small = asyncio.ensure_future(turns.acquire("small", "student:b"))
        await settle()
        clock.t = 5.0
        cancelled = threading.Event()
        chunk = threading.Thread(target=turns.between_chunks, args=("big", cancelled.is_set))
        chunk.start()
        assert await asyncio.wait_for(small, 5) is True
        cancelled.set()
        chunk.join(5)
        assert not chunk.is_alive() and turns.waiting() == []  # it no longer waits, nor holds the turn
        assert turns.holder() == "small"
        queued = asyncio.ensure_future(turns.acquire("queued", "student:c"))
        await settle()
        turns.withdraw("queued")  # a queued sweep cancelled: its wait ends without the turn
        assert await asyncio.wait_for(queued, 5) is False
        turns.release("small")
        assert turns.holder() is None

    run_async(main())
