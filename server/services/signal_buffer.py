"""The buffer of a running run's signals: chunks as they arrive from its worker, read in any range. Only its latest
samples stay in memory (a window of ``window_bytes``: what frames and late joiners read); the older ones, once
written as checkpoint parts, are read back from those parts on disk, so a run's memory does not grow with its
length."""

from __future__ import annotations

import bisect
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.store import LaneSignals

NAMES = tuple(sim_core.SIGNALS)  # the rows of every chunk's arrays, in order
Array = NDArray[np.float64]
READ = 65_536  # samples of one lane read at a time by ``lane_pieces`` (10 MB of one lane's signals at most)
Piece = tuple[str, dict[str, Array]]  # a lane's next samples: its name, its signals by name


class SignalBuffer:
    """Chunks of every lane's signals as they arrive from a worker: samples 0 .. n - 1, append-only. A chunk is
    one block of shape (len(lanes), len(NAMES), m): every lane's signals, lanes in ``lanes``' order.

    With ``window_bytes``, samples written to disk as checkpoint parts (``spilled``) leave memory once there are
    ``window_bytes / 2`` of newer ones; ``spill_due`` says when the samples not yet on disk call for a part
    before its time (a quarter of the window). ``read_part`` reads a part's block back (mapped, not loaded)."""

    def __init__(self, lanes: Sequence[str], window_bytes: int | None = None,
                 read_part: Callable[[str], Array] | None = None) -> None:
        self.lanes = list(lanes)
        self.n = 0
        per_sample = max(1, len(self.lanes)) * len(NAMES) * 8
        self.window = None if window_bytes is None else max(2, window_bytes // per_sample)  # samples
        self._read_part = read_part
        # (k0 of each chunk, the chunks): replaced whole when old chunks leave, so a reader's pair stays whole
        self._mem: tuple[list[int], list[Array]] = ([], [])
        self._parts: list[tuple[int, int, str]] = []  # samples a .. b - 1 in part file name, from 0 without a gap
        self.spilled_n = 0  # samples on disk
        self._lock = threading.Lock()
        self._readers = 0
        self._when_unread: Callable[[], None] | None = None

    # ------------------------------------------------------------------------------------------ writes

    def append(self, k0: int, block: Array) -> None:
        if k0 != self.n:
            raise ValueError(f"chunk at sample {k0}, expected {self.n}")
        if block.ndim != 3 or block.shape[:2] != (len(self.lanes), len(NAMES)):
            raise ValueError(f"chunk of shape {block.shape}, expected ({len(self.lanes)}, {len(NAMES)}, m)")
        k0s, chunks = self._mem
        k0s.append(k0)
        chunks.append(block)
        self.n += block.shape[2]  # (last: a thread reading below n finds every chunk there)
        self._evict()

    def spilled(self, a: int, b: int, name: str) -> None:
        """Samples a .. b - 1 are on disk now, in the part file ``name`` (read back with ``read_part``)."""
        if a != self.spilled_n or b < a:
            raise ValueError(f"part of samples {a} .. {b}, expected one from {self.spilled_n}")
        if b > a:
            self._parts.append((a, b, name))
            self.spilled_n = b
            self._evict()

    def spill_due(self, written: int) -> bool:
        """Whether the samples from ``written`` on (not yet given to a part) are a quarter of the window."""
        return self.window is not None and self._read_part is not None and self.n - written >= self.window // 4

    def _evict(self) -> None:
        if self.window is None:
            return
        below = min(self.spilled_n, self.n - self.window // 2)  # chunks wholly below this leave memory
        k0s, chunks = self._mem
        i = 0
        while i < len(chunks) - 1 and k0s[i] + chunks[i].shape[2] <= below:
            i += 1
        if i:
            self._mem = (k0s[i:], chunks[i:])

    @property
    def held(self) -> int:
        """Samples in memory (of every lane)."""
        k0s, _ = self._mem
        return self.n - k0s[0] if k0s else 0

    # ------------------------------------------------------------------------------------------- reads

    def block(self, a: int, b: int) -> Array:
        """Samples a .. b - 1 of every lane in one (len(lanes), len(NAMES), b - a) array: within one chunk in
        memory, a view of it (a frame of one chunk is sent without a copy; nothing writes a chunk once appended);
        samples no longer in memory are read from their parts (off the loop, then)."""
        return self._read(a, b, None)

    def lane_block(self, lane: int, a: int, b: int) -> Array:
        """Samples a .. b - 1 of lane number ``lane``: a (len(NAMES), b - a) array."""
        return self._read(a, b, lane)

    def _read(self, a: int, b: int, lane: int | None) -> Array:
        # a thread may read while the loop appends: append grows n last, so the chunks below n are all there; the
        # chunks in memory are taken after n, and every sample below the first of them is in a part by then
        b = min(b, self.n)
        shape: tuple[int, ...] = (len(NAMES), 0) if lane is not None else (len(self.lanes), len(NAMES), 0)
        if a >= b:
            return np.zeros(shape)
        k0s, chunks = self._mem
        start = k0s[0] if k0s else b
        parts = self._from_disk(a, min(b, start), lane) if a < start else []
        if b > start:
            lo = max(a, start)
            i = max(0, bisect.bisect_right(k0s, lo) - 1)
            j = bisect.bisect_left(k0s, b)
            for k0, chunk in zip(k0s[i:j], chunks[i:j], strict=True):
                piece = chunk if lane is None else chunk[lane]
                parts.append(piece[..., max(lo - k0, 0):min(b - k0, chunk.shape[2])])
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=-1)

    def _from_disk(self, a: int, b: int, lane: int | None) -> list[Array]:
        assert self._read_part is not None, "samples left memory with no parts to read them from"
        parts = self._parts
        i = max(0, bisect.bisect_right([p[0] for p in parts], a) - 1)
        out = []
        for pa, pb, name in parts[i:]:
            if pa >= b:
                break
            mapped = self._read_part(name)
            piece = mapped if lane is None else mapped[lane]
            out.append(np.array(piece[..., max(a - pa, 0):min(b, pb) - pa]))  # (a copy: the file is unmapped)
            del mapped, piece
        return out

    def in_memory(self, ks: NDArray[np.int64], rows: Sequence[int]) -> tuple[NDArray[np.int64], Array]:
        """The samples ``ks`` (increasing) that are still in memory, rows ``rows`` of every lane: those ks, and a
        (len(lanes), len(rows), len(those ks)) array. A few samples picked from the chunks that hold them, never a
        copy of a chunk: what a sparkline needs of a run's latest samples (older ones are left out, not read)."""
        k0s, chunks = self._mem
        got_k: list[NDArray[np.int64]] = []
        got: list[Array] = []
        if ks.size and k0s:
            i = max(0, bisect.bisect_right(k0s, int(ks[0])) - 1)
            j = bisect.bisect_right(k0s, int(ks[-1]))
            for k0, chunk in zip(k0s[i:j], chunks[i:j], strict=True):
                sel = ks[(ks >= k0) & (ks < k0 + chunk.shape[2])]
                if sel.size:
                    got_k.append(sel)
                    got.append(chunk[:, :, sel - k0][:, list(rows)])
        if not got:
            return np.zeros(0, dtype=np.int64), np.zeros((len(self.lanes), len(rows), 0))
        return np.concatenate(got_k), np.concatenate(got, axis=2)

    def slice(self, a: int, b: int) -> dict[str, Array]:
        """Samples a .. b - 1 of every lane, one (len(NAMES), b - a) array each (views of ``block``'s)."""
        return dict(zip(self.lanes, self.block(a, b), strict=True))

    def ends(self, lanes_status: dict[str, Any], ts: float, n: int | None = None) -> dict[str, int]:
        """Each lane's samples (of the first ``n``, all there are now if None): a diverged lane ends at its
        divergence, as in ``Run.result``."""
        n = self.n if n is None else n
        out = {}
        for lane in self.lanes:
            at = (lanes_status.get(lane) or {}).get("diverged_at")
            out[lane] = n if at is None else min(n, int(round(at / ts)) + 1)
        return out

    def lane_pieces(self, lanes_status: dict[str, Any], ts: float, n: int | None = None,
                    names: Sequence[str] = NAMES, only: Sequence[str] | None = None,
                    first: int = 0) -> Iterator[Piece]:
        """The samples so far (the first ``n``, from sample ``first`` on), lane after lane, ``READ`` samples at a
        time: never more of them in memory than that, whatever the run's length, and no part before ``first``
        read. ``names``: the signals wanted; ``only``: the lanes."""
        rows = [NAMES.index(name) for name in names]
        for lane, end in self.ends(lanes_status, ts, n).items():
            if only is not None and lane not in only:
                continue
            i = self.lanes.index(lane)
            for a in range(max(first, 0), end, READ):
                arr = self.lane_block(i, a, min(a + READ, end))
                yield lane, {name: arr[j] for name, j in zip(names, rows, strict=True)}

    def lane_signals(self, lanes_status: dict[str, Any], ts: float) -> LaneSignals:
        """Everything so far as named arrays (in memory: a whole run); a diverged lane ends at its divergence.

        It may run in a thread while the loop appends: it reads the samples there were when it began."""
        ends = self.ends(lanes_status, ts)
        out: LaneSignals = {}
        for i, lane in enumerate(self.lanes):
            arr = self.lane_block(i, 0, ends[lane])
            out[lane] = {name: arr[j] for j, name in enumerate(NAMES)}
        return out

    # ----------------------------------------------------------------------------- readers of the parts

    def reader(self) -> Callable[[], None]:
        """One more reader of the parts (an export of the running run): they stay until it has ended. Returns
        what ends it (once; later calls do nothing)."""
        with self._lock:
            self._readers += 1
        done = threading.Event()

        def release() -> None:
            if done.is_set():
                return
            done.set()
            with self._lock:
                self._readers -= 1
                then = self._when_unread if self._readers == 0 else None
                if then is not None:
                    self._when_unread = None
            if then is not None:
                then()

        return release

    def when_unread(self, then: Callable[[], None]) -> None:
        """``then()`` now if nothing reads the parts, else once the last reader has ended (in its thread)."""
        with self._lock:
            if self._readers:
                self._when_unread = then
                return
        then()


__all__ = ["NAMES", "READ", "Array", "Piece", "SignalBuffer"]
