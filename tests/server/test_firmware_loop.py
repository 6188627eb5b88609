"""Firmware in the loop: an exported lane's C code with its generated host main (``rig_main.c``), compiled with the
system's cc, drives ``pm1r rig --lockstep`` over UDP, and the voltages the rig applied (its ``--csv`` record) are
the simulation's within 1e-9 V; killed mid-run in real time, the rig's watchdog applies 0 V and says so."""

from __future__ import annotations

import csv
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from support import Rig, wait_for

import sim_core
from server.cli import main

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
TOL = 1e-9  # V and rad: the promise of docs/export.md, kept over the wire
WATCHDOG = 1  # the flag bit (docs/rig.md)


def _build(out: Path, preset: str, lane: str, *sets: str) -> Path:
    """Export ``lane`` with its host main and compile the two into ``out/rig_main``."""
    assert main(["export", "c", "--preset", preset, "--lane", lane, "--out", str(out), "--host-main", *sets]) == 0
    cc = shutil.which("cc")
    assert cc is not None, "no C compiler: the firmware-in-the-loop test needs the system's cc"
    exe = out / "rig_main"
    done = subprocess.run([cc, *CFLAGS, "-o", str(exe), str(out / "rig_main.c"), str(out / f"pm1r_{lane}.c"), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, f"cc failed:\n{done.stderr}"
    return exe


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _column(rows: list[dict[str, str]], key: str) -> np.ndarray:
    return np.array([float(r[key]) for r in rows])


def _host_port(rig: Rig) -> list[str]:
    return rig.address.removeprefix("udp://").rsplit(":", 1)


def _ended(rig: Rig) -> int:
    return sum(line.startswith("session with ") for line in rig.lines)


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Rig, Path]]:
    record = tmp_path_factory.mktemp("rig") / "rig.csv"
    rig = Rig("--udp", "127.0.0.1:0", "--preset", "C1", "--lockstep", "--timeout", "2", "--csv", str(record))
    yield rig, record
    rig.close()


@pytest.mark.parametrize(("lane", "sets"), [
    ("adrc", []),
    ("mfc", []),
    ("mfc", ["--set", "lanes.mfc.derivative=algebraic", "--set", "lanes.mfc.window=10"]),
], ids=["adrc", "mfc", "mfc-algebraic"])
def test_the_compiled_lane_drives_the_lockstep_rig_as_the_simulation(
        lockstep: tuple[Rig, Path], tmp_path: Path, lane: str, sets: list[str]) -> None:
    rig, record = lockstep
    exe = _build(tmp_path, "C1", lane, "--duration", "1", *sets)
    before = _ended(rig)
    done = subprocess.run([str(exe), *_host_port(rig)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0, done.stderr
    assert f"pm1r_{lane} against the rig at {rig.address}: 1000 of 1000 samples answered" in done.stdout
    assert "0 lost, 0 garbage" in done.stdout and "0 deadline misses (0 V), 0 clamped" in done.stdout
    wait_for(lambda: _ended(rig) > before, "the rig to end the session")  # then its rows are written
    rows = _rows(record)
    session = max(int(r["session"]) for r in rows)
    rows = [r for r in rows if int(r["session"]) == session]
    assert [int(r["k"]) for r in rows] == list(range(1000))
    with (tmp_path / "golden.csv").open() as fh:
        golden = list(csv.DictReader(fh))
    overrides: dict[str, object] = {"duration": 1.0}
    if sets:
        overrides |= {"lanes.mfc.derivative": "algebraic", "lanes.mfc.window": 10}
    sim = sim_core.simulate(sim_core.preset("C1", overrides)).lanes[lane].signals
    assert sim is not None
    u_rig, y_rig = _column(rows, "u"), _column(rows, "y")
    # what the rig applied is the voltage of golden.csv and of the simulation, and so is what it measured
    np.testing.assert_allclose(u_rig, _column(golden, "u"), rtol=0, atol=TOL)
    np.testing.assert_allclose(u_rig, sim["u"], rtol=0, atol=TOL)
    np.testing.assert_allclose(y_rig, sim["y"], rtol=0, atol=TOL)
    np.testing.assert_array_equal(_column(rows, "t"), sim["t"])
    assert np.all(_column(rows, "flags") == 0)
    assert np.abs(sim["u"]).max() == 12.0  # the law's saturation was exercised, in C as in the simulation


def test_the_rig_s_watchdog_applies_0_V_when_the_firmware_is_killed_mid_run(tmp_path: Path) -> None:
    sets = ["--set", "ts=0.01", "--set", "lanes.adrc.omega=100"]
    exe = _build(tmp_path, "C1", "adrc", *sets)
    record = tmp_path / "rig.csv"
    rig = Rig("--udp", "127.0.0.1:0", "--preset", "C1", *sets, "--timeout", "0.5", "--csv", str(record))
    try:
        prog = subprocess.Popen([str(exe), *_host_port(rig), "--samples", "100000"], stdout=subprocess.PIPE,
                                text=True)
        assert prog.stdout is not None
        assert prog.stdout.readline().startswith("session open with ")
        started = time.monotonic()
        wait_for(lambda: time.monotonic() - started > 0.2, "the firmware to run for 0.2 s")  # some periods
        prog.send_signal(signal.SIGKILL)
        assert prog.wait(10) == -signal.SIGKILL
        prog.stdout.close()
        wait_for(lambda: _ended(rig) > 0, "the rig to end the session", timeout=20)
    finally:
        rig.close()
    ended = next(line for line in rig.lines if line.startswith("session with "))
    assert "no answer in time for 0.5 s" in ended
    rows = _rows(record)
    flags = _column(rows, "flags").astype(int)
    u = _column(rows, "u")
    answered = np.flatnonzero((flags & WATCHDOG) == 0)
    assert answered.size >= 1 and np.all(u[answered] != 0.0)  # C1's reference: the law is never at 0 V
    silent = slice(answered[-1] + 1, None)  # after the last answer in time: the program is dead
    assert np.all(flags[silent] & WATCHDOG) and np.all(u[silent] == 0.0)
    assert len(u[silent]) >= 40  # 0.5 s of 10 ms periods before the rig gives up
    misses = int(ended.split(" deadline misses")[0].rsplit(" ", 1)[1])
    assert misses >= len(u[silent])  # the rig's count: these, and any answer that came too late before


def test_the_firmware_says_why_when_the_rig_refuses_or_is_not_there(lockstep: tuple[Rig, Path],
                                                                    tmp_path: Path) -> None:
    rig, _record = lockstep
    exe = _build(tmp_path, "C1", "adrc", "--duration", "0.1", "--set", "ts=0.002")
    done = subprocess.run([str(exe), *_host_port(rig)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 1
    assert (f"error: the rig at {rig.address} refused: this rig samples at ts = 0.001 s, the controller at "
            "0.002 s") in done.stderr
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]  # free once closed
    done = subprocess.run([str(exe), "127.0.0.1", str(port)], capture_output=True, text=True, timeout=30)
    assert done.returncode == 1 and f"nothing listens at udp://127.0.0.1:{port}" in done.stderr
    done = subprocess.run([str(exe), "127.0.0.1", str(port), "--samples", "0"], capture_output=True, text=True)
    assert done.returncode == 2 and "--samples 0: allowed 1 <= N <= 2147483647" in done.stderr
