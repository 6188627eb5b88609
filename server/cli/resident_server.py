"""The resident warm ``pm1r`` process's side (``resident`` has the client's and the protocol): it loads what
the commands need, listens on its socket, and forks a keeper per command, which forks the command.

Started by ``resident.start`` as ``serve(key)`` in a new interpreter with the client's ``sys.path``; it returns
(and the process ends) when idle for ``$PM1R_RESIDENT_IDLE`` seconds, when stopped (``Stop`` or SIGTERM), or
when its key changes (the code or the interpreter did).
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
from typing import TYPE_CHECKING, Any, NoReturn

from .resident import (
    CHECK_S,
    Command,
    Exited,
    Forward,
    Info,
    Killed,
    Limits,
    Message,
    Started,
    Status,
    Stop,
    Stopping,
    StreamSetup,
    directory,
    idle_s,
    key,
    peer_uid,
    receive,
    send,
    socket_path,
    take_lock,
)

if TYPE_CHECKING:
    from io import TextIOWrapper


class _Exit(Exception):
    """SIGTERM to the resident."""


def _on_term(signum: int, frame: Any) -> NoReturn:
    raise _Exit


def serve(want: str) -> None:
    """The resident process of key ``want``: load everything, listen, fork a keeper per command; returns when
    idle too long, stopped, or its key changed."""
    os.closerange(3, 1 << 16)  # nothing of the parent's is held open (a CI job's pipe, a make's jobserver)
    os.umask(0o077)
    os.chdir("/")
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _on_term)
    where = directory()
    if where is None:
        return
    lock = take_lock(where, want)
    if lock is None:  # another one is starting or running
        return
    path = socket_path(where, want)
    try:
        _preload()
        if key() != want:  # the code changed while it loaded, or this process finds another install
            return
        path.unlink(missing_ok=True)  # (one left by a resident that was killed: the lock was free)
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        listener.bind(str(path))
        listener.listen(64)
        _loop(listener, lock, want, idle_s())
    except _Exit:
        pass
    finally:
        path.unlink(missing_ok=True)
        (where / f"{want}.lock").unlink(missing_ok=True)
        os.close(lock)


def _preload() -> None:
    """What the commands load: the libraries, the command modules, the kernels (from numba's cache), and
    numba's set-up on a first compiled call."""
    import sim_core

    from . import commands

    for name in commands.RESIDENT_COMMANDS:
        commands.command_module(name)
    sim_core.warm_up()


def _loop(listener: socket.socket, lock: int, want: str, idle: float) -> None:
    import select

    keepers: dict[int, int] = {}  # pid: pidfd, to reap each keeper as it ends
    served, started, last, checked = 0, time.time(), time.monotonic(), time.monotonic()
    while True:
        now = time.monotonic()
        if not keepers and now - last > idle:
            return
        if now - checked > CHECK_S:
            checked = now
            if key() != want:
                return
        wait = CHECK_S if keepers else min(CHECK_S, max(0.05, idle - (now - last)))
        ready, _, _ = select.select([listener.fileno(), *keepers.values()], [], [], wait)
        for pid, pidfd in list(keepers.items()):
            if pidfd in ready:
                os.waitpid(pid, 0)
                os.close(pidfd)
                del keepers[pid]
                last = time.monotonic()
        if listener.fileno() not in ready:
            continue
        conn, _ = listener.accept()
        last = time.monotonic()
        with conn:
            conn.settimeout(5.0)
            try:
                if peer_uid(conn) != os.getuid():
                    continue
                data, fds, _, _ = socket.recv_fds(conn, 1 << 16, 3)
                msg = receive(conn, data)
            except OSError:
                continue
            match msg:
                case Command() if len(fds) == 3:
                    pid = os.fork()
                    if pid == 0:
                        listener.close()
                        os.close(lock)
                        for pidfd in keepers.values():
                            os.close(pidfd)
                        conn.settimeout(None)
                        _keep(conn, msg, fds)
                    keepers[pid] = os.pidfd_open(pid)
                    served += 1
                case Status():
                    send(conn, Info(os.getpid(), want, started, idle, served, len(keepers)))
                case Stop():
                    send(conn, Stopping(os.getpid()))
                    return
                case _:
                    pass
            for fd in fds:
                os.close(fd)


def _keep(conn: socket.socket, cmd: Command, fds: list[int]) -> NoReturn:
    """The keeper: fork the command, pass the client's signals on to its process group, report its end."""
    import select

    try:
        for sig in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        pid = os.fork()
        if pid == 0:
            _command(conn, cmd, fds)
        try:
            os.setpgid(pid, pid)  # (the command does too: whichever runs first)
        except OSError:
            pass
        for fd in fds:
            os.close(fd)
        pidfd = os.pidfd_open(pid)
        send(conn, Started(pid))
        while True:
            ready, _, _ = select.select([conn.fileno(), pidfd], [], [])
            if pidfd in ready:
                break
            msg = receive(conn)
            if msg is None:  # the client is gone (killed): so is its command, as it would be in it
                _signal_group(pid, signal.SIGKILL)
                break
            if isinstance(msg, Forward):
                _signal_group(pid, msg.signum)
        _, status = os.waitpid(pid, 0)
        end: Message = Killed(os.WTERMSIG(status)) if os.WIFSIGNALED(status) else Exited(os.WEXITSTATUS(status))
        send(conn, end)
    except BaseException:
        pass
    os._exit(0)


def _signal_group(pid: int, signum: int) -> None:
    try:
        os.killpg(pid, signum)
    except ProcessLookupError:
        pass


def _text_stream(fd: int, mode: str, setup: StreamSetup) -> TextIOWrapper:
    import io

    raw = io.FileIO(fd, mode, closefd=False)
    buffered = io.BufferedReader(raw) if mode == "r" else io.BufferedWriter(raw)
    return io.TextIOWrapper(buffered, encoding=setup.encoding, errors=setup.errors,
                            line_buffering=setup.line_buffering, write_through=setup.write_through)


def _command(conn: socket.socket, cmd: Command, fds: list[int]) -> NoReturn:
    """The command: the client's descriptors, cwd, environment and streams, then ``commands.main``."""
    import atexit
    import traceback

    code = 1
    try:
        conn.close()
        os.setpgid(0, 0)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for fd, target in zip(fds, (0, 1, 2), strict=True):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(cmd.cwd)
        os.umask(cmd.umask)  # (the resident's is 0077: its socket)
        _take_on(cmd.limits)
        os.environ.clear()
        os.environ.update(cmd.env)
        time.tzset()  # local time as the client's TZ says
        sys.argv = [cmd.argv0, *cmd.argv]
        sys.path[:] = cmd.path
        for n, name in enumerate(("stdin", "stdout", "stderr")):  # (and sys.__stdout__: the terminal's size)
            stream = _text_stream(n, "r" if n == 0 else "w", cmd.streams[n])
            setattr(sys, name, stream)
            setattr(sys, f"__{name}__", stream)
        _reseed()
        from .commands import main

        code = main(list(cmd.argv))
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if not isinstance(exc.code, int | None):
            print(exc.code, file=sys.stderr)
    except KeyboardInterrupt:  # as Python ends on one: the traceback, then killed by SIGINT
        traceback.print_exc()
        _flush()
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    except BaseException:
        traceback.print_exc()
        code = 1
    try:
        atexit._run_exitfuncs()
    finally:
        _flush()
        os._exit(code)


def _take_on(limits: Limits) -> None:
    """The client's nice value, CPUs and rlimits, as far as this process may take them (not above a hard
    limit; a nice value lower than the resident's only as root)."""
    import resource

    for r, soft, hard in limits.rlimits:
        try:
            resource.setrlimit(r, (soft, hard))
        except (OSError, ValueError):
            pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, limits.nice)
    except OSError:
        pass
    try:
        os.sched_setaffinity(0, limits.cpus)
    except OSError:
        pass


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass


def _reseed() -> None:
    """numpy's global generator from fresh entropy, as in a new process (Python's ``random`` reseeds itself
    after a fork)."""
    np = sys.modules.get("numpy")
    if np is not None:
        np.random.seed()


