"""Lessons as data: every shipped lesson starts short of its goal and its solution meets it (real simulations),
goals are checked on sim_core's metrics (also over a window), and bad lesson files are refused by name, field and
reason while the others load."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

import sim_core
from server import lessons
from server.lessons.goal import LaneFacts, check, window_metrics
from server.lessons.model import Condition

LIBRARY = lessons.load()
SHIPPED = sorted(LIBRARY.lessons)


def test_the_shipped_lessons_all_load() -> None:
    assert LIBRARY.refused == []
    assert len(LIBRARY.lessons) >= 8
    assert set(LIBRARY.source.values()) == {"shipped"}


def test_the_shipped_lessons_cover_the_paper_and_pm1rs_additions() -> None:
    moved = {path.split(".", 2)[-1] if path.startswith("lanes.") else path
             for lesson in LIBRARY.lessons.values() for path in lesson.controls}
    # the input gains, the observer's bandwidth, order and discretisation, MFC's derivative, where d enters
    assert {"beta_hat", "alpha_hat", "omega", "n_ext", "discretization", "derivative", "window",
            "disturbance.where", "ki", "reference.amplitude"} <= moved
    presets = {lesson.preset for lesson in LIBRARY.lessons.values()}
    assert {"C1", "C2-motor", "C3-motor", "demo"} <= presets
    quantities = {c.quantity for lesson in LIBRARY.lessons.values() for c in lesson.goal.conditions}
    assert {"iae", "iae_true", "sat_frac", "tv_u", "status"} <= quantities
    assert any(lesson.solution_at is not None for lesson in LIBRARY.lessons.values())  # a live retune
    assert any(lesson.goal.windowed for lesson in LIBRARY.lessons.values())
    noisy = [lesson for lesson in LIBRARY.lessons.values() if lesson.start().measurement.noise_std > 0]
    assert {lesson.start().lanes[c.lane].controller for lesson in noisy for c in lesson.goal.conditions} \
        == {"adrc", "mfc"}


@pytest.mark.parametrize("lesson_id", SHIPPED)
def test_a_shipped_lesson_is_not_passed_at_its_start_and_is_by_its_solution(lesson_id: str) -> None:
    lesson = LIBRARY.lessons[lesson_id]
    start = lessons.check_result(lesson, lessons.simulate(lesson))
    assert not all(c.met for c in start), f"{lesson_id}: its start already meets the goal: {start}"
    solved = lessons.check_result(lesson, lessons.simulate(lesson, solution=True))
    assert all(c.met for c in solved), f"{lesson_id}: its solution does not meet the goal: {solved}"
    for c in (*start, *solved):  # every condition got a value from the run
        assert c.value is not None and c.target is not None


def test_a_live_solution_is_applied_by_retune_at_its_time() -> None:
    lesson = next(x for x in LIBRARY.lessons.values() if x.solution_at is not None)
    result = lessons.simulate(lesson, solution=True)
    at = lesson.solution_at
    assert at is not None
    ts = result.scenario.ts
    k = round(at / ts)
    before = sim_core.simulate(lesson.start())
    for lane, lr in result.lanes.items():
        assert lr.signals is not None and before.lanes[lane].signals is not None
        # bit for bit the start's run up to the change, and the solution's values after it
        assert (lr.signals["u"][:k] == before.lanes[lane].signals["u"][:k]).all()
        assert not (lr.signals["u"][k:] == before.lanes[lane].signals["u"][k:]).all()
    for path, value in lesson.solution.items():
        node: Any = result.scenario.to_data()
        for part in path.split("."):
            node = node[part]
        assert node == value


def test_window_metrics_over_the_whole_run_are_the_runs_own() -> None:
    sc = sim_core.preset("demo", {"duration": 2.0})
    result = sim_core.simulate(sc)
    for lane in result.lanes.values():
        assert lane.signals is not None
        whole = window_metrics(lane.signals, sc.ts, sc.settle, None, None)
        for name, value in lane.metrics.items():
            if name == "energy":  # the signals hold the energy at each sample, not after the last one
                assert whole[name] == pytest.approx(value, rel=1e-3)
            else:
                assert whole[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
        later = window_metrics(lane.signals, sc.ts, sc.settle, 1.0, 2.0)
        assert later["iae"] < whole["iae"]
        t, e = lane.signals["t"], lane.signals["e"]
        assert later["iae"] == pytest.approx(float(abs(e[t >= 1.0 - 1e-12]).sum() * sc.ts), rel=1e-12)


def test_a_window_not_yet_reached_has_no_values() -> None:
    lesson = next(x for x in LIBRARY.lessons.values() if x.goal.t0)
    assert lesson.goal.t0 is not None
    run = sim_core.Run(lesson.start())
    run.advance(round(0.5 * lesson.goal.t0 / run.scenario.ts))  # half-way to the window
    partial = run.result()
    facts = lessons.lane_facts(lesson.goal, {n: "running" for n in partial.lanes}, partial.metrics(),
                               {n: lr.signals for n, lr in partial.lanes.items() if lr.signals is not None},
                               partial.scenario.ts, partial.scenario.settle)
    checked = lessons.evaluate(lesson.goal, facts)
    assert [(c.value, c.met) for c in checked] == [(None, False)] * len(checked)
    run.advance(round(0.5 * lesson.goal.t0 / run.scenario.ts) + 10)  # 10 samples into it
    partial = run.result()
    facts = lessons.lane_facts(lesson.goal, {n: "running" for n in partial.lanes}, partial.metrics(),
                               {n: lr.signals for n, lr in partial.lanes.items() if lr.signals is not None},
                               partial.scenario.ts, partial.scenario.settle)
    assert all(isinstance(c.value, float) for c in lessons.evaluate(lesson.goal, facts))


# ------------------------------------------------------------------------------------------ conditions


@pytest.mark.parametrize(("text", "lane", "quantity", "op", "target"), [
    ("adrc.iae < 0.1", "adrc", "iae", "<", 0.1),
    ("  mfc.sat_frac==0 ", "mfc", "sat_frac", "==", 0.0),
    ("adrc.iae <= mfc.iae", "adrc", "iae", "<=", "mfc.iae"),
    ("pd.status != diverged", "pd", "status", "!=", "diverged"),
    ("adrc.max_e_true >= 1e-3", "adrc", "max_e_true", ">=", 1e-3),
])
def test_conditions_parse(text: str, lane: str, quantity: str, op: str, target: float | str) -> None:
    c = Condition.parse(text)
    assert (c.lane, c.quantity, c.op, c.target) == (lane, quantity, op, target)
    assert c.text == text.strip()


@pytest.mark.parametrize(("text", "says"), [
    ("adrc.iea < 0.1", "unknown metric 'iea'; known: status, iae, iae_true"),
    ("adrc.iae ~ 0.1", "is not a condition like 'adrc.iae < 0.1'"),
    ("iae < 0.1", "is not a condition like"),
    ("adrc.status < completed", "a status is compared with == or !="),
    ("adrc.status == broken", "unknown status 'broken'; known: completed, diverged"),
    ("adrc.iae < mfc.speed", "unknown metric 'speed' on the right"),
    ("adrc.iae < small", "'small' is neither a number nor lane.metric"),
    ("adrc.iae < nan", "the target must be a finite number"),
])
def test_bad_conditions_say_what_is_wrong(text: str, says: str) -> None:
    with pytest.raises(ValueError) as info:
        Condition.parse(text)
    assert says in str(info.value)


def test_a_condition_holds_on_values_and_never_on_a_missing_one() -> None:
    lanes = {"adrc": LaneFacts("completed", {"iae": 0.05, "sat_frac": 0.0}),
             "mfc": LaneFacts("diverged", {"iae": math.nan, "sat_frac": 0.5})}
    assert check(Condition.parse("adrc.iae < 0.1"), lanes).met
    assert not check(Condition.parse("adrc.iae < 0.05"), lanes).met
    assert check(Condition.parse("adrc.iae <= 0.05"), lanes).met
    assert check(Condition.parse("adrc.sat_frac == 0"), lanes).met
    assert check(Condition.parse("mfc.status == diverged"), lanes).met
    got = check(Condition.parse("mfc.iae < 1"), lanes)  # a diverged lane's non-finite IAE meets nothing
    assert (got.value, got.met) == (None, False)
    assert not check(Condition.parse("adrc.iae < mfc.iae"), lanes).met
    cmp = check(Condition.parse("mfc.sat_frac > adrc.sat_frac"), lanes)
    assert (cmp.value, cmp.target, cmp.met) == (0.5, 0.0, True)


# what each operator says of a value just below, at and just above its target (written out, not computed)
TRUTH = {"<": (True, False, False), "<=": (True, True, False), ">": (False, False, True),
         ">=": (False, True, True), "==": (False, True, False), "!=": (True, False, True)}


@pytest.mark.parametrize("op", list(TRUTH))
@pytest.mark.parametrize("against", ["number", "lane"])
def test_every_operator_below_at_and_above_its_target(op: str, against: str) -> None:
    target = 0.25
    for value, expected in zip((np.nextafter(target, -1), target, np.nextafter(target, 1)), TRUTH[op], strict=True):
        lanes = {"adrc": LaneFacts("completed", {"sat_frac": float(value)}),
                 "mfc": LaneFacts("completed", {"sat_frac": target})}
        rhs = "0.25" if against == "number" else "mfc.sat_frac"
        got = check(Condition.parse(f"adrc.sat_frac {op} {rhs}"), lanes)
        assert (got.value, got.target, got.met) == (float(value), target, expected), f"{value!r} {op} {target}"
    # a lane that never saturates does not pass "sat_frac > 0"
    assert not check(Condition.parse("adrc.sat_frac > 0"), {"adrc": LaneFacts("completed", {"sat_frac": 0.0})}).met


# ----------------------------------------------------------------------------------- lesson files


def good_lesson(**changes: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "id": "my-lesson", "title": "Mine", "teaches": "Something.", "preset": "C1-motor",
        "overrides": {"duration": 1, "lanes.mfc": None}, "controls": ["lanes.adrc.omega"],
        "steps": [{"text": "Do it.", "chart": "output"}], "goal": {"conditions": ["adrc.iae < 1"]},
        "solution": {"lanes.adrc.omega": 100}, "closing": "Done.",
    }
    data.update(changes)
    return data


BAD: list[tuple[dict[str, Any], str]] = [
    (good_lesson(goal={"conditions": ["adrc.iea < 1"]}), "goal.conditions.0: 'adrc.iea < 1': unknown metric 'iea'"),
    (good_lesson(goal={"conditions": ["mfc.iae < 1"]}), "names lane 'mfc', which the scenario lacks; lanes: adrc"),
    (good_lesson(goal={"conditions": []}), "goal.conditions: List should have at least 1 item"),
    (good_lesson(goal={"conditions": ["adrc.iae < 1"], "t0": 0.5, "t1": 2}), "goal.t1 = 2.0 s is after the scenario"),
    (good_lesson(goal={"conditions": ["adrc.iae < 1"], "t0": 0.5, "t1": 0.2}), "t1 = 0.2 s must be after t0"),
    (good_lesson(controls=["lanes.adrc.omegaa"]), "controls: 'lanes.adrc.omegaa' is not a field of the lesson's"),
    (good_lesson(controls=["lanes.mfc.alpha_hat"]), "controls: 'lanes.mfc.alpha_hat' is not a field"),
    (good_lesson(solution={"lanes.adrc.kp": 3}), "solution: 'lanes.adrc.kp' is not one of the controls"),
    (good_lesson(solution={"lanes.adrc.omega": -5}), "solution: lanes.adrc.omega = -5: Input should be greater"),
    (good_lesson(overrides={"plant.J": 0}), "overrides: plant.J = 0: Input should be greater than 0"),
    (good_lesson(preset="C9"), "preset: unknown preset 'C9'; available: C1, C2"),
    (good_lesson(id="My Lesson"), "id: 'My Lesson' must match"),
    (good_lesson(steps=[{"text": "x", "chart": "speedometer"}]), "steps.0.chart: Input should be 'output'"),
    (good_lesson(colour="red"), "colour: unknown field"),
    ({k: v for k, v in good_lesson().items() if k != "goal"}, "goal: required"),
    (good_lesson(solution_at=5), "solution_at = 5.0 s is not before the end, duration = 1.0 s"),
]


@pytest.mark.parametrize(("data", "says"), BAD)
def test_a_bad_lesson_file_is_refused_with_its_field_and_reason(tmp_path: Path, data: dict[str, Any],
                                                                says: str) -> None:
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data, allow_unicode=True))
    (tmp_path / "good.json").write_text(json.dumps(good_lesson(id="fine")))
    lib = lessons.load(tmp_path)
    assert [r.file for r in lib.refused] == [str(tmp_path / "bad.yaml")]
    error = lib.refused[0].error
    assert error.startswith("bad.yaml: ")
    assert says in error, error
    assert "fine" in lib.lessons and lib.source["fine"] == "teacher"  # the others still load
    assert set(SHIPPED) < set(lib.lessons)


@pytest.mark.parametrize(("name", "text", "says"), [
    ("broken.yaml", "id: x\ntitle: [unclosed\n", "broken.yaml: not valid YAML: "),
    ("broken.json", '{"id": "x",', "broken.json: not valid JSON: "),
    ("list.yaml", "- a\n- b\n", "list.yaml: a lesson is a mapping of fields (id, title, ...), not list"),
    ("latin1.yaml", "title: caf\xe9", "latin1.yaml: cannot read it: "),
])
def test_a_file_that_does_not_parse_is_refused(tmp_path: Path, name: str, text: str, says: str,
                                               caplog: pytest.LogCaptureFixture) -> None:
    (tmp_path / name).write_bytes(text.encode("latin-1"))
    (tmp_path / "notes.txt").write_text("not a lesson: ignored")
    with caplog.at_level(logging.WARNING, logger="pm1r.lessons"):
        lib = lessons.load(tmp_path)
    assert len(lib.refused) == 1 and lib.refused[0].error.startswith(says), lib.refused
    assert [r.getMessage() for r in caplog.records] == [f"lesson refused: {lib.refused[0].error}"]
    assert set(lib.lessons) == set(SHIPPED)


def test_a_teacher_lesson_cannot_take_a_shipped_id(tmp_path: Path) -> None:
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(good_lesson(id=SHIPPED[0])))
    lib = lessons.load(tmp_path)
    assert lib.refused[0].error == f"mine.yaml: id: {SHIPPED[0]!r} is already the id of a shipped lesson; " \
                                   "choose another"
    assert lib.lessons[SHIPPED[0]] == LIBRARY.lessons[SHIPPED[0]]


def test_a_missing_teacher_folder_is_reported_and_the_shipped_lessons_load(tmp_path: Path) -> None:
    lib = lessons.load(tmp_path / "nowhere")
    assert lib.refused[0].error.startswith("cannot read the lessons folder: ")
    assert set(lib.lessons) == set(SHIPPED)
