"""``pm1r sweep`` end to end on small sweeps (``main([...])`` in-process): files, summary, progress, errors; and
Ctrl-C at a terminal (a real process group and real signals)."""

from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from support import wait_for

import sim_core
from server.cli import main
from sim_core import METRICS
from sim_core.axes import parse_axis
from sim_core.monte_carlo import parse_monte_carlo
from sim_core.sweep import Sweep

SMALL = ["sweep", "--preset", "C3", "--duration", "0.2", "--workers", "0"]  # in this process: no pool to start
METRIC_NAMES = [m.name for m in METRICS]


def test_a_small_sweep_runs_in_this_process_unless_workers_are_asked_for(capsys: pytest.CaptureFixture[str]
                                                                          ) -> None:
    argv = ["sweep", "--preset", "C3", "--duration", "0.2", "--axis", "lanes.adrc.omega=100:300:3"]
    assert main(argv) == 0
    assert "sweep: 3 runs (3 configuration(s) x 1 sample(s)) of 0.2 s, 2 lane(s) each, on this process" \
        in capsys.readouterr().err
    assert main([*argv, "--workers", "1"]) == 0
    assert "on 1 local process(es)" in capsys.readouterr().err


def test_sweep_writes_parquet_csv_and_prints_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out, csv_path = tmp_path / "sub" / "sweep.parquet", tmp_path / "sweep.csv"
    argv = [*SMALL, "--axis", "lanes.adrc.omega=100:300:3", "--axis", "lanes.adrc.n_ext=1,2",
            "--set", "lanes.mfc.kp=5", "--out", str(out), "--csv", str(csv_path), "--chunk", "4"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    table = pq.read_table(out)
    assert table.num_rows == 6
    expected = ["run", "lanes.adrc.omega", "lanes.adrc.n_ext"]
    for lane in ("adrc", "mfc"):
        expected += [f"{lane}.{m}" for m in METRIC_NAMES] + [f"{lane}.status", f"{lane}.diverged_at"]
    assert table.column_names == expected
    assert table.column("lanes.adrc.omega").to_pylist() == [100, 100, 200, 200, 300, 300]
    assert table.column("lanes.adrc.n_ext").to_pylist() == [1, 2] * 3
    assert set(table.column("adrc.status").to_pylist()) == {"completed"}
    with csv_path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == expected and len(rows) == 7
    assert float(rows[1][expected.index("adrc.iae")]) == table.column("adrc.iae")[0].as_py()
    # the summary: best and worst ADRC configuration (its own table row), MFC the same everywhere
    iae = table.column("adrc.iae").to_pylist()
    best, worst = iae.index(min(iae)), iae.index(max(iae))
    lines = captured.out.splitlines()
    assert lines[0].startswith("C3: 6 configuration(s) x 1 sample(s) = 6 runs of 0.2 s; iae [rad s]")
    assert lines[1].split()[:3] == ["adrc", "best", f"{min(iae):.4g}"] and f"(run {best})" in lines[1]
    assert lines[2].split()[:2] == ["worst", f"{max(iae):.4g}"] and f"(run {worst})" in lines[2]
    assert "failed in 0 of 6" in lines[2]
    assert lines[3].split()[:2] == ["mfc", "all"]
    # progress after each chunk, then the files
    assert "sweep: 4/6 runs" in captured.err and "sweep: 6/6 runs (100%)" in captured.err
    assert "runs/s" in captured.err and "left" in captured.err and "on this process" in captured.err
    assert f"wrote {out} (6 rows)" in captured.err


def test_monte_carlo_from_the_command_line_is_seeded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def sweep(seed: str, name: str) -> list[float]:
        path = tmp_path / name
        assert main([*SMALL, "--axis", "lanes.adrc.omega=100,200", "--monte-carlo", "plant.J=rel:0.3",
                     "--monte-carlo", "plant.f_c=normal:rel:0.5", "--samples", "3", "--seed", seed,
                     "--metric", "ise", "--out", str(path)]) == 0
        table = pq.read_table(path)
        assert table.num_rows == 6
        assert table.column_names[:5] == ["run", "lanes.adrc.omega", "sample", "plant.J", "plant.f_c"]
        values: list[float] = table.column("plant.J").to_pylist()
        assert values[:3] == values[3:]
        return values

    a, b, c = sweep("1", "a.parquet"), sweep("1", "b.parquet"), sweep("2", "c.parquet")
    assert a == b and a != c
    assert "ise [V^2 s], mean over the samples" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--axis", "lanes.adrc.omega=50:600"], "axis lanes.adrc.omega = '50:600': not a range"),
        (["--axis", "lanes.adrc.omgea=1,2"], "axis lanes.adrc.omgea = 1: "),
        (["--axis", "lanes.adrc.n_ext=1,7"], "axis lanes.adrc.n_ext = 7: "),
        (["--monte-carlo", "plant.J=rel"], "Monte Carlo plant.J = 'rel': not a spread"),
        (["--samples", "5"], "samples = 5: Monte Carlo samples need"),
        (["--metric", "nope"], "--metric 'nope': unknown"),
        # counted from the text, before anything is built (10^8 points, 10^12 runs)
        (["--axis", "lanes.adrc.omega=1:2:100000000"],
         "runs = 100000000 (100000000 configuration(s) x 1 sample(s)): allowed <= 10000000 (--max-runs)"),
        (["--axis", "lanes.adrc.omega=1:2:1000000", "--monte-carlo", "plant.J=rel:0.1", "--samples", "1000000"],
         "runs = 1000000000000 (1000000 configuration(s) x 1000000 sample(s)): allowed <= 10000000"),
        (["--axis", "lanes.adrc.omega=100:300:3", "--axis", "lanes.adrc.n_ext=1,2", "--max-runs", "5"],
         "runs = 6 (3 x 2 configuration(s) x 1 sample(s)): allowed <= 5 (--max-runs)"),
        (["--axis", "ts=0.001,0.002", "--axis", "solver=ode4,ode5", "--axis", "substeps=1,2", "--plot", "x.png"],
         "--plot: needs one axis (line plot) or two (heat map); this sweep has 3"),
    ],
)
def test_bad_sweeps_exit_2_naming_the_problem(args: list[str], needle: str, capsys: pytest.CaptureFixture[str]
                                               ) -> None:
    assert main([*SMALL, *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and "Traceback" not in err
    assert "sweep: " not in err  # refused before running anything


def test_plot_heat_map_and_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # matplotlib is a test dependency: this runs in CI
    heat, line = tmp_path / "heat.png", tmp_path / "line.png"
    assert main([*SMALL, "--axis", "lanes.adrc.omega=100:300:3", "--axis", "lanes.adrc.n_ext=1,2",
                 "--plot", str(heat)]) == 0
    assert main([*SMALL, "--axis", "lanes.adrc.omega=10:1000:3:log", "--set", "lanes.adrc.discretization=zoh",
                 "--monte-carlo", "plant.J=rel:0.2", "--samples", "2", "--plot", str(line)]) == 0
    for path in (heat, line):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {heat}" in capsys.readouterr().err


def test_invalid_draws_are_reported_not_fatal(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--preset", "C3", "--duration", "0.1", "--monte-carlo", "plant.J=normal:rel:3",
                 "--samples", "12"]) == 0
    captured = capsys.readouterr()
    assert "run(s) had an invalid scenario" in captured.err and "plant.J = -" in captured.err
    assert "no configuration completed (failed in 1 of 1)" in captured.out


def test_sweep_on_a_dask_cluster_writes_the_same_table(tmp_path: Path, dask_cluster: Any,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    argv = [*SMALL, "--axis", "lanes.adrc.omega=100:300:3", "--monte-carlo", "plant.J=rel:0.3", "--samples", "2"]
    assert main([*argv, "--out", str(tmp_path / "local.parquet")]) == 0
    assert main([*argv, "--dask", dask_cluster.scheduler_address, "--out", str(tmp_path / "dask.parquet")]) == 0
    err = capsys.readouterr().err
    assert f"on the Dask scheduler at {dask_cluster.scheduler_address}" in err and "sweep: 6/6 runs" in err
    local, dask = pq.read_table(tmp_path / "local.parquet"), pq.read_table(tmp_path / "dask.parquet")
    assert dask.schema == local.schema and dask.num_rows == 6
    assert dask.to_pandas().equals(local.to_pandas())  # every value identical (NaN where NaN)



CUT_AXES = ["--axis", "lanes.adrc.omega=100:600:40", "--axis", "lanes.adrc.n_ext=1,2,3",
            "--monte-carlo", "plant.J=rel:0.2", "--samples", "10"]  # 1200 runs


class Terminal:
    """``pm1r sweep`` in a process group of its own, as at a terminal, where Ctrl-C sends SIGINT to the whole
    group: the command and its worker processes."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "server.cli", "sweep", "--preset", "C3", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
        self.err: list[str] = []

    def until(self, pattern: str) -> None:
        """Read stderr up to a line that matches."""
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.err.append(line)
            if re.search(pattern, line):
                return
        raise AssertionError(f"no line like {pattern!r} in: {''.join(self.err)}")

    def ctrl_c(self) -> None:
        os.killpg(self.proc.pid, signal.SIGINT)

    def end(self) -> tuple[int, str, str]:
        """Exit code, stdout and stderr; and no process of the group is left (its workers are gone too)."""
        try:
            out, rest = self.proc.communicate(timeout=120)
        finally:
            self.proc.kill()
        wait_for(lambda: not _group_alive(self.proc.pid), "the sweep's worker processes to be gone", 30)
        return self.proc.returncode, out, "".join(self.err) + rest


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def test_ctrl_c_stops_the_sweep_and_keeps_the_runs_done(tmp_path: Path) -> None:
    """The first Ctrl-C stops after the chunks being simulated, writes the table of the runs done (the others
    'cancelled'), summarises them and exits 130."""
    out, plot = tmp_path / "cut.parquet", tmp_path / "cut.png"
    term = Terminal("--duration", "2", *CUT_AXES, "--workers", "1", "--chunk", "10", "--out", str(out),
                    "--plot", str(plot))
    term.until(r"^sweep: \d+/1200 runs")  # the first chunk is done, most are not
    term.ctrl_c()
    code, stdout, err = term.end()
    assert code == 130, err
    assert "sweep: stopping after the chunks being simulated" in err and "Traceback" not in err
    m = re.search(r"sweep: cancelled after (\d+) of 1200 runs", err)
    assert m is not None, err
    done = int(m.group(1))
    assert 0 < done < 1200 and f"wrote {out} (1200 rows)" in err and f"wrote {plot}" in err
    assert f"cancelled after {done} runs" in stdout.splitlines()[0]
    table = pq.read_table(out)
    status = table.column("adrc.status").to_pylist()
    assert len(status) == 1200 and sum(s != "cancelled" for s in status) == done
    assert status[0] == "completed"  # one worker: the chunks are done in order
    sweep = Sweep(sim_core.preset("C3", {"duration": 2}), (parse_axis("lanes.adrc.omega=100:600:40"),
                  parse_axis("lanes.adrc.n_ext=1,2,3")), parse_monte_carlo("plant.J=rel:0.2"), samples=10)
    want = sim_core.simulate(sweep.scenario(0)).lanes["adrc"].metrics["iae"]
    assert table.column("adrc.iae")[0].as_py() == pytest.approx(want, rel=1e-12)


def test_ctrl_c_while_the_workers_start_cancels_without_failing(tmp_path: Path) -> None:
    """A Ctrl-C that reaches the worker processes while they start (importing, for seconds) must not kill them:
    the sweep is cancelled, not failed, and says how far it got."""
    out = tmp_path / "early.parquet"
    term = Terminal("--duration", "2", *CUT_AXES, "--workers", "2", "--chunk", "10", "--out", str(out))
    term.until(r"^sweep: 1200 runs .* on 2 local process\(es\)")
    time.sleep(0.2)  # the processes are being started (each imports the kernels before its first chunk)
    term.ctrl_c()
    code, _, err = term.end()
    assert code == 130 and "Traceback" not in err and "sweep failed" not in err, err
    cut = re.search(r"sweep: cancelled after (\d+) of 1200 runs", err)
    if cut is None:  # no chunk had been taken yet
        assert "sweep: cancelled before any run was done" in err and "nothing written" in err, err
        assert not out.exists()
    else:
        assert pq.read_table(out).num_rows == 1200


def test_a_second_ctrl_c_quits_at_once_and_leaves_no_process(tmp_path: Path) -> None:
    out = tmp_path / "quit.parquet"
    term = Terminal("--duration", "20", *CUT_AXES, "--workers", "1", "--chunk", "200", "--out", str(out))
    term.until(r"^sweep: \d+/1200 runs")  # the next chunk takes about half a second
    term.ctrl_c()
    term.until("stopping after the chunks being simulated")
    for _ in range(4):  # the second quits; those after it change nothing, and break nothing on the way out
        term.ctrl_c()
        time.sleep(0.01)
    code, _, err = term.end()
    assert code == 130 and err.rstrip().endswith("interrupted") and "Traceback" not in err, err
    assert "Exception ignored" not in err and not list(tmp_path.iterdir())  # no file, whole or half-written


def test_a_second_ctrl_c_that_python_dropped_is_raised_again_and_not_printed(capsys: Any) -> None:
    """The second press's KeyboardInterrupt raised where Python drops it (a finaliser, a weakref callback: it
    prints "Exception ignored" and goes on) is remembered: ``check`` raises it again, and nothing is printed."""
    from server.cli.sweep import CtrlC
    from server.workers.sweep_backends import Control

    class Finalised:
        def __del__(self) -> None:
            ctrl_c._handler(signal.SIGINT, None)  # the second press, arriving in a finaliser

    previous = signal.getsignal(signal.SIGINT)
    try:
        with CtrlC(Control()) as ctrl_c:
            ctrl_c._handler(signal.SIGINT, None)  # the first press: cancels
            ctrl_c.check()  # nothing to raise yet
            Finalised()  # dropped at once: its KeyboardInterrupt is unraisable
            with pytest.raises(KeyboardInterrupt):
                ctrl_c.check()
    finally:
        signal.signal(signal.SIGINT, previous)
    err = capsys.readouterr().err
    assert "Exception ignored" not in err and "KeyboardInterrupt" not in err, err


def test_a_cancelled_sweeps_summary_and_plot_titles_say_what_is_not_done() -> None:
    from server.cli.sweep import summary
    from server.cli.sweep_plot import panel_title as _panel_title
    from sim_core.sweep import assemble, run_chunk

    sweep = Sweep(sim_core.preset("C3", {"duration": 0.2}), (parse_axis("lanes.adrc.omega=100:300:3"),
                  parse_axis("lanes.adrc.n_ext=1,2")))
    whole = assemble(sweep, [run_chunk(sweep, 0, 6)])
    cut = assemble(sweep, [run_chunk(sweep, 0, 2), run_chunk(sweep, 4, 5)], cancelled=True)  # runs 0, 1 and 4
    assert _panel_title(whole, "adrc", " (grey)") == "adrc (adrc)"
    assert _panel_title(cut, "adrc", " (grey)") == "adrc (adrc): 3 not done (grey)"
    lines = summary(cut, "iae").splitlines()
    assert lines[0].endswith("iae [rad s]; cancelled after 3 runs: ranked among the configurations done")
    iae = cut.column("adrc.iae")
    best = int(np.nanargmin(iae))
    assert lines[1].split()[:3] == ["adrc", "best", f"{iae[best]:.4g}"] and f"(run {best})" in lines[1]
    assert lines[2].endswith("failed in 0 of 6, not done in 3")
    assert "not done" not in summary(whole, "iae")
