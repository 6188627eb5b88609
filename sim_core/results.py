"""What a simulation gives back: the signals' names and units, per-lane and per-run results, chunks of a run."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import RunStateError
from .scenario import Scenario

Array = NDArray[np.float64]

SIGNALS: dict[str, tuple[str, str]] = {
    "t": ("s", "sample time t_n = n T_s"),
    "q_ref": ("rad", "reference q_ref"),
    "dq_ref": ("rad/s", "reference velocity q_ref'"),
    "ddq_ref": ("rad/s^2", "reference acceleration q_ref'' (fed forward)"),
    "q": ("rad", "true controlled angle (link, or motor with plant.output = motor)"),
    "dq": ("rad/s", "true controlled angular velocity"),
    "y": ("rad", "measured output: q + output disturbance + noise, quantised"),
    "u": ("V", "applied (saturated) voltage, held over [t_n, t_n + T_s)"),
    "u_cmd": ("V", "commanded voltage before saturation"),
    "e": ("rad", "e = q_ref - y, the error the controller sees"),
    "e_true": ("rad", "e_true = q_ref - q, where the link really is"),
    "d_hat": ("rad/s^2", "disturbance estimate: ESO x3 (ADRC), F (MFC), 0 (PD)"),
    "d_true": ("rad/s^2", "true lumped disturbance q'' - b_hat u at t_n+"),
    "d_total": ("rad/s^2", "what the estimator chases: d_true plus the output disturbance's y''"),
    "qm": ("rad", "motor shaft angle"),
    "dqm": ("rad/s", "motor shaft velocity"),
    "q_link": ("rad", "link angle eta qm (for drawing the arm)"),
    "current": ("A", "armature current at t_n+"),
    "energy": ("J", "electrical energy delivered since t = 0"),
}


@dataclass
class LaneResult:
    """One lane's signals (named arrays, units in ``SIGNALS``) and metrics (units in ``metrics.UNITS``)."""

    name: str
    controller: str
    signals: dict[str, Array] | None
    metrics: dict[str, float]
    status: str = "completed"  # or "diverged"
    diverged_at: float | None = None
    message: str = ""

    @property
    def success(self) -> bool:
        return self.status == "completed"


@dataclass
class Result:
    """What a run produced: the scenario, per-lane signals and metrics, ``success`` and a ``message``."""

    scenario: Scenario
    lanes: dict[str, LaneResult]
    t_end: float
    message: str = ""

    @property
    def success(self) -> bool:
        return all(lane.success for lane in self.lanes.values())

    @property
    def status(self) -> str:
        return "completed" if self.success else "diverged"

    def metrics(self) -> dict[str, dict[str, float]]:
        return {name: dict(lane.metrics) for name, lane in self.lanes.items()}

    def to_columns(self) -> dict[str, NDArray[Any]]:
        """Tidy long format, one row per lane and sample (the columns of ``pm1r run --csv``)."""
        cols: dict[str, list[NDArray[Any]]] = {"lane": []}
        for name, lane in self.lanes.items():
            if lane.signals is None:
                raise RunStateError("this result kept no signals (simulate_many(..., keep_signals=False))")
            n = lane.signals["t"].shape[0]
            cols["lane"].append(np.full(n, name, dtype=object))
            for key, arr in lane.signals.items():
                cols.setdefault(key, []).append(arr)
        return {k: np.concatenate(v) if v else np.array([]) for k, v in cols.items()}

    def to_arrow(self) -> Any:
        import pyarrow as pa

        cols = self.to_columns()
        return pa.table({k: (list(v) if k == "lane" else v) for k, v in cols.items()})

    def to_pandas(self) -> Any:
        return self.to_arrow().to_pandas()


class BlockRows(Mapping[str, Array]):
    """One lane's signals as the rows of its (len(SIGNALS), n) block, by name: each row's view made when it is
    asked for (a live run's chunk, 30 a second, is mostly sent as its block and never read by name)."""

    __slots__ = ("rows",)

    def __init__(self, rows: Array) -> None:
        self.rows = rows

    def __getitem__(self, key: str) -> Array:
        row: Array = self.rows[_ROW_OF[key]]
        return row

    def __iter__(self) -> Iterator[str]:
        return iter(SIGNALS)

    def __len__(self) -> int:
        return len(SIGNALS)


@dataclass
class Chunk:
    """Signals of samples k0 .. k0 + n - 1 of every lane (``signals[lane][name]``). ``block``, when there is
    one: every lane's signals in one (lanes, len(SIGNALS), n) array, rows in ``SIGNALS``' order, lanes in
    ``signals``' order, of which ``signals`` are views."""

    k0: int
    t: Array
    signals: Mapping[str, Mapping[str, Array]]
    status: dict[str, str] = field(default_factory=dict)
    block: Array | None = None


_ROW_OF = {name: i for i, name in enumerate(SIGNALS)}

__all__ = ["SIGNALS", "BlockRows", "Chunk", "LaneResult", "Result"]
