"""``pm1r reproduce``: the paper's cases C1-C3 (both readings), Table II beside ours, the claims checked; with
``--out`` the report, its figures, JSON, CSV and recordings."""

from __future__ import annotations

import argparse
import json
import textwrap
from pathlib import Path
from typing import Any

import sim_core
from sim_core import paper

from .files import write, write_csv, write_json, write_rrd
from .tables import num, table
from .warmup import say_if_compiling

INDEX_LABEL = {"iae": "IAE", "ise": "ISE", "iae_true": "IAE_true"}
DESCRIPTION = """\
    Run the paper's cases C1-C3 with the link angle as output (as printed) and with the motor angle as
    output (C1-motor .. C3-motor), plus each C3 case again with a 5-state ESO (lanes.adrc.n_ext=3).
    Prints this project's IAE [rad s] and ISE [V^2 s] beside the paper's Table II (reported values,
    not targets), then whether each of the paper's qualitative claims holds for each reading."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.add_argument("--json", action="store_true", help="print cases, Table II and claims as JSON")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="also write DIR/report.md (settings, Table II beside the paper's, the claims, the "
                        "figures), the paper's Figs. 4-9 redrawn as DIR/fig4.png .. fig9.png (link reading) and "
                        "fig4-motor.png .. (motor reading), DIR/disturbance-<case>.png, DIR/reproduce.json, and "
                        "DIR/<case>.csv and DIR/<case>.rrd (signals and a Rerun recording of each case, both "
                        "lanes in each)")
    p.add_argument("--report-only", action="store_true",
                   help="with --out: write only report.md and its figures (no JSON, CSV or recordings)")
    p.add_argument("--best", action="store_true",
                   help="also tune both lanes of each case within the effort the paper's gains spent and check "
                        "the claims again: the section 'both at their best'")
    p.add_argument("--best-budget", type=int, default=500, metavar="N",
                   help="with --best: candidate runs per lane and case (default 500)")


def reproduce() -> tuple[dict[str, sim_core.Result], list[paper.Verdict]]:
    """Run every case of ``paper.CASES`` (and the extended re-runs) and check the claims."""
    results = {name: sim_core.simulate(sim_core.preset(name)) for name in paper.CASES}
    extended = {name: sim_core.simulate(sim_core.preset(name, overrides=paper.EXTENDED_OVERRIDES))
                for name in paper.CASES if paper.needs_extended(name)}
    return results, paper.evaluate_all(results, extended)


def reproduce_data(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict]) -> dict[str, Any]:
    """What ``--json`` prints and ``reproduce.json`` holds: our indices, Table II and the claim checks."""
    cases = {
        name: {lane.controller: {k: num(lane.metrics[k]) for k in ("iae", "ise", "iae_true")}
               for lane in result.lanes.values()}
        for name, result in results.items()
    }
    return {"cases": cases, "paper": paper.table_ii_data(), "claims": [v.to_data() for v in verdicts]}


def reproduce_text(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict]) -> str:
    """Per reading, our indices beside Table II's and the claims that hold or fail."""
    out = []
    for reading, cases in paper.READINGS.items():
        names = [name for name in cases if name in results]
        if not names:
            continue
        out.append(f"== {reading} reading: {paper.READING_TEXT[reading]}")
        rows = []
        for name in names:
            lanes = {lane.controller: lane for lane in results[name].lanes.values()}
            ref = paper.TABLE_II[paper.PAPER_CASE[name]]
            for key in ("iae", "ise", "iae_true"):
                cells = [name if key == "iae" else "", f"{INDEX_LABEL[key]} [{sim_core.UNITS[key]}]"]
                for ctrl in ("adrc", "mfc"):
                    cells.append(f"{lanes[ctrl].metrics[key]:.4g}")
                    cells.append(f"{ref[ctrl][key]:g}" if key in ref[ctrl] else "-")
                rows.append(cells)
        out.append(table(["case", "index", "ADRC ours", "ADRC paper", "MFC ours", "MFC paper"], rows, left=2))
        for v in verdicts:
            if v.reading == reading:
                out.append(f"[{'holds' if v.holds else 'fails'}] {v.preset}: {v.claim} — {v.detail}")
        out.append("")
    n_hold = sum(v.holds for v in verdicts)
    out.append(f"{n_hold} of {len(verdicts)} claim checks hold. Paper values are Table II as reported, not targets.")
    return "\n".join(out)


def write_report(out: Path, results: dict[str, sim_core.Result], verdicts: list[paper.Verdict],
                 data: dict[str, Any], report_only: bool, extra: str = "") -> None:
    """``--out``: the report and its figures, and (unless ``report_only``) the JSON, CSV and recordings."""
    from . import report

    data_files: list[tuple[str, str]] = []
    if not report_only:
        write("JSON", out / "reproduce.json", write_json, data)
        data_files.append(("reproduce.json", "our indices, Table II and the claim checks (as `--json` prints)"))
        for name, result in results.items():
            write("CSV", out / f"{name}.csv", write_csv, result)
            write("recording", out / f"{name}.rrd", write_rrd, result)
            data_files += [(f"{name}.csv", f"{name}: every signal of both lanes, one row per lane and sample"),
                           (f"{name}.rrd", f"{name}: a Rerun recording of both lanes (`rerun {name}.rrd`)")]
    figure_list = report.figures(results) + report.frequency_figures(results)
    for spec in figure_list:
        write("figure", out / spec.file, report.save_figure, report.draw(spec, results[spec.preset]))
    text = report.markdown(results, verdicts, figure_list, data_files) + extra
    write("report", out / "report.md", report.write_markdown, text)


def command(args: argparse.Namespace) -> int:
    say_if_compiling()
    if args.report_only and args.out is None:
        raise sim_core.ScenarioError("--report-only: needs --out DIR, where the report and its figures go")
    if args.best_budget < 1:
        raise sim_core.ScenarioError(f"--best-budget {args.best_budget}: must be >= 1 (candidate runs)")
    results, verdicts = reproduce()  # run once: the table, the claims, the files and the figures all use these
    data = reproduce_data(results, verdicts)
    text, extra = reproduce_text(results, verdicts), ""
    if args.best:
        from . import best

        at_best, after = best.at_their_best(results, args.best_budget)
        data["best"] = best.best_data(at_best, after)
        text += "\n\n" + best.best_text(results, verdicts, at_best, after)
        extra = best.best_markdown(results, verdicts, at_best, after, args.best_budget)
    if args.out is not None:
        write_report(args.out, results, verdicts, data, args.report_only, extra)
    print(json.dumps(data, indent=2) if args.json else text)
    return 0
