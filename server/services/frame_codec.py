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

A reduced chunk (a stream asked for ``px`` and ``window``: ``server.services.stream_view``) has the layout
``{"view": [j0, n, samples]}`` (``"m": 1`` with the metrics), no k0 and no t: its lanes and signals are the
hello's, and after the header

    2n x 4 each one float32 row per lane and signal, as above: columns j0 .. j0 + n - 1 of ``samples`` samples,
                each column's two extremes in the order they occurred (a0, b0, a1, b1, ...)
    4 each      the frame's last sample of every lane and signal, in the same order
    4 each      with "m": 1, the metrics of every lane, lane by lane, in the order of the hello's ``metric_names``
                (nan where a lane has none yet); ``lane_status`` is in the header then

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


def view_body(k0: int, k1: int, j0: int, samples: int, columns: Array, last: Array | None, metrics: Array | None,
              tail: dict[str, Any]) -> Body:
    """Encode the shared part of a reduced binary chunk: ``columns`` (lanes x signals, 2n), ``last`` (lanes x
    signals,) or None, ``metrics`` (lanes, len(metric_names)) or None; ``tail``: status, t_reached, and what else
    is sent."""
    layout: dict[str, Any] = {"view": [j0, columns.shape[1] // 2, samples]}
    if last is not None:
        layout["l"] = 1
    if metrics is not None:
        layout["m"] = 1
    # (no k0: the columns say which samples they hold, and every byte of a header is 30 a second)
    head = orjson.dumps({"k1": k1, **tail, "layout": layout}, option=orjson.OPT_SERIALIZE_NUMPY)[1:]
    parts = [columns.astype(VALUE_DTYPE, order="C").tobytes()]
    if last is not None:
        parts.append(last.astype(VALUE_DTYPE).tobytes())
    if metrics is not None:
        parts.append(metrics.astype(VALUE_DTYPE, order="C").tobytes())
    return Body(head, b"".join(parts))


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


def decode(data: bytes, hello: dict[str, Any] | None = None) -> dict[str, Any]:
    """A binary chunk message as the JSON frame it stands for: t and values as float lists, nan/inf as None. A
    reduced chunk (its lanes and signals are the ``hello``'s) has ``view`` {j0, n, samples}, ``lanes`` with 2n
    values per signal and, with every few frames, ``last`` {lane: {signal: value}} and ``metrics``."""
    (size,) = struct.unpack_from("<I", data)
    frame: dict[str, Any] = orjson.loads(data[4:4 + size])
    layout = frame.pop("layout")
    if "view" in layout:
        assert hello is not None, "a reduced chunk takes its lanes and signals from the hello"
        return _decode_view(frame, layout, data[4 + size:], hello)
    n, start = layout["n"], 4 + size
    t = np.frombuffer(data, dtype=layout["t"], count=n, offset=start)
    width = len(layout["lanes"]) * len(layout["signals"])
    values = np.frombuffer(data, dtype=layout["values"], count=n * width, offset=start + t.nbytes).reshape(width, n)
    frame["t"] = floats(t.astype(np.float64))
    names = layout["signals"]
    frame["lanes"] = {lane: {name: floats(values[i * len(names) + j].astype(np.float64))
                             for j, name in enumerate(names)} for i, lane in enumerate(layout["lanes"])}
    return frame


def _decode_view(frame: dict[str, Any], layout: dict[str, Any], data: bytes, hello: dict[str, Any]) -> dict[str, Any]:
    j0, n, samples = layout["view"]
    lanes, names = hello["lanes"], [s for s in hello["signals"] if s != "t"]
    width = len(lanes) * len(names)
    rows = 2 * n + (1 if layout.get("l") else 0)
    values = np.frombuffer(data, dtype=VALUE_DTYPE, count=width * rows).astype(np.float64)
    columns, last = values[:width * 2 * n].reshape(width, 2 * n), values[width * 2 * n:]
    frame["view"] = {"j0": j0, "n": n, "samples": samples}
    frame["lanes"] = {lane: {name: floats(columns[i * len(names) + j]) for j, name in enumerate(names)}
                      for i, lane in enumerate(lanes)}
    if layout.get("l"):
        frame["last"] = {lane: dict(zip(names, floats(last[i * len(names):(i + 1) * len(names)]), strict=True))
                         for i, lane in enumerate(lanes)}
    if layout.get("m"):
        metric_names = hello["metric_names"]
        m = np.frombuffer(data, dtype=VALUE_DTYPE, count=len(lanes) * len(metric_names),
                          offset=4 * width * rows).astype(np.float64).reshape(len(lanes), -1)
        frame["metrics"] = {lane: dict(zip(metric_names, floats(m[i]), strict=True)) for i, lane in enumerate(lanes)}
    return frame
