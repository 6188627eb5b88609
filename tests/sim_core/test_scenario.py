"""Scenarios, presets and the dotted-path override mechanism: what is accepted, and what is refused how."""

from __future__ import annotations

import json

import pytest

from sim_core import Limits, Scenario, ScenarioError, UnknownPresetError, preset, validate, with_overrides
from sim_core.presets import PRESETS


def test_every_preset_validates_and_round_trips_through_json() -> None:
    for name in PRESETS:
        sc = preset(name)
        again = validate(json.loads(json.dumps(sc.to_data())))
        assert again == sc


def test_paper_presets_are_as_printed() -> None:
    c1, c2, c3 = preset("C1"), preset("C2"), preset("C3")
    p = c1.plant
    assert (p.L, p.G, p.M, p.k_i, p.k_e, p.J, p.f_c, p.f_v, p.R) == (0.25, 9.81, 0.5, 0.241, 0.024, 0.083,
                                                                      0.003, 0.001, 2.23)
    assert p.eta == pytest.approx(1 / 21) and p.u_max == 12.0
    assert p.back_emf == "paper" and p.friction == "sign" and p.output == "link"
    assert (c1.ts, c1.solver, c1.duration) == (0.001, "ode5", 10.0)
    adrc, mfc = c1.lanes["adrc"], c1.lanes["mfc"]
    assert adrc.controller == "adrc" and mfc.controller == "mfc"
    assert (adrc.omega, adrc.beta_hat, adrc.n_ext, adrc.kp, adrc.kd, adrc.discretization) == (
        300.0, 1.0, 1, 6.0, 3.0, "euler")
    assert (mfc.alpha_hat, mfc.kp, mfc.kd, mfc.derivative) == (1.0, 6.0, 3.0, "difference")
    assert c1.disturbance.terms() == []
    (d2,) = c2.disturbance.terms()
    assert (d2.kind, d2.amplitude, d2.where) == ("constant", 10.0, "output")
    (d3,) = c3.disturbance.terms()
    assert (d3.kind, d3.amplitude, d3.frequency, d3.where) == ("sine", 0.05, 12.0, "output")
    for case in ("C1", "C2", "C3"):
        motor = preset(f"{case}-motor")
        assert motor.plant.output == "motor"
        assert with_overrides(motor, {"plant.output": "link"}).model_dump(exclude={"name", "description"}) == \
            preset(case).model_dump(exclude={"name", "description"})


def test_overrides_set_nested_fields_lanes_and_list_items() -> None:
    sc = preset("C2", {"duration": 20, "lanes.adrc.omega": 200, "disturbance.amplitude": 5,
                       "lanes.pd": {"controller": "pd", "kp": 9}, "lanes.mfc": None})
    assert sc.duration == 20 and sc.lanes["adrc"].omega == 200 and sc.disturbance.amplitude == 5
    assert list(sc.lanes) == ["adrc", "pd"] and sc.lanes["pd"].kp == 9
    sc2 = with_overrides(sc, {"disturbance.extra": [{"kind": "sine", "amplitude": 1}],
                              "lanes.adrc.controller": "mfc"})
    sc3 = with_overrides(sc2, {"disturbance.extra.0.amplitude": 2.5})
    assert sc3.disturbance.extra[0].amplitude == 2.5
    assert sc2.lanes["adrc"].controller == "mfc"  # the lane starts afresh with MFC's defaults


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        ({"plant.J": -1}, ["plant.J", "-1", "greater than 0", "0.0 < J <= 1000000.0", "kg m^2"]),
        ({"ts": 0}, ["ts = 0", "greater than 0"]),
        ({"ts": float("nan")}, ["ts", "nan", "finite"]),
        ({"duration": float("inf")}, ["duration", "inf", "finite"]),
        ({"lanes.adrc.omega": "fast"}, ["lanes.adrc.omega", "'fast'", "valid number"]),
        ({"lanes.adrc.n_ext": 4}, ["lanes.adrc.n_ext", "4", "1 <= n_ext <= 3"]),
        ({"lanes.adrc.omega": 2500}, ["lanes.adrc.omega = 2500", "unstable", "below 2000 rad/s"]),
        ({"ts": 20.0}, ["ts", "20.0", "<= 10.0"]),
        ({"ts": 0.5, "duration": 0.1}, ["ts = 0.5 s is longer than duration = 0.1 s", "0 < ts <= duration"]),
        ({"disturbance.where": "motor"}, ["disturbance.where", "'motor'", "'output', 'input' or 'load'"]),
        ({"lanes.mfc.derivative": "magic"}, ["lanes.mfc.derivative", "'magic'"]),
        ({"plant.mass": 1}, ["plant.mass", "unknown field 'mass'"]),
        ({"lanes.ardc.omega": 1}, ["lanes.ardc.omega", "no lane 'ardc'", "adrc, mfc"]),
        ({"reference.extra.3.amplitude": 1}, ["reference.extra.3.amplitude", "index 3"]),
        ({"lanes.x": {"controller": "lqr"}}, ["lanes.x", "lqr"]),
        ({"lanes.BAD": {"controller": "pd"}}, ["lanes", "BAD", "must match"]),
    ],
)
def test_bad_input_names_field_value_and_range(overrides: dict[str, object], expected: list[str]) -> None:
    with pytest.raises(ScenarioError) as info:
        preset("C1", overrides)
    message = str(info.value)
    for part in expected:
        assert part in message, (part, message)


def test_unknown_fields_are_refused_everywhere() -> None:
    data = preset("C1").to_data()
    data["plant"]["colour"] = "red"
    with pytest.raises(ScenarioError, match=r"plant\.colour = 'red': unknown field"):
        validate(data)
    with pytest.raises(UnknownPresetError, match="preset = 'C9': unknown; available: C1, C2, C3"):
        preset("C9")


def test_limits_bound_horizon_samples_and_lanes() -> None:
    limits = Limits(max_duration=30.0, max_samples=20_000, max_lanes=2)
    with pytest.raises(ScenarioError, match=r"duration = 60.0: allowed 0 < duration <= 30.0 s"):
        preset("C1", {"duration": 60}, limits=limits)
    with pytest.raises(ScenarioError, match="25000 samples: at most 20000"):
        preset("C1", {"duration": 25}, limits=limits)
    with pytest.raises(ScenarioError, match="3 lanes, at most 2"):
        preset("C1", {"lanes.pd": {"controller": "pd"}}, limits=limits)


def test_a_scenario_is_a_frozen_value() -> None:
    sc = Scenario()
    with pytest.raises(ValueError):
        sc.duration = 5.0  # type: ignore[misc]
    assert sc.n_samples == 10_000 and list(sc.lanes) == ["adrc", "mfc"]


def test_overrides_may_bring_a_preset_within_the_limits() -> None:
    limits = Limits(max_duration=5.0)
    assert preset("demo", {"duration": 1.0}, limits=limits).duration == 1.0
    with pytest.raises(ScenarioError, match=r"duration = 16.0: allowed 0 < duration <= 5.0 s"):
        preset("demo", limits=limits)


def test_a_huge_value_is_described_from_its_first_characters() -> None:
    """An error quotes a value cut to 80 characters, built from no more of it than that: a whole repr of a
    10,000-level list would overflow the stack, of a 5000-digit integer raise (Python's limit on int to str), of a
    million floats take its size."""
    from sim_core._errors import shown

    deep: list[object] = []
    inner = deep
    for _ in range(10_000):
        inner.append([])
        inner = inner[0]  # type: ignore[assignment]
    floats = [0.5] * 1_000_000
    for value, starts in ((deep, "[" * 77), (10**5000, "<an integer of about 5001 digits>"),
                          (floats, repr(floats[:30])[:77]), ("x" * 10**7, "'" + "x" * 76),
                          ({"k" * 10**6: 1}, "{'" + "k" * 75)):
        with pytest.raises(ScenarioError) as info:
            preset("C1", overrides={"duration": value})
        quoted = str(info.value).split(": Input should", 1)[0].removeprefix("duration = ")
        assert quoted.startswith(starts) and len(quoted) <= 80, quoted
    for small in (1, -2.5, None, "abc", [1, [2, (3,)]], {"a": {"b": []}}, (), (1,)):
        assert shown(small) == repr(small)
