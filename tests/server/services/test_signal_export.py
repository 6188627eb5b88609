"""A run's signals exported in pieces: joined, they are the JSON of the chosen samples (nan and inf as null), and
no piece holds more than one signal of one lane, so that nothing copies the whole answer into one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from server.services import signal_export as sig

TS = 0.001


def recorded(lanes: tuple[str, ...], n: int) -> sig.LaneSignals:
    rng = np.random.default_rng(7)
    out: sig.LaneSignals = {}
    for lane in lanes:
        arrays = {name: rng.normal(size=n) for name in sig.NAMES}
        arrays["t"] = np.arange(n) * TS
        arrays["u"][3], arrays["u"][5] = np.nan, np.inf  # JSON has neither: null
        out[lane] = arrays
    return out


@pytest.mark.parametrize(("lanes", "every", "t0", "t1"), [
    (None, 1, None, None), (["mfc"], 3, None, None), (None, 2, 0.01, 0.02), (None, 1, 5.0, None)])
def test_the_pieces_joined_are_the_json_of_the_chosen_samples(lanes: list[str] | None, every: int,
                                                             t0: float | None, t1: float | None) -> None:
    signals = recorded(("adrc", "mfc"), 40)
    pieces = sig.export_pieces("0123456789abcdef", signals, "json", lanes, every, t0, t1, TS)
    expected = {"run": "0123456789abcdef", "every": every, "columns": list(sig.NAMES),
                "lanes": sig.to_json(sig.select(signals, lanes, every, t0, t1, TS))}
    assert json.loads(b"".join(pieces)) == expected


def test_no_piece_holds_more_than_one_signal_of_one_lane() -> None:
    signals = recorded(("adrc", "mfc", "pd"), 5000)
    pieces = sig.export_pieces("0123456789abcdef", signals, "json", None, 1, None, None, TS)
    longest_signal = max(len(sig.json_array(a)) for lane in signals.values() for a in lane.values())
    assert max(len(p) for p in pieces) <= longest_signal + 64  # its name and punctuation


def test_csv_and_parquet_come_in_pieces_that_join_to_the_whole() -> None:
    """A CSV or Parquet export is handed to the server in pieces of about ``SENT`` bytes, not in one of tens of
    megabytes: joined, the CSV is the csv module's of the tidy rows and the Parquet reads back to the samples."""
    import csv
    import io

    import pyarrow.parquet as pq

    signals = recorded(("adrc", "mfc", "pd"), 20_000)
    pieces = sig.export_pieces("0123456789abcdef", signals, "csv", None, 1, None, None, TS)
    text = io.StringIO()
    writer = csv.writer(text)
    writer.writerow(sig.COLUMNS)
    for lane, arrays in signals.items():
        writer.writerows([lane, *row] for row in zip(*(arrays[c].tolist() for c in sig.COLUMNS[1:]), strict=True))
    assert len(pieces) > 3 and b"".join(pieces) == text.getvalue().encode()
    assert max(len(p) for p in pieces) < sig.SENT + 64 * sig.CSV_VALUES  # at most one block of rows over
    pieces = sig.export_pieces("0123456789abcdef", signals, "parquet", ["mfc"], 1, None, None, TS)
    table = pq.read_table(io.BytesIO(b"".join(pieces)))
    assert len(pieces) > 1 and max(len(p) for p in pieces) <= sig.SENT
    np.testing.assert_array_equal(table.column("u").to_numpy(), signals["mfc"]["u"])


@pytest.mark.parametrize("fmt", ["json", "csv", "parquet"])
@pytest.mark.parametrize(("lanes", "every", "t0", "t1"), [(None, 1, None, None), (["mfc"], 7, 30.0, 150.5)])
def test_a_file_or_a_running_runs_buffer_exports_what_the_signals_in_memory_do(
        tmp_path: Path, fmt: str, lanes: list[str] | None, every: int, t0: float | None, t1: float | None) -> None:
    """The same answer, byte for byte, from a run's Parquet file (read a row group at a time)
    and from a running run's buffer (most of it in parts on disk), as from the signals themselves."""
    from server.services.signal_buffer import SignalBuffer
    from server.store import Store

    n = 70_000  # row groups of 65,536 rows: one holds the end of a lane and the start of the next
    signals = recorded(("adrc", "mfc"), n)
    store = Store(tmp_path)
    run_id = "00000000000000f1"
    name = store.runs.write_signal_pieces(run_id, ((lane, {k: v[a:a + 30_000] for k, v in sig.items()})
                                                   for lane, sig in signals.items() for a in range(0, n, 30_000)))
    buf = SignalBuffer(list(signals), 20_000 * 2 * len(sig.NAMES) * 8, store.runs.part_block)
    block = np.stack([np.stack([s[k] for k in sig.NAMES]) for s in signals.values()])
    for index, a in enumerate(range(0, n, 5000)):
        buf.append(a, block[:, :, a:a + 5000])
        buf.spilled(a, a + 5000, store.runs.write_part(run_id, index, buf.lanes, block[:, :, a:a + 5000]))
    assert buf.held < n // 4
    want = b"".join(sig.export_pieces(run_id, signals, fmt, lanes, every, t0, t1, TS))
    from_file = sig.stream(run_id, sig.FileSource(store.runs.signal_path(name)), fmt, lanes, every, t0, t1, TS)
    from_buffer = sig.stream(run_id, sig.BufferSource(buf, {}, TS), fmt, lanes, every, t0, t1, TS)
    if fmt == "parquet":  # (row groups may differ: the table is the same)
        import io

        import pyarrow.parquet as pq

        expected = pq.read_table(io.BytesIO(want))
        assert expected.num_rows > 0
        for got in (pq.read_table(io.BytesIO(b"".join(from_file))), pq.read_table(io.BytesIO(b"".join(from_buffer)))):
            assert got.schema == expected.schema
            for column in expected.column_names:  # (nan as nan: the table's equals has nan != nan)
                np.testing.assert_array_equal(got.column(column).to_numpy(), expected.column(column).to_numpy())
    else:
        assert len(want) > 1000
        assert b"".join(from_file) == want
        assert b"".join(from_buffer) == want
    store.close()


def test_exports_beyond_the_limit_are_refused_and_a_slot_is_given_back_once() -> None:
    from server.errors import LimitReached

    slots = sig.ExportSlots(2)
    first, second = slots.take(), slots.take()
    with pytest.raises(LimitReached, match=r"max_concurrent_exports = 2: 2 exports .* PM1R_MAX_CONCURRENT_EXPORTS"):
        slots.take()
    first()
    first()  # (twice: given back once)
    assert slots.busy == 1
    export = sig.Export(iter([b"a", b"b"]), [slots.take()])
    assert slots.busy == 2 and list(export) == [b"a", b"b"] and slots.busy == 1  # all sent: given back
    second()
    assert slots.busy == 0


def test_every_lanes_blocks_from_a_file_are_its_samples_with_an_early_end_padded(tmp_path: Path) -> None:
    """A finished run's history, read from its file a block of every lane at a time: the blocks joined are each
    lane's samples, a lane that diverged early padded with nan after its end and given the run's times."""
    from server.store import Store

    n, cut = 70_000, 41_234
    signals = recorded(("adrc", "mfc", "pd"), n)
    signals["mfc"] = {k: v[:cut] for k, v in signals["mfc"].items()}  # diverged at sample cut
    store = Store(tmp_path)
    name = store.runs.write_signal_pieces("00000000000000f2", ((lane, sig) for lane, sig in signals.items()))
    source = sig.FileSource(store.runs.signal_path(name))
    blocks = list(sig.aligned_blocks(source, sig.NAMES, 9_000))
    assert [b.shape[2] for _, b in blocks] == [9_000] * 7 + [n - 63_000]
    assert all(lanes == ["adrc", "mfc", "pd"] for lanes, _ in blocks)
    whole = np.concatenate([b for _, b in blocks], axis=2)
    for i, lane in enumerate(("adrc", "mfc", "pd")):
        for j, name_ in enumerate(sig.NAMES):
            got = whole[i, j]
            if name_ == "t":
                np.testing.assert_array_equal(got, signals["adrc"]["t"])
            elif lane == "mfc":
                np.testing.assert_array_equal(got[:cut], signals["mfc"][name_])
                assert np.isnan(got[cut:]).all()
            else:
                np.testing.assert_array_equal(got, signals[lane][name_])
    store.close()


@pytest.mark.parametrize(("t0", "t1"), [(None, None), (40.0, 41.5), (0.0, 0.0105), (69.99, None), (80.0, 90.0)])
def test_a_span_read_from_a_file_or_a_buffer_is_the_span_of_the_signals_and_reads_only_its_pieces(
        tmp_path: Path, t0: float | None, t1: float | None) -> None:
    """``between``, which a lesson's check over a window reads: the samples at t0 <= t <= t1 of every lane, the
    same from a run's file and from a running run's buffer as from the signals themselves; a short span of a long
    run reads the parts (and row groups) that hold it, not the run's others."""
    from server.services.signal_buffer import SignalBuffer
    from server.store import Store

    n = 70_000
    signals = recorded(("adrc", "mfc"), n)
    names = ("t", "q", "u")
    store = Store(tmp_path)
    run_id = "00000000000000f3"
    name = store.runs.write_signal_pieces(run_id, ((lane, sig) for lane, sig in signals.items()))
    read: list[str] = []

    def part(part_name: str) -> sig.Array:
        read.append(part_name)
        return store.runs.part_block(part_name)

    buf = SignalBuffer(list(signals), 20_000 * 2 * len(sig.NAMES) * 8, part)
    block = np.stack([np.stack([s[k] for k in sig.NAMES]) for s in signals.values()])
    for index, a in enumerate(range(0, n, 5000)):
        buf.append(a, block[:, :, a:a + 5000])
        buf.spilled(a, a + 5000, store.runs.write_part(run_id, index, buf.lanes, block[:, :, a:a + 5000]))
    lo, hi = -np.inf if t0 is None else t0, np.inf if t1 is None else t1
    want = {lane: {k: s[k][(s["t"] >= lo) & (s["t"] <= hi)] for k in names} for lane, s in signals.items()}
    for source in (sig.MemorySource(signals), sig.FileSource(store.runs.signal_path(name)),
                   sig.BufferSource(buf, {}, TS)):
        got = sig.between(source, names, t0, t1)
        assert list(got) == ["adrc", "mfc"]
        for lane in got:
            for k in names:
                np.testing.assert_array_equal(got[lane][k], want[lane][k])
    if t0 == 40.0:  # 1.5 s of 70 (14 parts of 5 s): the part that holds it and the one before (a sample of
        # margin), for each lane, and no other
        assert want["adrc"]["t"].size == 1501 and len(read) == 4 and len(set(read)) == 2
    store.close()
