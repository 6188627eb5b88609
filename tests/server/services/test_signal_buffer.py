"""The live runs' signal buffer: any range of samples, whatever the chunks they arrived in, equals the samples
themselves; a range within one chunk is that chunk's own arrays (a frame is sent without a copy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from server.services.signal_buffer import NAMES, READ, SignalBuffer
from server.store import Store


def test_any_range_is_the_samples_and_one_chunk_is_not_copied() -> None:
    rng = np.random.default_rng(5)
    lanes = ["adrc", "mfc"]
    whole = rng.standard_normal((len(lanes), len(NAMES), 500))
    buf = SignalBuffer(lanes)
    sizes = [1, 33, 34, 2, 100, 130, 200]
    k = 0
    chunks = []
    for n in sizes:
        chunk = whole[:, :, k:k + n].copy()
        buf.append(k, chunk)
        chunks.append((k, chunk))
        k += n
    assert buf.n == sum(sizes) == 500
    for a, b in [(0, 500), (0, 1), (1, 34), (5, 70), (67, 68), (100, 499), (499, 600), (300, 300)]:
        np.testing.assert_array_equal(buf.block(a, b), whole[:, :, a:min(b, 500)])
        got = buf.slice(a, b)
        assert list(got) == lanes
        for i, lane in enumerate(lanes):
            np.testing.assert_array_equal(got[lane], whole[i, :, a:min(b, 500)])
    for k0, chunk in chunks:  # one whole chunk, or a part of one: the chunk's own samples
        n = chunk.shape[2]
        for a, b in [(k0, k0 + n), (k0, k0 + max(1, n // 2))]:
            assert np.shares_memory(buf.block(a, b), chunk)
            got = buf.slice(a, b)
            assert all(np.shares_memory(got[lane], chunk) for lane in lanes)


def test_a_chunk_out_of_order_or_of_another_shape_is_refused() -> None:
    buf = SignalBuffer(["adrc", "mfc"])
    buf.append(0, np.zeros((2, len(NAMES), 10)))
    with pytest.raises(ValueError, match="chunk at sample 5, expected 10"):
        buf.append(5, np.zeros((2, len(NAMES), 10)))
    with pytest.raises(ValueError, match=r"chunk of shape \(1, "):
        buf.append(10, np.zeros((1, len(NAMES), 10)))
    assert buf.n == 10


# ------------------------------------------------------------------- a window in memory, the rest on disk

RUN = "00000000000000e1"


def windowed(tmp_path: Path, lanes: list[str], window_samples: int) -> tuple[SignalBuffer, Store]:
    store = Store(tmp_path)
    return SignalBuffer(lanes, window_samples * len(lanes) * len(NAMES) * 8, store.runs.part_block), store


def fill(buf: SignalBuffer, store: Store, whole: np.ndarray, sizes: list[int], part_every: int) -> None:
    """Append ``whole`` in chunks of ``sizes`` (cycled), writing a part of what is not on disk every
    ``part_every`` chunks, as the run manager does."""
    k = written = index = count = 0
    while k < whole.shape[2]:
        m = min(sizes[count % len(sizes)], whole.shape[2] - k)
        buf.append(k, whole[:, :, k:k + m].copy())
        k += m
        count += 1
        if count % part_every == 0 or buf.spill_due(written):
            name = store.runs.write_part(RUN, index, buf.lanes, buf.block(written, buf.n))
            buf.spilled(written, buf.n, name)
            written, index = buf.n, index + 1


def test_only_a_window_stays_in_memory_and_reads_across_it_equal_the_samples(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    lanes = ["adrc", "mfc", "pd"]
    whole = rng.standard_normal((len(lanes), len(NAMES), 20_000))
    buf, store = windowed(tmp_path, lanes, 2000)
    most = 0
    k = written = index = 0
    for count, m in enumerate([37, 250, 3, 400, 61] * 100, 1):
        if k >= whole.shape[2]:
            break
        m = min(m, whole.shape[2] - k)
        buf.append(k, whole[:, :, k:k + m].copy())
        k += m
        if count % 7 == 0 or buf.spill_due(written):
            name = store.runs.write_part(RUN, index, lanes, buf.block(written, buf.n))
            buf.spilled(written, buf.n, name)
            written, index = buf.n, index + 1
        most = max(most, buf.held)
    assert buf.n == k == 20_000 and index > 5
    # never more than the window (half of it recent, a quarter waiting for its part) and one chunk of each
    assert most <= 2000 * 3 // 4 + 2 * 400, most
    assert buf.held < buf.n - buf.spilled_n + 2000  # the old samples have left memory
    start = buf.n - buf.held
    for a, b in [(0, 20_000), (0, 1), (start - 1, start + 1), (start, 20_000), (123, 4567), (19_999, 30_000),
                 (start - 5000, start - 10), (5, 5)]:
        np.testing.assert_array_equal(buf.block(a, b), whole[:, :, a:min(b, 20_000)])
        for i in range(len(lanes)):
            np.testing.assert_array_equal(buf.lane_block(i, a, b), whole[i, :, a:min(b, 20_000)])
    got = buf.lane_signals({}, 0.001)
    for i, lane in enumerate(lanes):
        for j, name in enumerate(NAMES):
            np.testing.assert_array_equal(got[lane][name], whole[i, j])
    # samples picked from memory: those still there, exactly; the ones that left are left out, not read
    rows = [NAMES.index("e"), NAMES.index("u")]
    for ks in (np.arange(0, 20_000, 100), np.arange(start - 7, start + 300, 3), np.array([19_999]),
               np.arange(0, 10), np.zeros(0, dtype=np.int64)):
        kept, values = buf.in_memory(ks, rows)
        np.testing.assert_array_equal(kept, ks[ks >= start])
        np.testing.assert_array_equal(values, whole[:, rows][:, :, kept])
    store.close()


def test_the_pieces_are_the_signals_lane_after_lane_a_diverged_lane_cut(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    lanes = ["adrc", "mfc"]
    n = 3 * READ + 17
    whole = rng.standard_normal((len(lanes), len(NAMES), n))
    buf, store = windowed(tmp_path, lanes, 4 * READ // 3)
    fill(buf, store, whole, [5000, 777], 3)
    assert buf.spilled_n > 0 and buf.held < n
    status = {"mfc": {"diverged_at": 0.001 * 100_000}}
    pieces = list(buf.lane_pieces(status, 0.001, names=("t", "u")))
    assert [lane for lane, _ in pieces] == ["adrc"] * 4 + ["mfc"] * 2
    assert max(len(p["t"]) for _, p in pieces) == READ
    for i, lane in enumerate(lanes):
        end = n if lane == "adrc" else 100_001
        for name in ("t", "u"):
            joined = np.concatenate([p[name] for got, p in pieces if got == lane])
            np.testing.assert_array_equal(joined, whole[i, NAMES.index(name), :end])
    assert [lane for lane, _ in buf.lane_pieces({}, 0.001, only=["mfc"])] == ["mfc"] * 4
    store.close()


def test_without_parts_on_disk_nothing_leaves_memory() -> None:
    """A data directory that cannot be written: no part is spilled, so every sample stays (the run goes on)."""
    buf = SignalBuffer(["adrc"], 100 * len(NAMES) * 8, lambda name: np.zeros(0))
    whole = np.random.default_rng(3).standard_normal((1, len(NAMES), 5000))
    for k in range(0, 5000, 50):
        buf.append(k, whole[:, :, k:k + 50])
    assert buf.held == 5000 and buf.spill_due(0)
    np.testing.assert_array_equal(buf.block(0, 5000), whole)


def test_the_parts_are_dropped_once_the_last_reader_has_ended() -> None:
    buf = SignalBuffer(["adrc"])
    dropped: list[int] = []
    first, second = buf.reader(), buf.reader()
    buf.when_unread(lambda: dropped.append(1))
    first()
    first()  # (ending one twice ends it once)
    assert dropped == []
    second()
    assert dropped == [1]
    buf.when_unread(lambda: dropped.append(2))  # nothing reads: at once
    assert dropped == [1, 2]
