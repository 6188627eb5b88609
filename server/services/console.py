"""The teacher's view of a class: the roster with each student's live runs and lesson progress, the progress as
CSV, the class's live runs paused or resumed at once, what the students' next Start uses (a push), and the run
on the projector (the spotlight). What it keeps is in ``Roster`` (and so in the index: it survives a restart)."""

from __future__ import annotations

import csv
import io
import json
from datetime import UTC, datetime
from typing import Any

import sim_core
from server.access import TEACHER_OWNER, Caller, student_owner
from server.config import Settings
from server.errors import Conflict, NotFound
from server.lessons import Library
from server.models.classes import (
    ClassOut,
    ClassPush,
    ClassRuns,
    LiveBrief,
    ProgressOut,
    PushOut,
    RosterStudent,
    SpotlightIn,
    SpotlightOut,
)
from server.services import presets
from server.services.classes import Roster
from server.services.runs import RunManager
from server.services.runs.active import ActiveRun
from server.store import ClassRow, ProgressRow, StudentRow

CSV_COLUMNS = ("student", "student_id", "lesson", "passed", "passed_at", "step", "checks", "metrics")


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def progress_out(p: ProgressRow) -> ProgressOut:
    return ProgressOut(lesson=p.lesson_id, opened=p.opened, updated=p.updated, step=p.step, checks=p.checks,
                       run=p.run_id, passed=p.passed_at is not None, passed_at=p.passed_at, metrics=p.metrics)


def by_name(roster: Roster, class_id: str) -> list[StudentRow]:
    """The class's students as the console lists them: by name."""
    return sorted(roster.students_of(class_id), key=lambda s: (s.name.casefold(), s.id))


def live_runs(manager: RunManager, owner: str) -> list[ActiveRun]:
    return [r for r in manager.active.values() if r.owner == owner and r.mode == "live" and not r.finished_state]


def _brief(run: ActiveRun) -> LiveBrief:
    return LiveBrief(id=run.id, status=run.status, t=run.t, duration=run.scenario.duration, preset=run.preset)


def roster_student(roster: Roster, manager: RunManager, s: StudentRow) -> RosterStudent:
    current = roster.current(s.id)
    return RosterStudent(
        id=s.id, name=s.name, class_id=s.class_id, joined=s.created, removed=s.revoked,
        last_seen=roster.last_seen.get(s.id), live=[_brief(r) for r in live_runs(manager, student_owner(s.id))],
        lesson=current.lesson_id if current else None, step=current.step if current else None,
        passed=[p.lesson_id for p in roster.progress_of(s.id) if p.passed_at is not None])


def class_view(c: ClassRow, roster: Roster, manager: RunManager | None = None) -> ClassOut:
    """A class as the teacher sees it (with ``manager``: its roster, live runs and progress too) or as its
    students do (its code, what is pushed, whether it is locked)."""
    state = roster.state_of(c.id)
    students = None
    spot = None
    if manager is not None:
        students = [roster_student(roster, manager, s) for s in by_name(roster, c.id)]
        spot = SpotlightOut.model_validate(state.spotlight) if state.spotlight else None
    push = PushOut.model_validate(state.push) if state.push else None
    return ClassOut(id=c.id, name=c.name, code=c.code, created=c.created, students=students, push=push,
                    locked=state.locked, spotlight=spot)


def progress_csv(roster: Roster, lib: Library, class_id: str) -> str:
    """One row per student and lesson (the library's lessons, then any other a student checked): passed as
    ``true``/``false``, when, and the values that passed it (JSON, by condition)."""
    roster.get(class_id)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for s in by_name(roster, class_id):
        mine = {p.lesson_id: p for p in roster.progress_of(s.id)}
        for lesson_id in [*lib.lessons, *(x for x in mine if x not in lib.lessons)]:
            p = mine.get(lesson_id)
            passed = p is not None and p.passed_at is not None
            w.writerow([s.name, s.id, lesson_id, "true" if passed else "false", p.passed_at if p else "",
                        p.step if p else "", p.checks if p else 0,
                        json.dumps(p.metrics, sort_keys=True) if passed and p else ""])
    return out.getvalue()


async def pause_class(roster: Roster, manager: RunManager, class_id: str, paused: bool, caller: Caller) -> ClassRuns:
    """Every live run of the class's students paused (or resumed), and only those; a run that cannot be (it
    ended meanwhile, it is queued) is named with why."""
    roster.get(class_id)
    changed: list[str] = []
    skipped: dict[str, str] = {}
    for s in roster.students_of(class_id):
        for run in live_runs(manager, student_owner(s.id)):
            if run.status != ("running" if paused else "paused"):
                skipped[run.id] = f"it is {run.status}"
                continue
            try:
                await manager.set_paused(run.id, paused=paused, caller=caller)
                changed.append(run.id)
            except (Conflict, NotFound) as exc:
                skipped[run.id] = str(exc)
    return ClassRuns(changed=changed, skipped=skipped)


def check_push(body: ClassPush, lib: Library, settings: Settings) -> dict[str, Any] | None:
    """What a push keeps, checked as a Start would check it (a preset's overrides within the limits, a lesson
    that exists); None: the push is taken back."""
    if body.lesson is not None:
        if body.preset is not None or body.overrides:
            raise sim_core.ScenarioError("push: give either lesson or preset with overrides, not both")
        if lib.get(body.lesson) is None:
            raise NotFound(f"lesson = {body.lesson!r}: no such lesson; lessons: {', '.join(lib.lessons) or 'none'}")
        return {"lesson": body.lesson, "at": _now()}
    if body.preset is None and not body.overrides:
        return None
    presets.requested(body.preset, None, body.overrides, settings.limits)  # ScenarioError (422) naming the field
    return {"preset": body.preset, "overrides": body.overrides, "at": _now()}


def spotlight(roster: Roster, manager: RunManager, class_id: str, body: SpotlightIn) -> dict[str, Any] | None:
    """The run the projector shows: a run of the class's students (or the teacher's); None: none."""
    roster.get(class_id)
    if body.run_id is None:
        return None
    owner = manager.owner_of(body.run_id)  # NotFound for no such run
    students = {student_owner(s.id) for s in roster.students_of(class_id)}
    if owner is not None and owner not in students and owner != TEACHER_OWNER:
        raise Conflict(f"run_id = {body.run_id}: not a run of this class's students or the teacher's")
    return {"run_id": body.run_id, "hide_names": body.hide_names, "owner_name": manager.owner_name(owner),
            "at": _now()}


__all__ = ["CSV_COLUMNS", "check_push", "class_view", "live_runs", "pause_class", "progress_csv", "progress_out",
           "spotlight"]
