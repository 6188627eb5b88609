"""``pm1r run``: simulate one scenario and print its metrics; write its signals and recording on request."""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path
from typing import Any

import sim_core

from .errors import CliError
from .files import write, write_csv, write_parquet, write_rrd
from .scenario import scenario_from
from .tables import num, table
from .warmup import say_if_compiling

TABLE_METRICS = ("iae", "iae_true", "ise", "itae", "max_e", "tv_u", "sat_frac", "energy")
EPILOG = """\
    --set examples (units as in the scenario; see 'pm1r presets' for the cases):
      lanes.adrc.omega=200              ESO bandwidth [rad/s]
      lanes.adrc.n_ext=3                extended ESO states (1 = the paper's 3-state ESO)
      lanes.mfc.alpha_hat=0.062         MFC input-gain estimate [rad/(s^2 V)]
      lanes.pd={"controller":"pd"}      add a lane; lanes.pd=null removes it
      disturbance.amplitude=5           disturbance size [rad at the output, Nm as load, V as input]
      ts=0.0005                         sampling time T_s [s]
      solver=ode4                       fixed-step solver, ode1 .. ode5
      plant.u_max=24                    voltage saturation [V] (null: none)
      measurement.noise_std=0.001       sensor noise [rad]
    Metrics: iae, iae_true [rad s], ise [V^2 s], itae [rad s^2], max_e [rad], tv_u [V], sat_frac [1],
    energy [J]."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = "Simulate one preset, changed by --controller/--set/--duration, and print each lane's metrics."
    p.epilog = textwrap.dedent(EPILOG)
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"scenario to start from (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--controller", metavar="LIST",
                   help="comma-separated lanes to keep, e.g. adrc,mfc; a name that is not a lane of the preset "
                        "adds a lane with that controller's defaults (adrc, mfc or pd)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario field by dotted path, in the field's unit (repeatable); VALUE is JSON "
                        "(number, true/false, null, object) or a plain string")
    p.add_argument("--duration", type=float, metavar="S", help="simulated horizon [s] (same as --set duration=S)")
    p.add_argument("--csv", type=Path, metavar="FILE",
                   help="write the signals, one row per lane and sample: lane, t [s], q_ref, q, y, e [rad], "
                        "u [V], d_hat, d_true [rad/s^2], qm [rad], dqm [rad/s], ...")
    p.add_argument("--parquet", type=Path, metavar="FILE", help="write the same table as Parquet")
    p.add_argument("--rrd", type=Path, metavar="FILE",
                   help="write a Rerun recording (every lane, the arm, a ready layout): open with `rerun FILE`")
    p.add_argument("--json", action="store_true", help="print metrics, lane status and scenario as JSON")
    p.add_argument("--rig", type=_rig_address, metavar="ADDRESS",
                   help="run one lane (--lane) against a rig instead of the simulated plant: udp://HOST:PORT or "
                        "serial:PATH, e.g. a 'pm1r rig' (docs/rig.md); --csv gets that lane's rows with the rig's "
                        "round trip (rtt [s]), the voltage it applied (u_rig [V]) and its flags")
    p.add_argument("--lane", metavar="NAME", help="with --rig: the lane run against the rig (default: the only one)")
    p.add_argument("--rig-timeout", type=float, default=2.0, metavar="S",
                   help="with --rig: give up when the rig sends no sample for S seconds (default 2)")


def _rig_address(text: str) -> Any:
    from server.rig.link import parse_address

    try:
        return parse_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _status(lane: sim_core.LaneResult) -> str:
    return "completed" if lane.diverged_at is None else f"diverged at t={lane.diverged_at:g} s"


def metrics_table(result: sim_core.Result) -> str:
    """Each lane's metrics (with units) and status."""
    header = ["lane", *(f"{m} [{sim_core.UNITS[m]}]" for m in TABLE_METRICS), "status"]
    rows = [[name, *(f"{lane.metrics[m]:.4g}" for m in TABLE_METRICS), _status(lane)]
            for name, lane in result.lanes.items()]
    return table(header, rows)


def run_data(result: sim_core.Result) -> dict[str, Any]:
    """What ``--json`` prints: each lane's metrics and status, and the scenario."""
    lanes = {
        name: {**{k: num(v) for k, v in lane.metrics.items()}, "status": lane.status,
               "diverged_at": lane.diverged_at}
        for name, lane in result.lanes.items()
    }
    return {"lanes": lanes, "scenario": result.scenario.to_data()}


def command(args: argparse.Namespace) -> int:
    if args.rig is not None or args.lane is not None:
        return _against_rig(args, scenario_from(args))
    say_if_compiling()
    result = sim_core.simulate(scenario_from(args))
    if args.csv is not None:
        write("CSV", args.csv, write_csv, result)
    if args.parquet is not None:
        write("Parquet", args.parquet, write_parquet, result)
    if args.rrd is not None:
        write("recording", args.rrd, write_rrd, result)
    if args.json:
        print(json.dumps(run_data(result), indent=2))
    else:
        sc = result.scenario
        print(f"{sc.name}: {sc.duration:g} s, ts = {sc.ts:g} s, {sc.solver}, {sc.n_samples} samples per lane")
        print(metrics_table(result))
    return 0


def _against_rig(args: argparse.Namespace, scenario: sim_core.Scenario) -> int:
    """``--rig``: the lane against the rig (server/rig/drive.py), its rows written, also those done when the
    rig fails."""
    from server.rig.drive import RigError, check_lane, drive
    from server.rig.drive import write_csv as write_rows

    if args.rig is None:
        raise sim_core.ScenarioError("--lane names the lane run against a rig: give the rig with --rig ADDRESS")
    for option in ("parquet", "rrd"):
        if getattr(args, option) is not None:
            raise sim_core.ScenarioError(f"--{option} is not written with --rig (use --csv)")
    if not 0.0 < args.rig_timeout <= 3600.0:
        raise sim_core.ScenarioError(f"--rig-timeout {args.rig_timeout:g}: allowed 0 < S <= 3600")
    try:
        run = drive(scenario, check_lane(scenario, args.lane), args.rig, args.rig_timeout)
    except RigError as exc:
        if exc.run is not None and exc.run.done and args.csv is not None:
            write("CSV", args.csv, write_rows, exc.run)
        raise CliError(str(exc)) from None
    if args.csv is not None:
        write("CSV", args.csv, write_rows, run)
    print(json.dumps(run.to_data(), indent=2) if args.json else run.report(), flush=True)
    return 0
