"""Chunk frames of a stream as bytes on the wire: JSON text (the default) or binary (``?format=binary``).

A chunk is encoded in two parts: the part every client of the same subscription shares (its samples, metrics,
status and events: ``Body``), encoded once, and the few fields of one client (``seq``, ``history``,
``dropped``), prepended when it is sent. The binary message is

    uint32 LE   H, the length of the header in bytes
    H bytes     the header: UTF-8 JSON, padded with spaces so that 4 + H is a multiple of 8
    n x 8       t as little-endian float64
    n x 4 each  one little-endian float32 row per lane and signal, lane by lane, the signals in the
                header's order: row r = lane_index * len(signals) + signal_index at 4 + H + 8n + 4nr

where n, the lanes and the signals are the header's ``layout``. nan and inf stay IEEE values (JSON: null).
``decode`` reads one back (for tests and Python clients); ``web/frames.js`` is the browser's decoder.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import orjson

from server.services.signal_buffer import Array
from server.services.signal_export import floats

Format = Literal["json", "binary"]
FORMATS: tuple[Format, ...] = ("json", "binary")
T_DTYPE = "<f8"  # t in float64: float32 has 7 digits, too few for t = 100.001 s
VALUE_DTYPE = "<f4"  # the signals in float32: 7 digits are more than a chart or a reader needs
_ALIGN = 8


@dataclass(frozen=True)
class Body:
    """The shared part of one chunk, encoded: JSON text without its opening brace, or a binary header part
    (JSON without its opening brace) and the samples."""

    text: bytes
    samples: bytes = b""


def body(fmt: Format, k0: int, k1: int, t: Array, lanes: Sequence[str], signals: Sequence[str], values: Array,
         tail: dict[str, Any]) -> Body:
    """Encode the part of a chunk every client of a subscription shares.

    ``t``: the frame's sample times [s], shape (n,); ``values``: shape (len(lanes) * len(signals), n), row
    ``i * len(signals) + j`` signal j of lane i; ``tail``: metrics, lane status, status, t_reached, events."""
    if fmt == "json":
        rows = _json_rows(values)
        width = len(signals)
        frame = {"k0": k0, "k1": k1, "t": floats(t),
                 "lanes": {lane: dict(zip(signals, rows[i * width:(i + 1) * width], strict=True))
                           for i, lane in enumerate(lanes)}, **tail}
        # orjson, not json.dumps: encoding frames is the largest part of the server's CPU under load
        return Body(orjson.dumps(frame, option=orjson.OPT_SERIALIZE_NUMPY)[1:])
    layout = {"n": len(t), "t": T_DTYPE, "values": VALUE_DTYPE, "lanes": list(lanes), "signals": list(signals)}
    head = orjson.dumps({"k0": k0, "k1": k1, **tail, "layout": layout}, option=orjson.OPT_SERIALIZE_NUMPY)[1:]
    samples = np.ascontiguousarray(t, dtype=T_DTYPE).tobytes() + values.astype(VALUE_DTYPE, order="C").tobytes()
    return Body(head, samples)


def _json_rows(values: Array) -> list[list[float | None]]:
    """The rows as JSON-safe lists (nan/inf as null): one tolist for the whole block, the rare bad rows fixed."""
    rows: list[list[float | None]] = values.tolist()
    finite = np.isfinite(values)
    if not finite.all():
        for i in np.nonzero(~finite.all(axis=1))[0]:
            rows[i] = floats(values[i])
    return rows


def _own(seq: int, history: bool, dropped: dict[str, int] | None) -> bytes:
    own = b'{"type":"chunk","seq":%d,"history":%s,' % (seq, b"true" if history else b"false")
    if dropped:
        own += b'"dropped":' + orjson.dumps(dropped) + b","
    return own


def text(shared: Body, seq: int, history: bool, dropped: dict[str, int] | None) -> str:
    """A JSON chunk frame: this client's fields and the shared body."""
    return (_own(seq, history, dropped) + shared.text).decode()


def binary(shared: Body, seq: int, history: bool, dropped: dict[str, int] | None) -> bytes:
    """A binary chunk message: length, header (this client's fields and the shared ones), samples."""
    own = _own(seq, history, dropped)
    size = len(own) + len(shared.text)
    pad = -(4 + size) % _ALIGN
    return b"".join((struct.pack("<I", size + pad), own, shared.text, b" " * pad, shared.samples))


def decode(data: bytes) -> dict[str, Any]:
    """A binary chunk message as the JSON frame it stands for: t and values as float lists, nan/inf as None."""
    (size,) = struct.unpack_from("<I", data)
    frame: dict[str, Any] = orjson.loads(data[4:4 + size])
    layout = frame.pop("layout")
    n, start = layout["n"], 4 + size
    t = np.frombuffer(data, dtype=layout["t"], count=n, offset=start)
    width = len(layout["lanes"]) * len(layout["signals"])
    values = np.frombuffer(data, dtype=layout["values"], count=n * width, offset=start + t.nbytes).reshape(width, n)
    frame["t"] = floats(t.astype(np.float64))
    names = layout["signals"]
    frame["lanes"] = {lane: {name: floats(values[i * len(names) + j].astype(np.float64))
                             for j, name in enumerate(names)} for i, lane in enumerate(layout["lanes"])}
    return frame
