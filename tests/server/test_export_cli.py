"""``pm1r export c``: every controller variant, exported, compiled with the system's cc and replayed through its own
check.c, gives the simulation's voltage within 1e-9 V in double precision; the float build within the tolerance
docs/export.md states over the paper's cases; golden.csv is ``pm1r run --csv``'s signals; bad input exits 2."""

from __future__ import annotations

import csv
import ctypes
import json
import re
import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from server.cli import main

CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
DOUBLE_TOL = 1e-9  # V: the promise (docs/export.md)
# V, the float build over the paper's cases C1-C3 (10 s): its inputs rounded to float, amplified by the laws
# (the backward differences by 4 / T_s^2 on y''): docs/export.md
FLOAT_TOL = {"adrc": 0.05, "mfc": 0.3}

VARIANTS: dict[str, dict[str, Any]] = {
    "adrc_e1": {"controller": "adrc", "discretization": "euler", "n_ext": 1},
    "adrc_e2": {"controller": "adrc", "discretization": "euler", "n_ext": 2},
    # five euler states at omega T_s = 0.3 amplify rounding a millionfold (docs/export.md): a gentler omega
    "adrc_e3": {"controller": "adrc", "discretization": "euler", "n_ext": 3, "omega": 100.0},
    "adrc_z1": {"controller": "adrc", "discretization": "zoh", "n_ext": 1},
    "adrc_z2": {"controller": "adrc", "discretization": "zoh", "n_ext": 2},
    "adrc_z3": {"controller": "adrc", "discretization": "zoh", "n_ext": 3},
    "mfc_diff": {"controller": "mfc", "derivative": "difference"},
    "mfc_alg": {"controller": "mfc", "derivative": "algebraic", "window": 10},
    "pd": {"controller": "pd", "derivative": "difference"},
    "pid": {"controller": "pd", "derivative": "algebraic", "window": 10, "ki": 20.0},
}
FAMILIES = ["C1", "C2", "C3", "C3-motor"]
DURATION = 1.0  # s: 1000 samples per case


def _cc() -> str:
    cc = shutil.which("cc")
    assert cc is not None, "no C compiler: the export's tests need the system's cc (make test installs gcc)"
    return cc


def _export(out: Path, preset: str, lane: str, *sets: str, duration: float | None = DURATION) -> None:
    argv = ["export", "c", "--preset", preset, "--lane", lane, "--out", str(out), *sets]
    assert main(argv + (["--duration", str(duration)] if duration is not None else [])) == 0


def _compile(d: Path, real: str, shared: bool = False) -> Path:
    source = next(d.glob("pm1r_*.c"))
    out = d / (f"lib_{real}.so" if shared else f"check_{real}")
    files = [str(source)] + ([] if shared else [str(d / "check.c")])
    extra = ["-shared", "-fPIC"] if shared else []
    done = subprocess.run([_cc(), *CFLAGS, *extra, f"-DPM1R_REAL={real}", "-o", str(out), *files, "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, f"cc failed on {source}:\n{done.stderr}"
    return out


def _replay(d: Path, real: str, tol: float) -> tuple[int, float]:
    done = subprocess.run([str(d / f"check_{real}"), str(d / "golden.csv"), repr(tol)], capture_output=True,
                          text=True)
    found = re.search(r"max \|u - u_golden\| = (\S+) V", done.stdout)
    assert found, done.stdout + done.stderr
    return done.returncode, float(found.group(1))


def _golden(d: Path) -> dict[str, np.ndarray]:
    with (d / "golden.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return {key: np.array([float(r[key]) for r in rows]) for key in rows[0]}


@dataclass
class Built:
    """An exported lane: its directory, its C prefix and its step in the double build (through ctypes)."""

    dir: Path
    ident: str
    lib: ctypes.CDLL

    def replay(self) -> float:
        """The largest |u - u_golden| [V] of the step fed golden.csv's inputs."""
        step = getattr(self.lib, f"{self.ident}_step")
        step.restype = ctypes.c_double
        step.argtypes = [ctypes.c_void_p] + [ctypes.c_double] * 4
        size = getattr(self.lib, f"{self.ident}_state_size")
        size.restype = ctypes.c_size_t
        state = ctypes.create_string_buffer(size())
        getattr(self.lib, f"{self.ident}_init")(state)
        g = _golden(self.dir)
        u = [step(state, y, r, dr, ddr) for y, r, dr, ddr in zip(g["y"], g["r"], g["dr"], g["ddr"], strict=True)]
        return float(np.max(np.abs(np.array(u) - g["u"])))


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Built]:
    """Every variant of every family exported (each a lane named after both) and compiled (double) into two shared
    libraries, one cc call each, side by side."""
    _cc()
    root = tmp_path_factory.mktemp("export")
    dirs: dict[tuple[str, str], tuple[Path, str]] = {}
    for family in FAMILIES:
        for name, lane in VARIANTS.items():
            lane_name = f"{name}-{family.lower()}"
            d = root / family / name
            _export(d, family, lane_name, "--set", f"lanes={json.dumps({lane_name: lane})}")
            dirs[family, name] = d, "pm1r_" + lane_name.replace("-", "_")
    halves = [[key for key in dirs if key[0] in FAMILIES[i::2]] for i in range(2)]

    def build(i: int) -> ctypes.CDLL:
        lib = root / f"lanes{i}.so"
        sources = [str(dirs[key][0] / f"{dirs[key][1]}.c") for key in halves[i]]
        done = subprocess.run([_cc(), *CFLAGS, "-shared", "-fPIC", "-o", str(lib), *sources], capture_output=True,
                              text=True)
        assert done.returncode == 0, f"cc failed:\n{done.stderr}"
        return ctypes.CDLL(str(lib))

    with ThreadPoolExecutor(2) as pool:
        libs = list(pool.map(build, range(2)))
    return {key: Built(dirs[key][0], dirs[key][1], libs[i]) for i in range(2) for key in halves[i]}


@pytest.mark.parametrize("family", FAMILIES)
def test_every_variant_equals_the_simulation_in_double(built: dict[tuple[str, str], Built], family: str) -> None:
    worst = {name: built[family, name].replay() for name in VARIANTS}
    bad = {name: diff for name, diff in worst.items() if not diff <= DOUBLE_TOL}
    assert not bad, f"{family}: max |u - u_sim| [V] above {DOUBLE_TOL:g}: {bad}"


def test_saturation_and_anti_windup_are_exercised(built: dict[tuple[str, str], Built]) -> None:
    """The cases drive every controller into the 12 V limit, and the PID's integral freezes there."""
    for name in VARIANTS:
        hits = [family for family in FAMILIES if np.any(np.abs(_golden(built[family, name].dir)["u"]) == 12.0)]
        assert hits, f"{name} never saturates"
    frozen = {family: int(np.sum((np.abs(g["u"]) == 12.0) & ((g["r"] - g["y"]) * g["u"] > 0)))
              for family in FAMILIES for g in [_golden(built[family, "pid"].dir)]}
    assert sum(frozen.values()) > 100, f"the PID hardly winds against the limit: {frozen}"


def test_another_sampling_time_than_the_solvers_step_noise_and_quantisation(tmp_path: Path) -> None:
    """The controller runs at T_s whatever the solver's step (T_s / substeps) and sees the measured y: noise and
    quantisation are the plant's side, in golden.csv's y."""
    sets = ["--set", "ts=0.002", "--set", "substeps=4", "--set", "solver=ode4", "--set",
            "measurement.noise_std=0.0002", "--set", "measurement.quantization=0.0005", "--duration", "2"]
    lanes = {"z2": VARIANTS["adrc_z2"], "e2": VARIANTS["adrc_e2"], "alg": VARIANTS["mfc_alg"], "pid": VARIANTS["pid"]}
    for name in lanes:
        _export(tmp_path / name, "C3-motor", name, "--set", f"lanes={json.dumps(lanes)}", *sets, duration=None)
    lib = tmp_path / "lanes.so"
    sources = [str(tmp_path / name / f"pm1r_{name}.c") for name in lanes]
    done = subprocess.run([_cc(), *CFLAGS, "-shared", "-fPIC", "-o", str(lib), *sources], capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    for name in lanes:
        g = _golden(tmp_path / name)
        assert len(g["k"]) == 1000 and g["t"][1] == 0.002
        assert np.all(np.abs(g["y"] / 0.0005 - np.round(g["y"] / 0.0005)) < 1e-6)  # quantised
        assert Built(tmp_path / name, f"pm1r_{name}", ctypes.CDLL(str(lib))).replay() <= DOUBLE_TOL, name
    assert "#define PM1R_Z2_TS 0.002 " in (tmp_path / "z2" / "pm1r_z2.h").read_text()


def test_float_build_is_within_the_stated_tolerance_over_the_papers_cases(tmp_path: Path) -> None:
    dirs = []
    for family in ("C1", "C2", "C3"):
        for lane in FLOAT_TOL:  # the paper's lanes as the presets have them, over their 10 s
            d = tmp_path / family / lane
            _export(d, family, lane, duration=None)
            dirs.append((d, lane))
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda dl: _compile(dl[0], "float"), dirs))
    for d, lane in dirs:
        code, diff = _replay(d, "float", FLOAT_TOL[lane])
        assert len(_golden(d)["k"]) == 10000
        assert code == 0 and diff <= FLOAT_TOL[lane], f"{d}: float build off by {diff:g} V"
        assert diff > 1e-6  # it is a float build: its rounding shows


def test_the_state_size_printed_is_sizeof_the_state(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("adrc_z3", "mfc_alg", "pid"):
        d = tmp_path / name
        _export(d, "C3", name, "--set", f"lanes={json.dumps({name: VARIANTS[name]})}")
        printed = capsys.readouterr().out
        found = re.search(r"state: (\d+) bytes \(double\), (\d+) bytes \(float\)", printed)
        ops = re.search(r"per step: (.*)", printed)
        assert found and ops, printed
        assert f"Per step: {ops.group(1)}" in (d / f"pm1r_{name}.c").read_text()
        for real, expected in (("double", int(found.group(1))), ("float", int(found.group(2)))):
            lib = ctypes.CDLL(str(_compile(d, real, shared=True)))
            getattr(lib, f"pm1r_{name}_state_size").restype = ctypes.c_size_t
            assert getattr(lib, f"pm1r_{name}_state_size")() == expected, (name, real)


def test_golden_is_pm1r_runs_csv_of_the_same_scenario(tmp_path: Path) -> None:
    sets = ["--set", "lanes.adrc.discretization=zoh", "--set", "lanes.adrc.n_ext=2", "--set",
            "measurement.noise_std=0.0005", "--duration", "0.5"]
    _export(tmp_path / "out", "C3", "adrc", *sets, duration=None)
    assert main(["run", "--preset", "C3", *sets, "--csv", str(tmp_path / "run.csv")]) == 0
    with (tmp_path / "run.csv").open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["lane"] == "adrc"]
    g = _golden(tmp_path / "out")
    for gold, run in (("t", "t"), ("y", "y"), ("r", "q_ref"), ("dr", "dq_ref"), ("ddr", "ddq_ref"), ("u", "u")):
        assert g[gold].tolist() == [float(r[run]) for r in rows], gold


def test_check_c_replays_and_fails_above_its_tolerance(tmp_path: Path) -> None:
    d = tmp_path / "bad"
    _export(d, "C2", "mfc")
    _compile(d, "double")
    assert _replay(d, "double", DOUBLE_TOL) == (0, pytest.approx(0.0, abs=DOUBLE_TOL))
    lines = (d / "golden.csv").read_text().splitlines()
    k = 400
    cells = lines[1 + k].split(",")
    cells[-1] = repr(float(cells[-1]) + 1e-6)
    lines[1 + k] = ",".join(cells)
    (d / "golden.csv").write_text("\n".join(lines) + "\n")
    code, diff = _replay(d, "double", DOUBLE_TOL)
    assert code == 1 and abs(diff - 1e-6) < 1e-9
    missing = subprocess.run([str(d / "check_double"), str(d / "missing.csv"), "1e-9"], capture_output=True)
    assert missing.returncode == 2


@pytest.mark.parametrize(("argv", "words"), [
    (["--preset", "C3", "--lane", "pid"], ["--lane = 'pid'", "its lanes: adrc, mfc"]),
    (["--preset", "C3", "--lane", "mfc", "--set", "lanes.mfc.derivative=exact"],
     ["lanes.mfc.derivative = 'exact'", "'difference', 'algebraic'"]),
    (["--preset", "C3", "--lane", "pd", "--set", 'lanes.pd={"controller": "pd", "derivative": "exact"}'],
     ["lanes.pd.derivative = 'exact'"]),
    (["--preset", "C3", "--lane", "adrc", "--set", "lanes.adrc.n_ext=4"], ["lanes.adrc.n_ext", "4"]),
])
def test_bad_input_exits_2_naming_the_field_and_value(argv: list[str], words: list[str], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", "c", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Traceback" not in err
    for word in words:
        assert word in err
    assert not (tmp_path / "out").exists()  # nothing written


def test_a_lane_that_diverges_has_no_golden_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["export", "c", "--preset", "C1", "--lane", "adrc", "--set", "plant.u_max=null", "--set",
            "lanes.adrc.kp=1e8", "--set", "lanes.adrc.kd=1e5", "--duration", "1", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--lane = 'adrc': the lane diverged at t = " in err and "a golden run must complete" in err
    assert not (tmp_path / "out").exists()  # nothing written


def test_an_unwritable_out_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["export", "c", "--preset", "C1", "--lane", "adrc", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --out = ") and str(blocker / "sub") in err and "Not a directory" in err


MOCK_ARDUINO = r"""
#include <stdio.h>
#define HIGH 1
#define LOW 0
#define OUTPUT 1
#define INPUT_PULLUP 2
#define RISING 3
static unsigned long mock_us = 0;
static long mock_writes = 0;
static void pinMode(int p, int m) { (void)p; (void)m; }
static void digitalWrite(int p, int v) { (void)p; (void)v; }
static int digitalRead(int p) { (void)p; return 0; }
static void analogWrite(int p, int v) { (void)p; if (v >= 0 && v <= 255) ++mock_writes; }
static int digitalPinToInterrupt(int p) { return p; }
static void attachInterrupt(int i, void (*f)(void), int m) { (void)i; (void)m; f(); }
static unsigned long micros(void) { return mock_us; }
static void noInterrupts(void) { }
static void interrupts(void) { }
"""
MOCK_MAIN = r"""
int main(void)
{
    long i;
    double r, dr, ddr;
    setup();
    for (i = 0; i < 4000; ++i) {  /* 1 s at T_s = 1 ms, loop() called four times per sample */
        loop();
        mock_us += 250;
    }
    printf("%ld\n", mock_writes);
    for (i = 0; i < N; ++i) {
        reference((double)i * TS, &r, &dr, &ddr);
        printf("%.17g %.17g %.17g\n", r, dr, ddr);
    }
    return 0;
}
"""


@pytest.mark.parametrize(("preset", "sets"), [
    ("demo", []),  # 0.5 (1 - cos t): a sine and a constant
    ("C1", ["--set", 'reference.kind=step', "--set", "reference.t0=0.2", "--set", "reference.rise=0.3",
            "--set", 'reference.extra=[{"kind": "sine", "amplitude": 0.1, "frequency": 7, "phase": 0.5}]']),
])
def test_the_arduino_sketch_builds_against_a_mock_and_steps_at_ts(preset: str, sets: list[str],
                                                                   tmp_path: Path) -> None:
    """The sketch is a template for a board (not built for one here): as C against a mock of the Arduino calls it
    compiles cleanly, calls the step once per T_s, and its reference is the scenario's."""
    d = tmp_path / "sketch"
    _export(d, preset, "mfc", *sets, "--arduino")
    sketch = (d / "pm1r_mfc.ino").read_text()
    (d / "all.c").write_text(MOCK_ARDUINO + sketch + MOCK_MAIN)
    n = 1000
    done = subprocess.run([_cc(), *CFLAGS, f"-DN={n}", "-DTS=1e-3", "-o", str(d / "sketch"), str(d / "all.c"),
                           str(d / "pm1r_mfc.c"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    out = subprocess.run([str(d / "sketch")], capture_output=True, text=True, check=True).stdout.splitlines()
    assert int(out[0]) == 1000  # one voltage per sample over 1 s
    ref = np.array([[float(v) for v in line.split()] for line in out[1:]])
    g = _golden(d)
    for col, key in enumerate(("r", "dr", "ddr")):
        np.testing.assert_allclose(ref[:, col], g[key], rtol=1e-12, atol=1e-12, err_msg=key)
