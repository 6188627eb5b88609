"""/api/classes, /api/join, /api/me: the teacher's classes and their join codes, a student joining one, and who
the server takes a caller for."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, Request, Response, WebSocket, status

from server.api.credentials import BackOff
from server.api.deps import (
    AccessDep,
    CallerDep,
    LessonsDep,
    ManagerDep,
    MaybeCallerDep,
    SettingsDep,
    TeacherDep,
    client_address,
    refuse_ws,
    ws_caller,
)
from server.api.errors import documented
from server.errors import Conflict
from server.models.classes import (
    ClassCreate,
    ClassOut,
    ClassPush,
    ClassRuns,
    JoinOut,
    JoinRequest,
    MeOut,
    ProgressOut,
    SpotlightIn,
    StudentOut,
)
from server.services import class_watch, console
from server.services.classes import Roster
from server.store import ClassRow, StudentRow

router = APIRouter(tags=["classes"])
ClassId = Annotated[str, Path(pattern=r"^[0-9a-f]{8}$", description="class id: 8 hex digits")]
StudentId = Annotated[str, Path(pattern=r"^[0-9a-f]{12}$", description="student id: 12 hex digits")]
TEACHER_ONLY = documented(401, 403, 409, 429)  # 409: a solo server has no classes


def student_out(s: StudentRow) -> StudentOut:
    return StudentOut(id=s.id, name=s.name, class_id=s.class_id, joined=s.created, removed=s.revoked)


def class_out(c: ClassRow) -> ClassOut:
    return ClassOut(id=c.id, name=c.name, code=c.code, created=c.created)


async def class_roster(access: AccessDep) -> Roster:
    """The classes of a server in class mode; a solo server has none (409)."""
    if not access.class_mode:
        raise Conflict("this server is in solo mode (loopback, no teacher token): there are no classes; start it "
                       "with PM1R_TEACHER_TOKEN set, or PM1R_MODE=class")
    return access.roster


RosterDep = Annotated[Roster, Depends(class_roster)]


@router.get("/me", response_model=MeOut, response_model_by_alias=True)
async def me(caller: MaybeCallerDep, access: AccessDep) -> MeOut:
    """Who the server takes the caller for: the solo user, the teacher, a student (with their class), or no one
    yet (class mode without a token: join a class)."""
    mode = "class" if access.class_mode else "solo"
    if caller is None:
        return MeOut(mode=mode, role="anonymous")
    if caller.role != "student" or caller.student_id is None:
        return MeOut(mode=mode, role=caller.role)
    student = access.roster.students[caller.student_id]
    return MeOut.model_validate({"mode": mode, "role": "student", "student": student_out(student),
                                 "class": console.class_view(access.roster.get(student.class_id), access.roster)})


@router.get("/me/progress", response_model=list[ProgressOut], responses=documented(401, 409))
async def my_progress(caller: CallerDep, access: AccessDep) -> list[ProgressOut]:
    """A student's progress in each lesson they checked, kept on the server (their page on another machine
    shows it too); the solo user's and the teacher's are in their browser (409)."""
    if caller.role != "student" or caller.student_id is None:
        raise Conflict(f"progress is kept on the server for the students of a class; the {caller.role} user's is "
                       "kept in the browser")
    return [console.progress_out(p) for p in access.roster.progress_of(caller.student_id)]


@router.post("/classes", status_code=status.HTTP_201_CREATED, response_model=ClassOut,
             responses=documented(401, 403, 409, 429))
async def create_class(body: ClassCreate, teacher: TeacherDep, roster: RosterDep) -> ClassOut:
    """A new class with a join code to write on the board (the teacher only)."""
    return class_out(await asyncio.to_thread(roster.create, body.name))


@router.get("/classes", response_model=list[ClassOut], responses=TEACHER_ONLY)
async def list_classes(teacher: TeacherDep, roster: RosterDep) -> list[ClassOut]:
    """Every class, oldest first, with its code (the teacher only)."""
    return [class_out(c) for c in roster.classes.values()]


@router.get("/classes/{class_id}", response_model=ClassOut, responses={**TEACHER_ONLY, **documented(404)})
async def get_class(class_id: ClassId, teacher: TeacherDep, roster: RosterDep, manager: ManagerDep) -> ClassOut:
    """A class, its code and its students (the teacher only), each with their live runs, the lesson they checked
    last, their step in it and the lessons they passed; what is pushed, and the run on the projector."""
    return console.class_view(roster.get(class_id), roster, manager)


@router.get("/classes/{class_id}/progress.csv", response_model=None,
            responses={200: {"content": {"text/csv": {}}}, **TEACHER_ONLY, **documented(404)})
async def get_progress_csv(class_id: ClassId, teacher: TeacherDep, roster: RosterDep, lib: LessonsDep) -> Response:
    """One row per student and lesson: name, lesson id, passed (``true``/``false``), when, the step reached,
    the checks, and the values of the goal's conditions that passed it (JSON)."""
    text = await asyncio.to_thread(console.progress_csv, roster, lib, class_id)
    return Response(text, media_type="text/csv", headers={
        "Content-Disposition": f'attachment; filename="pm1r-class-{class_id}-progress.csv"'})


@router.post("/classes/{class_id}/pause", response_model=ClassRuns, responses={**TEACHER_ONLY, **documented(404)})
async def pause_class(class_id: ClassId, teacher: TeacherDep, roster: RosterDep, manager: ManagerDep) -> ClassRuns:
    """Pause every running live run of the class's students, and only those (paused by the teacher, they wait:
    the idle rule does not end them)."""
    return await console.pause_class(roster, manager, class_id, paused=True, caller=teacher)


@router.post("/classes/{class_id}/resume", response_model=ClassRuns, responses={**TEACHER_ONLY, **documented(404)})
async def resume_class(class_id: ClassId, teacher: TeacherDep, roster: RosterDep, manager: ManagerDep) -> ClassRuns:
    """Resume every paused live run of the class's students."""
    return await console.pause_class(roster, manager, class_id, paused=False, caller=teacher)


@router.post("/classes/{class_id}/push", response_model=ClassOut,
             responses={**TEACHER_ONLY, **documented(404, 422)})
async def push(class_id: ClassId, body: ClassPush, teacher: TeacherDep, roster: RosterDep, lib: LessonsDep,
               settings: SettingsDep) -> ClassOut:
    """What every student's next Start uses (a preset with overrides, or a lesson; checked as a Start is; an
    empty body takes it back), and whether their controls are locked (a student's PATCH is then refused)."""
    kept = console.check_push(body, lib, settings)
    await asyncio.to_thread(roster.set_state, class_id, push=kept, locked=body.locked)
    return console.class_view(roster.get(class_id), roster)


@router.post("/classes/{class_id}/spotlight", response_model=ClassOut,
             responses={**TEACHER_ONLY, **documented(404)})
async def set_spotlight(class_id: ClassId, body: SpotlightIn, teacher: TeacherDep, roster: RosterDep,
                        manager: ManagerDep) -> ClassOut:
    """The run the projector view shows (a run of the class's students or the teacher's; null: none), names
    hidden on demand."""
    spot = console.spotlight(roster, manager, class_id, body)
    await asyncio.to_thread(roster.set_state, class_id, spotlight=spot)
    return console.class_view(roster.get(class_id), roster, manager)


@router.post("/classes/{class_id}/code", response_model=ClassOut, responses={**TEACHER_ONLY, **documented(404)})
async def rotate_code(class_id: ClassId, teacher: TeacherDep, roster: RosterDep) -> ClassOut:
    """A new join code for the class (or a first one, if joining was closed); the old one admits no one."""
    return class_out(await asyncio.to_thread(roster.rotate, class_id))


@router.delete("/classes/{class_id}/code", response_model=ClassOut, responses={**TEACHER_ONLY, **documented(404)})
async def close_code(class_id: ClassId, teacher: TeacherDep, roster: RosterDep) -> ClassOut:
    """Joining closed: no code admits anyone to the class (those in it stay) until a new one is made."""
    return class_out(await asyncio.to_thread(roster.close, class_id))


@router.delete("/classes/{class_id}/students/{student_id}", status_code=status.HTTP_204_NO_CONTENT,
               responses={**TEACHER_ONLY, **documented(404)})
async def remove_student(class_id: ClassId, student_id: StudentId, teacher: TeacherDep, roster: RosterDep
                         ) -> Response:
    """The student's token no longer works (their runs and sweeps stay, the teacher's to see and delete)."""
    await asyncio.to_thread(roster.revoke, class_id, student_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/join", status_code=status.HTTP_201_CREATED, response_model=JoinOut,
             responses=documented(404, 409, 429))
async def join(body: JoinRequest, roster: RosterDep, request: Request) -> JoinOut:
    """Join a class with its code and a name: the student's own token (anyone may; wrong codes are counted per
    address, as wrong tokens are, on a count of their own: beyond, joining waits, tokens still work)."""
    backoff: BackOff = request.app.state.join_backoff
    address = client_address(request)
    wait = backoff.retry_after(address)
    if wait is not None:
        raise HTTPException(429, backoff.refusal(address, wait), headers={"Retry-After": str(wait)})
    try:
        joined = await asyncio.to_thread(roster.join, body.code, body.name)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    if joined is None:
        backoff.failed(address)
        raise HTTPException(404, f"code = {body.code!r}: no class is open to join with this code; check it with "
                                 "your teacher (6 letters and digits, as on the board)")
    student, token = joined
    return JoinOut(student=student_out(student), token=token)


@router.websocket("/classes/{class_id}/watch")
async def watch_class(ws: WebSocket, class_id: str) -> None:
    """The console's view of a class as it goes (the teacher only, with a ticket or the Authorization header):
    the roster whenever it changes, and every 0.5 s each live run's status, time and new sparkline points of e and
    u (``server.services.class_watch``); at most ``MAX_WATCHERS`` consoles per class."""
    found = ws_caller(ws)
    access = ws.app.state.access
    if isinstance(found, tuple):
        await refuse_ws(ws, *found)
        return
    if not access.class_mode or found.role != "teacher":
        why = "only the teacher may watch a class" if access.class_mode else "a solo server has no classes"
        await ws.close(code=1008, reason=why)
        return
    if class_id not in access.roster.classes:
        await ws.close(code=1008, reason=f"class {class_id[:20]}: no such class")
        return
    watchers: class_watch.Watchers = ws.app.state.class_watchers
    if not watchers.take(class_id):
        await ws.close(code=1008, reason=f"at most {class_watch.MAX_WATCHERS} consoles watch a class at once")
        return
    try:
        await ws.accept()
        await class_watch.serve(ws, class_watch.Watch(access.roster, ws.app.state.manager, class_id))
    finally:
        watchers.give_back(class_id)
