"""``pm1r lessons``: list the lessons, show one, and check a lesson's start or solution by simulating it.

    pm1r lessons                          (every lesson; refused lesson files are named on stderr)
    pm1r lessons show wrong-beta          (its steps, controls, goal and hints)
    pm1r lessons check wrong-beta         (exit 1: the start does not meet the goal)
    pm1r lessons check wrong-beta --solution   (exit 0: the solution does)

Teacher lessons come from PM1R_LESSONS_DIR or --lessons-dir.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: `pm1r lessons --help` needs none of it
    from server.lessons import Checked, Lesson, Library


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = ("Guided, checked exercises: each starts from a preset, lets you move a few controls and "
                     "checks a goal on the run's metrics (docs/lessons.md).")
    p.epilog = "Exit codes of check: 0 the goal is met, 1 it is not, 2 no such lesson."
    p.add_argument("--lessons-dir", type=Path, metavar="DIR",
                   help="a teacher's lesson files, beside the shipped ones (default: PM1R_LESSONS_DIR)")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    show = actions.add_parser("show", help="print a lesson: steps, controls, goal, hints")
    show.add_argument("id", metavar="ID")
    check = actions.add_parser("check", help="simulate a lesson's start (or --solution) and check its goal")
    check.add_argument("id", metavar="ID")
    check.add_argument("--solution", action="store_true", help="run the lesson's solution instead of its start")
    check.add_argument("--json", action="store_true", help="print the conditions as JSON")


def _library(args: argparse.Namespace) -> Library:
    from server import lessons

    folder = args.lessons_dir
    if folder is None and os.environ.get("PM1R_LESSONS_DIR"):
        folder = Path(os.environ["PM1R_LESSONS_DIR"])
    logging.getLogger("pm1r.lessons").addHandler(logging.NullHandler())  # said below, once, in the CLI's words
    lib = lessons.load(folder)
    for refused in lib.refused:
        print(f"warning: lesson refused: {refused.error}", file=sys.stderr)
    return lib


def _value(value: float | str | None) -> str:
    if value is None:
        return "none"
    return value if isinstance(value, str) else f"{value:.4g}"


def _lines(checked: list[Checked]) -> list[str]:
    width = max(len(c.condition.text) for c in checked)
    out = []
    for c in checked:
        unit = f" {c.condition.unit}" if c.condition.unit not in ("", "1") and not isinstance(c.value, str) else ""
        out.append(f"  [{'met' if c.met else 'NOT'}] {c.condition.text.ljust(width)}   value {_value(c.value)}{unit}"
                   f" (target {c.condition.op} {_value(c.target)})")
    return out


def _list(lib: Library) -> int:
    width = max((len(i) for i in lib.lessons), default=0)
    for lesson_id, lesson in lib.lessons.items():
        mark = "  (teacher)" if lib.source[lesson_id] == "teacher" else ""
        print(f"{lesson_id.ljust(width)}  {lesson.title}{mark}")
        goal = ", ".join(c.text for c in lesson.goal.conditions)
        print(textwrap.fill(f"{lesson.teaches} [{lesson.preset}; goal: {goal}]", width=100,
                            initial_indent=" " * (width + 2), subsequent_indent=" " * (width + 2)))
    return 0


def _show(lesson: Lesson) -> int:
    print(f"{lesson.id}: {lesson.title}\n{textwrap.fill(lesson.teaches, width=100)}\n")
    print(f"starts from: preset {lesson.preset}"
          + "".join(f"\n  {k} = {json.dumps(v)}" for k, v in lesson.overrides.items()))
    print(f"you may move: {', '.join(lesson.controls)}\n")
    for i, step in enumerate(lesson.steps, 1):
        extra = ", ".join(x for x in (step.chart and f"look at: {step.chart}", step.equation and f"eq. {step.equation}")
                          if x)
        print(textwrap.fill(f"{i}. {step.text}" + (f" ({extra})" if extra else ""), width=100, subsequent_indent="   "))
    window = (f" over {lesson.goal.t0 or 0:g} s <= t < {lesson.goal.t1:g} s" if lesson.goal.t1 is not None
              else f" from t = {lesson.goal.t0:g} s" if lesson.goal.t0 is not None else "")
    print(f"\ngoal{window}: " + "; ".join(c.text for c in lesson.goal.conditions))
    for i, hint in enumerate(lesson.hints, 1):
        print(f"hint {i}: {hint}")
    return 0


def _check(lesson: Lesson, solution: bool, as_json: bool) -> int:
    from server import lessons

    result = lessons.simulate(lesson, solution)
    checked = lessons.check_result(lesson, result)
    met = all(c.met for c in checked)
    if as_json:
        data = {"lesson": lesson.id, "solution": solution, "met": met, "conditions": [c.to_data() for c in checked]}
        print(json.dumps(data, indent=2))
        return 0 if met else 1
    what = "its start"
    if solution:
        change = ", ".join(f"{k} = {json.dumps(v)}" for k, v in lesson.solution.items())
        when = f" at t = {lesson.solution_at:g} s" if lesson.solution_at is not None else ""
        what = f"its solution ({change}{when})"
    print(f"{lesson.id}: {what}, {result.scenario.duration:g} s simulated")
    print("\n".join(_lines(checked)))
    failing = sum(not c.met for c in checked)
    print("goal met" if met else f"goal not met: {failing} of {len(checked)} conditions do not hold")
    return 0 if met else 1


def command(args: argparse.Namespace) -> int:
    lib = _library(args)
    if args.action is None:
        return _list(lib)
    lesson = lib.get(args.id)
    if lesson is None:
        print(f"error: lesson {args.id!r}: no such lesson; lessons: {', '.join(lib.lessons)}", file=sys.stderr)
        return 2
    if args.action == "show":
        return _show(lesson)
    return _check(lesson, args.solution, args.json)
