"""Classes and their students in the index, and the teacher token's SHA-256 in the data directory: a student's
token and the teacher's are kept as their SHA-256 only, never as text."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from server.store.database import Database

TEACHER_TOKEN_FILE = "teacher-token.sha256"


@dataclass
class ClassRow:
    id: str
    created: str
    name: str
    code: str | None  # the join code; None: joining is closed


@dataclass
class StudentRow:
    id: str
    class_id: str
    created: str
    name: str
    token_sha256: bytes
    revoked: str | None = None


@dataclass
class ProgressRow:
    """How far one student is in one lesson: opened, the step they are on, checked how often, passed when and with
    which values (the goal's conditions, by their text)."""

    student_id: str
    lesson_id: str
    opened: str
    updated: str
    step: int = 0
    checks: int = 0
    run_id: str | None = None
    passed_at: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)


@dataclass
class ClassState:
    """What the teacher set for a class: the scenario or lesson pushed to every student's next Start, the run on
    the projector, and whether the students' controls are locked."""

    class_id: str
    push: dict[str, Any] | None = None
    spotlight: dict[str, Any] | None = None
    locked: bool = False


@dataclass
class ShareRow:
    """A capability link to one run's recording: its secret kept as its SHA-256 only."""

    id: str
    run_id: str
    secret_sha256: bytes
    created: str
    expires: str
    revoked: str | None = None
    owner: str | None = None


class ClassStore:
    """The classes and students of a data directory (rows of its index), and the teacher token's digest (a file)."""

    def __init__(self, db: Database, root: Path) -> None:
        self.db = db
        self.root = root

    def classes(self) -> list[ClassRow]:
        return [ClassRow(id=r["id"], created=r["created"], name=r["name"], code=r["code"])
                for r in self.db.read("SELECT * FROM classes ORDER BY created, id")]

    def students(self) -> list[StudentRow]:
        return [StudentRow(id=r["id"], class_id=r["class_id"], created=r["created"], name=r["name"],
                           token_sha256=bytes(r["token_sha256"]), revoked=r["revoked"])
                for r in self.db.read("SELECT * FROM students ORDER BY created, id")]

    def insert_class(self, row: ClassRow) -> None:
        self.db.insert("classes", {"id": row.id, "created": row.created, "name": row.name, "code": row.code})

    def set_code(self, class_id: str, code: str | None) -> None:
        with self.db.tx() as db:
            db.execute("UPDATE classes SET code = ? WHERE id = ?", (code, class_id))

    def insert_student(self, row: StudentRow) -> None:
        self.db.insert("students", {"id": row.id, "class_id": row.class_id, "created": row.created,
                                    "name": row.name, "token_sha256": row.token_sha256, "revoked": row.revoked})

    def revoke(self, student_id: str, when: str) -> None:
        with self.db.tx() as db:
            db.execute("UPDATE students SET revoked = ? WHERE id = ?", (when, student_id))

    def progress(self) -> list[ProgressRow]:
        return [ProgressRow(student_id=r["student_id"], lesson_id=r["lesson_id"], opened=r["opened"],
                            updated=r["updated"], step=int(r["step"]), checks=int(r["checks"]), run_id=r["run_id"],
                            passed_at=r["passed_at"], metrics=json.loads(r["metrics"]))
                for r in self.db.read("SELECT * FROM progress ORDER BY opened, student_id, lesson_id")]

    def keep_progress(self, row: ProgressRow) -> None:
        with self.db.tx() as db:
            db.execute("INSERT OR REPLACE INTO progress (student_id, lesson_id, opened, updated, step, checks, run_id, "
                       "passed_at, metrics) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (row.student_id, row.lesson_id, row.opened, row.updated, row.step, row.checks, row.run_id,
                        row.passed_at, json.dumps(row.metrics)))

    def class_states(self) -> list[ClassState]:
        return [ClassState(class_id=r["class_id"], push=json.loads(r["push"]) if r["push"] else None,
                           spotlight=json.loads(r["spotlight"]) if r["spotlight"] else None, locked=bool(r["locked"]))
                for r in self.db.read("SELECT * FROM class_state")]

    def keep_class_state(self, state: ClassState) -> None:
        with self.db.tx() as db:
            db.execute("INSERT OR REPLACE INTO class_state (class_id, push, spotlight, locked) VALUES (?, ?, ?, ?)",
                       (state.class_id, json.dumps(state.push) if state.push is not None else None,
                        json.dumps(state.spotlight) if state.spotlight is not None else None, int(state.locked)))

    def shares(self) -> list[ShareRow]:
        return [ShareRow(id=r["id"], run_id=r["run_id"], secret_sha256=bytes(r["secret_sha256"]), created=r["created"],
                         expires=r["expires"], revoked=r["revoked"], owner=r["owner"])
                for r in self.db.read("SELECT * FROM shares ORDER BY created, id")]

    def insert_share(self, row: ShareRow) -> None:
        self.db.insert("shares", {"id": row.id, "run_id": row.run_id, "secret_sha256": row.secret_sha256,
                                  "created": row.created, "expires": row.expires, "revoked": row.revoked,
                                  "owner": row.owner})

    def revoke_share(self, share_id: str, when: str) -> None:
        with self.db.tx() as db:
            db.execute("UPDATE shares SET revoked = ? WHERE id = ?", (when, share_id))

    @property
    def teacher_token_path(self) -> Path:
        return self.root / TEACHER_TOKEN_FILE

    def teacher_digest(self) -> bytes | None:
        """The SHA-256 of the teacher token made at an earlier start, if any."""
        try:
            data = self.teacher_token_path.read_text().strip()
        except FileNotFoundError:
            return None
        return bytes.fromhex(data) if len(data) == 64 else None

    def keep_teacher_digest(self, digest: bytes) -> None:
        path = self.teacher_token_path
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(digest.hex() + "\n")
        os.replace(tmp, path)
