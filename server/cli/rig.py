"""``pm1r rig``: a virtual PM1R that speaks the rig protocol (docs/rig.md) on a UDP port or a pseudo-terminal."""

from __future__ import annotations

import argparse
import csv
import os
import socket
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import sim_core

if TYPE_CHECKING:
    from server.rig.virtual import SessionReport

DESCRIPTION = """\
    Serve a virtual PM1R: the preset's plant (changed by --set, e.g. plant.J=0.1 for another load), sampled at
    the scenario's ts in real time, behind the rig protocol (docs/rig.md). A controller's first datagram opens a
    session: the plant starts from its initial state and sends its first sample. A voltage that does not take
    effect within the deadline gets 0 V for its period (the watchdog) and a flag in the next sample. Serves one
    session after the other until stopped (Ctrl-C). Prints 'listening on udp://HOST:PORT' (or
    'listening on serial:PATH') once ready."""
EPILOG = """\
    pm1r rig --udp 127.0.0.1:9999 --preset C1
    pm1r rig --udp 127.0.0.1:0 --lockstep                  (port 0: any free port, printed)
    pm1r rig --udp 127.0.0.1:9999 --lockstep --csv rig.csv (what the rig applied, per period)
    pm1r rig --serial --preset C3 --encoder-counts 4096 --backlash 0.002
    pm1r rig --udp 127.0.0.1:9999 --latency 0.2 --jitter 0.3 --set plant.J=0.1"""


def _port(text: str) -> tuple[str, int]:
    from server.rig.link import host_port

    try:
        return host_port(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _counts(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 2**31:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed 1 <= N <= 2^31 counts per turn")
    return int(text)


def _number(unit: str, symbol: str, lo: float, hi: float, scale: float = 1.0,
            above: bool = False) -> Callable[[str], float]:
    """An option's parser: a number of ``unit`` within [lo, hi] (``above``: lo excluded), times ``scale``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: not a number of {unit}") from None
        if not (lo < value if above else lo <= value) or not value <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: allowed {lo:g} {'<' if above else '<='} {symbol} <= {hi:g}")
        return value * scale

    return parse


_milliseconds = _number("milliseconds", "MS", 0.0, 10_000.0, scale=1e-3)
_radians = _number("radians", "RAD", 0.0, 1.0)
_seconds = _number("seconds", "S", 0.0, 3600.0, above=True)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.epilog = textwrap.dedent(EPILOG)
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--udp", type=_port, metavar="HOST:PORT", help="listen for datagrams there (port 0: any)")
    where.add_argument("--serial", action="store_true",
                       help="open a pseudo-terminal and speak the line format on it (its path is printed)")
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"the scenario whose plant the rig is (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario field by dotted path (repeatable), e.g. plant.J=0.1, ts=0.002")
    p.add_argument("--lockstep", action="store_true",
                   help="no clock: each sample waits for its answer (exact, for tests)")
    p.add_argument("--encoder-counts", type=_counts, metavar="N",
                   help="round the measured angle to 2 pi / N rad (an encoder of N counts per turn)")
    p.add_argument("--backlash", type=_radians, default=0.0, metavar="RAD",
                   help="play between the drive and the measured angle [rad] (default 0)")
    p.add_argument("--latency", type=_milliseconds, default=0.0, metavar="MS",
                   help="delay of each sample's sending and of each voltage's taking effect [ms] (default 0)")
    p.add_argument("--jitter", type=_milliseconds, default=0.0, metavar="MS",
                   help="a further delay of each, uniform in [0, MS], seeded by --seed [ms] (default 0)")
    p.add_argument("--deadline", type=_milliseconds, metavar="MS",
                   help="by when after its sample a voltage must take effect [ms] (default: the sample time)")
    p.add_argument("--timeout", type=_seconds, default=5.0, metavar="S",
                   help="end a session after S seconds without an answer (default 5)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the jitter (default 0)")
    p.add_argument("--csv", type=Path, metavar="PATH",
                   help="write what the rig did, one row per period (session, k, t, y, u, rtt, flags), each "
                        "session's rows added as it ends")


CSV_COLUMNS = ("session", "k", "t", "y", "u", "rtt", "flags")


def _record(path: Path) -> Callable[[SessionReport], None]:
    """What writes each session's periods to ``path`` (started anew, with its header) as the session ends."""
    path.write_text(",".join(CSV_COLUMNS) + "\n")
    sessions = 0

    def ended(report: SessionReport) -> None:
        nonlocal sessions
        sessions += 1
        with path.open("a", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerows((sessions, row.k, repr(row.t), repr(row.y), repr(row.u), repr(row.rtt), int(row.flags))
                             for row in report.periods)

    return ended


def command(args: argparse.Namespace) -> int:
    from server.rig.link import Link, SerialLink, UdpLink, raw
    from server.rig.virtual import RigOptions, VirtualRig
    from sim_core.stepper import CompiledPlant

    from .scenario import scenario_from

    args.controller, args.duration = None, None
    scenario = scenario_from(args)
    if args.lockstep and (args.latency or args.jitter or args.deadline is not None):
        print("error: --lockstep has no clock: --latency, --jitter and --deadline need real time",
              file=sys.stderr)
        return 2
    if args.deadline is not None and not 0.0 < args.deadline <= scenario.ts:
        print(f"error: --deadline {args.deadline * 1e3:g} ms: allowed 0 < MS <= the sample time "
              f"ts = {scenario.ts * 1e3:g} ms", file=sys.stderr)
        return 2
    options = RigOptions(encoder_counts=args.encoder_counts, backlash=args.backlash, latency=args.latency,
                         jitter=args.jitter, deadline=args.deadline, lockstep=args.lockstep,
                         timeout=args.timeout, seed=args.seed, record=args.csv is not None)
    ended = None
    if args.csv is not None:
        try:
            ended = _record(args.csv)
        except OSError as exc:
            print(f"error: --csv {str(args.csv)!r}: cannot write there ({exc.strerror or exc})", file=sys.stderr)
            return 2

    def say(line: str) -> None:
        print(line, flush=True)

    link: Link
    if args.serial:
        master, slave = os.openpty()
        raw(slave)  # kept open: the pseudo-terminal lives while the rig does, whoever opens and closes it
        link = SerialLink(master)
        where = f"serial:{os.ttyname(slave)}"
    else:
        host, port = args.udp
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
            sock = socket.socket(info[0], socket.SOCK_DGRAM)
            sock.bind(info[4])
        except OSError as exc:
            print(f"error: --udp {host}:{port}: cannot listen there: {exc.strerror or exc}", file=sys.stderr)
            return 2
        link = UdpLink(sock)
        bound = sock.getsockname()
        where = f"udp://{'[' + bound[0] + ']' if ':' in bound[0] else bound[0]}:{bound[1]}"
    rig = VirtualRig(scenario, options, say, ended)
    CompiledPlant(scenario).step(0.0)  # its kernel compiled (or loaded from the cache) before the first session
    clock = "lockstep" if options.lockstep else f"real time, deadline {rig.deadline * 1e3:g} ms"
    say(f"rig: {scenario.name}, ts = {scenario.ts:g} s, {scenario.solver} x {scenario.substeps}, "
        f"u_max = {rig.u_max:g} V, {clock}")
    say(f"listening on {where}")
    try:
        rig.serve(link)
    finally:
        link.close()
    return 0
