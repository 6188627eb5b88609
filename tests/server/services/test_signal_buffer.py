"""The live runs' signal buffer: any range of samples, whatever the chunks they arrived in, equals the samples
themselves; a range within one chunk is that chunk's own arrays (a frame is sent without a copy)."""

from __future__ import annotations

import numpy as np

from server.services.signal_buffer import NAMES, SignalBuffer


def test_any_range_is_the_samples_and_one_chunk_is_not_copied() -> None:
    rng = np.random.default_rng(5)
    lanes = ["adrc", "mfc"]
    whole = {lane: rng.standard_normal((len(NAMES), 500)) for lane in lanes}
    buf = SignalBuffer(lanes)
    sizes = [1, 33, 34, 2, 100, 130, 200]
    k = 0
    chunks = []
    for n in sizes:
        chunk = {lane: whole[lane][:, k:k + n].copy() for lane in lanes}
        buf.append(k, chunk)
        chunks.append((k, chunk))
        k += n
    assert buf.n == sum(sizes) == 500
    for a, b in [(0, 500), (0, 1), (1, 34), (5, 70), (67, 68), (100, 499), (499, 600), (300, 300)]:
        got = buf.slice(a, b)
        for lane in lanes:
            np.testing.assert_array_equal(got[lane], whole[lane][:, a:min(b, 500)])
    for k0, chunk in chunks:  # one whole chunk, or a part of one: the chunk's own samples
        n = chunk["adrc"].shape[1]
        for a, b in [(k0, k0 + n), (k0, k0 + max(1, n // 2))]:
            got = buf.slice(a, b)
            assert all(np.shares_memory(got[lane], chunk[lane]) for lane in lanes)
