"""``pm1r analyze``: the lanes' linearised loops in the frequency domain (``sim_core.analysis``).

    pm1r analyze --preset C3 --omega 1,12,100
    pm1r analyze --preset C3-motor --set lanes.adrc.n_ext=3 --omega 0.1:1000:400 --csv c3.csv --plot c3.png

Prints, per lane, whether the linearised loop is stable, its margins, and a table of the disturbance-to-error
and noise-to-voltage magnitudes and the loop gain at the frequencies (at most 25 rows, spread over them);
``--csv`` writes every response as a tidy table (lane, input, output, omega, magnitude, phase_deg) and
``--plot`` Bode plots per lane.
"""

from __future__ import annotations

import argparse
import csv
import math
import textwrap
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import sim_core
from server.services.disturbance_markers import disturbance_input, disturbance_markers
from sim_core.analysis import (
    INPUTS,
    MAX_REQUEST_FREQUENCIES,
    OUTPUTS,
    Analysis,
    analyze,
)

from .files import write
from .scenario import scenario_from

TABLE_ROWS = 25
DESCRIPTION = """\
    Linearise every lane's loop about a rest point (Coulomb friction and saturation left out), exactly
    as sampled, and print whether it is stable, its margins and its disturbance rejection."""


def parse_omega(text: str, max_points: int) -> NDArray[np.float64]:
    """``a:b:n`` (n log-spaced from a to b) or a comma-separated list, in rad/s."""
    what = f"--omega = {text!r}"
    try:
        if ":" in text:
            a_s, b_s, n_s = text.split(":")  # a ValueError unless three parts
            a, b, n = float(a_s), float(b_s), int(n_s)
        else:
            values = np.array([float(v) for v in text.split(",") if v.strip()])
    except ValueError:
        raise sim_core.ScenarioError(f"{what}: give a:b:n (n log-spaced from a to b rad/s) or a list "
                                     "w1,w2,...") from None
    if ":" in text:
        if not (0 < a < b and math.isfinite(b) and 1 <= n <= max_points):
            raise sim_core.ScenarioError(f"{what}: needs 0 < a < b and 1 <= n <= {max_points}")
        return np.geomspace(a, b, n)
    if not 1 <= values.size <= max_points:
        raise sim_core.ScenarioError(f"{what}: {values.size} frequencies, allowed 1 .. {max_points}")
    return values


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.epilog = textwrap.dedent(f"""\
        --omega: a:b:n (n log-spaced from a to b rad/s) or w1,w2,... [rad/s], each below pi/ts;
          default 200 from 0.1 rad/s to 0.9 pi/ts, at most {MAX_REQUEST_FREQUENCIES}.
        inputs: {', '.join(INPUTS)}; outputs: {', '.join(OUTPUTS)}.
        Exit codes: 0 done, 1 a file could not be written, 2 a bad option or scenario.""")
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"scenario (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field (repeatable), as for pm1r run")
    p.add_argument("--omega", metavar="A:B:N|LIST", help="frequencies [rad/s]")
    p.add_argument("--q-rest", dest="q_rest", type=float, metavar="RAD",
                   help="rest angle of the controlled output to linearise about (default: where it starts)")
    p.add_argument("--csv", type=Path, metavar="FILE", help="every response as a tidy CSV table")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="Bode plots, one column per lane")
    p.set_defaults(controller=None, duration=None)  # what pm1r run's scenario builder reads besides --set


def _fmt(v: float | None, unit: str = "") -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.4g}{unit}"


def table(a: Analysis) -> str:
    """Per lane its stability and margins, then the magnitudes at (up to 25 of) the frequencies."""
    out = [f"{a.scenario.name}: ts = {a.ts:g} s, linearised about q = {a.operating_point.q_rad:g} rad",
           "left out: " + "; ".join(a.neglected)]
    for name, la in a.lanes.items():
        m = la.margins
        radius = "" if la.spectral_radius is None else f" (max |pole| {la.spectral_radius:.6f})"
        out.append(f"{name} ({la.controller}): {'stable' if la.stable else 'UNSTABLE'}{radius}; gain margin "
                   f"{_fmt(m.gain_margin_db, ' dB')} at {_fmt(m.phase_crossover_rad_s, ' rad/s')}, phase margin "
                   f"{_fmt(m.phase_margin_deg, ' deg')} at {_fmt(m.gain_crossover_rad_s, ' rad/s')}"
                   + (f"; {la.open_loop_unstable} unstable open-loop poles" if la.open_loop_unstable else ""))
    dist = disturbance_input(a.scenario) or "output_disturbance"
    cols: list[tuple[str, str, str]] = []  # (lane, label, key)
    for name, la in a.lanes.items():
        if dist in la.responses and "e" in la.responses[dist]:
            cols.append((name, f"{name} |e/d|", "e"))
        if "noise" in la.responses and "u" in la.responses["noise"]:
            cols.append((name, f"{name} |u/n|", "u"))
        cols.append((name, f"{name} |L|", "L"))
    rows = np.unique(np.linspace(0, a.omega_rad_s.size - 1, min(TABLE_ROWS, a.omega_rad_s.size)).round()
                     ).astype(int)
    out.append(f"d = {dist}, n = noise, L = loop gain at the plant input")
    out.append(f"{'omega [rad/s]':>14}" + "".join(f"{c[1]:>16}" for c in cols))
    for i in rows:
        cells = []
        for lane, _, key in cols:
            la = a.lanes[lane]
            fr = la.loop_gain if key == "L" else la.responses[dist if key == "e" else "noise"][key]
            cells.append(f"{fr.magnitude[i]:>16.4g}")
        out.append(f"{a.omega_rad_s[i]:>14.4g}" + "".join(cells))
    return "\n".join(out)


def write_csv(a: Analysis, path: Path) -> int:
    rows = 0
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["lane", "input", "output", "omega", "magnitude", "phase_deg"])
        for name, la in a.lanes.items():
            for inp, outs in la.responses.items():
                for out, fr in outs.items():
                    for w, mag, ph in zip(fr.omega_rad_s, fr.magnitude, fr.phase_deg, strict=True):
                        writer.writerow([name, inp, out, repr(float(w)), repr(float(mag)), repr(float(ph))])
                        rows += 1
    return rows


def write_plot(a: Analysis, path: Path) -> None:
    """Per lane: magnitudes of d -> e, noise -> u and the loop gain; the loop gain's phase; markers."""
    from matplotlib.figure import Figure

    lanes = list(a.lanes)
    dist = disturbance_input(a.scenario) or "output_disturbance"
    marks = [m["frequency_rad_s"] for m in disturbance_markers(a.scenario)]
    fig = Figure(figsize=(4.6 * len(lanes) + 0.8, 6.4), layout="constrained")
    axs = fig.subplots(2, len(lanes), sharex=True, squeeze=False)
    w = a.omega_rad_s
    for j, name in enumerate(lanes):
        la = a.lanes[name]
        top, bottom = axs[0][j], axs[1][j]
        if dist in la.responses and "e" in la.responses[dist]:
            top.loglog(w, la.responses[dist]["e"].magnitude, label=f"e / {dist}")
        if "noise" in la.responses and "u" in la.responses["noise"]:
            top.loglog(w, la.responses["noise"]["u"].magnitude, label="u / noise [V/rad]")
        top.loglog(w, la.loop_gain.magnitude, label="loop gain L", color="k", lw=0.8)
        top.axhline(1.0, color="grey", lw=0.5)
        bottom.semilogx(w, la.loop_gain.phase_deg, color="k", lw=0.8)
        m = la.margins
        if m.gain_crossover_rad_s is not None:
            bottom.axvline(m.gain_crossover_rad_s, color="tab:green", ls=":",
                           label=f"PM {_fmt(m.phase_margin_deg, ' deg')}")
        if m.phase_crossover_rad_s is not None:
            bottom.axvline(m.phase_crossover_rad_s, color="tab:red", ls=":",
                           label=f"GM {_fmt(m.gain_margin_db, ' dB')}")
        for f in marks:
            for ax in (top, bottom):
                ax.axvline(f, color="tab:orange", lw=1.0, alpha=0.6)
        top.set_title(f"{name} ({la.controller}){'' if la.stable else ': UNSTABLE'}")
        top.legend(fontsize="small")
        bottom.legend(fontsize="small")
        bottom.set_xlabel("omega [rad/s]")
        for ax in (top, bottom):
            ax.grid(True, which="both", alpha=0.3)
    axs[0][0].set_ylabel("magnitude")
    axs[1][0].set_ylabel("phase of L [deg]")
    fig.suptitle(f"{a.scenario.name}: linearised loops (markers: the disturbance's frequencies)")
    fig.savefig(path, dpi=110)


def command(args: argparse.Namespace) -> int:
    sc = scenario_from(args)
    omega = None if args.omega is None else parse_omega(args.omega, MAX_REQUEST_FREQUENCIES)
    a = analyze(sc, omega, q_rest=args.q_rest)
    if args.csv is not None:
        write("CSV", args.csv, write_csv, a)
    if args.plot is not None:
        write("plot", args.plot, write_plot, a)
    print(table(a))
    return 0
