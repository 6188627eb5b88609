"""``pm1r sweep``: a parameter sweep and/or Monte Carlo study from the command line.

    pm1r sweep --preset C3 --axis lanes.adrc.omega=50:600:12 --axis lanes.adrc.n_ext=1,2,3 \\
        --monte-carlo plant.J=rel:0.3,plant.f_c=rel:0.5 --samples 200 --seed 1 --out sweep.parquet --plot iae.png

Progress on stderr (runs done, rate, time left), the best and worst configuration per lane on stdout, the table
as Parquet (``--out``) and/or CSV (``--csv``), and ``--plot`` a heat map (two axes) or line plot (one axis) of
``--metric``, one panel per lane (``sweep_plot``).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any, TextIO

import sim_core
from sim_core.axes import AXIS_FORMS, Axis, axis_size, parse_axis_values, split_axis
from sim_core.metrics import METRIC_NAMES
from sim_core.monte_carlo import MC_FORMS, parse_monte_carlo, samples_for
from sim_core.sweep import Pick, Sweep, SweepResult, count_runs

from ..workers.sweep_backends import Control, InProcess, SweepCancelled, SweepFailed, backend_for, runs_inline
from .errors import CliError
from .files import write, write_sweep_csv, write_sweep_parquet
from .scenario import scenario_from
from .sweep_plot import write_plot
from .tables import value
from .warmup import say_if_compiling

MAX_RUNS = 10_000_000  # pm1r sweep refuses more runs unless --max-runs says otherwise
DESCRIPTION = """\
    Run every combination of the --axis values (a grid), each with --samples Monte Carlo draws of the
    --monte-carlo fields, through the batch engine; write one row per run (the values used and every
    metric of every lane) and print the best and worst configuration per lane for --metric."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.epilog = "\n".join(textwrap.fill(text, width=100, subsequent_indent="  ") for text in (
        f"--axis PATH=VALUES: {AXIS_FORMS}.",
        f"--monte-carlo FIELD=SPREAD,...: {MC_FORMS}. Every grid point gets the same draws (the same seed "
        "gives the same numbers); a configuration's value is the mean over its samples, and it is ranked "
        "only if the lane completed in all of them.",
        f"Metrics: {', '.join(METRIC_NAMES)} (lower is better).",
        "Ctrl-C stops the sweep after the chunks being simulated (a second Ctrl-C quits at once): the runs "
        "done so far are written to --out/--csv/--plot and summarised as usual, the others with status "
        "'cancelled'.",
        "Exit codes: 0 done (runs that diverged are in the table), 1 a file could not be written or the sweep "
        "failed, 2 a bad axis, spread or option, 130 stopped by Ctrl-C.",
    ))
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"base scenario (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--controller", metavar="LIST", help="comma-separated lanes to keep or add, as for pm1r run")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field of the base scenario (repeatable), as for pm1r run")
    p.add_argument("--duration", type=float, metavar="S", help="simulated horizon of every run [s]")
    p.add_argument("--axis", dest="axes", action="append", default=[], metavar="PATH=VALUES",
                   help="a grid axis (repeatable), e.g. lanes.adrc.omega=50:600:12 or lanes.adrc.n_ext=1,2,3")
    p.add_argument("--monte-carlo", dest="monte_carlo", action="append", default=[], metavar="FIELD=SPREAD,...",
                   help="Monte Carlo spreads (repeatable), e.g. plant.J=rel:0.3,plant.f_c=normal:abs:0.001")
    p.add_argument("--samples", type=int, default=None, metavar="N",
                   help="Monte Carlo draws per grid point (default 100 with --monte-carlo)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="Monte Carlo seed (default 0)")
    p.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                   help=f"refuse a sweep of more runs, counted before anything is built (default {MAX_RUNS:,}; a "
                        "run's row in the table takes about 100 bytes per lane)")
    p.add_argument("--out", type=Path, metavar="FILE", help="write the table as Parquet")
    p.add_argument("--csv", type=Path, metavar="FILE", help="write the table as CSV")
    p.add_argument("--metric", default="iae", metavar="NAME",
                   help="metric for the summary and the plot (default iae)")
    p.add_argument("--plot", type=Path, metavar="FILE.png",
                   help="heat map (two axes) or line plot (one axis) of --metric, one panel per lane")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="runs per chunk (one batch call; default: about four chunks per worker, at most 1000)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: none for a small sweep, which runs in this process "
                        "on every core; one per CPU for a large one); 0: always in this process")
    p.add_argument("--dask", default=os.environ.get("PM1R_DASK_ADDRESS") or None, metavar="ADDRESS",
                   help="run the chunks on the Dask scheduler at ADDRESS, e.g. tcp://scheduler:8786 (default: "
                        "$PM1R_DASK_ADDRESS, else the local processes); its workers need pm1r installed")


# ---------------------------------------------------------------------------------------------- progress


class Progress:
    """A progress line on ``stream``: runs done, rate, time left; rewritten in place on a terminal."""

    def __init__(self, total: int, stream: TextIO | None = None) -> None:
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        elapsed = time.monotonic() - self.t0
        rate = done / elapsed if elapsed > 0 else math.inf
        left = (total - done) / rate if rate > 0 else math.inf
        line = (f"sweep: {done}/{total} runs ({100 * done / max(total, 1):.0f}%), {rate:.4g} runs/s, "
                f"{_duration(left)} left")
        if self.tty:
            self.stream.write("\r" + line.ljust(72) + ("\n" if done >= total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    @property
    def elapsed(self) -> float:
        return time.monotonic() - self.t0


def _say(msg: str, stream: TextIO | None = None) -> None:
    """One line to stderr (or ``stream``); the CLI's output, written without print so the linter's no-print
    rule holds for this module too."""
    out = sys.stderr if stream is None else stream
    out.write(msg + "\n")
    out.flush()


def _duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.1f} s"
    return f"{int(s // 60)} min {int(s % 60):02d} s"


# ----------------------------------------------------------------------------------------------- summary


def _at(pick: Pick) -> str:
    where = ", ".join(f"{k}={value(v)}" for k, v in pick.axes.items()) or "(the base scenario)"
    return f"{where} (run {pick.runs[0]})"


def _spread(pick: Pick, samples: int) -> str:
    return f"{pick.value:.4g}" + (f" [{pick.low:.4g} .. {pick.high:.4g}]" if samples > 1 else "")


def summary(result: SweepResult, metric: str) -> str:
    """Best and worst configuration of each lane for ``metric`` (lower is better), and how many failed."""
    s = result.sweep
    unit = sim_core.UNITS[metric]
    head = (f"{s.base.name}: {s.n_configs} configuration(s) x {s.samples} sample(s) = {s.n_runs} runs of "
            f"{s.base.duration:g} s; {metric} [{unit}]" + (", mean over the samples" if s.samples > 1 else ""))
    if result.not_run is not None:
        head += f"; cancelled after {result.done} runs: ranked among the configurations done"
    if not result.lanes:
        return f"{head}\nno lane to rank: each run done had an invalid scenario"
    rows: list[list[str]] = []
    for lane in result.lanes:
        best, worst = result.best(lane, metric), result.worst(lane, metric)
        failed = f"failed in {result.failed_configs(lane)} of {s.n_configs}"
        if result.not_run is not None:
            failed += f", not done in {result.cancelled_configs(lane)}"
        if best is None or worst is None:
            rows.append([lane, "-", "-", f"no configuration completed ({failed})"])
            continue
        if best.value == worst.value:
            rows.append([lane, "all", f"{best.value:.4g}", f"the same in every configuration; {failed}"])
            continue
        rows.append([lane, "best", _spread(best, s.samples), _at(best)])
        rows.append(["", "worst", _spread(worst, s.samples), f"{_at(worst)}; {failed}"])
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [head] + ["  ".join(c.ljust(w) for c, w in zip(r[:3], widths, strict=True)) + "  " + r[3]
                      for r in rows]
    return "\n".join(lines)




# ----------------------------------------------------------------------------------------------- command


class CtrlC:
    """pm1r sweep's Ctrl-C, in the main thread: the first one cancels the sweep (the chunks being simulated are
    finished and kept), or, once the runs are done, lets the files be written; a second one quits at once
    (KeyboardInterrupt), and Ctrl-C is ignored from then on, so that more presses cannot break the exit.

    The handler runs between two bytecodes of the main thread, which may hold a lock the cancel needs (a Dask
    client's) or be writing to stderr: so it writes with os.write and cancels in a thread of its own. Those
    bytecodes may be a weakref callback's or a finaliser's, where Python prints and drops the KeyboardInterrupt
    raised: so the second press is also remembered, its drop left unprinted, and ``check`` raises it again.
    """

    def __init__(self, control: Control) -> None:
        self.control = control
        self.simulating = True
        self.pressed = False
        self.main = threading.current_thread() is threading.main_thread()  # (signals are the main thread's)
        self.previous: Any = None
        self.quit = False
        self.unraisable = sys.unraisablehook

    def __enter__(self) -> CtrlC:
        if self.main:
            self.previous = signal.signal(signal.SIGINT, self._handler)
            sys.unraisablehook = self._unraisable
        return self

    def __exit__(self, *exc: object) -> None:
        if self.main and self.previous is not None and signal.getsignal(signal.SIGINT) == self._handler:
            signal.signal(signal.SIGINT, self.previous)
        if sys.unraisablehook == self._unraisable:
            sys.unraisablehook = self.unraisable

    def check(self) -> None:
        """Raise the second press's KeyboardInterrupt if Python dropped it where the handler raised it."""
        if self.quit:
            raise KeyboardInterrupt

    def _unraisable(self, info: Any) -> None:
        if not (self.quit and isinstance(info.exc_value, KeyboardInterrupt)):
            self.unraisable(info)

    def _handler(self, signum: int, frame: Any) -> None:
        if self.pressed:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            self.quit = True
            raise KeyboardInterrupt
        self.pressed = True
        if self.simulating:
            os.write(2, b"\nsweep: stopping after the chunks being simulated (Ctrl-C again to quit at once)\n")
            threading.Thread(target=self.control.cancel, name="pm1r-sweep-cancel", daemon=True).start()
        else:
            os.write(2, b"\nsweep: the runs are done, writing their files (Ctrl-C again to quit at once)\n")


def _sweep(args: argparse.Namespace) -> Sweep:
    specs = [split_axis(text) for text in args.axes]
    mc = parse_monte_carlo(",".join(args.monte_carlo)) if args.monte_carlo else ()
    samples = samples_for(args.samples, len(mc))
    # counted from the text: nothing built yet
    count_runs([axis_size(path, spec) for path, spec in specs], samples, args.max_runs, "--max-runs")
    base = scenario_from(args)
    axes: tuple[Axis, ...] = tuple(parse_axis_values(path, spec) for path, spec in specs)
    return Sweep(base, axes, mc, samples=samples, seed=args.seed)


def _check_plot(args: argparse.Namespace, n_axes: int) -> None:
    if args.plot is not None and n_axes not in (1, 2):
        raise sim_core.ScenarioError(f"--plot: needs one axis (line plot) or two (heat map); this sweep has "
                                     f"{n_axes}")


def command(args: argparse.Namespace) -> int:
    if args.metric not in METRIC_NAMES:
        raise sim_core.ScenarioError(f"--metric {args.metric!r}: unknown; metrics: {', '.join(METRIC_NAMES)}")
    if args.chunk is not None and args.chunk < 1:
        raise sim_core.ScenarioError(f"--chunk {args.chunk}: must be >= 1")
    if args.workers is not None and not 0 <= args.workers <= 256:
        raise sim_core.ScenarioError(f"--workers {args.workers}: allowed 0 .. 256")
    sweep = _sweep(args)
    _check_plot(args, len(sweep.axes))
    for path in (args.out, args.csv, args.plot):  # fail before a long sweep, not after it
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise CliError(f"cannot create {path.parent}: {exc.strerror or exc}") from None
    # a small sweep runs here, where it starts at once; --workers N asks for the process pool whatever the size
    backend = InProcess() if args.workers is None and not args.dask and runs_inline(sweep) else \
        backend_for(args.dask, args.workers)
    _say(f"sweep: {sweep.n_runs} runs ({sweep.n_configs} configuration(s) x {sweep.samples} sample(s)) of "
         f"{sweep.base.duration:g} s, {len(sweep.base.lanes)} lane(s) each, on "
         f"{backend.describe()}")
    say_if_compiling()  # (a pool's processes compile them too, each)
    progress = Progress(sweep.n_runs)
    control = Control()
    with CtrlC(control) as ctrl_c:
        try:
            try:
                result = backend.run(sweep, args.chunk, progress, control)
            except SweepCancelled as cut:
                result = cut.partial
            backend.close()  # (after a Ctrl-C nothing is left running: the chunks taken were waited for)
            ctrl_c.check()
        except SweepFailed as exc:
            backend.close()
            raise CliError(f"sweep failed: {exc}") from None
        except KeyboardInterrupt:  # the second Ctrl-C: the worker processes killed, and out at once
            backend.terminate()
            raise
        except BaseException:
            backend.close()
            raise
        ctrl_c.simulating = False
        return _report(args, sweep, result, progress)


def _report(args: argparse.Namespace, sweep: Sweep, result: SweepResult, progress: Progress) -> int:
    """What pm1r sweep says and writes once the runs are done (all of them, or those before a Ctrl-C)."""
    if result.done == 0:
        _say(f"sweep: cancelled before any run was done, after {progress.elapsed:.2f} s; nothing written")
        return 130
    rate = result.done / progress.elapsed
    if result.not_run is None:
        _say(f"sweep: {sweep.n_runs} runs in {progress.elapsed:.2f} s ({rate:.4g} runs/s)")
    else:
        _say(f"sweep: cancelled after {result.done} of {sweep.n_runs} runs in {progress.elapsed:.2f} s "
             f"({rate:.4g} runs/s); the table has those, the others with status 'cancelled'")
    if result.invalid:
        first, why = next(iter(result.invalid.items()))
        _say(f"warning: {len(result.invalid)} run(s) had an invalid scenario and were not simulated "
             f"(status 'invalid'); first, run {first}: {why}")
    if args.out is not None:
        write("Parquet", args.out, write_sweep_parquet, result)
    if args.csv is not None:
        write("CSV", args.csv, write_sweep_csv, result)
    if args.plot is not None and not result.lanes:
        _say(f"warning: no plot written to {args.plot}: no run done has a lane (each one's scenario was invalid)")
    elif args.plot is not None:
        write("plot", args.plot, write_plot, result, args.metric)
    _say(summary(result, args.metric), sys.stdout)
    return 0 if result.not_run is None else 130
