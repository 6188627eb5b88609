"""A live run whose lane runs against a rig: the request's checks, and the rig's extras the server keeps.

Who may drive which rig: the addresses in ``rigs`` (``PM1R_RIGS``), one run at a time each (``RigBook``); anyone
who may start a live run may use one. The run goes at the rig's pace (realtime_factor 1), its lane one a rig can
run (``server.rig.drive.check_lane``). Its worker sends the rig's extras per sample (``RigRows``), kept here for
the whole run (bounded by its samples, and so by ``max_duration``) and in a file beside its signals once it ends:
``GET /api/runs/{id}/rig`` pages them.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.config import Settings
from server.errors import Conflict, Forbidden, NotFound
from server.rig.drive import check_lane
from server.rig.link import parse_address
from server.workers.protocol import RIG_ROWS, RigRows, RigSpec, RigSummary

Array = NDArray[np.float64]
PAGE = 5_000  # the most samples of a rig's extras one answer of GET /api/runs/{id}/rig carries (paged: since=)
KEPT = 16  # finished rig runs whose extras stay in memory after they end (the newest; then read from their file)


def rig_lane(lane: str) -> str:
    """The name of the rig's lane beside the simulated lane ``lane`` (``server.workers.rig_job``'s)."""
    return f"{lane}_rig"


def check_rig(rig: Any, mode: str, realtime_factor: float, scenario: sim_core.Scenario, settings: Settings
              ) -> RigSpec:
    """A request's ``rig`` (``RigRequest``) checked: 422 (ScenarioError) for a batch run, another pace, a lane
    that is not the scenario's or one a rig cannot run; 403 for an address this server may not drive."""
    if mode != "live":
        raise sim_core.ScenarioError(f"rig: with mode = {mode!r}; a run against a rig is paced by the rig's clock: "
                                     "allowed only with mode = 'live'")
    if realtime_factor != 1.0:
        raise sim_core.ScenarioError(f"realtime_factor = {realtime_factor:g} with rig: a rig's clock runs at real "
                                     "time; allowed only realtime_factor = 1")
    try:
        address = str(parse_address(rig.address))
    except ValueError as exc:
        raise sim_core.ScenarioError(f"rig.address = {exc}") from None
    allowed = settings.rigs
    if address not in allowed:
        which = f"allowed: {', '.join(allowed)}" if allowed else "it drives none (PM1R_RIGS is empty)"
        raise Forbidden(f"rig.address = {address!r}: not a rig this server may drive (PM1R_RIGS); {which}")
    lane = check_lane(scenario, rig.lane, "rig.lane =")
    return RigSpec(lane, address, settings.rig_timeout_s)


@dataclass
class RigExtras:
    """A rig run's extras as its worker sent them (rows of ``RIG_ROWS``, samples 0 .. n - 1) and its summary."""

    spec: RigSpec
    rows: Array  # (len(RIG_ROWS), the scenario's samples)
    n: int = 0
    summary: RigSummary | None = None

    @classmethod
    def of(cls, spec: RigSpec, samples: int) -> RigExtras:
        return cls(spec, np.full((len(RIG_ROWS), samples), np.nan))

    def add(self, rows: RigRows) -> None:
        m = rows.block.shape[1]
        end = min(rows.k0 + m, self.rows.shape[1])
        if end > rows.k0:
            self.rows[:, rows.k0:end] = rows.block[:, :end - rows.k0]
            self.n = max(self.n, end)
        self.summary = rows.summary

    def page(self, since: int, limit: int = PAGE) -> dict[str, Any]:
        """Samples ``since`` .. at most ``since + limit - 1`` (JSON: NaN as None), the summary, and where the next
        page starts (``next``: ``since`` for the next request; equal to ``n`` when this is all there is)."""
        a = min(max(since, 0), self.n)
        b = min(a + limit, self.n)
        out: dict[str, Any] = {"k0": a, "next": b, "n": self.n, "lane": rig_lane(self.spec.lane),
                               "address": self.spec.address}
        for i, name in enumerate(RIG_ROWS):
            col = self.rows[i, a:b]
            out[name] = [None if not np.isfinite(v) else v for v in col.tolist()]
        out["flags"] = [None if v is None else int(v) for v in out["flags"]]
        out["summary"] = self.summary_data()
        return out

    def save(self, path: Path) -> None:
        """(In a thread.) The extras so far to ``path`` (NumPy's .npy: rows of RIG_ROWS), written whole or not at
        all."""
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as fh:
            np.save(fh, self.rows[:, :self.n])
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path, summary: RigSummary) -> RigExtras:
        """A saved run's extras (``save``), with its summary (its last event's)."""
        rows = np.load(path, mmap_mode="r")
        return cls(RigSpec(summary["lane"], summary["address"]), rows, rows.shape[1], summary)

    def summary_data(self) -> dict[str, Any]:
        if self.summary is not None:
            return dict(self.summary)
        return {"lane": self.spec.lane, "address": self.spec.address, "samples": 0, "misses": 0, "lost": 0,
                "garbage": 0, "rtt_s": {"median": None, "p99": None, "max": None}}


@dataclass
class RigBook:
    """Which rig each live run holds (one run per rig), and the extras of the runs against one."""

    holder: dict[str, str] = field(default_factory=dict)  # address -> the run holding it
    extras: OrderedDict[str, RigExtras] = field(default_factory=OrderedDict)  # run id -> its extras

    def take(self, spec: RigSpec, run_id: str, samples: int) -> RigExtras:
        held = self.holder.get(spec.address)
        if held is not None:
            raise Conflict(f"rig {spec.address} is in use by run {held}: one run at a time per rig; stop that run "
                           "or wait for it to end")
        self.holder[spec.address] = run_id
        extras = self.extras[run_id] = RigExtras.of(spec, samples)
        return extras

    def release(self, run_id: str) -> None:
        """The run has ended: its rig is free; its extras are kept (the newest ``KEPT`` ended runs')."""
        extras = self.extras.get(run_id)
        if extras is None:
            return
        if self.holder.get(extras.spec.address) == run_id:
            del self.holder[extras.spec.address]
        ended = [r for r in self.extras if r not in self.holder.values()]
        for old in ended[:-KEPT]:
            del self.extras[old]

    def forget(self, run_id: str) -> None:
        self.release(run_id)
        self.extras.pop(run_id, None)

    def of(self, run_id: str) -> RigExtras:
        extras = self.extras.get(run_id)
        if extras is None:
            raise NotFound(f"run {run_id}: no rig's extras (it ran no lane against a rig, or its worker ended "
                           "before it could say how its run ended)")
        return extras

    def listing(self, allowed: list[str]) -> list[dict[str, Any]]:
        return [{"address": a, "busy": a in self.holder, "run": self.holder.get(a)} for a in allowed]


__all__ = ["KEPT", "PAGE", "RigBook", "RigExtras", "check_rig", "rig_lane"]
