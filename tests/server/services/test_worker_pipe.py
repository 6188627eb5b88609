"""The server reads a worker's pipe on the event loop, in whatever pieces the bytes come: ``take_messages``
must give back exactly the objects ``Connection.send`` sent, in order, whole messages only."""

from __future__ import annotations

import multiprocessing as mp
import os
import random
import threading
from typing import Any

import numpy as np

from server.workers.pool import read_messages, take_messages


def sent_bytes(messages: list[Any]) -> bytes:
    """What a ``Connection.send`` of each message writes to its pipe."""
    reader, writer = mp.Pipe(duplex=False)
    out = bytearray()

    def drain() -> None:
        while chunk := os.read(reader.fileno(), 1 << 16):
            out.extend(chunk)

    thread = threading.Thread(target=drain)
    thread.start()
    for message in messages:
        writer.send(message)
    writer.close()
    thread.join(30)
    reader.close()
    return bytes(out)


def test_messages_come_back_whole_and_in_order_from_any_pieces() -> None:
    rng = np.random.default_rng(18)
    messages: list[Any] = [{"k0": k, "t": rng.random(n)} for k, n in enumerate([0, 1, 7, 40_000, 3, 150_000, 2])]
    messages.insert(3, "a short one")
    data = sent_bytes(messages)
    pieces = random.Random(18)
    for _ in range(3):
        buf, got, at = bytearray(), [], 0
        while at < len(data):
            size = pieces.choice([1, 3, 4, 5, 11, 4096, 65_536, 300_000])
            buf += data[at:at + size]
            at += size
            got += take_messages(buf)
        assert not buf  # nothing left over, nothing half taken
        assert len(got) == len(messages)
        for a, b in zip(got, messages, strict=True):
            if isinstance(b, dict):
                assert a["k0"] == b["k0"] and np.array_equal(a["t"], b["t"])
            else:
                assert a == b


def test_a_partial_message_waits_for_the_rest() -> None:
    data = sent_bytes([np.arange(1000.0)])
    buf = bytearray(data[:-1])
    assert take_messages(buf) == [] and len(buf) == len(data) - 1
    buf += data[-1:]
    (arr,) = take_messages(buf)
    assert np.array_equal(arr, np.arange(1000.0)) and not buf


def test_messages_read_in_place_say_how_many_bytes_they_took() -> None:
    first, second = sent_bytes(["one"]), sent_bytes([np.arange(1000.0)])
    data = first + second
    got, used = read_messages(memoryview(data[:-1]))
    assert got == ["one"] and used == len(first)  # the rest waits, whole
    got, used = read_messages(memoryview(data))
    assert got[0] == "one" and np.array_equal(got[1], np.arange(1000.0)) and used == len(data)
