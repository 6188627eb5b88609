"""``pm1r tune``: search the gains of one lane for the lowest run metric under constraints (``sim_core.tune``).

    pm1r tune --preset C1-motor --lane adrc --param lanes.adrc.omega=50:1500 --param lanes.adrc.kp=1:1e4 \\
        --objective iae --constraint 'tv_u<40' --constraint 'phase_margin_deg>45' --budget 600 --seed 1 --json

Prints the best values found, the tuned lane's metrics and loop figures, and whether it met the constraints;
``--json`` prints them as one JSON object instead.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
import time

import sim_core
from server.services.tune_json import result_json as result_json  # (pm1r compare prints it too)
from sim_core.metrics import METRIC_NAMES
from sim_core.tune import (
    CONSTRAINT_FORMS,
    LOOP_DESCRIPTIONS,
    PARAM_FORMS,
    QUANTITIES,
    TuneResult,
    check_objective,
    parse_constraint,
    parse_param,
    tune,
)
from sim_core.tune.space import Scale

from .errors import CliError
from .scenario import scenario_from
from .tables import table, value
from .warmup import say_if_compiling

DEFAULT_BUDGET = 500
DESCRIPTION = """\
    Search the --param ranges of one lane (--lane) for the lowest --objective under the --constraint
    limits, in batches of candidates run through the batch engine (differential evolution, then CMA-ES about
    the best). A candidate that meets every constraint always beats one that does not; when none does, the
    result is the one that misses them least, reported as infeasible."""


def add_common(p: argparse.ArgumentParser) -> None:
    """The options ``pm1r tune`` and ``pm1r compare`` share: the scenario, the objective and the constraints."""
    p.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                   help=f"base scenario (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field of the base scenario (repeatable), as for pm1r run")
    p.add_argument("--duration", type=float, metavar="S", help="simulated horizon of every candidate [s]")
    p.add_argument("--objective", default="iae", metavar="METRIC",
                   help=f"run metric to minimise (default iae): {', '.join(METRIC_NAMES)}")
    p.add_argument("--constraint", dest="constraints", action="append", default=[], metavar="'Q<V'",
                   help="a limit (repeatable) on a run metric or a loop figure, e.g. 'tv_u<50', 'phase_margin_deg>45'")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="N",
                   help=f"candidate runs in all (default {DEFAULT_BUDGET})")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="the search's seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(controller=None)


def epilog() -> str:
    loops = "; ".join(f"{k}: {v}" for k, v in LOOP_DESCRIPTIONS.items())
    return "\n".join(textwrap.fill(text, width=100, subsequent_indent="  ") for text in (
        f"--param: {PARAM_FORMS}; integer fields take the integers LO..HI.",
        f"--constraint: {CONSTRAINT_FORMS}. Quantities: the run metrics ({', '.join(METRIC_NAMES)}) and the "
        f"linearised loop's figures ({loops}). A loop constraint analyses every candidate (several times the "
        "cost of its run) and counts an unstable linearised loop as violated.",
        "Exit codes: 0 done (also when no candidate met the constraints: see 'feasible'), 2 a bad option, "
        "range, constraint or scenario.",
    ))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.epilog = epilog()
    add_common(p)
    p.add_argument("--lane", required=True, metavar="NAME", help="the lane to tune, e.g. adrc")
    p.add_argument("--param", dest="params", action="append", default=[], metavar="PATH=LO:HI",
                   help="a searched field and its range (repeatable), e.g. lanes.adrc.omega=50:1500")
    p.add_argument("--dask", default=os.environ.get("PM1R_DASK_ADDRESS") or None, metavar="ADDRESS",
                   help="run each batch on the Dask scheduler at ADDRESS (tcp://host:8786), a part per worker "
                        "(default $PM1R_DASK_ADDRESS; else here): the same best as here")


def check_budget(budget: int) -> None:
    if budget < 1:
        raise sim_core.ScenarioError(f"--budget {budget}: must be >= 1 (candidate runs)")


def parsed_params(texts: list[str]) -> tuple[dict[str, tuple[float, float]], dict[str, Scale]]:
    """--param texts as ranges and explicit scales (path -> ...)."""
    if not texts:
        raise sim_core.ScenarioError(f"--param: give at least one, {PARAM_FORMS}")
    ranges: dict[str, tuple[float, float]] = {}
    scales: dict[str, Scale] = {}
    for text in texts:
        path, lo, hi, scale = parse_param(text)
        if path in ranges:
            raise sim_core.ScenarioError(f"--param {text!r}: {path} is searched twice")
        ranges[path] = (lo, hi)
        if scale is not None:
            scales[path] = scale
    return ranges, scales


def summary(result: TuneResult, seconds: float) -> str:
    """The result as plain text: the best values, then its metrics and loop figures."""
    verdict = "meets every constraint" if result.feasible else \
        f"INFEASIBLE: no candidate met the constraints; the least violating (total relative violation " \
        f"{result.violation:.3g}) is shown"
    cons = ", ".join(str(c) for c in result.constraints) or "none"
    lines = [f"{result.scenario.name}: lane {result.lane}, {result.objective} minimised, constraints: {cons}",
             f"{result.evaluations} of {result.budget} runs in {seconds:.2f} s (seed {result.seed}); {verdict}",
             table(["field", "best"], [[k, value(v) + ("  (an end of its range: the optimum may lie beyond)"
                                                     if k in result.at_bound else "")]
                                       for k, v in result.best.items()]), ""]
    rows = [[k, f"{v:.4g}", QUANTITIES[k]] for k, v in result.metrics.items()]
    lines.append(table(["quantity", "value", "unit"], rows))
    return "\n".join(lines)


def command(args: argparse.Namespace) -> int:
    check_objective(args.objective)
    check_budget(args.budget)
    constraints = [parse_constraint(text) for text in args.constraints]
    ranges, scales = parsed_params(args.params)
    base = scenario_from(args)
    say_if_compiling()
    t0 = time.perf_counter()
    if args.dask:
        from server.workers.sweep_backends import DaskRunner, SweepFailed

        try:
            with DaskRunner(args.dask) as runner:
                result = tune(base, args.lane, ranges, args.objective, constraints, args.budget, args.seed, scales,
                              runner=runner)
        except SweepFailed as exc:
            raise CliError(f"--dask {args.dask}: {exc}") from None
    else:
        result = tune(base, args.lane, ranges, args.objective, constraints, args.budget, args.seed, scales)
    elapsed = time.perf_counter() - t0
    if args.json:
        sys.stdout.write(json.dumps(result_json(result)) + "\n")
    else:
        sys.stdout.write(summary(result, elapsed) + "\n")
    return 0
