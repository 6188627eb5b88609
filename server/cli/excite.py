"""``pm1r excite``: write an excitation signal that identifies the plant well, as CSV (``sim_core.identify``).

    pm1r excite --out chirp.csv                           # a voltage chirp, t and u columns
    pm1r excite --signal multisine --reference --out ref.csv   # a reference, and the --set that runs it here
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import textwrap
from pathlib import Path

import numpy as np

import sim_core
from sim_core.identify.excitation import SIGNALS, Excitation, excitation, peak_acceleration

from .files import write

EPILOG = """\
    Two ways to use it:
      as an open-loop voltage (the default: columns t [s], u [V]): apply u to the motor of a rig whose link may
        turn freely, record the angle, then pm1r identify the file of t, u and the measured y.
      as a reference of a closed-loop run (--reference: columns t [s], q_ref [rad]): let any controller track
        it (a rig's own, or pm1r's: a multisine prints the --set that makes it pm1r's reference), record the
        applied voltage and the angle, then pm1r identify them: pm1r run --csv writes such a file.
    The voltage stays within the preset's limit plant.u_max; a reference's acceleration within what half of
    that limit gives at the preset's input gain (the other half is left to the controller).
    Exit codes: 0 done, 1 the file could not be written, 2 a bad option."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = "Write a chirp, PRBS or multisine that makes a record identify well (for pm1r identify)."
    p.epilog = textwrap.dedent(EPILOG)
    p.add_argument("--out", type=Path, required=True, metavar="FILE.csv", help="the CSV to write")
    p.add_argument("--signal", choices=SIGNALS, default="chirp", help="the signal's shape (default chirp)")
    p.add_argument("--reference", action="store_true", help="a reference angle [rad] rather than a voltage [V]")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="length [s] (default 20)")
    p.add_argument("--ts", type=float, default=0.001, metavar="S", help="sample time [s] (default 0.001)")
    p.add_argument("--amplitude", type=float, metavar="X",
                   help="peak [V], or [rad] with --reference (default half of plant.u_max, or 0.5 rad)")
    p.add_argument("--band", default="0.05:2", metavar="F0:F1",
                   help="frequency band [Hz] (default 0.05:2; the PRBS holds each level 1/(2 F1) s)")
    p.add_argument("--seed", type=int, default=0, help="the PRBS's seed (default 0)")
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"the plant whose voltage limit and gain bound the signal (default {sim_core.DEFAULT_PRESET})")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario field (repeatable), e.g. plant.u_max=24")


def _band(text: str) -> tuple[float, float]:
    try:
        f0, f1 = (float(x) for x in text.split(":"))
    except ValueError:
        raise sim_core.ScenarioError(f"--band = {text!r}: give F0:F1 in Hz, e.g. 0.05:2") from None
    return f0, f1


def reference_override(ex: Excitation) -> dict[str, object]:
    """The pm1r reference that is this multisine: its first sine and 8 extra."""
    terms = [{"kind": "sine", "amplitude": a, "frequency": w, "phase": ph} for a, w, ph in ex.sines]
    return {**terms[0], "extra": terms[1:]}


def command(args: argparse.Namespace) -> int:
    sc = sim_core.preset(args.preset, dict(sim_core.parse_assignment(s) for s in args.sets) or None)
    u_max = sc.plant.u_max
    f0, f1 = _band(args.band)
    if args.reference and args.signal == "prbs":
        raise sim_core.ScenarioError("--signal prbs --reference: a PRBS jumps, so no controller can track it "
                                     "(its acceleration is unbounded); use chirp or multisine as a reference")
    if args.reference:
        amplitude = 0.5 if args.amplitude is None else args.amplitude
    else:
        amplitude = (0.5 * u_max if u_max is not None else 6.0) if args.amplitude is None else args.amplitude
        if u_max is not None and amplitude > u_max:
            raise sim_core.ScenarioError(f"--amplitude = {amplitude} V: above the voltage limit plant.u_max = "
                                         f"{u_max} V; allowed 0 < amplitude <= {u_max}")
    ex = excitation(args.signal, args.duration, args.ts, amplitude, f0, f1, args.seed)
    column = "q_ref" if args.reference else "u"
    value = ex.value
    if args.reference and u_max is not None:
        # the feed-forward voltage q_ref'' / gain within half the limit: scale the reference down if need be
        acc = peak_acceleration(ex.sines, ex.t) if ex.sines else float(np.max(np.abs(np.gradient(
            np.gradient(value, args.ts), args.ts))))
        room = 0.5 * u_max * sc.plant.gain
        if acc > room:
            scale = room / acc
            value = value * scale
            ex = Excitation(ex.kind, ex.t, value, tuple((a * scale, w, ph) for a, w, ph in ex.sines))
            print(f"scaled the reference to {scale:.3g} of --amplitude: its acceleration needs at most half of "
                  f"plant.u_max = {u_max} V at the gain {sc.plant.gain:.4g} rad/(s^2 V)", file=sys.stderr)
    write("CSV", args.out, _write_csv, ex, column)
    if args.reference and ex.sines:
        ref = json.dumps(reference_override(ex), separators=(",", ":"))
        print(f"run it in pm1r: pm1r run --preset {args.preset} --duration {args.duration:g} "
              f"--set disturbance.enabled=false --set 'reference={ref}' --csv run.csv")
    return 0


def _write_csv(ex: Excitation, column: str, path: Path) -> int:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", column])
        w.writerows(zip(ex.t.tolist(), ex.value.tolist(), strict=True))
    return int(ex.t.shape[0])
