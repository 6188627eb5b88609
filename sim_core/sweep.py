"""Parameter sweeps and Monte Carlo robustness studies: many scenarios from one, run through the batch path.

A ``Sweep`` is a base scenario, grid axes (``axes.Axis``) over any field given by its dotted path
(``lanes.adrc.omega``, ``plant.J``, ``ts``, ...) and Monte Carlo spreads (``monte_carlo.MonteCarloField``) of
numeric fields with a seed. Run ``i`` is the base with the overrides ``Sweep.overrides(i)`` applied by the one
override mechanism (``with_overrides``), so a sweep run is exactly the scenario ``pm1r run --set ...`` would
simulate. ``run_sweep`` simulates them in chunks through ``simulate_many`` and returns a ``SweepResult``: one row
per run with the values used and every metric per lane. Every grid point gets the same ``samples`` draws
(common random numbers), so configurations are compared on the same perturbed plants.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._overrides import apply_overrides, lookup
from .axes import (
    AXIS_FORMS,
    Axis,
    axis_size,
    parse_axis,
    parse_axis_values,
    split_axis,
)
from .batch import simulate_many
from .exceptions import ScenarioError
from .metrics import METRIC_NAMES
from .monte_carlo import MC_FORMS, MonteCarloField, parse_monte_carlo, samples_for
from .scenario import DEFAULT_LIMITS, Limits, Scenario, validate, with_overrides

Array = NDArray[np.float64]

# "absent": the run's scenario has no such lane; "cancelled": the sweep was cancelled before the run was simulated
STATUSES = ("completed", "diverged", "invalid", "absent", "cancelled")
_COMPLETED, _DIVERGED, _INVALID, _ABSENT, _CANCELLED = range(5)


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


# ---------------------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Pick:
    """A configuration (grid point) picked by ``SweepResult.best`` or ``worst``.

    ``value`` is the metric's mean over the configuration's Monte Carlo samples (the run's value without
    Monte Carlo), ``low``/``high`` its extremes over them; ``runs`` are the run indices of the configuration.
    """

    lane: str
    metric: str
    value: float
    low: float
    high: float
    config: int
    runs: tuple[int, ...]
    axes: dict[str, Any]


@dataclass
class SweepResult:
    """The table of a sweep: one row per run, with the values used and every metric of every lane.

    Columns (``to_columns``): ``run``, one per axis (the value used), ``sample`` and one per Monte Carlo field
    when there are any, then per lane ``<lane>.<metric>`` for each of ``metrics.METRIC_NAMES`` (NaN unless the
    lane completed or diverged: a diverged lane's metrics cover the run up to the divergence),
    ``<lane>.status`` (``completed``, ``diverged``, ``invalid``, ``absent``, or ``cancelled`` in the table of a
    sweep cancelled before it simulated the run) and ``<lane>.diverged_at`` [s].
    """

    sweep: Sweep
    inputs: dict[str, NDArray[Any]]
    lanes: dict[str, str]  # lane name -> controller
    metrics: dict[str, Array]  # lane -> (n_runs, len(METRIC_NAMES))
    status: dict[str, NDArray[np.int8]]
    diverged_at: dict[str, Array]
    invalid: dict[int, str] = field(default_factory=dict)  # run -> why its scenario is not valid
    # per run, True where the sweep was cancelled before simulating it (its row holds only its inputs); None: none
    not_run: NDArray[np.bool_] | None = None

    def __len__(self) -> int:
        return self.sweep.n_runs

    @property
    def done(self) -> int:
        """How many runs the table has results for (all of them unless the sweep was cancelled)."""
        return self.sweep.n_runs - (0 if self.not_run is None else int(np.count_nonzero(self.not_run)))

    def column(self, name: str) -> NDArray[Any]:
        """One column by name, e.g. ``"adrc.iae"``, ``"lanes.adrc.omega"`` or ``"mfc.status"``."""
        if name in self.inputs:
            return self.inputs[name]
        lane, _, key = name.rpartition(".")
        if lane in self.lanes:
            if key in METRIC_NAMES:
                col: NDArray[Any] = self.metrics[lane][:, METRIC_NAMES.index(key)]
                return col
            if key == "status":
                return np.array(STATUSES, dtype=object)[self.status[lane]]
            if key == "diverged_at":
                return self.diverged_at[lane]
        raise KeyError(f"{name!r}: no such column; columns: {', '.join(self.column_names())}")

    def column_names(self) -> list[str]:
        names = list(self.inputs)
        for lane in self.lanes:
            names += [f"{lane}.{m}" for m in METRIC_NAMES] + [f"{lane}.status", f"{lane}.diverged_at"]
        return names

    def to_columns(self) -> dict[str, NDArray[Any]]:
        """Every column as a numpy array of length ``len(self)``, in table order."""
        return {name: self.column(name) for name in self.column_names()}

    @classmethod
    def from_columns(cls, sweep: Sweep, columns: Mapping[str, Sequence[Any] | NDArray[Any]],
                     lanes: Mapping[str, str]) -> SweepResult:
        """The result back from its table (``to_columns``, e.g. read from Parquet) and its lanes (lane ->
        controller). The inputs are made again from ``sweep``; why a run was invalid is not in the table, so
        ``invalid`` maps those runs to ``"invalid scenario"``."""
        n = sweep.n_runs
        metrics: dict[str, Array] = {}
        status: dict[str, NDArray[np.int8]] = {}
        diverged_at: dict[str, Array] = {}
        codes = {name: code for code, name in enumerate(STATUSES)}
        for lane in lanes:
            metrics[lane] = np.stack([np.asarray(columns[f"{lane}.{m}"], dtype=np.float64) for m in METRIC_NAMES],
                                     axis=1).reshape(n, len(METRIC_NAMES))
            status[lane] = np.array([codes[str(v)] for v in columns[f"{lane}.status"]], dtype=np.int8)
            diverged_at[lane] = np.asarray(columns[f"{lane}.diverged_at"], dtype=np.float64)
            if len(status[lane]) != n or len(diverged_at[lane]) != n:
                raise ValueError(f"lane {lane}: the table has {len(status[lane])} rows, the sweep {n} runs")
        bad = sorted({int(i) for lane in lanes for i in np.flatnonzero(status[lane] == _INVALID)})
        not_run = np.zeros(n, dtype=bool)
        for lane in lanes:
            not_run |= status[lane] == _CANCELLED
        return cls(sweep, sweep.inputs(), dict(lanes), metrics, status, diverged_at,
                   {i: "invalid scenario" for i in bad}, not_run if not_run.any() else None)

    def to_arrow(self) -> Any:
        """A ``pyarrow.Table`` of ``to_columns`` (needs pyarrow)."""
        import pyarrow as pa

        return pa.table({k: (list(v) if v.dtype == object else v) for k, v in self.to_columns().items()})

    def to_pandas(self) -> Any:
        return self.to_arrow().to_pandas()

    def grid(self, lane: str, metric: str) -> tuple[Array, Array, Array]:
        """Mean, min and max of ``metric`` over each configuration's samples, each shaped ``sweep.shape``.

        A configuration counts only if the lane completed in every one of its samples: NaN otherwise (one
        diverged plant makes a configuration fail; a configuration of a cancelled sweep with a sample not run
        has no value either).
        """
        if lane not in self.lanes:
            raise KeyError(f"lane {lane!r}: not in this sweep; lanes: {', '.join(self.lanes)}")
        if metric not in METRIC_NAMES:
            raise KeyError(f"metric {metric!r}: unknown; metrics: {', '.join(METRIC_NAMES)}")
        s = self.sweep
        values = self.metrics[lane][:, METRIC_NAMES.index(metric)].reshape(s.n_configs, s.samples)
        ok = np.all(self.status[lane].reshape(s.n_configs, s.samples) == _COMPLETED, axis=1)
        mean = np.where(ok, values.mean(axis=1), np.nan)
        low = np.where(ok, values.min(axis=1), np.nan)
        high = np.where(ok, values.max(axis=1), np.nan)
        return mean.reshape(s.shape), low.reshape(s.shape), high.reshape(s.shape)

    def _failed_and_cancelled(self, lane: str) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
        s = self.sweep
        status = self.status[lane].reshape(s.n_configs, s.samples)
        failed = np.any((status != _COMPLETED) & (status != _CANCELLED), axis=1)
        return failed, ~failed & np.any(status == _CANCELLED, axis=1)

    def failed_configs(self, lane: str) -> int:
        """Configurations in which the lane did not complete in every sample it was run in (diverged, invalid or
        absent). With ``cancelled_configs``, the configurations ``grid`` gives no value."""
        return int(np.count_nonzero(self._failed_and_cancelled(lane)[0]))

    def cancelled_configs(self, lane: str) -> int:
        """Configurations that did not fail in the samples run, but have a sample the sweep was cancelled before
        simulating (none in a whole sweep)."""
        return int(np.count_nonzero(self._failed_and_cancelled(lane)[1]))

    def _pick(self, lane: str, metric: str, worst: bool) -> Pick | None:
        mean, low, high = self.grid(lane, metric)
        flat = mean.reshape(-1)
        if not np.any(np.isfinite(flat)):
            return None
        config = int(np.nanargmax(flat) if worst else np.nanargmin(flat))
        s = self.sweep
        runs = tuple(range(config * s.samples, (config + 1) * s.samples))
        axes = s.overrides(runs[0])
        return Pick(lane, metric, float(flat[config]), float(low.reshape(-1)[config]),
                    float(high.reshape(-1)[config]), config, runs, {a.path: axes[a.path] for a in s.axes})

    def best(self, lane: str, metric: str = "iae") -> Pick | None:
        """The configuration with the lowest mean ``metric`` among those where ``lane`` always completed."""
        return self._pick(lane, metric, worst=False)

    def worst(self, lane: str, metric: str = "iae") -> Pick | None:
        """The configuration with the highest mean ``metric`` among those where ``lane`` always completed
        (configurations that diverged are counted by ``failed_configs``, not ranked)."""
        return self._pick(lane, metric, worst=True)


@dataclass(frozen=True)
class SweepPart:
    """The outcome of runs ``start .. stop - 1`` of a sweep (``run_chunk``): plain arrays, picklable, so a
    process pool or a cluster can compute parts anywhere and ``assemble`` them in any order.

    ``lanes`` maps each lane seen in these runs to its controller, in order of first appearance; the arrays
    hold one row per run of the part (``metrics``: ``(stop - start, len(METRIC_NAMES))``).
    """

    start: int
    stop: int
    lanes: dict[str, str]
    metrics: dict[str, Array]
    status: dict[str, NDArray[np.int8]]
    diverged_at: dict[str, Array]
    invalid: dict[int, str]

    def __len__(self) -> int:
        return self.stop - self.start


def chunk_bounds(n_runs: int, chunk: int) -> list[tuple[int, int]]:
    """``[(0, chunk), (chunk, 2 chunk), ...]`` covering runs 0 .. n_runs - 1, the last one shorter."""
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ScenarioError(f"chunk = {chunk!r}: must be an integer >= 1")
    return [(start, min(start + chunk, n_runs)) for start in range(0, n_runs, chunk)]


def run_chunk(sweep: Sweep, start: int, stop: int, parallel: bool = True) -> SweepPart:
    """Simulate runs ``start .. stop - 1`` of ``sweep`` in one ``simulate_many`` call (metrics only).

    Pure: the same arguments give the same part wherever it runs. ``parallel`` runs the lanes on all cores
    (threads, ``sim_core._threads``); give False where several chunks run at once in one process (threads of a cluster
    worker), which is also what a pool of single-threaded processes wants.
    """
    if not 0 <= start <= stop <= sweep.n_runs:
        raise IndexError(f"runs {start}..{stop}: out of range 0..{sweep.n_runs}")
    n = stop - start
    built = sweep.scenarios(start, stop)
    invalid = {start + i: str(sc) for i, sc in enumerate(built) if isinstance(sc, ScenarioError)}
    offsets = [i for i, sc in enumerate(built) if isinstance(sc, Scenario)]
    valid = [sc for sc in built if isinstance(sc, Scenario)]
    results = simulate_many(valid, keep_signals=False, parallel=parallel, block=max(1, n)) if valid else []
    lanes: dict[str, str] = {}
    metrics: dict[str, Array] = {}
    status: dict[str, NDArray[np.int8]] = {}
    diverged_at: dict[str, Array] = {}
    for i, result in zip(offsets, results, strict=True):
        for name, lane in result.lanes.items():
            if name not in lanes:
                lanes[name] = lane.controller
                metrics[name] = np.full((n, len(METRIC_NAMES)), np.nan)
                status[name] = np.full(n, _ABSENT, dtype=np.int8)
                diverged_at[name] = np.full(n, np.nan)
            metrics[name][i] = [lane.metrics[m] for m in METRIC_NAMES]
            status[name][i] = _COMPLETED if lane.success else _DIVERGED
            if lane.diverged_at is not None:
                diverged_at[name][i] = lane.diverged_at
    if invalid:
        bad = np.array([run - start for run in invalid], dtype=np.int64)
        for name in lanes:
            status[name][bad] = _INVALID
    return SweepPart(start, stop, lanes, metrics, status, diverged_at, invalid)


def assemble(sweep: Sweep, parts: Iterable[SweepPart], cancelled: bool = False) -> SweepResult:
    """The ``SweepResult`` of parts that cover every run of ``sweep`` once, given in any order.

    Lanes are ordered by the first run that has them, as if the runs had been simulated in order; a lane a
    part lacks is ``absent`` in that part's runs, or ``invalid`` where the run's scenario was invalid.

    ``cancelled``: the parts a cancelled sweep finished, which may leave runs out (each run still at most once):
    the table has every run, and those left out have status ``cancelled`` in every lane (lanes no part has are
    not in it).
    """
    ordered = sorted(parts, key=lambda p: p.start)
    at = 0
    for part in ordered:
        if part.start < at:
            raise ValueError(f"sweep parts: runs {part.start}..{at} are given twice")
        if part.start > at and not cancelled:
            raise ValueError(f"sweep parts: runs {at}..{part.start} are missing")
        at = part.stop
    if at != sweep.n_runs and not cancelled:
        raise ValueError(f"sweep parts: runs {at}..{sweep.n_runs} are missing")
    n = sweep.n_runs
    lanes: dict[str, str] = {}
    for part in ordered:
        for name, controller in part.lanes.items():
            lanes.setdefault(name, controller)
    metrics = {name: np.full((n, len(METRIC_NAMES)), np.nan) for name in lanes}
    status = {name: np.full(n, _CANCELLED if cancelled else _ABSENT, dtype=np.int8) for name in lanes}
    diverged_at = {name: np.full(n, np.nan) for name in lanes}
    invalid: dict[int, str] = {}
    not_run = np.full(n, cancelled)
    for part in ordered:
        rows = slice(part.start, part.stop)
        not_run[rows] = False
        for name in lanes:
            if name not in part.lanes:
                status[name][rows] = _ABSENT
                continue
            metrics[name][rows] = part.metrics[name]
            status[name][rows] = part.status[name]
            diverged_at[name][rows] = part.diverged_at[name]
        invalid.update(part.invalid)
    if invalid:
        bad = np.fromiter(invalid, dtype=np.int64, count=len(invalid))
        for name in lanes:
            status[name][bad] = _INVALID
    return SweepResult(sweep, sweep.inputs(), lanes, metrics, status, diverged_at, dict(sorted(invalid.items())),
                       not_run if not_run.any() else None)


def run_sweep(
    sweep: Sweep, chunk: int = 1000, progress: Callable[[int, int], None] | None = None, parallel: bool = True
) -> SweepResult:
    """Simulate every run of ``sweep`` in this process, ``chunk`` runs at a time (``run_chunk``).

    Parameters
    ----------
    sweep : Sweep
        What to run.
    chunk : int
        Runs built and simulated per batch call. Memory grows with it (about 25 kB per lane, plus
        6 x 8 bytes per sample for every distinct reference/disturbance in the chunk); the default keeps a
        chunk of C3 runs of 20 s well under 100 MB.
    progress : callable, optional
        ``progress(done, total)`` after each chunk, in runs. An exception it raises stops the sweep there.
    parallel : bool
        Run the lanes of a chunk on all cores (threads, ``sim_core._threads``).

    Returns
    -------
    SweepResult
        One row per run, in run order; bit-identical whatever the chunking, serial or parallel, and to
        ``assemble`` of chunks computed elsewhere (the batch path's SIMD blocks give a lane the same bits in any
        company); equal to rounding (about 1e-15 relative) to simulating each ``sweep.scenario(i)`` alone.
    """
    parts: list[SweepPart] = []
    for start, stop in chunk_bounds(sweep.n_runs, chunk):
        parts.append(run_chunk(sweep, start, stop, parallel))
        if progress is not None:
            progress(stop, sweep.n_runs)
    return assemble(sweep, parts)


__all__ = ["AXIS_FORMS", "MC_FORMS", "STATUSES", "Axis", "MonteCarloField", "Pick", "Sweep", "SweepPart",
           "SweepResult", "assemble", "axis_size", "chunk_bounds", "count_runs", "parse_axis", "parse_axis_values",
           "parse_monte_carlo", "run_chunk", "run_sweep", "samples_for", "split_axis"]
