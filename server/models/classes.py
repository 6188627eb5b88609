"""The public models of the classroom's part of the REST API: classes, students joining, the teacher's console,
and share links."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field


class ClassCreate(BaseModel):
    """A new class: its name (a join code is made for it)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=40, description="e.g. Control 2B, Tuesday")


class StudentOut(BaseModel):
    id: str
    name: str
    class_id: str
    joined: str | None = Field(None, description="when (UTC, ISO 8601)")
    removed: str | None = Field(None, description="when the teacher removed them (their token no longer works)")


class LiveBrief(BaseModel):
    """A student's live run as the console shows it."""

    id: str
    status: str
    t: float = Field(description="simulated time reached [s]")
    duration: float = Field(description="the run's duration [s]")
    preset: str | None = None


class ProgressOut(BaseModel):
    """How far a student is in one lesson."""

    lesson: str = Field(description="lesson id")
    opened: str = Field(description="first checked (UTC, ISO 8601)")
    updated: str = Field(description="last checked")
    step: int = Field(description="the furthest step the student's page reported (0: the first)")
    checks: int = Field(description="how often the goal was checked")
    run: str | None = Field(None, description="the run last checked")
    passed: bool
    passed_at: str | None = Field(None, description="when the goal was first met")
    metrics: dict[str, Any] = Field(default_factory=dict, description="the values that passed it, by condition")


class RosterStudent(StudentOut):
    """A student as the teacher's console sees them."""

    last_seen: str | None = Field(None, description="their last request since the server started (UTC)")
    live: list[LiveBrief] = Field(default_factory=list, description="their live runs going now")
    lesson: str | None = Field(None, description="the lesson they checked last")
    step: int | None = Field(None, description="their step in it")
    passed: list[str] = Field(default_factory=list, description="the lessons whose goal they have met")


class ClassPush(BaseModel):
    """What every student's next Start uses: a preset with overrides, or a lesson; and whether their controls
    are locked. Empty: nothing pushed."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    preset: str | None = Field(None, description="a preset (GET /api/presets)")
    overrides: dict[str, Any] = Field(default_factory=dict, description="dotted paths on the preset")
    lesson: str | None = Field(None, description="a lesson id (GET /api/lessons), instead of a preset")
    locked: bool = Field(False, description="the students may not change their live runs (PATCH: 403)")


class PushOut(BaseModel):
    preset: str | None = None
    overrides: dict[str, Any] = Field(default_factory=dict)
    lesson: str | None = None
    at: str = Field(description="when it was pushed (UTC): a page uses a push once")


class SpotlightIn(BaseModel):
    model_config = ConfigDict(extra="forbid")

    run_id: str | None = Field(pattern=r"^[0-9a-f]{16}$", description="the run on the projector; null: none")
    hide_names: bool = Field(False, description="the projector view shows no student's name")


class SpotlightOut(BaseModel):
    run_id: str
    hide_names: bool
    owner_name: str | None = None
    at: str


class ClassOut(BaseModel):
    id: str
    name: str
    code: str | None = Field(description="the join code (6 characters, no look-alikes); none: joining is closed")
    created: str | None = None
    students: list[RosterStudent] | None = Field(None, description="GET /api/classes/{id} only")
    push: PushOut | None = Field(None, description="what the students' next Start uses")
    locked: bool = Field(False, description="the students' controls are locked")
    spotlight: SpotlightOut | None = Field(None, description="the run on the projector (GET /api/classes/{id})")


class ShareOut(BaseModel):
    """A share link of a run's recording."""

    id: str
    run: str
    created: str
    expires: str = Field(description="when it stops working (UTC), unless revoked first")
    revoked: str | None = None
    working: bool = Field(description="neither revoked nor expired")
    url: str | None = Field(None, description="the recording, without a token: given once, when the link is made")
    viewer_url: str | None = Field(None, description="the bundled Rerun viewer showing it (pm1r serve --rerun)")


class ClassRuns(BaseModel):
    """The class's live runs that a pause or resume changed."""

    changed: list[str] = Field(description="run ids")
    skipped: dict[str, str] = Field(default_factory=dict, description="run id -> why it was left as it was")


class JoinRequest(BaseModel):
    """Joining a class: the code the teacher shows, and the name the student goes by."""

    model_config = ConfigDict(extra="forbid")

    code: str = Field(min_length=1, max_length=32, description="the class's join code (any case)")
    name: str = Field(min_length=1, max_length=40, description="the student's name, as the teacher will see it")


class JoinOut(BaseModel):
    student: StudentOut
    token: str = Field(description="the student's own Bearer token: keep it; the server keeps only its SHA-256")


class MeOut(BaseModel):
    """Who the server takes the caller for."""

    mode: Literal["solo", "class"]
    role: Literal["solo", "teacher", "student", "anonymous"]
    student: StudentOut | None = None
    class_: ClassOut | None = Field(None, alias="class")

    model_config = ConfigDict(populate_by_name=True)
