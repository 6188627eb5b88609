"""The lessons as the API offers them, and a lesson's goal checked on a run of this server (running or
finished): the values so far while it runs, the verdict once it has ended."""

from __future__ import annotations

import asyncio
from typing import Any

from server.errors import NotFound
from server.lessons import WINDOW_SIGNALS, Checked, Lesson, Library, evaluate, lane_facts
from server.services.runs import RunManager
from server.store import FINISHED


def _lesson(lib: Library, lesson_id: str) -> Lesson:
    lesson = lib.get(lesson_id)
    if lesson is None:
        raise NotFound(f"lesson {lesson_id!r}: no such lesson; lessons: {', '.join(lib.lessons) or 'none'}")
    return lesson


def summaries(lib: Library, paths: bool = True) -> dict[str, Any]:
    """Every lesson in short; with ``paths``, the files refused too (their names are the teacher's paths)."""
    items = [{"id": x.id, "title": x.title, "teaches": x.teaches, "preset": x.preset, "source": lib.source[x.id],
              "steps": len(x.steps), "conditions": [c.text for c in x.goal.conditions]}
             for x in lib.lessons.values()]
    return {"items": items, "refused": [r.to_data() for r in lib.refused] if paths else []}


def detail(lib: Library, lesson_id: str) -> dict[str, Any]:
    lesson = _lesson(lib, lesson_id)
    return {**lesson.model_dump(mode="json"), "source": lib.source[lesson.id], "scenario": lesson.start().to_data()}


async def check(lib: Library, manager: RunManager, lesson_id: str, run_id: str) -> dict[str, Any]:
    """The lesson's goal on the run: each condition's value (so far), target and verdict."""
    lesson = _lesson(lib, lesson_id)
    run = manager.get(run_id)
    scenario = run.scenario or {}
    ts, settle = float(scenario.get("ts", 0.001)), float(scenario.get("settle", 0.0))
    goal = lesson.goal
    lanes = run.lanes
    status = {name: str(lanes[name].status) if name in lanes else run.status for name in scenario.get("lanes", {})}
    metrics = {name: lane.metrics for name, lane in lanes.items()}
    signals = None
    if goal.windowed:
        # the samples of the goal's window and one on each side (the metrics read the step into it and the
        # energy after it), from the pieces of the run that hold them: a check costs its window, whatever the
        # run's length; it takes one of the exports' slots while it reads
        t0 = None if goal.t0 is None else goal.t0 - 1.5 * ts
        t1 = None if goal.t1 is None else goal.t1 + 1.5 * ts
        signals, _ = await manager.signals_between(run_id, WINDOW_SIGNALS, t0, t1,
                                                   "exports or lesson checks are reading runs")

    def judge() -> tuple[list[Checked], list[tuple[str, Any, Any]]]:  # off the loop: metrics over a window
        return evaluate(goal, lane_facts(goal, status, metrics, signals, ts, settle)), lesson.locked_changes(scenario)

    checked, locked = await asyncio.to_thread(judge)
    setup = [{"path": p, "lesson": a, "run": b} for p, a, b in locked]
    t1 = goal.t1 if goal.t1 is not None else float(scenario.get("duration", 0.0))
    final = run.status in FINISHED
    reached = run.t >= t1 - 0.5 * ts
    met = all(c.met for c in checked)
    passed = final and reached and met and not setup
    if setup:
        message = ("this run is not the lesson's setup: it changed " + ", ".join(d["path"] for d in setup)
                   + ", which the lesson locks")
    elif passed:
        message = "passed: the run meets every condition of the goal"
    elif final and not reached:
        message = f"the run ended at t = {run.t:g} s, before the goal's window ends at t = {t1:g} s"
    elif final:
        message = f"not passed: {sum(not c.met for c in checked)} of {len(checked)} conditions do not hold"
    else:
        message = f"the run is {run.status}: values so far, the verdict comes when it has ended"
    return {"lesson": lesson.id, "run": run_id, "status": run.status, "t": run.t, "t0": goal.t0, "t1": t1,
            "final": final, "met": met, "passed": passed, "conditions": [c.to_data() for c in checked],
            "setup": setup, "message": message}
