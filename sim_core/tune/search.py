"""``tune``: search a lane's gains for the lowest objective under constraints, a batch of candidates at a time.

Asked and told in batches, each batch one ``simulate_many`` call. Three quarters of the budget go to
differential evolution (DE/current-to-best/1/bin, Storn and Price 1997) from a Latin hypercube of the space: the
mutation factor dithered per generation in [0.5, 1), crossover 0.9, trials that leave the cube put on its bound
(optima often lie there), a trial replacing its parent when no worse. The last quarter goes to CMA-ES (Hansen's
standard defaults) started at the best point with the population's spread as its step, which closes in on a
minimum along a ridge or an active constraint far faster than DE. Every comparison is feasibility first
(Deb 2000): a feasible candidate beats an infeasible one, two feasible ones compare by the objective, two
infeasible ones by their total violation. The search stops early when the population has shrunk to a point.

Reproducible: the same seed gives the same candidates and the same best, bit for bit (the batch path gives a
lane the same bits in any company).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._overrides import apply_overrides, lookup
from ..batch import simulate_many
from ..exceptions import ScenarioError
from ..metrics import METRIC_NAMES
from ..results import Result
from ..scenario import DEFAULT_LIMITS, Limits, Scenario, validate, with_overrides
from .constraints import LOOP_QUANTITIES, Constraint, check_objective, total_violation
from .loop import NOT_ANALYSED, loop_figures
from .result import Array, BatchRecord, Candidates, TuneResult
from .space import Scale, Space, make_space

CR = 0.9  # crossover probability
F_LOW, F_HIGH = 0.5, 1.0  # the mutation factor's dither
MIN_POP, MAX_POP, POP_PER_DIM = 16, 128, 12
GENERATIONS = 32  # a large budget: batches of budget / GENERATIONS (the batch path is cheaper per run in large ones)
CONVERGED = 1e-9
SIGMA0 = 0.2  # CMA-ES's first step, in the unit cube


@dataclass(frozen=True)
class Progress:
    """After each batch: runs made so far, the budget, and the best so far (``BatchRecord``)."""

    evaluations: int
    budget: int
    best: BatchRecord


def population_size(dim: int, budget: int) -> int:
    """Candidates per generation: POP_PER_DIM per dimension or budget / GENERATIONS, whichever is more, within
    [MIN_POP, MAX_POP], and at most a quarter of the budget (four generations at least) but never below 4 unless
    the budget is."""
    size = min(MAX_POP, max(MIN_POP, POP_PER_DIM * dim, budget // GENERATIONS))
    return max(min(size, budget // 4), min(4, budget))


Runner = Callable[[list[Scenario]], list[Result]]
"""Runs a batch of candidates and gives their results in order (``simulate_many`` by default; a Dask cluster's
workers through ``server.workers.sweep_backends.DaskRunner``): the same arithmetic wherever it runs."""


class _Evaluator:
    """Runs batches of unit points as candidates of the lane and keeps every one of them."""

    def __init__(self, base: Scenario, lane: str, space: Space, objective: str, constraints: tuple[Constraint, ...],
                 limits: Limits, parallel: bool, figures: bool, runner: Runner | None = None) -> None:
        self.base, self.lane, self.space, self.objective = base, lane, space, objective
        self.constraints, self.limits, self.parallel = constraints, limits, parallel
        self.runner = runner
        self.on_loop = figures or any(c.on_loop for c in constraints)
        self.data = base.to_data()
        # only the lane's fields searched: overrides applied to a copy of the lane's data alone (copying the
        # whole scenario's, reference and disturbance lists included, costs more than validating it)
        self.lane_only = all(p.startswith(f"lanes.{lane}.") for p in space.paths)
        self.values: list[Array] = []
        self.columns: dict[str, list[Array]] = {}
        self.viol: list[Array] = []
        self.obj: list[Array] = []
        self.status: list[NDArray[np.str_]] = []

    def __call__(self, U: Array, start: Array | None = None) -> tuple[Array, Array]:
        """The objective and total violation of the candidates at the unit points ``U`` (n, d); ``start``: the
        last candidate's values exactly (a unit point's round trip through a log scale may move them an ulp)."""
        X = self.space.values(U)
        if start is not None:
            X[-1] = start
        n = X.shape[0]
        built: list[Scenario | None] = []
        for row in X:
            try:
                built.append(validate(self._data(self.space.overrides(row)), self.limits))
            except ScenarioError:
                built.append(None)
        valid = [sc for sc in built if sc is not None]
        if not valid:
            results: Iterator[Result] = iter([])
        elif self.runner is not None:  # (elsewhere: a Dask cluster's workers, each running a part of the batch)
            results = iter(self.runner(valid))
        else:
            results = iter(simulate_many(valid, parallel=self.parallel, block=max(1, len(valid))))
        cols = {name: np.full(n, np.nan) for name in METRIC_NAMES}
        loop = {name: np.full(n, np.nan) for name in LOOP_QUANTITIES} if self.on_loop else {}
        status = np.full(n, "invalid", dtype="<U9")
        extra = np.zeros(n)  # an unstable linearised loop, when the loop is constrained: 1 + its growth rate
        for i, sc in enumerate(built):
            if sc is None:
                continue
            lane = next(results).lanes[self.lane]
            status[i] = "completed" if lane.success else "diverged"
            for name in METRIC_NAMES:
                cols[name][i] = lane.metrics[name]
            if self.on_loop:
                fig = loop_figures(sc, self.lane)
                for name, v in fig.as_dict().items():
                    loop[name][i] = v
                if not fig.stable and any(c.on_loop for c in self.constraints):
                    extra[i] = 1.0 + max(fig.growth_1_s, 0.0) if np.isfinite(fig.growth_1_s) else np.inf
        everything = {**cols, **loop}
        viol = total_violation(self.constraints, everything, n) + extra
        viol[status != "completed"] = np.inf
        obj = cols[self.objective].copy()
        obj[~np.isfinite(obj) | (status != "completed")] = np.inf  # (a diverged run's metrics stop where it did)
        self.values.append(X)
        for name, col in everything.items():
            self.columns.setdefault(name, []).append(col)
        self.viol.append(viol)
        self.obj.append(obj)
        self.status.append(status)
        return obj.copy(), viol.copy()  # the caller's to change (its population), these are kept

    def _data(self, overrides: dict[str, Any]) -> dict[str, Any]:
        """The base's data with ``overrides`` (the one override mechanism, on the lane's part alone if it can)."""
        if not self.lane_only:
            return apply_overrides(self.data, overrides)
        lanes = apply_overrides({"lanes": {self.lane: self.data["lanes"][self.lane]}}, overrides)
        return {**self.data, "lanes": lanes["lanes"]}

    def candidates(self) -> Candidates:
        cat = np.concatenate
        return Candidates(self.space.paths, cat(self.values), {k: cat(v) for k, v in self.columns.items()},
                          cat(self.viol), cat(self.status))


def _better(obj_a: Array, viol_a: Array, obj_b: Array, viol_b: Array) -> NDArray[np.bool_]:
    """Feasibility first: a is no worse than b (lower violation; equal violation: objective no higher)."""
    out: NDArray[np.bool_] = (viol_a < viol_b) | ((viol_a == viol_b) & (obj_a <= obj_b))
    return out


def _best_index(obj: Array, viol: Array) -> int:
    """The first of the best: least violation, then least objective (ties: the earliest)."""
    return int(np.lexsort((np.arange(obj.shape[0]), obj, viol))[0])


def _latin_hypercube(rng: np.random.Generator, n: int, d: int) -> Array:
    U = (np.argsort(rng.random((d, n)), axis=1).T + rng.random((n, d))) / n
    out: Array = U.astype(np.float64)
    return out


class _Cma:
    """CMA-ES (Hansen's purecma, the standard defaults) on the unit cube: ask a batch, tell it ranked best
    first (feasibility first, then the objective)."""

    def __init__(self, d: int, lam: int, rng: np.random.Generator) -> None:
        self.d, self.lam, self.rng = d, lam, rng
        mu = max(lam // 2, 1)
        w = np.log((lam + 1) / 2.0) - np.log(np.arange(1, mu + 1))
        self.w = w / w.sum()
        self.mu, self.mueff = mu, 1.0 / float(np.sum(self.w**2))
        mueff = self.mueff
        self.cc = (4 + mueff / d) / (d + 4 + 2 * mueff / d)
        self.cs = (mueff + 2) / (d + mueff + 5)
        self.c1 = 2 / ((d + 1.3) ** 2 + mueff)
        self.cmu = min(1 - self.c1, 2 * (mueff - 2 + 1 / mueff) / ((d + 2) ** 2 + mueff))
        self.damps = 1 + 2 * max(0.0, np.sqrt((mueff - 1) / (d + 1)) - 1) + self.cs
        self.chin = np.sqrt(d) * (1 - 1 / (4 * d) + 1 / (21 * d * d))

    def start(self, mean: Array, sigma: float = SIGMA0) -> None:
        d = self.d
        self.mean = mean.astype(np.float64).copy()
        self.sigma = sigma
        self.C = np.eye(d)
        self.B, self.D = np.eye(d), np.ones(d)
        self.pc, self.ps = np.zeros(d), np.zeros(d)
        self.gen = 0

    def ask(self, k: int) -> tuple[Array, Array]:
        """k standard normal draws and the points they give."""
        Z = self.rng.standard_normal((k, self.d))
        Y = (Z * self.D) @ self.B.T
        return Z, self.mean + self.sigma * Y

    def tell(self, Z: Array, X: Array) -> None:
        """Update from the batch's draws and points, best first (only the best mu count)."""
        d, mu = self.d, min(self.mu, X.shape[0])
        w = self.w[:mu] / self.w[:mu].sum()
        old = self.mean
        self.mean = w @ X[:mu]
        y = (self.mean - old) / self.sigma
        zmean = w @ Z[:mu]
        self.ps = (1 - self.cs) * self.ps + np.sqrt(self.cs * (2 - self.cs) * self.mueff) * (self.B @ zmean)
        self.gen += 1
        hsig = float(np.linalg.norm(self.ps) / np.sqrt(1 - (1 - self.cs) ** (2 * self.gen)) / self.chin
                     < 1.4 + 2 / (d + 1))
        self.pc = (1 - self.cc) * self.pc + hsig * np.sqrt(self.cc * (2 - self.cc) * self.mueff) * y
        Yk = (X[:mu] - old) / self.sigma
        self.C = ((1 - self.c1 - self.cmu) * self.C + self.c1 * (np.outer(self.pc, self.pc)
                  + (1 - hsig) * self.cc * (2 - self.cc) * self.C) + self.cmu * (Yk.T * w) @ Yk)
        self.sigma *= float(np.exp((self.cs / self.damps) * (np.linalg.norm(self.ps) / self.chin - 1)))
        self.C = np.triu(self.C) + np.triu(self.C, 1).T
        ev, self.B = np.linalg.eigh(self.C)
        self.D = np.sqrt(np.maximum(ev, 1e-30))

    def converged(self) -> bool:
        return bool(self.sigma * self.D.max() < CONVERGED) or not np.isfinite(self.sigma)


def tune(
    scenario: Scenario,
    lane: str,
    params: Mapping[str, tuple[float, float]],
    objective: str = "iae",
    constraints: Sequence[Constraint] = (),
    budget: int = 500,
    seed: int = 0,
    scales: Mapping[str, Scale] | None = None,
    population: int | None = None,
    limits: Limits = DEFAULT_LIMITS,
    parallel: bool = True,
    progress: Callable[[Progress], None] | None = None,
    figures: bool = False,
    from_base: bool = True,
    runner: Runner | None = None,
) -> TuneResult:
    """Search ``params`` of ``lane`` in ``scenario`` for the lowest ``objective`` under ``constraints``.

    Parameters
    ----------
    scenario : the base scenario; only ``lane`` is simulated (lanes run side by side do not interact).
    lane : the tuned lane's name.
    params : dotted path -> (lo, hi), e.g. ``{"lanes.adrc.omega": (50, 1500)}``; paths of the lane's fields
        or the scenario's. Log scale where a range spans a decade (``space``), integer fields take integers.
    objective : a run metric, minimised (``sim_core.metrics.METRIC_NAMES``).
    constraints : limits on run metrics and on the linearised loop (``constraints.parse_constraint``); a loop
        constraint analyses every candidate (several times the cost of its run) and counts an unstable loop as violated.
    budget : candidate runs in all (>= 1); the search makes at most that many.
    seed : the optimiser's seed (>= 0): the same seed gives the same best, bit for bit.
    scales : per path ``"log"`` or ``"linear"``, overriding the automatic choice.
    population : candidates per batch (default ``population_size``).
    progress : ``progress(Progress)`` after each batch; an exception it raises stops the tune there (cancels).
    from_base : run the base scenario's own values (when each lies in its range) in the first batch, so that
        a feasible start is never beaten by a worse result.
    figures : compute every candidate's loop figures (``Candidates.columns``) even without a loop constraint,
        e.g. for a Pareto front against the noise-to-voltage gain.
    runner : what runs each batch (``Runner``); default ``simulate_many`` here. The best is the same wherever the
        batches run (the kernel's arithmetic does not depend on the process).

    Returns
    -------
    TuneResult : the best candidate, its metrics and loop figures, the runs made and the history per batch.
    """
    check_objective(objective)
    cons = tuple(constraints)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise ScenarioError(f"budget = {budget!r}: must be an integer >= 1 (candidate runs)")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError(f"seed = {seed!r}: must be an integer >= 0")
    if lane not in scenario.lanes:
        raise ScenarioError(f"lane = {lane!r}: not in the scenario (lanes: {', '.join(scenario.lanes)})")
    base = with_overrides(scenario, {f"lanes.{other}": None for other in scenario.lanes if other != lane}, limits)
    space = make_space(base, params, lane, scales, limits)
    d = space.dim
    pop = population_size(d, budget) if population is None else population
    if isinstance(pop, bool) or not isinstance(pop, int) or pop < min(4, budget):
        raise ScenarioError(f"population = {pop!r}: must be an integer >= 4 (candidates per batch)")
    pop = min(pop, budget)
    rng = np.random.default_rng(seed)
    evaluate = _Evaluator(base, lane, space, objective, cons, limits, parallel, figures, runner)
    history: list[BatchRecord] = []
    all_obj: list[Array] = []
    all_viol: list[Array] = []
    used = 0

    def told(obj: Array, viol: Array) -> None:
        all_obj.append(obj.copy())  # (the population's arrays change as trials replace parents)
        all_viol.append(viol.copy())
        o, v = np.concatenate(all_obj), np.concatenate(all_viol)
        b = _best_index(o, v)
        record = BatchRecord(used, float(o[b]), float(v[b]))
        history.append(record)
        if progress is not None:
            progress(Progress(used, budget, record))

    # the first batch: a Latin hypercube, and the base's own values where they lie in the space, so that the tune
    # is never worse than its start; the base joins the population only when the budget has no room beside it
    # (a population pulled towards the start searches less of the space)
    here = [lookup(base.to_data(), p.path) for p in space.params]
    start = None
    if from_base and all(p.lo <= v <= p.hi for p, v in zip(space.params, here, strict=True)):
        start = np.array(here, dtype=np.float64)
    n_lhs = pop if start is None or budget > pop else pop - 1
    X = _latin_hypercube(rng, n_lhs, d)
    first = X if start is None else np.vstack([X, [[p.unit(v) for p, v in zip(space.params, here, strict=True)]]])
    used += first.shape[0]
    f0, v0 = evaluate(first, start)
    told(f0, v0)
    X, fx, vx = first[:pop].copy(), f0[:pop].copy(), v0[:pop].copy()
    polish = budget // 4 if budget >= 8 * pop else 0  # the last quarter: a local search about the best
    while used < budget - polish and np.ptp(X, axis=0).max() > CONVERGED:
        k = min(pop, budget - polish - used)
        b = _best_index(fx, vx)
        F = rng.uniform(F_LOW, F_HIGH)
        r = np.array([rng.choice(np.delete(np.arange(pop), i), 2, replace=False) for i in range(pop)])
        mutant = X + F * (X[b] - X) + F * (X[r[:, 0]] - X[r[:, 1]])
        cross = rng.random((pop, d)) < CR
        cross[np.arange(pop), rng.integers(0, d, pop)] = True
        trial = np.clip(np.where(cross, mutant, X), 0.0, 1.0)  # (on the bound: optima often lie there)
        idx = np.arange(k)  # a last, short batch: the first k trials
        used += k
        ft, vt = evaluate(trial[idx])
        told(ft, vt)
        win = _better(ft, vt, fx[idx], vx[idx])
        sel = idx[win]
        X[sel], fx[sel], vx[sel] = trial[sel], ft[win], vt[win]
    # the last quarter: CMA-ES from the best, its first step the population's spread (restarted if it converges)
    cma = _Cma(d, pop, rng)
    cma.start(X[_best_index(fx, vx)], float(np.mean(np.maximum(X.std(axis=0), 1e-3))))
    while used < budget and pop >= 4:
        k = min(pop, budget - used)
        Z, trial = cma.ask(k)
        used += k
        ft, vt = evaluate(np.clip(trial, 0.0, 1.0))
        told(ft, vt)
        # outside the cube the clipped point is what ran; the distance to it ranks after any feasible gain
        out = np.sum((trial - np.clip(trial, 0.0, 1.0)) ** 2, axis=1)
        order = np.lexsort((out, ft, vt))
        cma.tell(Z[order], trial[order])
        if cma.converged():
            break
    cands = evaluate.candidates()
    b = _best_index(np.concatenate(all_obj), np.concatenate(all_viol))
    best = space.overrides(cands.values[b])
    metrics = {name: float(cands.columns[name][b]) for name in METRIC_NAMES}
    try:
        tuned = with_overrides(base, best, limits)
        metrics.update(loop_figures(tuned, lane).as_dict())
    except ScenarioError:  # every candidate's scenario was invalid: the base stands, with no figures
        tuned = base
        metrics.update(NOT_ANALYSED.as_dict())
    return TuneResult(lane, objective, cons, space, best, metrics, float(cands.violation[b]), used, budget, seed,
                      tuple(history), cands, tuned)


__all__ = ["Progress", "population_size", "tune"]
