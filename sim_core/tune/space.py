"""The search space of a tune: dotted paths, each over a range, mapped to and from the unit cube.

The optimiser works in ``[0, 1]^d``; ``Space.values`` maps a point to the fields' values: linearly, or
logarithmically where a range spans a decade or more (``lo > 0`` and ``hi / lo >= 10``), so that 10..100 gets
as many candidates as 100..1000. An integer field (its value in the base scenario is an integer) takes the
integers lo..hi, each the same share of the cube.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .._overrides import lookup
from ..controllers import ADRC, MFC
from ..exceptions import ScenarioError
from ..scenario import DEFAULT_LIMITS, Limits, Scenario, with_overrides

Array = NDArray[np.float64]
Scale = Literal["linear", "log"]
PARAM_FORMS = "PATH=LO:HI (log-spaced if LO > 0 and HI/LO >= 10), PATH=LO:HI:log or PATH=LO:HI:linear"
LOG_SPAN = 10.0  # a range with hi / lo at least this is searched on a log scale unless told otherwise


@dataclass(frozen=True)
class Param:
    """One searched field: its dotted path, range [lo, hi] and scale; ``integer`` fields take lo..hi."""

    path: str
    lo: float
    hi: float
    scale: Scale = "linear"
    integer: bool = False

    def value(self, u: Array) -> Array:
        """The field's values at the unit coordinates ``u`` (each in [0, 1])."""
        if self.integer:  # lo - 1/2 .. hi + 1/2, rounded: each integer the same share
            x = self.lo - 0.5 + u * (self.hi - self.lo + 1.0)
            out: Array = np.clip(np.round(x), self.lo, self.hi)
            return out
        if self.scale == "log":
            out = np.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        else:
            out = self.lo + u * (self.hi - self.lo)
        return np.clip(out, self.lo, self.hi)  # exp's rounding must not leave the range

    def unit(self, value: float) -> float:
        """The unit coordinate of ``value`` (the inverse of ``value``, for a start point)."""
        if self.integer:
            return float(np.clip((value - self.lo + 0.5) / (self.hi - self.lo + 1.0), 0.0, 1.0))
        if self.scale == "log":
            return float(np.clip(math.log(value / self.lo) / math.log(self.hi / self.lo), 0.0, 1.0))
        return float(np.clip((value - self.lo) / (self.hi - self.lo), 0.0, 1.0))


@dataclass(frozen=True)
class Space:
    """The searched fields, in order: a point of the unit cube is one candidate's overrides."""

    params: tuple[Param, ...]

    @property
    def dim(self) -> int:
        return len(self.params)

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(p.path for p in self.params)

    def values(self, U: Array) -> Array:
        """The fields' values (n, d) at the unit points ``U`` (n, d)."""
        return np.stack([p.value(U[:, j]) for j, p in enumerate(self.params)], axis=1)

    def overrides(self, row: Array) -> dict[str, Any]:
        """One candidate's dotted-path overrides from its values (integers as int)."""
        return {p.path: int(v) if p.integer else float(v)
                for p, v in zip(self.params, row.tolist(), strict=True)}


def parse_param(text: str) -> tuple[str, float, float, Scale | None]:
    """``PATH=LO:HI[:log|:linear]`` as (path, lo, hi, scale or None for the automatic choice)."""
    path, sep, spec = text.partition("=")
    parts = [s.strip() for s in spec.split(":")]
    if not sep or not path.strip() or len(parts) not in (2, 3):
        raise ScenarioError(f"--param {text!r}: expected {PARAM_FORMS}, e.g. lanes.adrc.omega=50:1500")
    scale: Scale | None = None
    if len(parts) == 3:
        if parts[2] not in ("log", "linear"):
            raise ScenarioError(f"--param {text!r}: the scale {parts[2]!r} is not 'log' or 'linear'; "
                                f"allowed: {PARAM_FORMS}")
        scale = "log" if parts[2] == "log" else "linear"
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ScenarioError(f"--param {text!r}: LO and HI must be numbers; allowed: {PARAM_FORMS}") from None
    return path.strip(), lo, hi, scale


def make_space(base: Scenario, ranges: Mapping[str, tuple[float, float]], lane: str,
               scales: Mapping[str, Scale] | None = None, limits: Limits = DEFAULT_LIMITS) -> Space:
    """The space of ``ranges`` (path -> (lo, hi)) over ``base``, checked: each path a real or integer field of
    the base (a lane's field only of the tuned ``lane``), lo < hi, both finite, and each end valid on its own
    with the base. ScenarioError names the path, the value and what is allowed."""
    if not ranges:
        raise ScenarioError("params: give at least one PATH=LO:HI to search, e.g. lanes.adrc.omega=50:1500")
    data = base.to_data()
    seen: set[str] = set()
    params: list[Param] = []
    for path, (lo, hi) in ranges.items():
        parts = path.split(".")
        if parts[0] == "lanes" and len(parts) >= 2 and parts[1] != lane:
            raise ScenarioError(f"{path}: the tuned lane is {lane!r}; search its fields (lanes.{lane}.*) or the "
                                "scenario's (plant.*, ...)")
        if path in seen:
            raise ScenarioError(f"{path}: searched twice; give each field one range")
        seen.add(path)
        current = lookup(data, path)
        if isinstance(current, bool) or not isinstance(current, int | float):
            raise ScenarioError(f"{path} = {current!r}: not a number; only real and integer fields are searched")
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo >= hi:
            raise ScenarioError(f"{path}={lo:g}:{hi:g}: needs finite LO < HI")
        integer = isinstance(current, int)
        if integer and (lo != round(lo) or hi != round(hi)):
            raise ScenarioError(f"{path}={lo:g}:{hi:g}: an integer field; LO and HI must be integers")
        for end in (lo, hi):
            try:
                with_overrides(base, {path: int(end) if integer else end}, limits)
            except ScenarioError as exc:
                raise ScenarioError(f"{path}={lo:g}:{hi:g}: the end {end:g} is not valid: {exc}") from None
        scale = (scales or {}).get(path)
        if scale == "log" and lo <= 0:
            raise ScenarioError(f"{path}={lo:g}:{hi:g}:log: a log range needs LO > 0")
        if scale is None:
            scale = "log" if not integer and lo > 0 and hi / lo >= LOG_SPAN else "linear"
        params.append(Param(path, float(lo), float(hi), scale, integer))
    return Space(tuple(params))


GAIN_RANGE = (0.1, 100.0)  # beta_hat, alpha_hat, b_hat [rad/(s^2 V)]: about the motor's 1.30, low and high
KP_RANGE = (0.1, 1e4)  # [1/s^2]
KD_RANGE = (0.1, 200.0)  # [1/s]
OMEGA_RANGE = (20.0, 5000.0)  # the ESO's bandwidth [rad/s], below 0.9 of Euler's limit 2 / ts for that ESO


def default_ranges(scenario: Scenario, lane: str) -> dict[str, tuple[float, float]]:
    """The space a fair comparison searches for ``lane``, by its controller: the input-gain estimate and the PD
    gains of every controller, and the ESO's bandwidth of ADRC (below 0.9 x 2 / ts for a forward-Euler ESO)."""
    model = scenario.lanes[lane]
    p = f"lanes.{lane}."
    if isinstance(model, ADRC):
        top = OMEGA_RANGE[1] if model.discretization == "zoh" else min(OMEGA_RANGE[1], 0.9 * 2.0 / scenario.ts)
        gain = {p + "omega": (OMEGA_RANGE[0], top), p + "beta_hat": GAIN_RANGE}
    elif isinstance(model, MFC):
        gain = {p + "alpha_hat": GAIN_RANGE}
    else:
        gain = {p + "b_hat": GAIN_RANGE}
    return {**gain, p + "kp": KP_RANGE, p + "kd": KD_RANGE}
