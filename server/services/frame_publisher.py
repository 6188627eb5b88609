"""Live frames for WebSocket clients: each run publishes at most ``frame_rate`` frames per second, each a
range of samples; every client has a bounded queue that drops its oldest frames when the client lags.

A frame is encoded when the first client of a subscription (its lanes, signals, decimation and format) sends
it, and kept on the frame for the other clients of that subscription: N clients watching a run the same way
cost one encoding, a slow client costs nothing until it reads, and none stalls the simulation or the others.
Every subscriber queues the same ``Frame`` object; one that drops a frame queues a copy of the next one with
the dropped frame's events, so what the others share is never changed.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Hashable
from dataclasses import dataclass, field, replace
from typing import Any

from server.services.frame_codec import Body


@dataclass
class Frame:
    """Samples k0 .. k1 - 1 of a run, with the metrics and lane status at k1 and the events since the last."""

    k0: int
    k1: int
    t: float
    status: str
    lanes: dict[str, Any]
    events: list[dict[str, Any]] = field(default_factory=list)
    index: int = 0  # frames the run published before this one
    # encodings of this frame by subscription, made by the first client of each to send it
    encoded: dict[Hashable, Body] = field(default_factory=dict, init=False, compare=False, repr=False)


@dataclass
class End:
    status: str
    t: float
    message: str
    lanes: dict[str, Any]
    events: list[dict[str, Any]]


class Subscriber:
    """One client's bounded queue of frames."""

    def __init__(self, maxlen: int) -> None:
        self.frames: deque[Frame] = deque()
        self.maxlen = maxlen
        self.dropped_frames = 0
        self.dropped_samples = 0
        self.end: End | None = None
        self.wake = asyncio.Event()

    def offer(self, frame: Frame) -> None:
        if len(self.frames) >= self.maxlen:
            old = self.frames.popleft()
            self.dropped_frames += 1
            self.dropped_samples += old.k1 - old.k0
            # the events of a dropped frame still reach the client: they ride on (a copy of) the next one
            if old.events:
                if self.frames:
                    self.frames[0] = replace(self.frames[0], events=old.events + self.frames[0].events)
                else:
                    frame = replace(frame, events=old.events + frame.events)
        self.frames.append(frame)
        self.wake.set()

    def finish(self, end: End) -> None:
        self.end = end
        self.wake.set()

    def take(self) -> tuple[list[Frame], dict[str, int] | None]:
        """Every queued frame, and what was dropped since the last take (None if nothing)."""
        frames = list(self.frames)
        self.frames.clear()
        dropped = None
        if self.dropped_frames:
            dropped = {"frames": self.dropped_frames, "samples": self.dropped_samples}
            self.dropped_frames = self.dropped_samples = 0
        self.wake.clear()
        return frames, dropped


class Publisher:
    """Coalesces a run's chunks into frames at most ``frame_rate`` per second and hands them to subscribers."""

    def __init__(self, frame_rate: float, maxlen: int) -> None:
        self.period = 1.0 / frame_rate
        self.maxlen = maxlen
        self.subscribers: set[Subscriber] = set()
        self.published = 0  # samples already in frames
        self._last = -1e9
        self._pending: asyncio.TimerHandle | None = None
        self._events: list[dict[str, Any]] = []
        self.ended: End | None = None
        self._state: tuple[int, float, str, dict[str, Any]] | None = None
        self.frames = 0  # frames published
        self._status = ""  # the status in the last frame: a change (e.g. paused) is worth a frame of its own

    def subscribe(self) -> Subscriber:
        sub = Subscriber(self.maxlen)
        if self.ended is not None:
            sub.finish(self.ended)
        self.subscribers.add(sub)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        self.subscribers.discard(sub)

    def event(self, event: dict[str, Any]) -> None:
        self._events.append(event)

    def changed(self, n: int, t: float, status: str, lanes: dict[str, Any]) -> None:
        """New samples (or a new status) are there: publish now, or once the frame period has passed."""
        self._state = (n, t, status, lanes)
        if self._pending is not None:
            return
        loop = asyncio.get_running_loop()
        delay = self._last + self.period - loop.time()
        if delay <= 0:
            self._publish()
        else:
            self._pending = loop.call_later(delay, self._publish)

    def _publish(self) -> None:
        self._pending = None
        if self._state is None:
            return
        n, t, status, lanes = self._state
        if n == self.published and not self._events and status == self._status:
            return
        frame = Frame(self.published, n, t, status, lanes, self._events, index=self.frames)
        self.frames += 1
        self._events = []
        self.published = n
        self._status = status
        self._last = asyncio.get_running_loop().time()
        for sub in self.subscribers:
            sub.offer(frame)  # the same frame to all: its encodings are shared

    def end(self, n: int, end: End) -> None:
        if self._pending is not None:
            self._pending.cancel()
        self._pending = None
        self._state = (n, end.t, end.status, end.lanes)
        self._publish()
        self.ended = end
        for sub in self.subscribers:
            sub.finish(end)
