"""The live runs' signal buffer: any range of samples, whatever the chunks they arrived in, equals the samples
themselves; a range within one chunk is that chunk's own arrays (a frame is sent without a copy)."""

from __future__ import annotations

import numpy as np
import pytest

from server.services.signal_buffer import NAMES, SignalBuffer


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
