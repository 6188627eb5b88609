"""``pm1r compare``: tune several lanes under the same constraints, then each one's Pareto front.

    pm1r compare --preset C3-motor --lanes adrc,mfc,pd --objective iae --constraint 'tv_u<60' \\
        --constraint 'phase_margin_deg>30' --budget 400 --plot c3-fair.png

Each lane is tuned (``sim_core.tune``) over its controller's default space (``default_ranges``: the input-gain
estimate, k_p and k_d, and ADRC's ESO bandwidth) or the --param ranges given for it, under the same constraints.
Then, from every feasible candidate the search ran, the Pareto front of the objective against the control effort
(--effort, tv_u or energy) and the noise sensitivity (noise_u_hf, the linearised loop's noise-to-voltage gain at
high frequency): the candidates no other beats in all three. Printed as a table per lane; --plot draws the two
projections; --json prints everything.
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np

import sim_core
from sim_core.tune import (
    QUANTITIES,
    TuneResult,
    check_objective,
    default_ranges,
    pareto_front,
    parse_constraint,
    tune,
)
from sim_core.tune.space import Scale

from .files import write
from .scenario import scenario_from
from .tables import num, table, value
from .tune import add_common, check_budget, epilog, parsed_params, result_json
from .warmup import say_if_compiling

NOISE = "noise_u_hf"
EFFORTS = ("tv_u", "energy")
FRONT_ROWS = 8  # front points printed per lane, spread along the objective
DESCRIPTION = """\
    Tune each of --lanes under the same --constraint limits (each over its controller's default space, or
    the --param ranges given for it), then give per lane the Pareto front of --objective against the control
    effort and the noise sensitivity, from the candidates that met the constraints."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.epilog = epilog() + "\n" + textwrap.fill(
        "Default spaces: ADRC lanes.L.omega=20:5000 (below 0.9 x 2/ts for a forward-Euler ESO), "
        "lanes.L.beta_hat=0.1:100; MFC lanes.L.alpha_hat=0.1:100; PD lanes.L.b_hat=0.1:100; every lane "
        "lanes.L.kp=0.1:1e4, lanes.L.kd=0.1:200 (log scales). --budget is per lane.", width=100,
        subsequent_indent="  ")
    add_common(p)
    p.add_argument("--lanes", required=True, metavar="LIST",
                   help="comma-separated lanes to tune, e.g. adrc,mfc,pd (added with their defaults if the preset "
                        "lacks them)")
    p.add_argument("--param", dest="params", action="append", default=[], metavar="PATH=LO:HI",
                   help="a lane's searched range (repeatable), replacing its default space")
    p.add_argument("--effort", default="tv_u", choices=EFFORTS, help="the control effort of the front (default tv_u)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="the fronts: objective against effort and noise")


def _lanes(text: str) -> list[str]:
    lanes = [name.strip() for name in text.split(",") if name.strip()]
    if not lanes:
        raise sim_core.ScenarioError(f"--lanes {text!r}: list at least one lane, e.g. adrc,mfc,pd")
    return lanes


def fronts(results: dict[str, TuneResult], effort: str) -> dict[str, np.ndarray]:
    """Per lane, the indices of its candidates on the Pareto front (feasible ones only), by objective."""
    out: dict[str, np.ndarray] = {}
    for lane, r in results.items():
        c = r.candidates
        feasible = np.flatnonzero(c.feasible)
        points = np.stack([c.columns[r.objective][feasible], c.columns[effort][feasible], c.columns[NOISE][feasible]],
                          axis=1)
        out[lane] = feasible[pareto_front(points)]
    return out


def _front_rows(r: TuneResult, idx: np.ndarray, effort: str) -> list[dict[str, Any]]:
    c = r.candidates
    return [{"params": {p: (int(v) if isinstance(r.best[p], int) else float(v)) for p, v in
                        zip(c.paths, c.values[i].tolist(), strict=True)},
             r.objective: num(float(c.columns[r.objective][i])), effort: num(float(c.columns[effort][i])),
             NOISE: num(float(c.columns[NOISE][i]))} for i in idx.tolist()]


def report(results: dict[str, TuneResult], front: dict[str, np.ndarray], effort: str, seconds: float) -> str:
    """The tuned lanes side by side, then each one's front."""
    first = next(iter(results.values()))
    obj = first.objective
    cons = ", ".join(str(c) for c in first.constraints) or "none"
    lines = [f"{first.scenario.name}: {obj} minimised under {cons}; {sum(r.evaluations for r in results.values())} "
             f"runs in {seconds:.2f} s", ""]
    rows = []
    for lane, r in results.items():
        m = r.metrics
        best = ", ".join(f"{k.rpartition('.')[2]}={value(v)}" + ("*" if k in r.at_bound else "")
                         for k, v in r.best.items())
        rows.append([lane, r.scenario.lanes[lane].controller, "yes" if r.feasible else "NO", f"{m[obj]:.4g}",
                     f"{m[effort]:.4g}", f"{m[NOISE]:.4g}", f"{m['phase_margin_deg']:.3g}",
                     f"{m['modulus_margin']:.3g}", str(len(front[lane])), best])
    lines.append(table(["lane", "controller", "feasible", obj, effort, NOISE, "PM [deg]", "mod. margin", "front",
                        "best"], rows, left=3))
    if any(r.at_bound for r in results.values()):
        lines.append("* an end of its range: the optimum may lie beyond it (widen it with --param)")
    for lane, r in results.items():
        idx = front[lane]
        lines += ["", f"{lane}: Pareto front of {obj} against {effort} and {NOISE} ({len(idx)} of "
                  f"{int(r.candidates.feasible.sum())} feasible candidates)"]
        if not len(idx):
            lines.append("  no candidate met the constraints")
            continue
        shown = idx[np.unique(np.linspace(0, len(idx) - 1, min(FRONT_ROWS, len(idx))).round().astype(int))]
        c = r.candidates
        lines.append(table([obj, effort, NOISE, "values"], [
            [f"{c.columns[obj][i]:.4g}", f"{c.columns[effort][i]:.4g}", f"{c.columns[NOISE][i]:.4g}",
             ", ".join(f"{p.rpartition('.')[2]}={v:.4g}" for p, v in zip(c.paths, c.values[i].tolist(), strict=True))]
            for i in shown.tolist()], left=0))
    return "\n".join(lines)


def write_plot(results: dict[str, TuneResult], front: dict[str, np.ndarray], effort: str, path: Path) -> None:
    """Two panels: the objective against the effort and against the noise sensitivity; each lane's feasible
    candidates faint, those on its front (in all three) as dots, the front of that panel's two as a step line,
    its tuned best a star."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    fig = Figure(figsize=(11, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    obj = next(iter(results.values())).objective
    for k, (lane, r) in enumerate(results.items()):
        colour = f"C{k}"
        c = r.candidates
        ok = np.flatnonzero(c.feasible)
        label = f"{lane}: {len(front[lane])} on the front" if len(ok) else f"{lane}: no candidate met the constraints"
        for j, (ax, x) in enumerate(zip(axes, (effort, NOISE), strict=True)):
            xs, ys = c.columns[x], c.columns[obj]
            ax.scatter(xs[ok], ys[ok], s=6, alpha=0.2, color=colour)
            ax.scatter(xs[front[lane]], ys[front[lane]], s=12, color=colour, label=label if j == 0 else None)
            two = ok[pareto_front(np.stack([xs[ok], ys[ok]], axis=1))]
            ax.step(xs[two], ys[two], where="post", color=colour, lw=1.2)
            if r.feasible:
                ax.plot([r.metrics[x]], [r.metrics[obj]], "*", ms=14, color=colour, mec="k")
    for ax, x in zip(axes, (effort, NOISE), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        for axis in (ax.xaxis, ax.yaxis):  # (labels on the decades only: a short span crowds the minor ones)
            axis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"{x} [{QUANTITIES[x]}]")
        ax.set_ylabel(f"{obj} [{sim_core.UNITS[obj]}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    first = next(iter(results.values()))
    cons = ", ".join(str(c) for c in first.constraints) or "no constraint"
    fig.suptitle(f"{first.scenario.name}: each lane tuned under {cons} (stars: the best; dots: the Pareto front "
                 f"of {obj}, {effort} and {NOISE}; lines: each panel's two)", fontsize=9)
    fig.savefig(str(path), dpi=120)


def command(args: argparse.Namespace) -> int:
    check_objective(args.objective)
    check_budget(args.budget)
    constraints = [parse_constraint(text) for text in args.constraints]
    lanes = _lanes(args.lanes)
    args.controller = args.lanes
    base = scenario_from(args)
    given, scales = parsed_params(args.params) if args.params else ({}, {})
    for path in given:
        parts = path.split(".")
        if len(parts) < 3 or parts[0] != "lanes" or parts[1] not in lanes:
            raise sim_core.ScenarioError(f"--param {path}: name a field of one of --lanes, lanes.LANE.FIELD "
                                         f"(lanes: {', '.join(lanes)})")
    say_if_compiling()
    t0 = time.perf_counter()
    results: dict[str, TuneResult] = {}
    for lane in lanes:
        mine = {p: r for p, r in given.items() if p.split(".")[1] == lane}
        ranges = mine or default_ranges(base, lane)
        lane_scales: dict[str, Scale] = {p: s for p, s in scales.items() if p in ranges}
        results[lane] = tune(base, lane, ranges, args.objective, constraints, args.budget, args.seed, lane_scales,
                             figures=True)
    elapsed = time.perf_counter() - t0
    front = fronts(results, args.effort)
    if args.plot is not None:
        write("plot", args.plot, write_plot, results, front, args.effort)
    if args.json:
        out = {"effort": args.effort, "lanes": {lane: {**result_json(r), "front": _front_rows(r, front[lane],
                                                                                              args.effort)}
                                                for lane, r in results.items()}}
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        sys.stdout.write(report(results, front, args.effort, elapsed) + "\n")
    return 0
