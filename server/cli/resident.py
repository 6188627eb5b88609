"""``pm1r resident``: a warm ``pm1r`` process that stays in the background, so that a command starts at once.

A new process that runs a kernel pays numba's import and its set-up on the first compiled call (about a
second here) before it simulates anything. The resident process has paid it once: numpy, numba, sim_core and
the kernels are loaded. The ``pm1r`` entry point, before it imports anything heavy, asks it (``handover``):
it sends the command (argv, cwd, environment, how the standard streams are set up) with its stdin, stdout
and stderr file descriptors over a Unix socket, and the resident forks:

- a *keeper*, which forks the *command* and waits for it: it passes the client's SIGINT, SIGTERM and SIGHUP on
  to the command's process group and reports how the command ended (an exit code, or the signal that killed
  it, which the client then dies of too);
- the *command*, which takes the client's descriptors, cwd, environment and streams, and runs
  ``commands.main(argv)``: the code a new process would run, with the same output and exit code.

The first command that runs the engine without a resident starts one in the background (``start``), as does
``pm1r warmup``: fully detached (a session of its own, stdin, stdout and stderr on /dev/null, no other
descriptor), one per user and install. Its socket lives in a directory of mode 0700 (``$PM1R_RESIDENT_DIR``,
else ``$XDG_RUNTIME_DIR/pm1r``, else ``~/.cache/pm1r/resident``) and is named by ``key()``: a hash of the
interpreter, the installs of pm1r (every source file's size and time) and of the libraries it loads, and the
environment variables read at import. A changed key is a new socket: a stale resident is never asked, and it
exits within seconds of seeing its key change; it also exits after ``$PM1R_RESIDENT_IDLE`` seconds (default
900) without a command. A socket or directory owned by another user is refused, and each side checks the
other's uid on the socket (``SO_PEERCRED``). ``PM1R_RESIDENT=0`` turns it all off.

The resident's side is ``resident_server``. The client's side imports only the standard library's light
modules: the messages are ``NamedTuple`` classes (a dataclass would import ``inspect``, some milliseconds of
every command), pickled, each framed by its length.
"""

from __future__ import annotations

import argparse
import os
import pickle
import signal
import socket
import stat
import struct
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)
IDLE_S = 900.0  # default of $PM1R_RESIDENT_IDLE
CHECK_S = 2.0  # how often the resident looks at its key
# where the libraries it loads are installed: a reinstall is a new key
LIBRARIES = ("numba", "llvmlite", "numpy", "pydantic", "pydantic_core", "scipy")
# environment variables read when those libraries are imported: a different value is a different resident
ENV_PREFIXES = ("NUMBA_", "PYTHON", "OMP_", "MKL_", "OPENBLAS_", "LD_")
ENV_NAMES = ("PM1R_VECTOR_BITS",)  # pm1r's own, read at import (sim_core._simd)
SOCKET_PATH_MAX = 107  # bytes of a Unix socket's path (sun_path, less its terminating NUL)
SUPPORTED = hasattr(socket, "send_fds") and hasattr(os, "pidfd_open") and hasattr(socket, "SO_PEERCRED")


# ----------------------------------------------------------------------------------------------- messages


class StreamSetup(NamedTuple):
    """How the client's ``sys.stdin``/``stdout``/``stderr`` is set up, for the command to set up its own alike."""

    encoding: str
    errors: str
    line_buffering: bool
    write_through: bool


class Limits(NamedTuple):
    """What the client's process may use, which the command takes on: its nice value, its CPUs, its rlimits."""

    nice: int
    cpus: tuple[int, ...]
    rlimits: tuple[tuple[int, int, int], ...]  # (resource, soft, hard)


def limits() -> Limits:
    """This process's."""
    import resource

    names = ("RLIMIT_AS", "RLIMIT_CORE", "RLIMIT_CPU", "RLIMIT_DATA", "RLIMIT_FSIZE", "RLIMIT_NOFILE",
             "RLIMIT_STACK", "RLIMIT_NPROC", "RLIMIT_MEMLOCK")
    rlimits = tuple((r, *resource.getrlimit(r)) for r in (getattr(resource, n) for n in names if hasattr(resource, n)))
    return Limits(os.getpriority(os.PRIO_PROCESS, 0), tuple(sorted(os.sched_getaffinity(0))), rlimits)


class Command(NamedTuple):
    """Client to resident: run ``pm1r ARGV`` as this process would (its descriptors 0-2 come with it)."""

    argv: tuple[str, ...]
    argv0: str
    cwd: str
    env: dict[str, str]
    path: tuple[str, ...]  # the client's sys.path, entries absolute
    umask: int
    limits: Limits
    streams: tuple[StreamSetup, StreamSetup, StreamSetup]


class Started(NamedTuple):
    """Keeper to client: the command runs, as process ``pid``."""

    pid: int


class Forward(NamedTuple):
    """Client to keeper: the client got signal ``signum``; pass it on to the command."""

    signum: int


class Exited(NamedTuple):
    """Keeper to client: the command exited with ``code``."""

    code: int


class Killed(NamedTuple):
    """Keeper to client: the command was killed by signal ``signum``."""

    signum: int


class Status(NamedTuple):
    """Client to resident: say who you are."""


class Info(NamedTuple):
    """Resident to client: its process, key and settings, and what it has done."""

    pid: int
    key: str
    started: float  # time.time() [s]
    idle_s: float
    served: int
    running: int


class Stop(NamedTuple):
    """Client to resident: exit now (commands running go on)."""


class Stopping(NamedTuple):
    """Resident to client: exiting."""

    pid: int


Message = (StreamSetup | Limits | Command | Started | Forward | Exited | Killed | Status | Info | Stop | Stopping)
_HEADER = struct.Struct("!I")


def _frame(msg: Message) -> bytes:
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(data)) + data


def send(conn: socket.socket, msg: Message) -> None:
    conn.sendall(_frame(msg))


def _exactly(conn: socket.socket, n: int, start: bytes = b"") -> bytes | None:
    data = start
    while len(data) < n:
        more = conn.recv(n - len(data))
        if not more:
            return None
        data += more
    return data


def receive(conn: socket.socket, start: bytes = b"") -> Message | None:
    """The next message on ``conn`` (``start``: bytes of it already read), None at its end."""
    head = _exactly(conn, _HEADER.size, start[: _HEADER.size])
    if head is None:
        return None
    body = _exactly(conn, _HEADER.unpack(head)[0], start[_HEADER.size :])
    if body is None:
        return None
    msg: Message = pickle.loads(body)  # (from a process of this user: both sides check the peer's uid)
    return msg


def peer_uid(conn: socket.socket) -> int:
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return int(struct.unpack("3i", creds)[1])


# ------------------------------------------------------------------------------------------ where and who


def enabled() -> bool:
    return SUPPORTED and os.environ.get("PM1R_RESIDENT", "1") != "0"


def directory() -> Path | None:
    """The directory of this user's resident sockets (made with mode 0700), None if it is not this user's
    alone or too long a path for a socket (the resident is then not used)."""
    given = os.environ.get("PM1R_RESIDENT_DIR")
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    if given:
        where = Path(given)
    elif runtime and os.path.isdir(runtime):
        where = Path(runtime, "pm1r")
    else:
        where = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "pm1r", "resident")
    try:
        where.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(where)
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        return None
    return where if len(os.fsencode(where / f"{'0' * 24}.sock")) <= SOCKET_PATH_MAX else None  # (else unbindable)


def _spec_dirs(name: str) -> list[str]:
    """Where top-level package ``name`` would be imported from (without importing it)."""
    import importlib.util

    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return []
    if spec is None:
        return []
    if spec.submodule_search_locations:
        return [os.path.realpath(p) for p in spec.submodule_search_locations]
    return [os.path.realpath(spec.origin)] if spec.origin else []


def _tree(top: str) -> Iterator[tuple[str, int, int]]:
    """Every file under ``top`` but bytecode: its path, size and modification time [ns]."""
    for entry in os.scandir(top):
        if entry.is_dir(follow_symlinks=False):
            if entry.name != "__pycache__":
                yield from _tree(entry.path)
        elif entry.is_file():
            st = entry.stat()
            yield entry.path, st.st_size, st.st_mtime_ns


def _pm1r_dirs() -> list[str]:
    """pm1r's own packages, as this process imports them: every file of theirs is in the key."""
    return [os.path.dirname(os.path.dirname(os.path.realpath(__file__))), *_spec_dirs("sim_core")]


def key() -> str:
    """What names this install's resident: the interpreter, pm1r's sources (every file's size and time), where
    the libraries it loads are installed, and the environment read at import; 24 hex digits."""
    import hashlib

    h = hashlib.blake2b(digest_size=12)

    def add(*parts: object) -> None:
        h.update(repr(parts).encode())

    exe = os.path.realpath(sys.executable)
    st = os.stat(exe)
    add(exe, st.st_size, st.st_mtime_ns, sys.version, tuple(sys.flags))
    add(sorted((k, v) for k, v in os.environ.items() if k.startswith(ENV_PREFIXES) or k in ENV_NAMES))
    for d in _pm1r_dirs():
        add(d, sorted(_tree(d)) if os.path.isdir(d) else None)
    for name in LIBRARIES:
        for d in _spec_dirs(name):
            init = os.path.join(d, "__init__.py") if os.path.isdir(d) else d
            if os.path.exists(init):
                st = os.stat(init)
                add(name, init, st.st_size, st.st_mtime_ns)
    return h.hexdigest()


def idle_s() -> float:
    """``$PM1R_RESIDENT_IDLE`` [s]; its default where it is not a number > 0."""
    try:
        value = float(os.environ.get("PM1R_RESIDENT_IDLE", IDLE_S))
    except ValueError:
        return IDLE_S
    return value if value > 0 else IDLE_S


def socket_path(where: Path, k: str) -> Path:
    return where / f"{k}.sock"


def _connect(path: Path) -> socket.socket | None:
    """A connection to the resident listening on ``path`` if it is this user's, else None."""
    try:
        if os.lstat(path).st_uid != os.getuid():
            return None
    except OSError:
        return None
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(str(path))
        if peer_uid(conn) != os.getuid():
            raise OSError("the resident socket's peer is another user")
    except OSError:
        conn.close()
        return None
    return conn


# ------------------------------------------------------------------------------------------------ client


def _stream_setup(stream: Any) -> StreamSetup:
    return StreamSetup(getattr(stream, "encoding", None) or "utf-8", getattr(stream, "errors", None) or "strict",
                       bool(getattr(stream, "line_buffering", False)), bool(getattr(stream, "write_through", False)))


def handover(argv: list[str]) -> int | None:
    """Run ``pm1r ARGV`` in this install's resident process; its exit code, or None if no resident took it
    (then nothing has run: the caller runs the command itself)."""
    if not enabled():
        return None
    where = directory()
    if where is None:
        return None
    try:
        for fd in (0, 1, 2):
            os.fstat(fd)
        k = key()
        cwd = os.getcwd()
        umask = os.umask(0o022)
        os.umask(umask)
    except OSError:  # a standard descriptor closed, or the cwd gone: the command runs here and says so
        return None
    conn = _connect(socket_path(where, k))
    if conn is None:
        return None
    with conn:
        cmd = Command(tuple(argv), sys.argv[0], cwd, dict(os.environ), tuple(os.path.abspath(p) for p in sys.path),
                      umask, limits(),
                      (_stream_setup(sys.stdin), _stream_setup(sys.stdout), _stream_setup(sys.stderr)))
        try:
            socket.send_fds(conn, [_frame(cmd)], [0, 1, 2])
            started = receive(conn)
        except OSError:
            return None
        if not isinstance(started, Started):  # a resident on its way out
            return None
        return _wait(conn)


def _wait(conn: socket.socket) -> int:
    """Forward signals to the command until the keeper says how it ended; then end the same way."""
    def forward(signum: int, frame: Any) -> None:
        try:
            send(conn, Forward(signum))
        except OSError:
            pass

    previous = {sig: signal.signal(sig, forward) for sig in FORWARDED}
    try:
        end = receive(conn)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    match end:
        case Exited(code=code):
            return code
        case Killed(signum=signum):
            sys.stdout.flush()
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return 128 + signum  # (a signal this process does not die of)
        case _:
            print("pm1r: the resident process ended before the command did", file=sys.stderr)
            return 1


def take_lock(where: Path, k: str) -> int | None:
    """The lock of key ``k``'s resident, held (an open descriptor), or None if another process holds it."""
    import fcntl

    path = where / f"{k}.lock"
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:  # not a file a resident removed as it exited
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


_SPAWN = ("import json, sys; sys.path[:] = json.loads(sys.argv[1]); "
          "from server.cli.resident_server import serve; serve(sys.argv[2])")


def start() -> bool:
    """Start this install's resident in the background unless it runs or is starting; whether it was
    started."""
    if not enabled():
        return False
    where = directory()
    if where is None:
        return False
    k = key()
    fd = take_lock(where, k)
    if fd is None:  # it runs, or is starting
        return False
    os.close(fd)
    import json

    devnull = [(os.POSIX_SPAWN_OPEN, n, os.devnull, os.O_RDWR, 0) for n in (0, 1, 2)]
    path = json.dumps([os.path.abspath(p) for p in sys.path])
    os.posix_spawn(sys.executable, [sys.executable, "-c", _SPAWN, path, k], dict(os.environ),
                   file_actions=devnull, setsid=True)
    return True


# ----------------------------------------------------------------------------------------------- command


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = ("The resident warm pm1r process, which runs commands at once: its status, start it (pm1r "
                     "warmup and the first command that runs the engine do), stop it.\n\n"
                     "Settings: PM1R_RESIDENT=0 turns it off; PM1R_RESIDENT_IDLE, seconds without a command "
                     f"before it exits (default {IDLE_S:g}); PM1R_RESIDENT_DIR, where its socket is.")
    p.add_argument("action", choices=("status", "start", "stop"))
    p.add_argument("--wait", type=float, default=60.0, metavar="S",
                   help="start: wait at most S seconds for it to answer (default 60; 0: do not wait)")


def _residents(where: Path) -> Iterator[tuple[Path, Info | None]]:
    """Each socket in ``where`` and what its resident says (None: none answers)."""
    for path in sorted(where.glob("*.sock")):
        conn = _connect(path)
        if conn is None:
            yield path, None
            continue
        with conn:
            conn.settimeout(5.0)
            try:
                send(conn, Status())
                info = receive(conn)
            except OSError:
                info = None
        yield path, info if isinstance(info, Info) else None


def command(args: argparse.Namespace) -> int:
    if not SUPPORTED:
        print("pm1r resident: not on this platform (needs Linux)", file=sys.stderr)
        return 1
    where = directory()
    if where is None:
        print("pm1r resident: no directory of this user's alone for its socket (PM1R_RESIDENT_DIR, "
              "XDG_RUNTIME_DIR or ~/.cache/pm1r/resident, mode 0700)", file=sys.stderr)
        return 1
    current = key()
    if args.action == "start":
        return _start(where, current, args.wait)
    found = 0
    for path, info in _residents(where):
        if info is None:
            continue
        found += 1
        which = "this install" if info.key == current else "stale: another install or version"
        if args.action == "stop":
            conn = _connect(path)
            if conn is not None:
                with conn:
                    send(conn, Stop())
                    receive(conn)
            print(f"stopped pid {info.pid} ({which})")
        else:
            print(f"pid {info.pid} ({which}): up {time.time() - info.started:.0f} s, {info.served} command(s) "
                  f"served, {info.running} running, exits after {info.idle_s:g} s idle; socket {path}")
    if not found:
        print(f"no resident process{' to stop' if args.action == 'stop' else ''} (socket directory {where})")
    return 0


def _start(where: Path, current: str, wait_s: float) -> int:
    if not enabled():
        print("pm1r resident: turned off (PM1R_RESIDENT=0)", file=sys.stderr)
        return 1
    start()
    deadline = time.monotonic() + wait_s
    while True:
        conn = _connect(socket_path(where, current))
        if conn is not None:
            conn.close()
            print(f"resident process of this install ready (socket {socket_path(where, current)})")
            return 0
        if time.monotonic() > deadline:
            if wait_s > 0:
                print(f"pm1r resident: not answering after {wait_s:g} s", file=sys.stderr)
                return 1
            return 0
        time.sleep(0.05)
