"""A run's signals exported in pieces: joined, they are the JSON of the chosen samples (nan and inf as null), and
no piece holds more than one signal of one lane, so that nothing copies the whole answer into one."""

from __future__ import annotations

import json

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
