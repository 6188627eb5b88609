"""Disturbance terms: the plant's (input and load) terms are exactly the non-output ones, and the output's
are seen without building the terms."""

from __future__ import annotations

from typing import Any

import pytest

from sim_core.disturbances import Disturbance

CASES: list[dict[str, Any]] = [
    {},  # kind none
    {"kind": "sine", "amplitude": 2.0},  # output only
    {"kind": "step", "amplitude": 1.0, "where": "input"},
    {"kind": "none", "where": "load", "extra": [{"kind": "constant", "amplitude": 0.1, "where": "output"}]},
    {"kind": "sine", "amplitude": 1.0, "extra": [{"kind": "constant", "amplitude": 0.3, "where": "load"},
                                                 {"kind": "none", "where": "input"}]},
    {"kind": "constant", "amplitude": 1.0, "where": "load", "enabled": False},
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_plant_terms_are_the_terms_not_at_the_output(case: int) -> None:
    d = Disturbance.model_validate(CASES[case])
    want = [t.model_dump() for t in d.terms() if t.where != "output"]
    assert [t.model_dump() for t in d.plant_terms()] == want
    assert d.has_output_terms() == any(t.where == "output" for t in d.terms())
    assert len(want) == [0, 0, 1, 0, 1, 0][case]  # the cases cover none, some and switched off
