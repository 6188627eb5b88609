"""The teacher's console watching a class: ``WS /api/classes/{id}/watch``.

JSON text messages:

- ``{"type": "class", "class": <GET /api/classes/{id}>}`` first, and again whenever it changes (a student joins
  or is removed, a live run starts, ends or changes status, a lesson is checked, a push, a lock, a spotlight);
  the live runs' ``t`` alone is not a change: the ticks carry it;
- ``{"type": "tick", "at": "<UTC ISO>", "runs": {run_id: {"status", "t", "lanes": {lane: {"t": [...], "e": [...],
  "u": [...]}}}}}`` every ``TICK_S``: each live run of the class's students with its samples since the last tick,
  one every ``SPARK_DT_S`` of simulated time (at most ``MAX_POINTS`` a tick: a fast run's sparkline skips
  ahead), e = q_ref - y [rad] and u [V], 4 significant digits, non-finite as null; and ``seen`` {student id:
  their last request (UTC ISO)} when it changed since the last tick.

The samples are the ones the server already holds for the run's own streams (``SignalBuffer.in_memory``: a few
picked from its latest chunks): watching costs no simulation, and a tick a few hundred values per run.
"""

from __future__ import annotations

import asyncio
import json
import math
from datetime import UTC, datetime
from typing import Any

import numpy as np
from fastapi import WebSocket, WebSocketDisconnect

from server.access import student_owner
from server.services import console
from server.services.classes import Roster
from server.services.runs import ActiveRun, RunManager
from server.services.signal_buffer import NAMES

TICK_S = 0.5
SPARK_DT_S = 0.1  # simulated seconds between a sparkline's points
BACKFILL = 60  # points a new watcher gets of each run at once (6 s of simulated time)
MAX_POINTS = 25  # points of one run's lane in one tick
MAX_WATCHERS = 4  # consoles watching one class at once
SPARK = ("e", "u")
_ROWS = [NAMES.index(name) for name in SPARK]


def _round(v: float) -> float | None:
    return float(f"{v:.4g}") if math.isfinite(v) else None


class Watch:
    """What one console has been sent of a class: the last class message, and where each run's sparkline is."""

    def __init__(self, roster: Roster, manager: RunManager, class_id: str) -> None:
        self.roster = roster
        self.manager = manager
        self.class_id = class_id
        self.sent_class: str | None = None
        self.next_k: dict[str, int] = {}  # run id -> the next sample its sparkline takes
        self.sent_seen: dict[str, str] = {}

    def messages(self) -> list[dict[str, Any]]:
        """The class message if it changed, then a tick."""
        out: list[dict[str, Any]] = []
        view = console.class_view(self.roster.get(self.class_id), self.roster, self.manager).model_dump(mode="json")
        key = json.dumps([{**s, "live": [{**r, "t": None} for r in s["live"]], "last_seen": None}
                          for s in view["students"] or []] + [view["push"], view["locked"], view["spotlight"],
                                                               view["code"]], sort_keys=True)
        if key != self.sent_class:
            self.sent_class = key
            out.append({"type": "class", "class": view})
        runs: dict[str, Any] = {}
        students = self.roster.students_of(self.class_id)
        for s in students:
            for run in console.live_runs(self.manager, student_owner(s.id)):
                runs[run.id] = {"status": run.status, "t": run.t, "lanes": self._spark(run)}
        for gone in set(self.next_k) - set(runs):
            del self.next_k[gone]
        tick: dict[str, Any] = {"type": "tick", "at": datetime.now(UTC).isoformat(timespec="milliseconds"),
                                "runs": runs}
        seen = {s.id: self.roster.last_seen[s.id] for s in students if s.id in self.roster.last_seen}
        # a student's last request, when it changed (to 10 s): "connected" on the console
        if {k: v[:18] for k, v in seen.items()} != {k: v[:18] for k, v in self.sent_seen.items()}:
            self.sent_seen = seen
            tick["seen"] = seen
        out.append(tick)
        return out

    def _spark(self, run: ActiveRun) -> dict[str, dict[str, list[float | None]]]:
        ts = run.scenario.ts
        step = max(1, round(SPARK_DT_S / ts))
        n = run.buffer.n
        first = self.next_k.get(run.id)
        first = n - BACKFILL * step if first is None else max(first, n - MAX_POINTS * step)
        first = -(-max(0, first) // step) * step  # on the sparkline's grid: every step-th sample from 0
        ks = np.arange(first, n, step, dtype=np.int64)
        got_k, values = run.buffer.in_memory(ks, _ROWS)
        self.next_k[run.id] = int(ks[-1]) + step if ks.size else first
        t = [_round(k * ts) for k in got_k.tolist()]
        return {lane: {"t": t, **{name: [_round(v) for v in values[i, j].tolist()] for j, name in enumerate(SPARK)}}
                for i, lane in enumerate(run.buffer.lanes)}


class Watchers:
    """How many consoles watch each class (at most ``MAX_WATCHERS``)."""

    def __init__(self) -> None:
        self.count: dict[str, int] = {}

    def take(self, class_id: str) -> bool:
        if self.count.get(class_id, 0) >= MAX_WATCHERS:
            return False
        self.count[class_id] = self.count.get(class_id, 0) + 1
        return True

    def give_back(self, class_id: str) -> None:
        self.count[class_id] -= 1


async def serve(ws: WebSocket, watch: Watch) -> None:
    """Messages until the console closes (it sends nothing; its close ends the watch)."""

    async def until_closed() -> None:
        while (await ws.receive())["type"] != "websocket.disconnect":
            pass

    closed = asyncio.create_task(until_closed())
    try:
        while not closed.done():
            for message in watch.messages():
                await ws.send_text(json.dumps(message, separators=(",", ":")))
            await asyncio.wait([closed], timeout=TICK_S)
    except (WebSocketDisconnect, RuntimeError, OSError):  # (the socket went while a message was sent)
        pass
    finally:
        closed.cancel()


__all__ = ["BACKFILL", "MAX_POINTS", "MAX_WATCHERS", "SPARK_DT_S", "TICK_S", "Watch", "Watchers", "serve"]
