"""The two ways a rig and its controller talk: UDP datagrams and the lines of a serial link (a pseudo-terminal
here), each a ``Link`` that sends messages and receives them (or the ``ProtocolError`` of bytes that are none)
within a timeout. Also rig addresses: ``udp://HOST:PORT`` and ``serial:PATH``."""

from __future__ import annotations

import os
import select
import socket
import termios
import tty
from dataclasses import dataclass
from typing import Any, Protocol

from .protocol import Message, ProtocolError, decode, decode_line, encode, encode_line

MAX_DATAGRAM = 512  # bytes read per datagram: larger than any message, so a longer one is seen whole and refused
MAX_LINE = 512  # bytes of a line without its end, beyond which the line is refused and dropped


@dataclass(frozen=True)
class Received:
    """What arrived: a message, or the error that says why the bytes are none; and from whom (UDP)."""

    message: Message | ProtocolError
    peer: Any = None


class Link(Protocol):
    """Messages both ways over one transport."""

    def send(self, msg: Message, peer: Any = None) -> None:
        """Send ``msg`` (to ``peer``, for a link that serves many)."""

    def receive(self, timeout: float) -> Received | None:
        """The next message within ``timeout`` seconds, or None."""

    def close(self) -> None:
        """Release the transport."""


class UdpLink:
    """One socket: a rig's, bound and answering whoever wrote (``peer``), or a controller's, connected to its rig
    (so that a rig that is not there is seen at once: the kernel's port-unreachable comes back as an error)."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock

    def send(self, msg: Message, peer: Any = None) -> None:
        data = encode(msg)
        if peer is None:
            self.sock.send(data)
        else:
            self.sock.sendto(data, peer)

    def receive(self, timeout: float) -> Received | None:
        ready, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        if not ready:
            return None
        data, peer = self.sock.recvfrom(MAX_DATAGRAM)
        try:
            return Received(decode(data), peer)
        except ProtocolError as exc:
            return Received(exc, peer)

    def close(self) -> None:
        self.sock.close()


class SerialLink:
    """Lines over a file descriptor in raw mode (a pseudo-terminal's either end, or a serial device's)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._buffer = b""
        self._lines: list[bytes] = []

    def send(self, msg: Message, peer: Any = None) -> None:
        data = encode_line(msg)
        while data:
            data = data[os.write(self.fd, data):]

    def _take(self) -> Received | None:
        if self._lines:
            line = self._lines.pop(0)
            try:
                return Received(decode_line(line))
            except ProtocolError as exc:
                return Received(exc)
        if len(self._buffer) > MAX_LINE:
            dropped, self._buffer = self._buffer, b""
            return Received(ProtocolError(f"a line of more than {MAX_LINE} bytes ({dropped[:40]!r}...): dropped"))
        return None

    def receive(self, timeout: float) -> Received | None:
        got = self._take()
        if got is not None:
            return got
        ready, _, _ = select.select([self.fd], [], [], max(timeout, 0.0))
        if not ready:
            return None
        try:
            chunk = os.read(self.fd, 4096)
        except OSError:  # the pseudo-terminal's other end is closed: nothing to read
            return None
        *lines, self._buffer = (self._buffer + chunk).split(b"\n")
        self._lines.extend(line for line in lines if line.strip())
        return self._take()

    def close(self) -> None:
        os.close(self.fd)


def raw(fd: int) -> None:
    """No echo, no line editing, no newline translation: bytes as they are."""
    tty.setraw(fd, termios.TCSANOW)


@dataclass(frozen=True)
class RigAddress:
    """Where a rig listens: ``udp://HOST:PORT`` or ``serial:PATH``."""

    scheme: str  # "udp" or "serial"
    host: str = ""
    port: int = 0
    path: str = ""

    def __str__(self) -> str:
        return f"udp://{_host(self.host)}:{self.port}" if self.scheme == "udp" else f"serial:{self.path}"


def _host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def host_port(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6) as a host and a port, or ValueError naming what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{text!r}: expected HOST:PORT with a port 0 .. 65535, e.g. 127.0.0.1:9999")
    return host.strip("[]"), int(port)


def parse_address(text: str) -> RigAddress:
    """A rig address from the command line, or ValueError saying what is allowed."""
    if text.startswith("udp://"):
        host, port = host_port(text[len("udp://"):])
        if port == 0:
            raise ValueError(f"{text!r}: port 0 is no rig's; give the port the rig printed")
        return RigAddress("udp", host=host, port=port)
    if text.startswith("serial:"):
        path = text[len("serial:"):].removeprefix("//")
        if not path:
            raise ValueError(f"{text!r}: expected serial:PATH, e.g. serial:/dev/pts/3")
        return RigAddress("serial", path=path)
    raise ValueError(f"{text!r}: expected udp://HOST:PORT or serial:PATH")


def connect(address: RigAddress) -> Link:
    """A controller's link to the rig at ``address`` (OSError if it cannot be made)."""
    if address.scheme == "serial":
        fd = os.open(address.path, os.O_RDWR | os.O_NOCTTY)
        if os.isatty(fd):
            raw(fd)
        return SerialLink(fd)
    info = socket.getaddrinfo(address.host, address.port, type=socket.SOCK_DGRAM)[0]
    sock = socket.socket(info[0], socket.SOCK_DGRAM)
    sock.connect(info[4])
    return UdpLink(sock)


__all__ = ["Link", "Received", "RigAddress", "SerialLink", "UdpLink", "connect", "host_port", "parse_address",
           "raw"]
