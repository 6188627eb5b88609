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
    """Chunks of every lane's signals as they arrive from a worker: samples 0 .. n - 1, append-only. A chunk is
    one block of shape (len(lanes), len(NAMES), m): every lane's signals, lanes in ``lanes``' order."""

    def __init__(self, lanes: Sequence[str]) -> None:
        self.lanes = list(lanes)
        self.n = 0
        self._k0: list[int] = []
        self._chunks: list[Array] = []  # (lanes, len(NAMES), m)

    def append(self, k0: int, block: Array) -> None:
        if k0 != self.n:
            raise ValueError(f"chunk at sample {k0}, expected {self.n}")
        if block.ndim != 3 or block.shape[:2] != (len(self.lanes), len(NAMES)):
            raise ValueError(f"chunk of shape {block.shape}, expected ({len(self.lanes)}, {len(NAMES)}, m)")
        self._k0.append(k0)
        self._chunks.append(block)
        self.n += block.shape[2]

    def block(self, a: int, b: int) -> Array:
        """Samples a .. b - 1 of every lane in one (len(lanes), len(NAMES), b - a) array: within one chunk, a
        view of it (a frame of one chunk is sent without a copy; nothing writes a chunk once appended)."""
        # a thread may read while the loop appends: append grows n last, so the chunks below n are all there
        b = min(b, self.n)
        if a >= b:
            return np.zeros((len(self.lanes), len(NAMES), 0))
        i = max(0, bisect.bisect_right(self._k0, a) - 1)
        j = bisect.bisect_left(self._k0, b)
        parts = [chunk[:, :, max(a - k0, 0):min(b - k0, chunk.shape[2])]
                 for k0, chunk in zip(self._k0[i:j], self._chunks[i:j], strict=True)]
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=2)

    def slice(self, a: int, b: int) -> dict[str, Array]:
        """Samples a .. b - 1 of every lane, one (len(NAMES), b - a) array each (views of ``block``'s)."""
        return dict(zip(self.lanes, self.block(a, b), strict=True))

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
