"""/api/lessons: the lessons on offer, one lesson whole, and its goal checked on a run."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request

from server.access import Caller
from server.api.deps import AccessDep, CallerDep, LessonsDep, ManagerDep, MaybeCallerDep
from server.api.errors import documented
from server.api.offloop import OffLoopRoute
from server.api.ownership import check_run
from server.models import LessonCheck, LessonCheckOut, LessonOut, LessonPage
from server.services import lessons

router = APIRouter(prefix="/lessons", tags=["lessons"], route_class=OffLoopRoute)
LessonId = Annotated[str, Path(pattern=r"^[a-z0-9][a-z0-9-]{0,63}$", description="lesson id, e.g. wrong-beta")]


@router.get("", response_model=LessonPage)
async def list_lessons(lib: LessonsDep, caller: MaybeCallerDep) -> dict[str, Any]:
    """Every lesson (shipped, then the teacher's), and the lesson files that were refused with why (for the solo
    user and the teacher only: their paths are the teacher's folders)."""
    return lessons.summaries(lib, paths=_sees_paths(caller))


@router.get("/{lesson_id}", response_model=LessonOut, responses=documented(404))
async def get_lesson(lesson_id: LessonId, lib: LessonsDep) -> dict[str, Any]:
    """A lesson whole: steps, controls, goal, hints, solution, and the full scenario it starts from."""
    return lessons.detail(lib, lesson_id)


@router.post("/{lesson_id}/check", response_model=LessonCheckOut, responses=documented(401, 403, 404, 429))
async def check_lesson(lesson_id: LessonId, body: LessonCheck, lib: LessonsDep, manager: ManagerDep,
                       caller: CallerDep, access: AccessDep, request: Request) -> dict[str, Any]:
    """The lesson's goal on a run the caller may see (running or finished): each condition's value, target and
    verdict."""
    check_run(request, caller, body.run, change=False)
    checked = await lessons.check(lib, manager, lesson_id, body.run)
    if caller.role == "student" and caller.student_id is not None:  # their progress, kept on the server
        values = {c["text"]: c["value"] for c in checked["conditions"]}
        await asyncio.to_thread(access.roster.record, caller.student_id, lesson_id, body.step, body.run,
                                checked["passed"], values)
    return checked


def _sees_paths(caller: Caller | None) -> bool:
    return caller is not None and caller.role != "student"
