"""``pm1r export c``: one lane's controller as C99 for a microcontroller, with the simulation's voltage to check it.

    pm1r export c --preset C3 --set lanes.adrc.n_ext=2 --lane adrc --out build/adrc

writes ``pm1r_adrc.h``, ``pm1r_adrc.c`` (the law, its gains and observer as constants), ``golden.csv`` (the
lane's inputs and voltage from pm1r's own simulation of the scenario) and ``check.c`` (replays it), and prints
the state's size and the operations per step. The C text comes from ``sim_core.export_c``; this module writes it.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

import sim_core
from sim_core.export_arduino import arduino_sketch
from sim_core.export_c import CExport, export_c, golden_csv

from .files import write
from .scenario import scenario_from
from .warmup import say_if_compiling

EPILOG = """\
    Every lane a microcontroller can run: ADRC (euler or zoh observer, any n_ext), MFC and PD/PID with the
    difference or the algebraic estimator, saturated at plant.u_max (PID: conditional integration). The exact
    estimator reads the plant's true derivatives and is refused.
    Then: cc -std=c99 -O2 -o check DIR/check.c DIR/pm1r_LANE.c && ./check DIR/golden.csv 1e-9
    (-DPM1R_REAL=float for the single-precision build). --host-main: rig_main.c runs the lane against
    pm1r rig over UDP (firmware in the loop). See docs/export.md."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = "Write one lane's controller as C99 code, with the simulation's voltage to check it against."
    p.epilog = textwrap.dedent(EPILOG)
    p.add_argument("target", choices=["c"], help="the language: c (C99)")
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"scenario to start from (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario field by dotted path (repeatable), as in pm1r run")
    p.add_argument("--duration", type=float, metavar="S", help="horizon of golden.csv [s] (--set duration=S)")
    p.add_argument("--lane", required=True, metavar="NAME", help="the lane to export, e.g. adrc")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory to write the files into")
    p.add_argument("--arduino", action="store_true",
                   help="also write DIR/pm1r_LANE.ino, an Arduino-style sketch around the same C code (the loop at "
                        "T_s, the scenario's reference, stubs for the encoder and the PWM)")
    p.add_argument("--host-main", action="store_true",
                   help="also write DIR/rig_main.c, a POSIX host program that runs the lane against a rig over UDP "
                        "(the rig protocol, docs/rig.md): firmware in the loop with pm1r rig")
    p.set_defaults(controller=None)


def _writable(out: Path) -> str | None:
    """Why ``out`` cannot take the files, or None."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return exc.strerror or str(exc)
    if not out.is_dir():
        return "not a directory"
    return None


def _write_text(text: str, path: Path) -> None:
    path.write_text(text)


def summary(ex: CExport) -> str:
    """What the command prints: the lane, its state and its cost, and how to check it."""
    limit = "no limit" if ex.u_max is None else f"|u| <= {ex.u_max:g} V"
    return (f"{ex.ident}: lane {ex.lane}, {ex.summary}; T_s = {ex.ts:g} s, {limit}\n"
            f"  state: {ex.state_bytes} bytes (double), {ex.state_bytes_float} bytes (float)\n"
            f"  per step: {ex.ops}")


def command(args: argparse.Namespace) -> int:
    scenario = scenario_from(args)
    ex = export_c(scenario, args.lane)  # ScenarioError (exit 2): an unknown lane, the exact estimator
    say_if_compiling()
    golden = golden_csv(sim_core.simulate(scenario), args.lane)  # ScenarioError: the lane diverged
    why = _writable(args.out)
    if why is not None:
        print(f"error: --out = {str(args.out)!r}: cannot write there ({why}); give a directory pm1r may create "
              "or write", file=sys.stderr)
        return 2
    files = [*ex.files().items(), ("golden.csv", golden)]
    if args.arduino:
        files.append((f"{ex.ident}.ino", arduino_sketch(ex, scenario)))
    if args.host_main:
        from server.rig.host_main import rig_main

        files.append(("rig_main.c", rig_main(ex, scenario)))
    for name, text in files:
        write(name, args.out / name, _write_text, text)
    print(summary(ex))
    print(f"  check: cc -std=c99 -O2 -o check {args.out / 'check.c'} {args.out / (ex.ident + '.c')} -lm && "
          f"./check {args.out / 'golden.csv'} 1e-9")
    if args.host_main:
        print(f"  rig: cc -std=c99 -O2 -o rig_main {args.out / 'rig_main.c'} {args.out / (ex.ident + '.c')} -lm && "
              "./rig_main HOST PORT   (against pm1r rig --udp HOST:PORT)")
    return 0
