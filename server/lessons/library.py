"""The lessons on offer: the files shipped in this package and a teacher's own (``PM1R_LESSONS_DIR``).

Each file (``*.yaml``, ``*.yml`` or ``*.json``) is one lesson. A file that does not parse or does not validate
is refused with its name, the field and the reason, and logged; the other lessons still load. Lessons are
listed shipped first, each folder in file-name order.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

import sim_core

from .goal import Checked, evaluate, result_facts
from .model import Lesson

SHIPPED = Path(__file__).resolve().parent
SUFFIXES = (".yaml", ".yml", ".json")
log = logging.getLogger("pm1r.lessons")


@dataclass(frozen=True)
class Refused:
    """A lesson file that was not loaded, and why (its name, the field and the reason)."""

    file: str
    error: str

    def to_data(self) -> dict[str, str]:
        return {"file": self.file, "error": self.error}


@dataclass
class Library:
    lessons: dict[str, Lesson] = field(default_factory=dict)
    source: dict[str, str] = field(default_factory=dict)  # id -> "shipped" or "teacher"
    refused: list[Refused] = field(default_factory=list)

    def get(self, lesson_id: str) -> Lesson | None:
        return self.lessons.get(lesson_id)


def describe(exc: ValidationError) -> str:
    """pydantic's errors as one line each: ``goal.conditions.0: 'adrc.iea < 1': unknown metric ...``."""
    lines = []
    for err in exc.errors():
        path = ".".join(str(p) for p in err["loc"])
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown field"
        elif err["type"] == "missing":
            msg = "required"
        lines.append(f"{path}: {msg}" if path else msg)  # a check across fields names its field itself
    return "; ".join(lines)


def parse(text: str, name: str) -> Lesson:
    """A lesson from a file's text; ValueError naming the file, the field and the reason."""
    try:
        data: Any = json.loads(text) if name.endswith(".json") else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{name}: not valid {'JSON' if name.endswith('.json') else 'YAML'}: "
                         f"{' '.join(str(exc).split())}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{name}: a lesson is a mapping of fields (id, title, ...), not {type(data).__name__}")
    try:
        return Lesson.model_validate(data)
    except ValidationError as exc:
        raise ValueError(f"{name}: {describe(exc)}") from None


def _files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.suffix in SUFFIXES and p.is_file())


def load(teacher_dir: Path | None = None) -> Library:
    """The shipped lessons and those in ``teacher_dir``; refused files are kept in ``refused`` and logged."""
    lib = Library()
    folders: list[tuple[str, Path]] = [("shipped", SHIPPED)]
    if teacher_dir is not None:
        folders.append(("teacher", teacher_dir))
    for source, folder in folders:
        try:
            files = _files(folder)
        except OSError as exc:
            lib.refused.append(Refused(str(folder), f"cannot read the lessons folder: {exc.strerror or exc}"))
            log.warning("lessons: cannot read %s: %s", folder, exc.strerror or exc)
            continue
        for path in files:
            name = path.name if source == "shipped" else str(path)
            try:
                lesson = parse(path.read_text(encoding="utf-8"), path.name)
                if lesson.id in lib.lessons:
                    raise ValueError(f"{path.name}: id: {lesson.id!r} is already the id of a {lib.source[lesson.id]}"
                                     " lesson; choose another")
            except (OSError, UnicodeDecodeError, ValueError) as exc:
                reason = f"{path.name}: cannot read it: {exc}" if isinstance(exc, OSError | UnicodeDecodeError) \
                    else str(exc)
                lib.refused.append(Refused(name, reason))
                log.warning("lesson refused: %s", reason)
                continue
            lib.lessons[lesson.id] = lesson
            lib.source[lesson.id] = source
    return lib


def simulate(lesson: Lesson, solution: bool = False) -> sim_core.Result:
    """Run the lesson's start, or its solution (from the start, or as a live retune at ``solution_at``)."""
    if not solution:
        return sim_core.simulate(lesson.start())
    if lesson.solution_at is None:
        return sim_core.simulate(lesson.solved())
    start = lesson.start()
    run = sim_core.Run(start)
    run.advance(round(lesson.solution_at / start.ts))
    run.retune(lesson.solution)
    run.advance()
    return run.result()


def check_result(lesson: Lesson, result: sim_core.Result) -> list[Checked]:
    """The lesson's goal on a finished simulation."""
    return evaluate(lesson.goal, result_facts(lesson.goal, result))
