"""``pm1r``: run a scenario, reproduce the paper's comparison, list the presets.

    pm1r run --preset C2 --set lanes.adrc.omega=200 --duration 5 --csv c2.csv
    pm1r reproduce --out results/          (report.md, the paper's figures, CSV and recordings)
    pm1r presets
    pm1r sweep --preset C3 --axis lanes.adrc.omega=50:600:12 --axis lanes.adrc.n_ext=1,2,3 --out sweep.parquet
    pm1r analyze --preset C3 --omega 0.1:1000:400 --csv c3.csv --plot c3.png
    pm1r serve --port 8000 --data-dir ./data
    pm1r lessons check wrong-beta --solution

Exit codes: 0 success, 1 an output file could not be written or an optional dependency is missing, 2 a bad
command line or scenario (the message names the field, its value and its allowed range).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import secrets
import sys
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # imported where used: `import sim_core` loads numba, which `pm1r --help` does not need
    import sim_core
    from sim_core import paper

TABLE_METRICS = ("iae", "iae_true", "ise", "itae", "max_e", "tv_u", "sat_frac", "energy")
INDEX_LABEL = {"iae": "IAE", "ise": "ISE", "iae_true": "IAE_true"}


class CliError(Exception):
    """An error outside the scenario (a file that cannot be written, pyarrow missing): exit code 1."""


# --------------------------------------------------------------------------------------------- parser


# what `pm1r --help` lists, in its order; shared by the full parser and the one that lists the commands only
COMMAND_HELP = {
    "run": "simulate one scenario and print its metrics",
    "reproduce": "run the paper's cases C1-C3 and check its claims",
    "presets": "list the preset scenarios",
    "warmup": "compile the simulation kernels now (make run and make test do, after installing)",
    "serve": "start the REST/WebSocket server",
    "sweep": "run a parameter sweep / Monte Carlo study and tabulate the metrics",
    "lessons": "list, show and check the guided lessons",
    "analyze": "frequency responses, margins and poles of the linearised loops",
}


def _top(version: str) -> tuple[argparse.ArgumentParser, Any]:
    top = argparse.ArgumentParser(
        prog="pm1r", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulate the PM1R testbed (DC motor, 1:21 gear, unbalanced link) under ADRC and MFC.",
        epilog="Run 'pm1r COMMAND --help' for the options of a command.",
    )
    top.add_argument("--version", action="version", version=f"pm1r {version}")
    return top, top.add_subparsers(dest="command", required=True, metavar="COMMAND")


def _commands_parser() -> argparse.ArgumentParser:
    """The top level alone (the commands and their one-line help): what `pm1r` and `pm1r --help` show, built
    without importing the simulator."""
    top, sub = _top("")
    for name, text in COMMAND_HELP.items():
        sub.add_parser(name, help=text)
    return top


def _parser() -> argparse.ArgumentParser:
    import sim_core

    from . import analyze, lessons, sweep

    fmt = argparse.RawDescriptionHelpFormatter
    top, sub = _top(sim_core.__version__)
    run = sub.add_parser(
        "run", formatter_class=fmt, help=COMMAND_HELP["run"],
        description="Simulate one preset, changed by --controller/--set/--duration, and print each lane's metrics.",
        epilog=textwrap.dedent("""\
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
            energy [J]."""),
    )
    run.add_argument("--preset", default=sim_core.DEFAULT_PRESET, metavar="NAME",
                     help=f"scenario to start from (default {sim_core.DEFAULT_PRESET}; list: pm1r presets)")
    run.add_argument("--controller", metavar="LIST",
                     help="comma-separated lanes to keep, e.g. adrc,mfc; a name that is not a lane of the preset "
                          "adds a lane with that controller's defaults (adrc, mfc or pd)")
    run.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                     help="override a scenario field by dotted path, in the field's unit (repeatable); VALUE is JSON "
                          "(number, true/false, null, object) or a plain string")
    run.add_argument("--duration", type=float, metavar="S", help="simulated horizon [s] (same as --set duration=S)")
    run.add_argument("--csv", type=Path, metavar="FILE",
                     help="write the signals, one row per lane and sample: lane, t [s], q_ref, q, y, e [rad], "
                          "u [V], d_hat, d_true [rad/s^2], qm [rad], dqm [rad/s], ...")
    run.add_argument("--parquet", type=Path, metavar="FILE",
                     help="write the same table as Parquet (needs pyarrow: pip install 'pm1r[parquet]')")
    run.add_argument("--rrd", type=Path, metavar="FILE",
                     help="write a Rerun recording (every lane, the arm, a ready layout): open with `rerun FILE`")
    run.add_argument("--json", action="store_true", help="print metrics, lane status and scenario as JSON")

    rep = sub.add_parser(
        "reproduce", formatter_class=fmt, help=COMMAND_HELP["reproduce"],
        description=textwrap.dedent("""\
            Run the paper's cases C1-C3 with the link angle as output (as printed) and with the motor angle as
            output (C1-motor .. C3-motor), plus each C3 case again with a 5-state ESO (lanes.adrc.n_ext=3).
            Prints this project's IAE [rad s] and ISE [V^2 s] beside the paper's Table II (reported values,
            not targets), then whether each of the paper's qualitative claims holds for each reading."""),
    )
    rep.add_argument("--json", action="store_true", help="print cases, Table II and claims as JSON")
    rep.add_argument("--out", type=Path, metavar="DIR",
                     help="also write DIR/report.md (settings, Table II beside the paper's, the claims, the "
                          "figures), the paper's Figs. 4-9 redrawn as DIR/fig4.png .. fig9.png (link reading) and "
                          "fig4-motor.png .. (motor reading), DIR/disturbance-<case>.png, DIR/reproduce.json, and "
                          "DIR/<case>.csv and DIR/<case>.rrd (signals and a Rerun recording of each case, both "
                          "lanes in each)")
    rep.add_argument("--report-only", action="store_true",
                     help="with --out: write only report.md and its figures (no JSON, CSV or recordings)")

    sub.add_parser("presets", help=COMMAND_HELP["presets"], description="List the preset scenarios.")
    sub.add_parser("warmup", help=COMMAND_HELP["warmup"],
                   description="Compile the simulation kernels, or load them from numba's cache, so that the first "
                               "run, live run or sweep starts at once; says how long it took.")

    srv = sub.add_parser(
        "serve", formatter_class=fmt, help=COMMAND_HELP["serve"],
        description=textwrap.dedent("""\
            Start the pm1r server (FastAPI under uvicorn): batch and live runs in worker processes, live changes,
            WebSocket streams, and a store of every finished run. Every option is also an environment variable
            (PM1R_HOST, PM1R_PORT, PM1R_DATA_DIR, PM1R_WORKERS; PM1R_WEB_DIR, PM1R_API_TOKEN, PM1R_CORS_ORIGINS and
            the limits PM1R_MAX_LIVE_RUNS, PM1R_MAX_QUEUED_BATCH, PM1R_MAX_LANES, PM1R_MAX_DURATION,
            PM1R_MAX_SAMPLES, PM1R_MAX_BODY_BYTES).
            API docs at /docs once it runs."""),
    )
    srv.add_argument("--host", metavar="ADDR", help="address to bind (default 127.0.0.1: this machine only)")
    srv.add_argument("--port", type=int, metavar="PORT", help="TCP port (default 8000)")
    srv.add_argument("--data-dir", type=Path, metavar="PATH",
                     help="where runs are kept (default $XDG_DATA_HOME/pm1r or ~/.local/share/pm1r)")
    srv.add_argument("--workers", type=int, metavar="N", help="processes in the batch pool")
    srv.add_argument("--rerun", action="store_true",
                     help="also start the Rerun viewer that ships with rerun-sdk, on 127.0.0.1 only: a gRPC proxy "
                          "(--rerun-port, default 9876) that live runs stream to, and its web viewer "
                          "(--rerun-web-port, default 9090); stopped with the server")
    srv.add_argument("--rerun-port", type=int, metavar="PORT", help="the bundled viewer's gRPC port (9876)")
    srv.add_argument("--rerun-web-port", type=int, metavar="PORT", help="the bundled web viewer's port (9090)")
    srv.add_argument("--rerun-url", metavar="URL",
                     help="a Rerun viewer or gRPC proxy live runs also stream to, e.g. "
                          "rerun+http://127.0.0.1:9876/proxy (PM1R_RERUN_URL); a viewer that is down never blocks "
                          "or fails a run")
    srv.add_argument("--dask", metavar="ADDRESS",
                     help="run sweeps on this Dask scheduler, e.g. tcp://scheduler:8786 (PM1R_DASK_ADDRESS); "
                          "by default on a local process pool")

    sweep.add_parser(sub, fmt)
    lessons.add_parser(sub, fmt)
    analyze.add_parser(sub, fmt)
    return top


# ------------------------------------------------------------------------------------------ formatting


def _num(x: float) -> float | None:
    """A JSON-safe float: None for nan/inf."""
    return x if math.isfinite(x) else None


def _status(lane: sim_core.LaneResult) -> str:
    return "completed" if lane.diverged_at is None else f"diverged at t={lane.diverged_at:g} s"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]], left: int = 1) -> str:
    """A plain text table: the first ``left`` columns left-aligned, the others right-aligned."""
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    lines = []
    for row in (header, *rows):
        cells = [c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def _metrics_table(result: sim_core.Result) -> str:
    import sim_core

    header = ["lane", *(f"{m} [{sim_core.UNITS[m]}]" for m in TABLE_METRICS), "status"]
    rows = [[name, *(f"{lane.metrics[m]:.4g}" for m in TABLE_METRICS), _status(lane)]
            for name, lane in result.lanes.items()]
    return _table(header, rows)


def _run_data(result: sim_core.Result) -> dict[str, Any]:
    lanes = {
        name: {**{k: _num(v) for k, v in lane.metrics.items()}, "status": lane.status,
               "diverged_at": lane.diverged_at}
        for name, lane in result.lanes.items()
    }
    return {"lanes": lanes, "scenario": result.scenario.to_data()}


# ----------------------------------------------------------------------------------------------- files


def write_csv(result: sim_core.Result, path: Path) -> int:
    """Tidy long format (``Result.to_columns``), floats at repr precision; returns the number of rows."""
    cols = result.to_columns()
    names = ["lane", "t", *(k for k in cols if k not in ("lane", "t"))]
    columns = [cols[k].tolist() for k in names]
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        writer.writerows(zip(*columns, strict=True))
    return len(columns[0]) if columns else 0


def write_parquet(result: sim_core.Result, path: Path) -> int:
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise CliError("--parquet needs pyarrow: pip install 'pm1r[parquet]' (or pyarrow)") from None
    table = result.to_arrow()
    table = table.select(["lane", "t", *(k for k in table.column_names if k not in ("lane", "t"))])
    pq.write_table(table, str(path))
    return int(table.num_rows)


def write_rrd(result: sim_core.Result, path: Path) -> None:
    """A Rerun recording of the whole result; its recording id is new for every file."""
    from ..rerun_sink import write_recording

    write_recording(result, path, secrets.token_hex(8))


def write_json(data: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


def _write(what: str, path: Path, fn: Callable[..., int | None], *args: Any) -> None:
    """``fn(*args, path)`` into a temporary file beside ``path`` (its suffix kept, for writers that go by it),
    renamed into place once whole: an error or a Ctrl-C leaves no half-written file."""
    from ..store import write_then_rename

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        rows = write_then_rename(path, path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}"),
                                 lambda tmp: fn(*args, tmp))
    except OSError as exc:
        raise CliError(f"cannot write {what} {path}: {exc.strerror or exc}") from None
    print(f"wrote {path}" + (f" ({rows} rows)" if rows is not None else ""), file=sys.stderr)


# -------------------------------------------------------------------------------------------- commands


def _lane_overrides(preset: str, controllers: str) -> dict[str, Any]:
    """--controller as overrides: remove the preset's lanes not listed, add listed ones it lacks."""
    import sim_core

    wanted = [c.strip() for c in controllers.split(",") if c.strip()]
    if not wanted:
        raise sim_core.ScenarioError(f"--controller {controllers!r}: list at least one lane, e.g. adrc,mfc")
    lanes = sim_core.preset(preset).lanes
    out: dict[str, Any] = {f"lanes.{name}": None for name in lanes if name not in wanted}
    out.update({f"lanes.{name}": {"controller": name} for name in wanted if name not in lanes})
    return out


def _scenario(args: argparse.Namespace) -> sim_core.Scenario:
    """The preset; then --controller; then --set and --duration (which see the added lanes' defaults)."""
    import sim_core
    from sim_core._overrides import parse_assignment

    lanes = _lane_overrides(args.preset, args.controller) if args.controller is not None else None
    scenario = sim_core.preset(args.preset, overrides=lanes)
    overrides = dict(parse_assignment(text) for text in args.sets)
    if args.duration is not None:
        overrides["duration"] = args.duration
    return sim_core.with_overrides(scenario, overrides) if overrides else scenario


def say_if_compiling() -> None:
    """A line on stderr before the long wait of a first run after an install: the kernels are not in numba's
    cache yet (asked of the cache itself; nothing is said when it cannot tell)."""
    from sim_core.warmup import kernels_cached

    if kernels_cached() is False:
        print("pm1r: compiling the simulation kernels first (once after an install or an upgrade; "
              "`pm1r warmup` does it ahead) ...", file=sys.stderr, flush=True)


def cmd_run(args: argparse.Namespace) -> int:
    import sim_core

    say_if_compiling()
    result = sim_core.simulate(_scenario(args))
    if args.csv is not None:
        _write("CSV", args.csv, write_csv, result)
    if args.parquet is not None:
        _write("Parquet", args.parquet, write_parquet, result)
    if args.rrd is not None:
        _write("recording", args.rrd, write_rrd, result)
    if args.json:
        print(json.dumps(_run_data(result), indent=2))
    else:
        sc = result.scenario
        print(f"{sc.name}: {sc.duration:g} s, ts = {sc.ts:g} s, {sc.solver}, {sc.n_samples} samples per lane")
        print(_metrics_table(result))
    return 0


def reproduce() -> tuple[dict[str, sim_core.Result], list[paper.Verdict]]:
    """Run every case of ``paper.CASES`` (and the extended re-runs) and check the claims."""
    import sim_core
    from sim_core import paper

    results = {name: sim_core.simulate(sim_core.preset(name)) for name in paper.CASES}
    extended = {name: sim_core.simulate(sim_core.preset(name, overrides=paper.EXTENDED_OVERRIDES))
                for name in paper.CASES if paper.needs_extended(name)}
    return results, paper.evaluate_all(results, extended)


def _reproduce_data(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict]) -> dict[str, Any]:
    from sim_core import paper

    cases = {
        name: {lane.controller: {k: _num(lane.metrics[k]) for k in ("iae", "ise", "iae_true")}
               for lane in result.lanes.values()}
        for name, result in results.items()
    }
    return {"cases": cases, "paper": paper.table_ii_data(), "claims": [v.to_data() for v in verdicts]}


def _reproduce_text(results: dict[str, sim_core.Result], verdicts: list[paper.Verdict]) -> str:
    import sim_core
    from sim_core import paper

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
        out.append(_table(["case", "index", "ADRC ours", "ADRC paper", "MFC ours", "MFC paper"], rows, left=2))
        for v in verdicts:
            if v.reading == reading:
                out.append(f"[{'holds' if v.holds else 'fails'}] {v.preset}: {v.claim} — {v.detail}")
        out.append("")
    n_hold = sum(v.holds for v in verdicts)
    out.append(f"{n_hold} of {len(verdicts)} claim checks hold. Paper values are Table II as reported, not targets.")
    return "\n".join(out)


MATPLOTLIB_HINT = ("pm1r reproduce --out draws its figures with matplotlib, which is missing: "
                   "pip install matplotlib (a dependency of pm1r)")


def cmd_reproduce(args: argparse.Namespace) -> int:
    import sim_core

    say_if_compiling()
    if args.report_only and args.out is None:
        raise sim_core.ScenarioError("--report-only: needs --out DIR, where the report and its figures go")
    if args.out is not None:  # fail before the runs, not after them
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise CliError(MATPLOTLIB_HINT) from None
    results, verdicts = reproduce()  # run once: the table, the claims, the files and the figures all use these
    data = _reproduce_data(results, verdicts)
    if args.out is not None:
        from .. import report

        data_files: list[tuple[str, str]] = []
        if not args.report_only:
            _write("JSON", args.out / "reproduce.json", write_json, data)
            data_files.append(("reproduce.json", "our indices, Table II and the claim checks (as `--json` prints)"))
            for name, result in results.items():
                _write("CSV", args.out / f"{name}.csv", write_csv, result)
                _write("recording", args.out / f"{name}.rrd", write_rrd, result)
                data_files += [(f"{name}.csv", f"{name}: every signal of both lanes, one row per lane and sample"),
                               (f"{name}.rrd", f"{name}: a Rerun recording of both lanes (`rerun {name}.rrd`)")]
        figure_list = report.figures(results) + report.frequency_figures(results)
        for spec in figure_list:
            _write("figure", args.out / spec.file, report.save_figure, report.draw(spec, results[spec.preset]))
        text = report.markdown(results, verdicts, figure_list, data_files)
        _write("report", args.out / "report.md", report.write_markdown, text)
    print(json.dumps(data, indent=2) if args.json else _reproduce_text(results, verdicts))
    return 0


def cmd_presets(args: argparse.Namespace) -> int:
    import sim_core

    width = max(len(name) for name in sim_core.PRESETS)
    for name in sim_core.PRESETS:
        sc = sim_core.preset(name)
        mark = " (default)" if name == sim_core.DEFAULT_PRESET else ""
        head = f"{name.ljust(width)}  {sc.duration:g} s, lanes {', '.join(sc.lanes)}{mark}"
        print(head)
        print(textwrap.fill(sc.description, width=100, initial_indent=" " * (width + 2),
                            subsequent_indent=" " * (width + 2)))
    return 0


def cmd_warmup(args: argparse.Namespace) -> int:
    import sim_core

    print("pm1r: compiling the simulation kernels (or loading them from numba's cache) ...", end=" ", flush=True)
    print(f"done in {sim_core.warm_up():.1f} s", flush=True)
    return 0


def _startup_message(host: str, port: int, token: bool) -> str:
    import sim_core

    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}"
    if host in ("127.0.0.1", "localhost", "::1"):
        where = "this machine only (use --host to share it)"
    else:
        where = f"every machine that can reach {host}" + ("" if token else
                                                         "; without PM1R_API_TOKEN anyone there can start runs")
    return f"pm1r {sim_core.__version__} serving {url} (API docs {url}/docs), reachable from {where}"


def cmd_serve(args: argparse.Namespace) -> int:
    import pydantic
    import uvicorn

    import sim_core
    from server.config import Settings
    from server.errors import StorageError
    from server.main import create_app
    from server.store import check_data_dir
    from server.web import dashboard_missing

    given = {"host": args.host, "port": args.port, "data_dir": args.data_dir, "workers": args.workers,
             "rerun_url": args.rerun_url, "rerun": args.rerun or None, "rerun_port": args.rerun_port,
             "rerun_web_port": args.rerun_web_port, "dask_address": args.dask}
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except pydantic.ValidationError as exc:
        raise sim_core.ScenarioError(
            "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())) from None
    try:
        check_data_dir(settings.data_dir)
    except StorageError as exc:
        raise CliError(f"{exc}; not starting (choose another with --data-dir or PM1R_DATA_DIR)") from None
    print(_startup_message(settings.host, settings.port, settings.api_token is not None), file=sys.stderr)
    print(f"runs are kept in {settings.data_dir}", file=sys.stderr)
    missing = dashboard_missing(settings.web_dir)
    if missing is not None:
        print(f"warning: {missing}", file=sys.stderr)
    if settings.rerun:
        print(f"Rerun web viewer at http://127.0.0.1:{settings.rerun_web_port} (live runs stream to its gRPC "
              f"proxy, 127.0.0.1:{settings.rerun_port})", file=sys.stderr)
    elif settings.rerun_url:
        print(f"live runs also stream to the Rerun viewer at {settings.rerun_url}", file=sys.stderr)
    if settings.dask_address:
        print(f"sweeps run on the Dask scheduler at {settings.dask_address}", file=sys.stderr)
    # zlib at its default level costs more CPU than the JSON encoding of a frame (4 ms against 2.3 ms for every
    # signal of three lanes) to save half its bytes: off unless asked for, the CPU is what a shared machine lacks
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="warning",
                ws_per_message_deflate=settings.ws_compression)
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep

    return sweep.cmd_sweep(args)


def cmd_lessons(args: argparse.Namespace) -> int:
    from . import lessons

    return lessons.cmd_lessons(args)


def cmd_analyze(args: argparse.Namespace) -> int:
    from . import analyze

    return analyze.cmd_analyze(args)


COMMANDS = {"run": cmd_run, "reproduce": cmd_reproduce, "presets": cmd_presets, "serve": cmd_serve,
            "sweep": cmd_sweep, "lessons": cmd_lessons, "analyze": cmd_analyze, "warmup": cmd_warmup}
assert set(COMMANDS) == set(COMMAND_HELP)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pm1r`` console script; returns the exit code."""
    given = sys.argv[1:] if argv is None else argv
    try:
        if not given or given[0] in ("-h", "--help"):  # the list of commands: no simulator to load for it
            _commands_parser().parse_args(given)
        args = _parser().parse_args(given)
    except SystemExit as exc:  # --help, --version, or an argparse usage error (already printed)
        return exc.code if isinstance(exc.code, int) else 2
    import sim_core

    try:
        return COMMANDS[args.command](args)
    except sim_core.ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except (CliError, sim_core.Pm1rError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C: no traceback (pm1r sweep stops at the first and keeps its runs)
        print("\ninterrupted", file=sys.stderr)
        return 130

