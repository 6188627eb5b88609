"""The ``pm1r`` command line: its commands, the parser and the dispatch.

    pm1r run --preset C2 --set lanes.adrc.omega=200 --duration 5 --csv c2.csv
    pm1r reproduce --out results/          (report.md, the paper's figures, CSV and recordings)
    pm1r presets
    pm1r sweep --preset C3 --axis lanes.adrc.omega=50:600:12 --axis lanes.adrc.n_ext=1,2,3 --out sweep.parquet
    pm1r analyze --preset C3 --omega 0.1:1000:400 --csv c3.csv --plot c3.png
    pm1r export c --preset C3 --lane adrc --out build/adrc
    pm1r tune --preset C1-motor --lane adrc --param lanes.adrc.omega=50:1500 --constraint 'tv_u<40' --json
    pm1r compare --preset C3-motor --lanes adrc,mfc,pd --objective iae --constraint 'tv_u<40' --plot c3.png
    pm1r serve --port 8000 --data-dir ./data
    pm1r lessons check wrong-beta --solution
    pm1r excite --signal multisine --reference --out ref.csv
    pm1r identify run.csv --lane adrc --fix plant.R=2.23 --plot fit.png

Each command is a module of this package with ``add_arguments(parser)`` and ``command(args) -> exit code``. Only
the module of the command given is imported, and only its options are built: ``pm1r --help`` loads no simulator,
``pm1r run`` no server.

Exit codes: 0 success, 1 an output file could not be written (or a sweep failed), 2 a bad command line or
scenario (the message names the field, its value and its allowed range), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, Protocol

from .errors import CliError

# the commands that run the engine: handed to the resident warm process, which preloads their modules
RESIDENT_COMMANDS = ("run", "sweep", "reproduce", "presets", "lessons", "analyze", "warmup", "export", "tune",
                     "compare", "identify")

# what `pm1r --help` lists, in its order
COMMAND_HELP = {
    "run": "simulate one scenario and print its metrics",
    "reproduce": "run the paper's cases C1-C3 and check its claims",
    "presets": "list the preset scenarios",
    "warmup": "compile the simulation kernels now (make run and make test do, after installing)",
    "serve": "start the REST/WebSocket server",
    "sweep": "run a parameter sweep / Monte Carlo study and tabulate the metrics",
    "lessons": "list, show and check the guided lessons",
    "analyze": "frequency responses, margins and poles of the linearised loops",
    "export": "write one lane's controller as C code, with the simulation's voltage to check it",
    "tune": "search one lane's gains for the lowest metric under constraints",
    "compare": "tune several lanes under the same constraints and compare their Pareto fronts",
    "identify": "fit the plant to a record of voltage and angle; its parameters, intervals and gains",
    "excite": "write a chirp, PRBS or multisine that identifies the plant well",
    "resident": "the resident warm process that runs commands at once: status, start, stop",
    "rig": "serve a virtual PM1R over the rig protocol (UDP or a pseudo-terminal)",
}


class Command(Protocol):
    """A command's module."""

    def add_arguments(self, p: argparse.ArgumentParser) -> None:
        """Set the command's description, epilog and options on its (sub)parser ``p``."""

    def command(self, args: argparse.Namespace) -> int:
        """Do what the parsed ``args`` ask; returns the exit code."""


def command_module(name: str) -> Command:
    """The module of command ``name`` (one of ``COMMAND_HELP``), imported now."""
    if name == "run":
        from . import run
        return run
    if name == "reproduce":
        from . import reproduce
        return reproduce
    if name == "presets":
        from . import presets
        return presets
    if name == "warmup":
        from . import warmup
        return warmup
    if name == "serve":
        from . import serve
        return serve
    if name == "sweep":
        from . import sweep
        return sweep
    if name == "lessons":
        from . import lessons
        return lessons
    if name == "analyze":
        from . import analyze
        return analyze
    if name == "export":
        from . import export
        return export
    if name == "tune":
        from . import tune
        return tune
    if name == "compare":
        from . import compare
        return compare
    if name == "identify":
        from . import identify
        return identify
    if name == "excite":
        from . import excite
        return excite
    if name == "resident":
        from . import resident
        return resident
    if name == "rig":
        from . import rig
        return rig
    raise KeyError(name)


class _Version(argparse.Action):
    """``--version``: the simulator's version, imported only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS) -> None:
        super().__init__(option_strings, dest=dest, default=argparse.SUPPRESS, nargs=0,
                         help="show program's version number and exit")

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        import sim_core

        sys.stdout.write(f"pm1r {sim_core.__version__}\n")
        parser.exit()


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``pm1r`` parser: every command with its one-line help, and the options of ``command`` (if given)."""
    top = argparse.ArgumentParser(
        prog="pm1r", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulate the PM1R testbed (DC motor, 1:21 gear, unbalanced link) under ADRC and MFC.",
        epilog="Run 'pm1r COMMAND --help' for the options of a command.",
    )
    top.add_argument("--version", action=_Version)
    sub = top.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, text in COMMAND_HELP.items():
        p = sub.add_parser(name, help=text)
        if name == command:
            command_module(name).add_arguments(p)
    return top


def _command_named(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names: its first word that is not an option (pm1r's own take no value)."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMAND_HELP else None


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pm1r`` console script; returns the exit code.

    As the console script (no ``argv``), a command that runs the engine is handed to the resident warm process
    if one answers (``resident``), and run here otherwise, after which one is started for the next."""
    given = sys.argv[1:] if argv is None else argv
    name = _command_named(given)
    if argv is None and name in RESIDENT_COMMANDS:
        from . import resident

        code = resident.handover(given)
        if code is not None:
            return code
        try:
            return _main(given, name)
        finally:
            resident.start()
    return _main(given, name)


def _main(given: list[str], name: str | None) -> int:
    """``pm1r GIVEN`` in this process; returns the exit code."""
    try:
        args = build_parser(name).parse_args(given)
    except SystemExit as exc:  # --help, --version, or an argparse usage error (already printed)
        return exc.code if isinstance(exc.code, int) else 2
    import sim_core

    try:
        return command_module(args.command).command(args)
    except sim_core.ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (CliError, sim_core.Pm1rError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C: no traceback (pm1r sweep stops at the first and keeps its runs)
        print("\ninterrupted", file=sys.stderr)
        return 130
