"""/api/classes, /api/join, /api/me: the teacher's classes and their join codes, a student joining one, and who
the server takes a caller for."""

from __future__ import annotations

import asyncio
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Path, Request, Response, status

from server.api.credentials import BackOff
from server.api.deps import AccessDep, MaybeCallerDep, TeacherDep, client_address
from server.api.errors import documented
from server.errors import Conflict
from server.models import ClassCreate, ClassOut, JoinOut, JoinRequest, MeOut, StudentOut
from server.services.classes import Roster
from server.store import ClassRow, StudentRow

router = APIRouter(tags=["classes"])
ClassId = Annotated[str, Path(pattern=r"^[0-9a-f]{8}$", description="class id: 8 hex digits")]
StudentId = Annotated[str, Path(pattern=r"^[0-9a-f]{12}$", description="student id: 12 hex digits")]
TEACHER_ONLY = documented(401, 403, 409, 429)  # 409: a solo server has no classes


def student_out(s: StudentRow) -> StudentOut:
    return StudentOut(id=s.id, name=s.name, class_id=s.class_id, joined=s.created, removed=s.revoked)


def class_out(c: ClassRow, roster: Roster | None = None) -> ClassOut:
    students = [student_out(s) for s in roster.students_of(c.id)] if roster is not None else None
    return ClassOut(id=c.id, name=c.name, code=c.code, created=c.created, students=students)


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
                                 "class": class_out(access.roster.get(student.class_id))})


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
async def get_class(class_id: ClassId, teacher: TeacherDep, roster: RosterDep) -> ClassOut:
    """A class, its code and its students (the teacher only)."""
    return class_out(roster.get(class_id), roster)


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
