"""What a tune gives back: the best candidate, its metrics, how the search went, and every candidate it ran."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..scenario import Scenario
from .constraints import Constraint
from .space import Space

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BatchRecord:
    """The best so far after one batch: ``evaluations`` runs made in all, its objective and total violation."""

    evaluations: int
    objective: float
    violation: float

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0


@dataclass(frozen=True)
class Candidates:
    """Every candidate a tune ran, in the order run: ``values`` (n, d) in the space's order, each quantity's
    column ``columns[name]`` (n,) (run metrics; the loop's figures too when they were computed), the total
    violation (n,) and ``status`` (n,): "completed", "diverged" or "invalid" (the scenario was not valid)."""

    paths: tuple[str, ...]
    values: Array
    columns: dict[str, Array]
    violation: Array
    status: NDArray[np.str_]

    def __len__(self) -> int:
        return int(self.values.shape[0])

    @property
    def feasible(self) -> NDArray[np.bool_]:
        out: NDArray[np.bool_] = self.violation == 0.0
        return out


@dataclass(frozen=True)
class TuneResult:
    """A tuned lane.

    ``best`` holds the searched fields' values (dotted path -> value) of the best candidate: the feasible one
    with the lowest objective, or, when no candidate met the constraints (``feasible`` False), the one of
    least total violation. ``metrics`` are that candidate's run metrics (``sim_core.metrics``) and its loop's
    figures (``constraints.LOOP_QUANTITIES``); ``evaluations`` the runs made (at most the budget);
    ``history`` the best so far after each batch; ``scenario`` the tuned scenario (the base with ``best``)."""

    lane: str
    objective: str
    constraints: tuple[Constraint, ...]
    space: Space
    best: dict[str, Any]
    metrics: dict[str, float]
    violation: float
    evaluations: int
    budget: int
    seed: int
    history: tuple[BatchRecord, ...]
    candidates: Candidates
    scenario: Scenario

    @property
    def feasible(self) -> bool:
        return self.violation == 0.0

    @property
    def value(self) -> float:
        """The best candidate's objective."""
        return self.metrics[self.objective]

    @property
    def at_bound(self) -> tuple[str, ...]:
        """The searched fields whose best value is an end of its range: the optimum may lie beyond it."""
        return tuple(p.path for p in self.space.params if self.best[p.path] in (p.lo, p.hi)
                     or (not p.integer and min(abs(self.best[p.path] - p.lo), abs(self.best[p.path] - p.hi))
                         <= 1e-9 * max(abs(p.lo), abs(p.hi))))


def pareto_front(points: Array) -> NDArray[np.intp]:
    """Indices of the non-dominated rows of ``points`` (n, k), every column minimised, in increasing order of
    the first column: row i is dominated if another is no worse in every column and better in one. Rows with a
    NaN are left out."""
    ok = np.flatnonzero(np.all(np.isfinite(points), axis=1))
    P = points[ok]
    order = np.lexsort(P.T[::-1])  # by the first column, then the next ...
    keep: list[int] = []
    for i in order:
        p = P[i]
        dominated = False
        for j in keep:
            q = P[j]
            if np.all(q <= p) and np.any(q < p):
                dominated = True
                break
        if not dominated and not any(np.array_equal(P[j], p) for j in keep):
            keep.append(int(i))
    out: NDArray[np.intp] = ok[np.array(keep, dtype=np.intp)] if keep else np.zeros(0, dtype=np.intp)
    return out
