"""The growing buffer of a running run's signals: chunks as they arrive from its worker, read in any range."""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.store import LaneSignals

NAMES = tuple(sim_core.SIGNALS)  # the rows of every chunk's arrays, in order
Array = NDArray[np.float64]


class SignalBuffer:
    """Chunks of every lane's signals as they arrive from a worker: samples 0 .. n - 1, append-only."""

    def __init__(self, lanes: Sequence[str]) -> None:
        self.lanes = list(lanes)
        self.n = 0
        self._k0: list[int] = []
        self._chunks: list[dict[str, Array]] = []  # lane -> (len(NAMES), m)

    def append(self, k0: int, arrays: dict[str, Array]) -> None:
        if k0 != self.n:
            raise ValueError(f"chunk at sample {k0}, expected {self.n}")
        m = next(iter(arrays.values())).shape[1]
        self._k0.append(k0)
        self._chunks.append(arrays)
        self.n += m

    def slice(self, a: int, b: int) -> dict[str, Array]:
        """Samples a .. b - 1 of every lane, one (len(NAMES), b - a) array each."""
        # a thread may read while the loop appends: append grows n last, so the chunks below n are all there
        b = min(b, self.n)
        if a >= b:
            return {lane: np.zeros((len(NAMES), 0)) for lane in self.lanes}
        i = max(0, bisect.bisect_right(self._k0, a) - 1)
        j = bisect.bisect_left(self._k0, b)
        parts: dict[str, list[Array]] = {lane: [] for lane in self.lanes}
        for k0, chunk in zip(self._k0[i:j], self._chunks[i:j], strict=True):
            for lane in self.lanes:
                arr = chunk[lane]
                lo, hi = max(a - k0, 0), min(b - k0, arr.shape[1])
                parts[lane].append(arr[:, lo:hi])
        # (one piece, as a frame of one chunk is: that piece, not a copy; nothing writes a chunk once appended)
        return {lane: p[0] if len(p) == 1 else np.concatenate(p, axis=1) for lane, p in parts.items()}

    def lane_signals(self, lanes_status: dict[str, Any], ts: float) -> LaneSignals:
        """Everything so far as named arrays; a diverged lane ends at its divergence, as in ``Run.result``.

        It may run in a thread while the loop appends: it reads the samples there were when it began."""
        whole = self.slice(0, self.n)
        out: LaneSignals = {}
        for lane, arr in whole.items():
            at = (lanes_status.get(lane) or {}).get("diverged_at")
            if at is not None:
                arr = arr[:, : int(round(at / ts)) + 1]
            out[lane] = {name: arr[i] for i, name in enumerate(NAMES)}
        return out
