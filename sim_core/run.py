"""A resumable run: advance it in chunks and retune it between them (the live path), or run it in one shot."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _kernel as kn
from .batch import (
    HIST_LEN,
    NO_NOISE,
    OUT_COLS,
    Pack,
    initial_state,
    metrics_of,
    sample_inputs,
    sample_times,
)
from .controllers import ADRC
from .controllers.adrc import N_MAX
from .exceptions import RunStateError, ScenarioError
from .results import SIGNALS, BlockRows, Chunk, LaneResult, Result
from .scenario import DEFAULT_LIMITS, Limits, Scenario, with_overrides

# the rows of a chunk's block (SIGNALS' order): the time, the reference and its derivatives, the kernel's columns
_NAMES = list(SIGNALS)
_ROW_T = _NAMES.index("t")
_ROWS_REF = slice(_NAMES.index("q_ref"), _NAMES.index("q_ref") + 3)
_ROWS_OUT = slice(_NAMES.index("q"), _NAMES.index("q") + kn.NO)
# the reference's rows and the kernel's columns in SIGNALS' order: each is copied as one slice of rows
assert _NAMES[_ROWS_REF] == ["q_ref", "dq_ref", "ddq_ref"]
assert [OUT_COLS[key] for key in _NAMES[_ROWS_OUT]] == list(range(kn.NO))
assert _NAMES[_ROW_T] == "t" and len(_NAMES) == 1 + 3 + kn.NO  # every signal, once


class Run:
    """A resumable run: ``advance(n)`` simulates the next n samples and returns them; ``retune`` changes
    the scenario between two samples. Advancing in chunks without changes is bit-identical to one shot."""

    def __init__(self, scenario: Scenario, limits: Limits = DEFAULT_LIMITS, keep: bool = True) -> None:
        self.scenario = scenario
        self.limits = limits
        self.names = list(scenario.lanes)
        self.k = 0
        self._keep = keep
        self._pack = Pack([(scenario, n) for n in self.names], [0] * len(self.names), self._noise_ids())
        # the kernel's arrays, one row per lane: state (kn.X_*), y history, metric accumulators, status
        self._x = initial_state([scenario.plant] * len(self.names))
        self._hist = np.zeros((len(self.names), HIST_LEN))
        self._acc = np.zeros((len(self.names), kn.NA))
        self._status = np.zeros((len(self.names), 2), dtype=np.int64)
        self._all_diverged = False  # every lane's status not OK: kept by advance (a live host asks done often)
        self._rng: np.random.Generator | None = None  # the noise generator, made at its first draw
        self._chunks: list[Chunk] = []
        self.events: list[dict[str, Any]] = []

    def _noise_ids(self) -> list[int]:
        return [0 if self.scenario.measurement.noise_std > 0 else -1] * len(self.names)

    @property
    def n_total(self) -> int:
        return self.scenario.n_samples

    @property
    def done(self) -> bool:
        return self.k >= self.n_total or self._all_diverged

    @property
    def t(self) -> float:
        """Simulated time reached [s]."""
        return self.k * self.scenario.ts

    def advance(self, n: int | None = None) -> Chunk:
        """Simulate the next ``n`` samples (all that remain by default)."""
        sc = self.scenario
        remaining = self.n_total - self.k
        n = remaining if n is None else min(int(n), remaining)
        if n <= 0:
            raise RunStateError(f"the run is finished at t = {self.t:g} s")
        t = sample_times(self.k, n, sc.ts)
        ref, dout = sample_inputs(sc, t)
        if sc.measurement.noise_std > 0:
            if self._rng is None:  # made at the first draw: the same stream as one made at the start
                self._rng = np.random.default_rng(sc.measurement.seed)
            noise = self._rng.standard_normal(n)[None, :] * sc.measurement.noise_std
        else:
            noise = NO_NOISE
        out = np.empty((len(self.names), kn.NO, n))
        before = self._status[:, 0].copy()
        kn.run_serial(0, len(self.names), self.k, n, self._pack.params(), kn.Inputs(ref[None], dout[None], noise),
                      kn.State(self._x, self._hist, self._acc, self._status), out)
        # every lane's signals in one (lanes, SIGNALS, n) array, of which the signals are views: a live host
        # sends it as it is (one copy here rather than one per lane and signal there)
        block = np.empty((len(self.names), len(SIGNALS), n))
        block[:, _ROW_T] = t
        block[:, _ROWS_REF] = ref
        block[:, _ROWS_OUT] = out
        ok = [s == kn.STATUS_OK for s in self._status[:, 0].tolist()]
        for i in range(len(self.names)):
            if not ok[i]:  # nothing after the divergence is a signal (but the time and the reference)
                first_bad = 0 if before[i] != kn.STATUS_OK else int(self._status[i, 1]) - self.k + 1
                block[i, _ROWS_OUT, first_bad:] = np.nan
        chunk = Chunk(self.k, t, {name: BlockRows(block[i]) for i, name in enumerate(self.names)},
                      {name: "running" if good else "diverged" for name, good in zip(self.names, ok, strict=True)},
                      block)
        self.k += n
        self._all_diverged = not any(ok)
        if self._keep:
            self._chunks.append(chunk)
        return chunk

    def retune(self, overrides: Mapping[str, Any]) -> Scenario:
        """Apply dotted-path overrides from the next sample on; returns the new scenario (``retuned``, then
        ``apply``)."""
        new = retuned(self.scenario, overrides, self.limits)
        self.apply(new, overrides)
        return new

    def apply(self, new: Scenario, overrides: Mapping[str, Any]) -> None:
        """Run on ``new``, the scenario ``retuned`` made of this run's with ``overrides``, from the next sample on;
        it is trusted as it is (not validated again).

        The controllers' states carry over in physical units, so a retune causes no jump of its own: a new
        beta_hat re-expresses the ESO's D estimate for the new gain, a new observer order keeps the states
        both orders share, a new window reuses the stored history.
        """
        old = self.scenario
        for i, name in enumerate(self.names):
            a, b = old.lanes[name], new.lanes[name]
            if isinstance(a, ADRC) and isinstance(b, ADRC):
                obs = self._x[i, kn.X_OBS : kn.X_OBS + N_MAX]
                obs[b.order :] = 0.0
                obs[2] += (a.beta_hat - b.beta_hat) * self._x[i, kn.X_UPREV]
        if new.measurement.seed != old.measurement.seed:
            self._rng = None  # a new stream, from the new seed
        self.scenario = new
        self._pack = Pack([(new, n) for n in self.names], [0] * len(self.names), self._noise_ids())
        self.events.append({"t": self.t, "sample": self.k, "overrides": dict(overrides)})

    def lane_status(self) -> dict[str, tuple[str, float | None]]:
        out: dict[str, tuple[str, float | None]] = {}
        for i, name in enumerate(self.names):
            if self._status[i, 0] != kn.STATUS_OK:
                out[name] = ("diverged", float(self._status[i, 1] * self.scenario.ts))
            else:
                out[name] = ("completed" if self.k >= self.n_total else "running", None)
        return out

    def metrics(self) -> dict[str, dict[str, float]]:
        """Metrics of every lane over the samples simulated so far."""
        return dict(zip(self.names, metrics_of(self._acc, self._x[:, kn.X_E]), strict=True))

    def result(self) -> Result:
        sc = self.scenario
        lanes: dict[str, LaneResult] = {}
        metrics = self.metrics()
        for name, (_status, at) in self.lane_status().items():
            signals = None
            if self._keep and self._chunks:
                chunks = [c.signals[name] for c in self._chunks]
                signals = dict(chunks[0]) if len(chunks) == 1 else {
                    key: np.concatenate([c[key] for c in chunks]) for key in chunks[0]
                }
                if at is not None:
                    n_keep = int(round(at / sc.ts)) + 1
                    signals = {key: arr[:n_keep] for key, arr in signals.items()}
            msg = f"diverged at t = {at:g} s: the state went non-finite" if at is not None else ""
            lanes[name] = LaneResult(name, sc.lanes[name].controller, signals, metrics[name],
                                     "diverged" if at is not None else "completed", at, msg)
        bad = [f"{n}: {lane.message}" for n, lane in lanes.items() if not lane.success]
        return Result(sc, lanes, self.t, "; ".join(bad))


def retuned(scenario: Scenario, overrides: Mapping[str, Any], limits: Limits = DEFAULT_LIMITS) -> Scenario:
    """``scenario`` with ``overrides``, validated as a change to a run of it: like a new scenario, and then with
    the same sample time, lanes and controllers (``Run.apply`` runs on it). A pure function: the one check of a
    live change, whether the run is queued or running; ScenarioError names the field, the value and what is
    allowed."""
    new = with_overrides(scenario, overrides, limits)
    for key in ("ts",):
        if getattr(new, key) != getattr(scenario, key):
            raise ScenarioError(f"{key} = {getattr(new, key)!r}: cannot change during a run")
    names = list(scenario.lanes)
    if list(new.lanes) != names:
        raise ScenarioError(f"lanes: cannot add or remove lanes during a run (lanes: {', '.join(names)})")
    for name in names:
        if type(scenario.lanes[name]) is not type(new.lanes[name]):
            raise ScenarioError(f"lanes.{name}.controller: cannot change the controller during a run")
    return new


def simulate(scenario: Scenario) -> Result:
    """Run ``scenario`` over its whole horizon; returns signals and metrics of every lane."""
    run = Run(scenario)
    run.advance()
    return run.result()


__all__ = ["Run", "retuned", "simulate"]
