"""A sweep: a base scenario, grid axes and Monte Carlo spreads, and the scenario of each of its runs."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._overrides import apply_overrides, lookup
from ..axes import AXIS_FORMS, Axis
from ..exceptions import ScenarioError
from ..monte_carlo import MonteCarloField
from ..scenario import DEFAULT_LIMITS, Limits, Scenario, validate, with_overrides

Array = NDArray[np.float64]


def count_runs(sizes: Sequence[int], samples: int, limit: int, setting: str) -> int:
    """The runs of a sweep whose axes have ``sizes`` values, ``samples`` draws each, counted before anything
    is built; over ``limit`` a ScenarioError naming the count, its shape and what sets the limit."""
    n_runs = math.prod(sizes) * samples
    if n_runs > limit:
        shape = " x ".join(map(str, sizes)) or "1"
        raise ScenarioError(f"runs = {n_runs} ({shape} configuration(s) x {samples} sample(s)): allowed <= {limit} "
                            f"({setting})")
    return n_runs


def _lookup(data: Mapping[str, Any], path: str) -> Any:
    try:
        return lookup(data, path)
    except ScenarioError:
        raise ScenarioError(f"Monte Carlo {path}: no such field in the base scenario") from None


def _overlaps(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


@dataclass(frozen=True)
class Sweep:
    """A base scenario, grid axes and Monte Carlo spreads: ``n_runs = prod(len(axis)) * samples`` runs.

    Run ``i`` is grid point ``i // samples`` (axes in C order: the first axis varies slowest) and Monte Carlo
    sample ``i % samples``. Construction checks the axes and spreads: every axis value must apply and be valid
    on its own with the base, every Monte Carlo field must be a real number in the base. A combination of
    valid values that is not valid together, or a draw outside a field's range, makes that run ``invalid``
    (``SweepResult.invalid``), not the sweep.
    """

    base: Scenario
    axes: tuple[Axis, ...] = ()
    monte_carlo: tuple[MonteCarloField, ...] = ()
    samples: int = 1
    seed: int = 0
    limits: Limits = DEFAULT_LIMITS
    _base_data: dict[str, Any] = field(init=False, repr=False, compare=False)
    _mc_values: Array = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "axes", tuple(self.axes))
        object.__setattr__(self, "monte_carlo", tuple(self.monte_carlo))
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 1:
            raise ScenarioError(f"samples = {self.samples!r}: must be an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ScenarioError(f"seed = {self.seed!r}: must be an integer >= 0")
        if self.samples > 1 and not self.monte_carlo:
            raise ScenarioError(f"samples = {self.samples}: Monte Carlo samples need at least one Monte Carlo "
                                "field, e.g. plant.J=rel:0.3")
        paths = [a.path for a in self.axes] + [m.path for m in self.monte_carlo]
        for i, p in enumerate(paths):
            for q in paths[:i]:
                if _overlaps(p, q):
                    raise ScenarioError(f"{p}: swept twice (also {q}); give each field one axis or one spread")
        data = self.base.to_data()
        object.__setattr__(self, "_base_data", data)
        for axis in self.axes:
            if not axis.values:
                raise ScenarioError(f"axis {axis.path}: no values; allowed: {AXIS_FORMS}")
            for value in axis.values:
                try:
                    with_overrides(self.base, {axis.path: value}, self.limits)
                except ScenarioError as exc:
                    raise ScenarioError(f"axis {axis.path} = {json.dumps(value)}: {exc}") from None
        for mc in self.monte_carlo:
            base = _lookup(data, mc.path)
            if isinstance(base, bool) or not isinstance(base, float):
                raise ScenarioError(f"Monte Carlo {mc.path}: the base value {base!r} is not a real number; "
                                    "spread real-valued fields (sweep integers and choices as an axis)")
        object.__setattr__(self, "_mc_values", self._draw(data))

    def _draw(self, data: Mapping[str, Any]) -> Array:
        columns = [mc.values(_lookup(data, mc.path), self.samples, self.seed) for mc in self.monte_carlo]
        return np.stack(columns, axis=1) if columns else np.zeros((self.samples, 0))

    # A sweep travels to worker processes and cluster workers once per chunk: its pickle leaves out what the
    # seed and the base give back (the draws can be millions of numbers), and the checks already passed.
    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k not in ("_base_data", "_mc_values")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        data = self.base.to_data()
        self.__dict__["_base_data"] = data
        self.__dict__["_mc_values"] = self._draw(data)

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape: one length per axis (``()`` without axes)."""
        return tuple(len(a) for a in self.axes)

    @property
    def n_configs(self) -> int:
        """Grid points (configurations)."""
        return math.prod(self.shape)

    @property
    def n_runs(self) -> int:
        return self.n_configs * self.samples

    def grid_index(self, run: int) -> tuple[int, ...]:
        """Index of run ``run`` along each axis."""
        return tuple(int(i) for i in np.unravel_index(run // self.samples, self.shape)) if self.axes else ()

    def overrides(self, run: int) -> dict[str, Any]:
        """The dotted-path overrides that turn the base into run ``run``: axis values, then Monte Carlo draws."""
        if not 0 <= run < self.n_runs:
            raise IndexError(f"run {run} is out of range 0..{self.n_runs - 1}")
        out = {a.path: a.values[i] for a, i in zip(self.axes, self.grid_index(run), strict=True)}
        sample = run % self.samples
        for j, mc in enumerate(self.monte_carlo):
            out[mc.path] = float(self._mc_values[sample, j])
        return out

    def scenario(self, run: int) -> Scenario:
        """Run ``run``'s scenario, i.e. ``with_overrides(base, overrides(run))``; ScenarioError if invalid."""
        return validate(apply_overrides(self._base_data, self.overrides(run)), self.limits)

    def scenarios(self, start: int, stop: int) -> list[Scenario | ScenarioError]:
        """The scenarios of runs start .. stop - 1; an invalid run's entry is its ScenarioError."""
        out: list[Scenario | ScenarioError] = []
        for run in range(start, stop):
            try:
                out.append(self.scenario(run))
            except ScenarioError as exc:
                out.append(exc)
        return out

    def inputs(self) -> dict[str, NDArray[Any]]:
        """The values each run uses: ``run``, one column per axis, ``sample`` and one per Monte Carlo field."""
        n = self.n_runs
        run = np.arange(n, dtype=np.int64)
        cols: dict[str, NDArray[Any]] = {"run": run}
        if self.axes:
            idx = np.unravel_index(run // self.samples, self.shape)
            for axis, i in zip(self.axes, idx, strict=True):
                cols[axis.path] = _value_column(axis.values)[i]
        if self.monte_carlo:
            sample = run % self.samples
            cols["sample"] = sample
            for j, mc in enumerate(self.monte_carlo):
                cols[mc.path] = self._mc_values[sample, j]
        return cols


def _value_column(values: Sequence[Any]) -> NDArray[Any]:
    """A column for axis values: bool, int64 or float64 when they all are, else objects (JSON for nested)."""
    if all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.int64)
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.array(values, dtype=np.float64)
    out = np.empty(len(values), dtype=object)
    numbers = all(v is None or (isinstance(v, int | float) and not isinstance(v, bool)) for v in values)
    for i, v in enumerate(values):  # one type per column: numbers (with None), else text (with None)
        out[i] = v if v is None or numbers or isinstance(v, str) else json.dumps(v)
    return out
