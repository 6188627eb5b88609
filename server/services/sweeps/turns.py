"""Whose sweep runs its chunks now: one sweep at a time (each takes every sweep worker), served fairly across
owners, so that a classmate's 3-run sweep is not stuck behind another's ten thousand.

Each owner (a student, the teacher, the solo user) has a *used* time: the seconds its sweeps have held the turn
in this busy period. The turn goes to the waiting sweep whose owner has used least (ties: the first to come),
and the sweep holding it gives it up between two of its chunks as soon as another owner who has used less is
waiting; it waits for the turn to come back, then goes on from where it was. An owner who comes while others'
sweeps run starts level with the least-served of them (nothing is saved up while away), and when no sweep is
left the used times are forgotten. Sweeps of one owner run in the order they came, each to its end: with one
owner (solo mode) this is the queue in arrival order, as before.

What waits for its first turn waits on the event loop (``acquire``); a sweep that gave the turn up waits in its
own thread (``between_chunks``, from the backend's progress callback). Thread-safe.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

POLL_S = 0.2  # how often a sweep waiting in its thread looks at its cancel flag


@dataclass(eq=False)
class _Waiter:
    sweep_id: str
    owner: str
    seq: int
    grant: Callable[[bool], None]  # True: the turn is this sweep's; False: it was withdrawn


@dataclass(eq=False)
class _Holder:
    sweep_id: str
    owner: str
    since: float


@dataclass
class Turns:
    """The one turn to run chunks, and who waits for it (see the module's docstring)."""

    clock: Callable[[], float] = time.monotonic
    used: dict[str, float] = field(default_factory=dict)  # owner -> seconds of turns in this busy period
    _holder: _Holder | None = None
    _waiting: list[_Waiter] = field(default_factory=list)
    _seq: itertools.count[int] = field(default_factory=itertools.count)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    # ---------------------------------------------------------------- state (under the lock)

    def _used_now(self, owner: str, now: float) -> float:
        used = self.used.get(owner, 0.0)
        if self._holder is not None and self._holder.owner == owner:
            used += now - self._holder.since
        return used

    def _owners(self) -> set[str]:
        owners = {w.owner for w in self._waiting}
        if self._holder is not None:
            owners.add(self._holder.owner)
        return owners

    def _best(self, now: float) -> _Waiter | None:
        if not self._waiting:
            return None
        return min(self._waiting, key=lambda w: (self._used_now(w.owner, now), w.seq))

    def _enter(self, waiter: _Waiter, now: float) -> None:
        """Queue ``waiter``; its owner, if none of its sweeps is here, level with the least-served of those who
        are."""
        owners = self._owners()
        if waiter.owner not in owners and owners:
            self.used[waiter.owner] = min(self._used_now(o, now) for o in owners)
        self._waiting.append(waiter)

    def _pass_on(self, now: float) -> Callable[[], None] | None:
        """The turn, free now, to the best waiter: what grants it, to be called outside the lock."""
        assert self._holder is None
        best = self._best(now)
        if best is None:
            self.used.clear()  # the busy period is over
            return None
        self._waiting.remove(best)
        self._holder = _Holder(best.sweep_id, best.owner, now)
        return lambda: best.grant(True)

    def _leave_turn(self, now: float) -> None:
        assert self._holder is not None
        self.used[self._holder.owner] = self._used_now(self._holder.owner, now)
        self._holder = None

    # ------------------------------------------------------------------------------ the API

    def holder(self) -> str | None:
        with self._lock:
            return None if self._holder is None else self._holder.sweep_id

    def waiting(self) -> list[str]:
        with self._lock:
            return [w.sweep_id for w in self._waiting]

    async def acquire(self, sweep_id: str, owner: str) -> bool:
        """Wait (on the loop) for this sweep's first turn: True once it has it, False if it was withdrawn."""
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[bool] = loop.create_future()

        def resolve(granted: bool) -> None:
            if not fut.done():
                fut.set_result(granted)

        def grant(granted: bool) -> None:
            with contextlib.suppress(RuntimeError):  # (the loop is closed: nothing waits any more)
                loop.call_soon_threadsafe(resolve, granted)

        with self._lock:
            now = self.clock()
            if self._holder is None and not self._waiting:
                self._holder = _Holder(sweep_id, owner, now)
                return True
            self._enter(_Waiter(sweep_id, owner, next(self._seq), grant), now)
            start = self._pass_on(now) if self._holder is None else None
        if start is not None:
            start()
        try:
            return await fut
        except asyncio.CancelledError:
            self.release(sweep_id)  # (given the turn meanwhile, or still waiting)
            raise

    def between_chunks(self, sweep_id: str, cancelled: Callable[[], bool]) -> None:
        """(In the sweep's thread, after one of its chunks.) Give the turn up if another owner who has used less
        is waiting, and wait for it to come back; return at once when the sweep is cancelled."""
        event = threading.Event()
        got: list[bool] = []

        def grant(granted: bool) -> None:
            got.append(granted)
            event.set()

        with self._lock:
            holder = self._holder
            if holder is None or holder.sweep_id != sweep_id:
                return
            now = self.clock()
            best = self._best(now)
            mine = self._used_now(holder.owner, now)
            if best is None or best.owner == holder.owner or self._used_now(best.owner, now) >= mine:
                return
            self._leave_turn(now)
            self._waiting.append(_Waiter(sweep_id, holder.owner, next(self._seq), grant))
            start = self._pass_on(now)
        if start is not None:
            start()
        while not event.wait(POLL_S):
            if cancelled():
                self.release(sweep_id)
                return

    def withdraw(self, sweep_id: str) -> None:
        """A waiting sweep no longer waits (cancelled, or the server stops): its wait returns without the turn."""
        with self._lock:
            found = [w for w in self._waiting if w.sweep_id == sweep_id]
            for w in found:
                self._waiting.remove(w)
        for w in found:
            w.grant(False)

    def release(self, sweep_id: str) -> None:
        """The sweep is done with the turn (or no longer waits for it): the next one gets it."""
        self.withdraw(sweep_id)
        with self._lock:
            if self._holder is None or self._holder.sweep_id != sweep_id:
                return
            now = self.clock()
            self._leave_turn(now)
            start = self._pass_on(now)
        if start is not None:
            start()


__all__ = ["Turns"]
