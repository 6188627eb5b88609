"""The rig wire protocol, version 1 (docs/rig.md): its messages and their codecs, pure (no sockets, no clock).

One message per UDP datagram (binary, little-endian, ``struct`` formats below) or per line of a serial link
(ASCII, ``\\n``-terminated). Every datagram starts with the magic ``b"PR"``, the version byte and the kind byte
(``O``, ``S``, ``U``, ``C``, ``E``); a line starts with its kind letter.

    controller -> rig   Open(ts)              opens a session: the rig resets its plant and sends Sample 0
                        Voltage(seq, u)       the voltage for the period that starts at sample seq
                        Close(seq)            ends the session: the rig applies 0 V and listens again
    rig -> controller   Sample(seq, t, q, u, rtt, flags)
                                              the measured angle at sample seq, the voltage applied over the
                                              period before it, the round trip of the previous sample
                        Refusal(message)      the rig will not serve this (busy, another sampling time, ...)
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass

VERSION = 1
MAGIC = b"PR"
MAX_MESSAGE = 240  # bytes of a Refusal's text at most (a datagram stays well below any MTU)

HEADER = struct.Struct("<2sBc")  # magic, version, kind
OPEN = struct.Struct("<2sBcd")  # ts [s]
SAMPLE = struct.Struct("<2sBcIHxxdddd")  # seq, flags, t [s], q [rad], u [V], rtt [s]
VOLTAGE = struct.Struct("<2sBcId")  # seq, u [V]
CLOSE = struct.Struct("<2sBcI")  # seq
REFUSAL = struct.Struct("<2sBcH")  # text length, then the UTF-8 text


class ProtocolError(ValueError):
    """Bytes that are not a message of this protocol: the message says what is wrong with them."""


class Flag(enum.IntFlag):
    """What a sample reports about the period before it."""

    WATCHDOG = 1  # no voltage for that period arrived by its deadline: the rig applied 0 V
    CLAMPED = 2  # the voltage received was beyond the rig's limit: the rig applied the limit
    OVERRUN = 4  # the rig's clock fell behind: this sample was taken late
    GARBAGE = 8  # the rig received bytes that are not a message since the last sample (and ignored them)


@dataclass(frozen=True)
class Open:
    """Opens a session (controller -> rig): the controller's sampling time, which must be the rig's."""

    ts: float  # [s]


@dataclass(frozen=True)
class Sample:
    """One sample (rig -> controller)."""

    seq: int  # the sample's index n, from 0 at the session's opening
    t: float  # the rig's time of the sample, n T_s [s]
    q: float  # the measured angle y(n) [rad]
    u: float  # the voltage the rig applied over [t_n - T_s, t_n) [V] (0 before the first)
    rtt: float  # sample n - 1 sent to its voltage in effect, on the rig's clock [s]; NaN: none (yet)
    flags: Flag = Flag(0)


@dataclass(frozen=True)
class Voltage:
    """The answer to a sample (controller -> rig): the voltage to hold from sample ``seq`` on."""

    seq: int
    u: float  # [V]


@dataclass(frozen=True)
class Close:
    """Ends the session (controller -> rig)."""

    seq: int  # the last sample the controller answered


@dataclass(frozen=True)
class Refusal:
    """The rig will not serve what was asked, and says why (rig -> controller)."""

    message: str


Message = Open | Sample | Voltage | Close | Refusal

_SIZES = {b"O": OPEN.size, b"S": SAMPLE.size, b"U": VOLTAGE.size, b"C": CLOSE.size}
_SEQ_MAX = 2**32 - 1


def _seq(seq: int) -> int:
    if not 0 <= seq <= _SEQ_MAX:
        raise ProtocolError(f"seq = {seq}: allowed 0 <= seq <= {_SEQ_MAX}")
    return seq


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ProtocolError(f"{name} = {value!r}: must be a finite number")
    return value


def _positive_ts(ts: float) -> float:
    if not (math.isfinite(ts) and ts > 0):
        raise ProtocolError(f"ts = {ts!r}: must be a finite number of seconds > 0")
    return ts


def _flags(value: int) -> Flag:
    if value & ~int(Flag(15)):
        raise ProtocolError(f"flags = {value:#x}: unknown bits (known: {int(Flag(15)):#x})")
    return Flag(value)


# ---------------------------------------------------------------------------------------------- datagrams


def encode(msg: Message) -> bytes:
    """``msg`` as one datagram."""
    match msg:
        case Open(ts):
            return OPEN.pack(MAGIC, VERSION, b"O", _positive_ts(ts))
        case Sample(seq, t, q, u, rtt, flags):
            return SAMPLE.pack(MAGIC, VERSION, b"S", _seq(seq), int(flags), t, q, u, rtt)
        case Voltage(seq, u):
            return VOLTAGE.pack(MAGIC, VERSION, b"U", _seq(seq), _finite("u", u))
        case Close(seq):
            return CLOSE.pack(MAGIC, VERSION, b"C", _seq(seq))
        case Refusal(message):
            text = message.encode()[:MAX_MESSAGE]
            return REFUSAL.pack(MAGIC, VERSION, b"E", len(text)) + text
    raise TypeError(f"not a message: {msg!r}")


def decode(data: bytes) -> Message:
    """The message in one datagram, or ProtocolError saying what is wrong with it."""
    if len(data) < HEADER.size:
        raise ProtocolError(f"{len(data)} bytes: shorter than the {HEADER.size}-byte header")
    magic, version, kind = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"magic {magic!r}: not a pm1r rig datagram (expected {MAGIC!r})")
    if version != VERSION:
        raise ProtocolError(f"version {version}: this end speaks version {VERSION}")
    if kind == b"E":
        if len(data) < REFUSAL.size:
            raise ProtocolError(f"a refusal of {len(data)} bytes: shorter than its {REFUSAL.size}-byte head")
        (n,) = struct.unpack_from("<H", data, HEADER.size)
        if len(data) != REFUSAL.size + n:
            raise ProtocolError(f"a refusal of {len(data)} bytes: its head announces {REFUSAL.size + n}")
        return Refusal(data[REFUSAL.size:].decode(errors="replace"))
    size = _SIZES.get(kind)
    if size is None:
        raise ProtocolError(f"kind {kind!r}: unknown (known: O, S, U, C, E)")
    if len(data) != size:
        raise ProtocolError(f"a {kind.decode()} datagram of {len(data)} bytes: it has {size}")
    if kind == b"O":
        return Open(_positive_ts(OPEN.unpack(data)[3]))
    if kind == b"S":
        _m, _v, _k, seq, flags, t, q, u, rtt = SAMPLE.unpack(data)
        return Sample(seq, t, q, u, rtt, _flags(flags))
    if kind == b"U":
        _m, _v, _k, seq, u = VOLTAGE.unpack(data)
        return Voltage(seq, _finite("u", u))
    return Close(CLOSE.unpack(data)[3])


# -------------------------------------------------------------------------------------------------- lines


def encode_line(msg: Message) -> bytes:
    """``msg`` as one line of the serial format (floats at repr precision: they read back to the same bits)."""
    match msg:
        case Open(ts):
            return f"O {float(_positive_ts(ts))!r}\n".encode()
        case Sample(seq, t, q, u, rtt, flags):
            return f"S {_seq(seq)} {float(t)!r} {float(q)!r} {float(u)!r} {float(rtt)!r} {int(flags)}\n".encode()
        case Voltage(seq, u):
            return f"U {_seq(seq)} {float(_finite('u', u))!r}\n".encode()
        case Close(seq):
            return f"C {_seq(seq)}\n".encode()
        case Refusal(message):
            text = " ".join(message.split())[:MAX_MESSAGE]
            return f"E {text}\n".encode()
    raise TypeError(f"not a message: {msg!r}")


def _number(field: str, word: str) -> float:
    try:
        return float(word)
    except ValueError:
        raise ProtocolError(f"{field} = {word!r}: not a number") from None


def _integer(field: str, word: str) -> int:
    if not word.isdigit():
        raise ProtocolError(f"{field} = {word!r}: not a non-negative integer")
    return int(word)


_FIELDS = {"O": ("ts",), "S": ("seq", "t", "q", "u", "rtt", "flags"), "U": ("seq", "u"), "C": ("seq",)}


def decode_line(line: bytes) -> Message:
    """The message in one line (with or without its ``\\n``), or ProtocolError saying what is wrong with it."""
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise ProtocolError(f"line {line[:40]!r}: not ASCII") from None
    kind, _, rest = text.partition(" ")
    if kind == "E":
        return Refusal(rest)
    fields = _FIELDS.get(kind)
    if fields is None:
        raise ProtocolError(f"line {text[:40]!r}: unknown kind {kind[:8]!r} (known: O, S, U, C, E)")
    words = rest.split()
    if len(words) != len(fields):
        raise ProtocolError(f"line {text[:40]!r}: a {kind} line has {len(fields)} fields "
                            f"({', '.join(fields)}), this one {len(words)}")
    if kind == "O":
        return Open(_positive_ts(_number("ts", words[0])))
    if kind == "S":
        return Sample(_seq(_integer("seq", words[0])), _number("t", words[1]), _number("q", words[2]),
                      _number("u", words[3]), _number("rtt", words[4]), _flags(_integer("flags", words[5])))
    if kind == "U":
        return Voltage(_seq(_integer("seq", words[0])), _finite("u", _number("u", words[1])))
    return Close(_seq(_integer("seq", words[0])))


__all__ = ["MAGIC", "VERSION", "Close", "Flag", "Message", "Open", "ProtocolError", "Refusal", "Sample",
           "Voltage", "decode", "decode_line", "encode", "encode_line"]
