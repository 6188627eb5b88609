"""The classes of a server in class mode: each with a join code, its students with their own tokens.

A student joins with the class's code and a name and gets a token of their own (random, 192 bits), which the
server keeps as its SHA-256 only; the teacher may rotate or close the code and remove a student (their token no
longer works). Everything is in the index (``server.store.ClassStore``) and in memory here: a request's token is
found by its digest without a query."""

from __future__ import annotations

import hashlib
import secrets
import threading
from datetime import UTC, datetime

from server.access import STUDENT_PREFIX, TEACHER_OWNER, Caller
from server.errors import Conflict, NotFound
from server.store import ClassRow, ClassState, ClassStore, ProgressRow, StudentRow

CODE_ALPHABET = "ACEFGHJKMNPRTUVWXY34679"  # no look-alikes: 0 O D Q, 1 I L, 2 Z, 5 S, 8 B left out
CODE_LENGTH = 6
MAX_NAME = 40


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def token_digest(token: str) -> bytes:
    return hashlib.sha256(token.encode()).digest()


def new_code() -> str:
    return "".join(secrets.choice(CODE_ALPHABET) for _ in range(CODE_LENGTH))


def normal_code(code: str) -> str:
    """A code as typed (any case, spaces or a dash between its halves) as the server keeps it."""
    return "".join(code.split()).replace("-", "").upper()


def clean_name(name: str, field: str = "name") -> str:
    text = " ".join(name.split())
    if not text or len(text) > MAX_NAME or not text.isprintable():
        raise ValueError(f"{field} = {name!r}: 1 to {MAX_NAME} printable characters")
    return text


class Roster:
    """Every class and student of the data directory, in memory, written through to the store. Its methods may
    run in threads (each write is a transaction of the index); one lock orders them."""

    def __init__(self, store: ClassStore) -> None:
        self.store = store
        self._lock = threading.Lock()
        self.classes: dict[str, ClassRow] = {c.id: c for c in store.classes()}
        self.students: dict[str, StudentRow] = {s.id: s for s in store.students()}
        self._by_digest = {s.token_sha256: s for s in self.students.values() if s.revoked is None}
        self.progress: dict[tuple[str, str], ProgressRow] = {(p.student_id, p.lesson_id): p for p in store.progress()}
        self.states: dict[str, ClassState] = {c.class_id: c for c in store.class_states()}
        self.last_seen: dict[str, str] = {}  # student id -> their last request (in memory: "connected" on the console)

    # ------------------------------------------------------------------------------------------ reads

    def caller(self, presented: str) -> Caller | None:
        """The student whose token this is, or None (a digest looked up: no comparison of secrets to time)."""
        student = self._by_digest.get(token_digest(presented))
        if student is None or student.revoked is not None:
            return None
        self.last_seen[student.id] = _now()
        return Caller("student", student_id=student.id, name=student.name, class_id=student.class_id)

    def get(self, class_id: str) -> ClassRow:
        found = self.classes.get(class_id)
        if found is None:
            raise NotFound(f"class {class_id}: no such class; classes: {', '.join(self.classes) or 'none'}")
        return found

    def students_of(self, class_id: str) -> list[StudentRow]:
        return [s for s in self.students.values() if s.class_id == class_id]

    def state_of(self, class_id: str) -> ClassState:
        """What the teacher set for the class (nothing pushed, no spotlight, unlocked, until they do)."""
        self.get(class_id)
        return self.states.get(class_id) or ClassState(class_id)

    def progress_of(self, student_id: str) -> list[ProgressRow]:
        """The student's progress in each lesson they opened, in the order they opened them."""
        return sorted((p for (s, _), p in self.progress.items() if s == student_id), key=lambda p: p.opened)

    def current(self, student_id: str) -> ProgressRow | None:
        """The lesson the student worked on last."""
        return max(self.progress_of(student_id), key=lambda p: p.updated, default=None)

    def name_of(self, owner: str | None) -> str | None:
        """The name an owner is shown by: the teacher, a student's name, or None (no owner: solo mode)."""
        if owner is None:
            return None
        if owner == TEACHER_OWNER:
            return "the teacher"
        student = self.students.get(owner.removeprefix(STUDENT_PREFIX))
        return student.name if student is not None else "a removed student"

    # ----------------------------------------------------------------------------------------- writes

    def create(self, name: str) -> ClassRow:
        with self._lock:
            row = ClassRow(id=secrets.token_hex(4), created=_now(), name=clean_name(name), code=self._free_code())
            self.store.insert_class(row)
            self.classes[row.id] = row
            return row

    def _free_code(self) -> str:
        taken = {c.code for c in self.classes.values()}
        while (code := new_code()) in taken:
            pass
        return code

    def rotate(self, class_id: str) -> ClassRow:
        """A new join code (the old one no longer admits anyone; those who joined stay)."""
        with self._lock:
            row = self.get(class_id)
            code = self._free_code()
            self.store.set_code(class_id, code)
            row.code = code
            return row

    def close(self, class_id: str) -> ClassRow:
        """Joining closed: no code admits anyone to this class until the teacher rotates a new one."""
        with self._lock:
            row = self.get(class_id)
            self.store.set_code(class_id, None)
            row.code = None
            return row

    def join(self, code: str, name: str) -> tuple[StudentRow, str] | None:
        """A new student of the class whose code this is, and their token; None: no open class has this code."""
        wanted = normal_code(code)
        with self._lock:
            found = next((c for c in self.classes.values() if c.code is not None and c.code == wanted), None)
            if found is None:
                return None
            shown = clean_name(name)
            if any(s.name.casefold() == shown.casefold() and s.revoked is None for s in self.students_of(found.id)):
                raise Conflict(f"name = {shown!r}: a student of class {found.name!r} already has it; choose another "
                               "(or ask the teacher to remove the old one)")
            token = secrets.token_urlsafe(24)  # 192 bits
            row = StudentRow(id=secrets.token_hex(6), class_id=found.id, created=_now(), name=shown,
                             token_sha256=token_digest(token))
            self.store.insert_student(row)
            self.students[row.id] = row
            self._by_digest[row.token_sha256] = row
            return row, token

    def revoke(self, class_id: str, student_id: str) -> StudentRow:
        """The student's token no longer works; their runs and sweeps stay (the teacher's to see and delete)."""
        with self._lock:
            student = self.students.get(student_id)
            if student is None or student.class_id != class_id:
                raise NotFound(f"student {student_id}: not a student of class {class_id}")
            if student.revoked is None:
                student.revoked = _now()
                self.store.revoke(student_id, student.revoked)
                self._by_digest.pop(student.token_sha256, None)
            return student

    # ------------------------------------------------------------------------------------ the console

    def record(self, student_id: str, lesson_id: str, step: int | None, run_id: str, passed: bool,
               values: dict[str, object]) -> ProgressRow:
        """A lesson checked by a student: their progress in it, kept (a pass stays a pass, with the values that
        passed it, whatever later checks say)."""
        with self._lock:
            now = _now()
            row = self.progress.get((student_id, lesson_id)) or ProgressRow(student_id, lesson_id, opened=now,
                                                                            updated=now)
            row.updated = now
            row.checks += 1
            row.run_id = run_id
            if step is not None:
                row.step = max(row.step, step)
            if passed and row.passed_at is None:
                row.passed_at = now
                row.metrics = dict(values)
            self.store.keep_progress(row)
            self.progress[(student_id, lesson_id)] = row
            return row

    def set_state(self, class_id: str, **changes: object) -> ClassState:
        """Change what the teacher set for the class (``push``, ``spotlight``, ``locked``), kept."""
        with self._lock:
            state = self.state_of(class_id)
            for key, value in changes.items():
                setattr(state, key, value)
            self.store.keep_class_state(state)
            self.states[class_id] = state
            return state
