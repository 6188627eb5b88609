"""A sweep run through the batch path: its runs in chunks (``run_chunk``), each a picklable ``SweepPart`` that
can be computed anywhere, and the parts assembled into the ``SweepResult`` (``assemble``, ``run_sweep``)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..batch import simulate_many
from ..exceptions import ScenarioError
from ..metrics import METRIC_NAMES
from ..scenario import Scenario
from .definition import Array, Sweep
from .result import _ABSENT, _CANCELLED, _COMPLETED, _DIVERGED, _INVALID, SweepResult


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
        Runs built and simulated per batch call. Memory grows with it (the lanes' state, plus 6 x 8 bytes
        per sample for every distinct reference/disturbance in the chunk); the default keeps a chunk of C3
        runs of 20 s small (its figure: docs/performance.md).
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
