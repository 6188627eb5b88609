"""The tunes of the server (``POST /api/tunes``): a tune of one lane (``sim_core.tune``) checked up front, queued,
run in a thread of its own off the event loop, followed batch by batch, and cancellable.

A tune is a loop of small batches with the optimiser's step between two of them (ask, run, tell), so it runs in a
thread of this process with ``parallel=False`` (one core; the batch kernel releases the GIL): sending each batch of
a few dozen runs to the sweep processes would cost a round trip per batch for no gain. Tunes run one at a time,
served fairly across owners by the sweeps' ``Turns``: a tune gives its turn up between two batches to another
owner's that has used less. Tunes live in memory, the last KEPT finished ones with their results: a restart
forgets them.

Bounds: ``max_tune_budget`` runs in one tune (422 beyond), ``max_tunes_per_owner`` queued or running per owner
and ``max_queued_tunes`` in all (429 beyond).
"""

from __future__ import annotations

import asyncio
import re
import secrets
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import sim_core
from server.access import SOLO, Caller
from server.config import Settings
from server.errors import Conflict, LimitReached, NotFound, OutOfBounds
from server.models.lab import TuneCreate
from server.services.presets import requested
from server.services.runs import now
from server.services.sweeps.turns import Turns
from server.services.tune_json import result_json
from sim_core.tune import Constraint, Progress, TuneResult, check_objective, make_space, parse_constraint, tune

TUNE_STATUSES = ("queued", "running", "completed", "failed", "cancelled")
ACTIVE = ("queued", "running")
CANCEL_WAIT_S = 10.0
KEPT = 256  # finished tunes remembered (the oldest forgotten beyond): each holds its result's JSON, a few kB
ID = re.compile(r"^[0-9a-f]{16}$")


class TuneCancelled(Exception):
    """Raised from the progress callback: stops the tune after the batch it has just run."""


@dataclass(frozen=True)
class TuneJob:
    """What a checked request runs: the base scenario, the lane, the ranges and the search's settings."""

    scenario: sim_core.Scenario
    preset: str | None
    lane: str
    params: dict[str, tuple[float, float]]
    objective: str
    constraints: tuple[Constraint, ...]
    budget: int
    seed: int


@dataclass
class ActiveTune:
    id: str
    job: TuneJob
    request: dict[str, Any]
    owner: str | None
    created: str
    status: str = "queued"
    started: str | None = None
    finished: str | None = None
    message: str = ""
    progress: Progress | None = None
    result: dict[str, Any] | None = None  # once completed: ``pm1r tune --json``'s (not the candidates: memory)
    history: list[dict[str, Any]] = field(default_factory=list)
    cancelled: threading.Event = field(default_factory=threading.Event)
    ended: asyncio.Event = field(default_factory=asyncio.Event)
    t0: float | None = None
    elapsed: float | None = None

    @property
    def owner_key(self) -> str:
        return self.owner or "solo"


def check(req: TuneCreate, settings: Settings, caller: Caller = SOLO) -> TuneJob:
    """The request checked and built: every error names the field, the value and what is allowed
    (``ScenarioError``, 422). A student's candidate runs are bounded as their batch runs are
    (``max_student_lane_samples``: one lane, the tuned one, runs)."""
    limit = settings.max_tune_budget
    if req.budget > limit:
        raise OutOfBounds(f"budget = {req.budget}: allowed 1..{limit} candidate runs in one tune (max_tune_budget, "
                          "PM1R_MAX_TUNE_BUDGET)")
    check_objective(req.objective)
    constraints = tuple(_constraint(i, text) for i, text in enumerate(req.constraints))
    if not req.params:
        raise sim_core.ScenarioError('params: give at least one searched field, e.g. {"lanes.adrc.omega": [50, 1500]}')
    params: dict[str, tuple[float, float]] = {}
    for path, pair in req.params.items():
        lo, hi = pair
        if not lo < hi:
            raise sim_core.ScenarioError(f"params.{path} = [{lo}, {hi}]: the low end must be below the high end")
        params[path] = (lo, hi)
    base = requested(req.preset, None, req.overrides, settings.limits)
    preset = req.preset or sim_core.DEFAULT_PRESET
    if req.lane not in base.lanes:
        raise sim_core.ScenarioError(f"lane = {req.lane!r}: not in the scenario (lanes: {', '.join(base.lanes)})")
    try:  # the ranges, checked against the lane's fields and their bounds
        make_space(base, params, req.lane, None, settings.limits)
    except sim_core.ScenarioError as exc:
        raise sim_core.ScenarioError(f"params: {exc}") from None
    bound = settings.max_student_lane_samples
    if caller.limited and base.n_samples > bound:
        raise OutOfBounds(f"samples = {base.n_samples} (duration {base.duration:g} s / ts {base.ts:g} s) of each "
                          f"candidate run; allowed <= {bound} in a student's tune (max_student_lane_samples, "
                          "PM1R_MAX_STUDENT_LANE_SAMPLES): shorten the duration or raise ts")
    return TuneJob(base, preset, req.lane, params, req.objective, constraints, req.budget, req.seed)


def _constraint(i: int, text: str) -> Constraint:
    try:
        return parse_constraint(text)
    except sim_core.ScenarioError as exc:
        why = str(exc).removeprefix(f"--constraint {text!r}: ")  # (the CLI's wording)
        raise sim_core.ScenarioError(f"constraints[{i}] = {text!r}: {why}") from None


class TuneManager:
    """Every tune of this server, in memory."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.tunes: dict[str, ActiveTune] = {}
        self.turns = Turns()
        self._threads = ThreadPoolExecutor(settings.max_queued_tunes, thread_name_prefix="pm1r-tune")
        self._tasks: set[asyncio.Task[None]] = set()
        self.closing = False
        self.owner_name: Callable[[str | None], str | None] = lambda owner: owner

    # ------------------------------------------------------------------------------------------ create

    def _check_room(self, caller: Caller) -> None:
        if self.closing:
            raise Conflict("the server is shutting down")
        s = self.settings
        active = [t for t in self.tunes.values() if t.status in ACTIVE]
        mine = sum(1 for t in active if t.owner == caller.owner)
        if mine >= s.max_tunes_per_owner:
            raise LimitReached(f"tunes per owner: max_tunes_per_owner = {s.max_tunes_per_owner} "
                               f"(PM1R_MAX_TUNES_PER_OWNER); you have {mine} queued or running: wait for one to end, "
                               "or cancel it (POST /api/tunes/{id}/cancel)")
        if len(active) >= s.max_queued_tunes:
            raise LimitReached(f"limit max_queued_tunes = {s.max_queued_tunes}: {len(active)} tunes are queued or "
                               "running; cancel one, or raise PM1R_MAX_QUEUED_TUNES")

    async def create(self, req: TuneCreate, caller: Caller = SOLO) -> dict[str, Any]:
        self._check_room(caller)
        job = await asyncio.to_thread(check, req, self.settings, caller)
        self._check_room(caller)  # (it may have changed while this one was checked)
        item = ActiveTune(secrets.token_hex(8), job, req.model_dump(), caller.owner, now())
        self.tunes[item.id] = item
        task = asyncio.get_running_loop().create_task(self._run(item))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return self.view(item)

    # --------------------------------------------------------------------------------------------- run

    def _progress(self, item: ActiveTune, p: Progress) -> None:
        """(In the tune's thread, after each batch.) The progress; the turn given up if another owner's tune is
        owed it; a cancel raised here stops the tune."""
        item.progress = p
        item.history.append({"evaluations": p.best.evaluations, "objective": _num(p.best.objective),
                             "violation": _num(p.best.violation), "feasible": p.best.feasible})
        if item.cancelled.is_set():
            raise TuneCancelled
        if p.evaluations < p.budget:
            self.turns.between_chunks(item.id, item.cancelled.is_set)
            if item.cancelled.is_set():
                raise TuneCancelled

    def _tune(self, item: ActiveTune) -> TuneResult:
        j = item.job
        return tune(j.scenario, j.lane, j.params, j.objective, j.constraints, j.budget, j.seed,
                    limits=self.settings.limits, parallel=False, progress=lambda p: self._progress(item, p))

    async def _run(self, item: ActiveTune) -> None:
        try:
            if not await self.turns.acquire(item.id, item.owner_key):
                return  # cancelled while it waited
            try:
                if item.status != "queued":
                    return
                item.status, item.started, item.t0 = "running", now(), time.monotonic()
                result = await asyncio.get_running_loop().run_in_executor(self._threads, self._tune, item)
                item.result = result_json(result)
                self._end(item, "completed", "" if result.feasible else
                          "no candidate met the constraints: the best is the one that misses them least")
            except TuneCancelled:
                done = item.progress.evaluations if item.progress is not None else 0
                why = "the server stopped" if self.closing else "cancelled"
                self._end(item, "cancelled", f"{why} after {done} of {item.job.budget} runs")
            finally:
                self.turns.release(item.id)
        except Exception as exc:  # a bug must fail the tune, never leave it running forever
            self._end(item, "failed", f"{type(exc).__name__}: {exc}")
        finally:
            item.ended.set()

    def _end(self, item: ActiveTune, status: str, message: str) -> None:
        item.status, item.message, item.finished = status, message, now()
        if item.t0 is not None:
            item.elapsed = time.monotonic() - item.t0
        finished = [t.id for t in self.tunes.values() if t.status not in ACTIVE]
        for old in finished[:max(0, len(finished) - KEPT)]:  # (in the order created: the oldest first)
            del self.tunes[old]

    # ------------------------------------------------------------------------------------------- reads

    def _item(self, tune_id: str) -> ActiveTune:
        item = self.tunes.get(tune_id) if ID.match(tune_id) else None
        if item is None:
            raise NotFound(f"tune {tune_id}: no such tune")
        return item

    def owner_of(self, tune_id: str) -> str | None:
        """Who made the tune (NotFound if there is no such tune)."""
        return self._item(tune_id).owner

    def view(self, item: ActiveTune) -> dict[str, Any]:
        p = item.progress
        best = None if p is None else {"objective": _num(p.best.objective), "violation": _num(p.best.violation),
                                       "feasible": p.best.feasible}
        elapsed = item.elapsed
        if item.status == "running" and item.t0 is not None:
            elapsed = time.monotonic() - item.t0
        base = f"/api/tunes/{item.id}"
        req = item.request
        return {
            "id": item.id, "status": item.status, "message": item.message, "created": item.created,
            "started": item.started, "finished": item.finished, "elapsed": elapsed,
            "preset": item.job.preset, "overrides": req["overrides"], "lane": item.job.lane,
            "params": {k: list(v) for k, v in item.job.params.items()}, "objective": item.job.objective,
            "constraints": [str(c) for c in item.job.constraints], "budget": item.job.budget, "seed": item.job.seed,
            "progress": {"evaluations": 0 if p is None else p.evaluations, "budget": item.job.budget, "best": best},
            "history": list(item.history),
            "result": item.result,
            "owner": item.owner, "owner_name": self.owner_name(item.owner),
            "links": {"self": base, "cancel": f"{base}/cancel"},
        }

    async def get(self, tune_id: str) -> dict[str, Any]:
        return self.view(self._item(tune_id))

    def list(self, caller: Caller, status: str | None) -> list[dict[str, Any]]:
        """The caller's tunes (the teacher's and the solo user's: every one), newest first."""
        items = [t for t in self.tunes.values() if caller.may_change(t.owner)
                 and (status is None or t.status == status)]
        return [self.view(t) for t in reversed(items)]

    # ---------------------------------------------------------------------------------------- commands

    async def cancel(self, tune_id: str) -> dict[str, Any]:
        item = self._item(tune_id)
        if item.status not in ACTIVE:
            raise Conflict(f"tune {tune_id} is {item.status}: it has already ended")
        item.cancelled.set()
        if item.status == "queued":
            self._end(item, "cancelled", "cancelled before it started")
            self.turns.withdraw(tune_id)
        else:
            try:
                await asyncio.wait_for(item.ended.wait(), CANCEL_WAIT_S)
            except TimeoutError:
                pass
        return self.view(item)

    async def shutdown(self) -> None:
        self.closing = True
        for item in list(self.tunes.values()):
            item.cancelled.set()
            if item.status == "queued":
                self._end(item, "cancelled", "the server stopped before the tune started")
                self.turns.withdraw(item.id)
        if self._tasks:
            await asyncio.wait(list(self._tasks), timeout=30)
        self._threads.shutdown(wait=False)


def _num(v: float) -> float | None:
    return v if v == v and abs(v) != float("inf") else None


__all__ = ["TUNE_STATUSES", "TuneCancelled", "TuneJob", "TuneManager", "check"]
