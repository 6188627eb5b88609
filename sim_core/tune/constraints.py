"""What a tune may ask of a candidate: limits on its run metrics and on its linearised loop, and how far a
candidate is from meeting them.

A constraint is ``QUANTITY<VALUE`` or ``QUANTITY>VALUE`` (``<=``/``>=`` read the same): QUANTITY one of the run
metrics (``sim_core.metrics.METRIC_NAMES``) or of the loop's figures (``LOOP_QUANTITIES``, from
``sim_core.analysis``). A candidate's violation of one constraint is relative, ``(x - v) / |v|`` for ``x < v``
(``(v - x) / |v|`` for ``x > v``; ``|v|`` taken as 1 for v = 0), and 0 when met; its total violation the sum
over the constraints, infinite when a quantity could not be had (the run diverged, the scenario was invalid).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from ..exceptions import ScenarioError
from ..metrics import METRIC_NAMES, UNITS

Array = NDArray[np.float64]

#: the linearised loop's figures a constraint may name (``loop_figures``), with their units
LOOP_QUANTITIES: Final = {
    "gain_margin_db": "dB",
    "phase_margin_deg": "deg",
    "modulus_margin": "1",
    "noise_u_hf": "V/rad",
}
LOOP_DESCRIPTIONS: Final = {
    "gain_margin_db": "gain margin of the loop broken at the plant input (inf without a phase crossover)",
    "phase_margin_deg": "phase margin at the gain crossover (inf without one)",
    "modulus_margin": "min |1 + L| over the frequencies: the distance of the loop gain to -1 (1 / max |S|)",
    "noise_u_hf": "max |u / noise| over the top decade below 0.9 of the Nyquist frequency [V/rad]",
}
QUANTITIES: Final = {**UNITS, **LOOP_QUANTITIES}
CONSTRAINT_FORMS = "QUANTITY<VALUE or QUANTITY>VALUE, e.g. 'tv_u<50' or 'phase_margin_deg>45'"
_FORM = re.compile(r"^\s*([a-z_0-9]+)\s*(<=|>=|<|>)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Constraint:
    """``quantity < bound`` (``sense`` "<") or ``quantity > bound`` (">")."""

    quantity: str
    sense: Literal["<", ">"]
    bound: float

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise ScenarioError(f"constraint {self.quantity!r}: unknown quantity; allowed: {', '.join(QUANTITIES)}")
        if self.sense not in ("<", ">"):
            raise ScenarioError(f"constraint {self.quantity}{self.sense}: the sense must be '<' or '>'")
        if not math.isfinite(self.bound):
            raise ScenarioError(f"constraint {self.quantity}{self.sense}{self.bound}: the bound must be finite")

    @property
    def on_loop(self) -> bool:
        """True for a figure of the linearised loop (it needs an analysis of each candidate)."""
        return self.quantity in LOOP_QUANTITIES

    def violation(self, x: Array) -> Array:
        """The relative violation of each value in ``x`` (0 when met, inf for NaN)."""
        scale = abs(self.bound) if self.bound != 0 else 1.0
        with np.errstate(invalid="ignore"):
            over = (x - self.bound) if self.sense == "<" else (self.bound - x)
            v: Array = np.where(np.isnan(x), np.inf, np.maximum(over, 0.0) / scale)
        return v

    def __str__(self) -> str:
        return f"{self.quantity}{self.sense}{self.bound:g}"


def parse_constraint(text: str) -> Constraint:
    """``'tv_u<50'`` -> Constraint("tv_u", "<", 50.0); ScenarioError naming the text and the allowed forms."""
    m = _FORM.match(text)
    if m is None:
        raise ScenarioError(f"--constraint {text!r}: expected {CONSTRAINT_FORMS}; quantities: {', '.join(QUANTITIES)}")
    name, op, value = m.groups()
    if name not in QUANTITIES:
        raise ScenarioError(f"--constraint {text!r}: unknown quantity {name!r}; allowed: {', '.join(QUANTITIES)}")
    try:
        bound = float(value)
    except ValueError:
        raise ScenarioError(f"--constraint {text!r}: the bound {value!r} is not a number") from None
    if not math.isfinite(bound):
        raise ScenarioError(f"--constraint {text!r}: the bound must be finite")
    return Constraint(name, "<" if op.startswith("<") else ">", bound)


def check_objective(name: str) -> str:
    """The objective, a run metric (lower is better); ScenarioError otherwise."""
    if name not in METRIC_NAMES:
        raise ScenarioError(f"objective = {name!r}: unknown; allowed (run metrics, minimised): "
                            f"{', '.join(METRIC_NAMES)}")
    return name


def total_violation(constraints: tuple[Constraint, ...], columns: dict[str, Array], n: int) -> Array:
    """Each candidate's total violation from its quantities (``columns[name]``, shape (n,))."""
    total = np.zeros(n)
    for c in constraints:
        total += c.violation(columns[c.quantity])
    return total
