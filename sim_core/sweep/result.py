"""A sweep's table: one row per run with the values used and every metric of every lane, and what it picks."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..metrics import METRIC_NAMES
from .definition import Array, Sweep

# "absent": the run's scenario has no such lane; "cancelled": the sweep was cancelled before the run was simulated
STATUSES = ("completed", "diverged", "invalid", "absent", "cancelled")
_COMPLETED, _DIVERGED, _INVALID, _ABSENT, _CANCELLED = range(5)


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
