"""``pm1r lessons``: the list, one lesson shown, and ``check ID [--solution]`` with its exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from server import lessons
from server.cli import main

LIBRARY = lessons.load()
LESSON = "wrong-beta"


def test_lessons_lists_every_lesson(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["lessons"]) == 0
    out = capsys.readouterr().out
    for lesson_id, lesson in LIBRARY.lessons.items():
        assert f"{lesson_id}  " in out and lesson.title in out


def test_check_exits_1_at_the_start_and_0_with_the_solution(capsys: pytest.CaptureFixture[str]) -> None:
    lesson = LIBRARY.lessons[LESSON]
    assert main(["lessons", "check", LESSON]) == 1
    out = capsys.readouterr().out
    assert out.startswith(f"{LESSON}: its start, 8 s simulated\n")
    assert out.rstrip().endswith("goal not met: 2 of 2 conditions do not hold")
    assert main(["lessons", "check", LESSON, "--solution"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{LESSON}: its solution (lanes.adrc.beta_hat = 0.062), 8 s simulated\n")
    assert out.rstrip().endswith("goal met")
    for c in lesson.goal.conditions:
        assert f"[met] {c.text}" in out


def test_check_json_has_the_values_of_the_simulation(capsys: pytest.CaptureFixture[str]) -> None:
    lesson = LIBRARY.lessons["live-retune"]
    assert main(["lessons", "check", lesson.id, "--solution", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    expected = lessons.check_result(lesson, lessons.simulate(lesson, solution=True))
    assert data["met"] is True and data["solution"] is True
    assert [(c["text"], c["value"], c["met"]) for c in data["conditions"]] == \
        [(e.condition.text, e.value, e.met) for e in expected]
    assert main(["lessons", "check", lesson.id, "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["met"] is False


def test_show_prints_steps_goal_and_hints(capsys: pytest.CaptureFixture[str]) -> None:
    lesson = LIBRARY.lessons["pd-integral"]
    assert main(["lessons", "show", lesson.id]) == 0
    out = capsys.readouterr().out
    assert "you may move: lanes.pd.ki" in out
    assert "goal over 6 s <= t < 10 s: pd.iae < 0.004; pd.max_e < 0.002" in out
    assert f"hint 1: {lesson.hints[0]}" in out and "1. The PD baseline" in out


def test_an_unknown_lesson_exits_2_naming_the_lessons(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["lessons", "check", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: lesson 'nope': no such lesson; lessons: plant-and-gear, wrong-beta")
    assert main(["lessons", "check"]) == 2  # no ID: argparse's usage error
    assert "the following arguments are required: ID" in capsys.readouterr().err


def test_a_teachers_folder_from_the_option_or_the_environment(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    mine = LIBRARY.lessons[LESSON].model_dump(mode="json")
    mine["goal"]["conditions"] = [c["text"] for c in mine["goal"]["conditions"]]
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump({**mine, "id": "mine", "title": "My own"}))
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({**mine, "id": "bad", "preset": "C9"}))
    assert main(["lessons", "--lessons-dir", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    assert "mine  " in captured.out and "My own  (teacher)" in captured.out
    assert captured.err == "warning: lesson refused: bad.yaml: preset: unknown preset 'C9'; available: C1, C2, C3, " \
                           "C1-motor, C2-motor, C3-motor, demo\n"
    monkeypatch.setenv("PM1R_LESSONS_DIR", str(tmp_path))
    assert main(["lessons", "check", "mine", "--solution"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("goal met")
