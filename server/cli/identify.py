"""``pm1r identify FILE``: fit the plant to a record of applied voltage and measured angle (``sim_core.identify``).

    pm1r identify rig.csv --fix plant.R=2.23 --plot fit.png
    pm1r run --preset demo --controller adrc --csv run.csv && pm1r identify run.csv --json

FILE is a CSV with a header, or Parquet (by its suffix): a time column, the voltage applied and the measured
output (``server.services.identifications.COLUMNS``), one row a sample; a pm1r run's signals (``pm1r run
--csv`` / ``--parquet``) are such a file, with a ``lane`` column that ``--lane`` picks from; so is a pm1r
run's recording (``.rrd``: ``pm1r run --rrd``, the server's recording of a run), read for its lanes' u and y.
"""

from __future__ import annotations

import argparse
import json
import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.services import identifications as records
from server.services.identifications import csv_columns
from sim_core.identify import FIXABLE, GROUPS, DataError, Identification, identify

from .files import write
from .scenario import scenario_from
from .tables import table

Array = NDArray[np.float64]
EPILOG = f"""\
    FILE: CSV with a header row (or Parquet, by the suffix .parquet), one row a sample, evenly spaced:
      time [s]              t or time
      applied voltage [V]   u, v or voltage (what reached the motor, after any limit, held to the next sample)
      measured angle [rad]  y or q (the link angle, or the motor angle with --set plant.output=motor)
    Or a pm1r recording (.rrd: pm1r run --rrd, a server run's recording.rrd): each lane's u and y.
    A file with a lane column (pm1r run --csv) holds several lanes: --lane picks one (default the only one).
    --preset/--set give the model's structure (plant.output, plant.back_emf, plant.friction, plant.eta) and
    its starting values, as for pm1r run; the lanes of that scenario get the suggested gains.
    --fix may hold {', '.join(f'plant.{n}' for n in FIXABLE[:6])},
      {', '.join(f'plant.{n}' for n in FIXABLE[6:])}; the four groups give J (or k_i, or R), f_v (or k_e), f_c
      and M (or L) of the rest.
    The last --holdout of the record is not fitted: its NRMSE (|y - y_fit| / |y - mean y|, 0 is perfect)
    says how well the model predicts. pm1r excite writes a signal that makes a good record.
    Exit codes: 0 done, 1 a file could not be written, 2 bad input (the message names the column or field)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = ("Fit the PM1R plant (motor, 1:21 gear, unbalanced link) to a record of voltage and angle by "
                     "nonlinear least squares; print its parameters with 95 % intervals and the gains they imply.")
    p.epilog = textwrap.dedent(EPILOG)
    p.add_argument("file", type=Path, metavar="FILE", help="the record: CSV or Parquet (see below)")
    p.add_argument("--lane", metavar="NAME", help="the lane of a file with several (default: the only one)")
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"scenario for the structure and starting values (default {sim_core.DEFAULT_PRESET})")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario field (repeatable), as for pm1r run")
    p.add_argument("--fix", dest="fixes", action="append", default=[], metavar="PATH=VALUE",
                   help="hold a plant parameter at VALUE (repeatable), e.g. plant.R=2.23")
    p.add_argument("--holdout", type=float, default=0.3, metavar="F",
                   help="fraction of the record, at its end, kept out of the fit to test it (default 0.3)")
    p.add_argument("--segment", type=float, default=1.0, metavar="S",
                   help="length of the segments fitted each from its own initial state [s] (default 1)")
    p.add_argument("--json", action="store_true", help="print parameters, groups, fit and suggestions as JSON")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="the measured output against the fitted")
    p.set_defaults(controller=None, duration=None)  # what pm1r run's scenario builder reads besides --set


def read_table(path: Path) -> dict[str, NDArray[Any]]:
    """The columns of a CSV or Parquet file by name, or a pm1r recording's (``.rrd``: t, lane, u and y); DataError
    names what is wrong."""
    if not path.is_file():
        raise DataError(f"FILE = {str(path)!r}: no such file")
    if path.suffix == ".rrd":  # a pm1r run's recording: each lane's applied voltage and measured output
        from server.recording.reader import NotARecording, read_signals

        try:
            return read_signals(path, ("u", "y"))
        except NotARecording as exc:
            raise DataError(f"FILE = {str(path)!r}: {exc}") from None
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        try:
            tab = pq.read_table(str(path))
        except Exception as exc:  # pyarrow's errors are many: whatever it says, the file is not Parquet
            raise DataError(f"FILE = {str(path)!r}: not a Parquet table ({exc})") from None
        return {name: tab.column(name).to_numpy(zero_copy_only=False) for name in tab.column_names}
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"FILE = {str(path)!r}: cannot read it as CSV ({exc})") from None
    return csv_columns(text, str(path))


def record(path: Path, lane: str | None) -> tuple[Array, Array, Array, str | None]:
    """t, u, y of ``path`` (of ``lane`` in a file with a lane column), and the lane read."""
    try:
        return records.record(read_table(path), lane, str(path))
    except DataError as exc:  # the field as the command line names it
        raise DataError(str(exc).replace("lane: ", "--lane: ", 1).replace("lane = ", "--lane = ", 1)) from None


def fixes(texts: list[str]) -> dict[str, float]:
    """--fix PATH=VALUE as numbers."""
    out: dict[str, float] = {}
    for text in texts:
        path, value = sim_core.parse_assignment(text)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise sim_core.ScenarioError(f"--fix {path} = {value!r}: a finite number is needed")
        out[path] = float(value)
    return out


def _g(x: float) -> str:
    return f"{x:.5g}" if math.isfinite(x) else "-"


def report(ident: Identification, preset: str) -> str:
    """The groups, the parameters, the fit and the suggestions as text."""
    rows = [[f"group {k}", _g(e.value), "held" if e.held else f"{_g(e.ci95[0])} .. {_g(e.ci95[1])}", e.unit]
            for k, e in ident.groups.items()]
    rows += [[k, _g(e.value), f"{_g(e.ci95[0])} .. {_g(e.ci95[1])}", e.unit] for k, e in ident.parameters.items()]
    rows += [[k, _g(v), "fixed", ""] for k, v in ident.fixed.items()]
    f = ident.fit
    lines = [table(["", "value", "95 % interval", "unit"], rows),
             f"fit: {f.samples} samples, {f.segments} segments of {f.segment_s:g} s, rms residual "
             f"{_g(f.rms_residual_rad)} rad, NRMSE {_g(f.nrmse_estimation)} fitted, {_g(f.nrmse_holdout)} held out"
             + (f" (from t = {f.holdout_from_s:g} s)" if math.isfinite(f.holdout_from_s) else "")
             + ("" if f.success else f"; the optimizer stopped: {f.message}"),
             "suggested: " + ", ".join(f"{k}={_g(v)}" for k, v in ident.suggested.items()),
             f"apply: pm1r run --preset {preset} "
             + " ".join(f"--set {k}={v:.6g}" for k, v in ident.overrides().items())]
    return "\n".join(lines)


def write_plot(ident: Identification, path: Path) -> None:
    """The measured output and the fitted one over time (the held-out part shaded), and their difference."""
    from matplotlib.figure import Figure

    s = ident.signals
    fig = Figure(figsize=(9.0, 5.6), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    top.plot(s["t"], s["y"], color="k", lw=0.8, label="measured y")
    top.plot(s["t"], s["y_fit"], color="tab:orange", lw=0.8, ls="--", label="fitted model")
    bottom.plot(s["t"], s["y"] - s["y_fit"], color="tab:blue", lw=0.6)
    if math.isfinite(ident.fit.holdout_from_s):
        for ax in (top, bottom):
            ax.axvspan(ident.fit.holdout_from_s, float(s["t"][-1]), color="grey", alpha=0.15)
        top.text(ident.fit.holdout_from_s, 1.0, " held out", transform=top.get_xaxis_transform(), va="top")
    top.set_ylabel("angle [rad]")
    bottom.set_ylabel("y - fit [rad]")
    bottom.set_xlabel("t [s]")
    top.legend(loc="best", fontsize="small")
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
    f = ident.fit
    fig.suptitle(f"identification: NRMSE {_g(f.nrmse_estimation)} fitted, {_g(f.nrmse_holdout)} held out\n"
                 + ", ".join(f"{k} {_g(e.value)} {GROUPS[k][0]}" for k, e in ident.groups.items()),
                 fontsize="medium")
    fig.savefig(str(path), dpi=110)


def command(args: argparse.Namespace) -> int:
    t, u, y, lane = record(args.file, args.lane)
    scenario = scenario_from(args)
    ident = identify(t, u, y, scenario, fixes(args.fixes), holdout=args.holdout, segment_s=args.segment)
    if args.plot is not None:
        write("plot", args.plot, write_plot, ident)
    if args.json:
        print(json.dumps(records.to_data(ident, lane), indent=2))
    else:
        print(report(ident, args.preset))
    return 0
