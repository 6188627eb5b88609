"""`pm1r identify` and `pm1r excite`: the CLI on files written by `pm1r run` gives the library's numbers, bad
input exits 2 naming the field, and an excitation's file is what it says."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import sim_core
from server.cli import main
from sim_core.identify import identify
from sim_core.references import Reference, evaluate

RUN = ["--preset", "demo", "--duration", "3", "--set", "disturbance.enabled=false", "--set", "plant.J=0.1",
       "--set", "measurement.noise_std=1e-4", "--set", "reference.frequency=2.5", "--set", "reference.amplitude=0.05",
       "--set", "lanes.mfc=null"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, sim_core.Result]:
    """One run of two lanes (ADRC and PD) as pm1r run writes it, CSV and Parquet, and its result."""
    d = tmp_path_factory.mktemp("rec")
    assert main(["run", *RUN, "--csv", str(d / "run.csv"), "--parquet", str(d / "run.parquet"),
                 "--rrd", str(d / "run.rrd")]) == 0
    sc = sim_core.with_overrides(sim_core.preset("demo"), {
        "duration": 3, "disturbance.enabled": False, "plant.J": 0.1, "measurement.noise_std": 1e-4,
        "reference.frequency": 2.5, "reference.amplitude": 0.05, "lanes.mfc": None})
    return d / "run.csv", d / "run.parquet", sim_core.simulate(sc)


def identify_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    capsys.readouterr()
    assert main(["identify", *args, "--json"]) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    return data


FIX = ("--lane", "adrc", "--fix", "plant.R=2.23")


@pytest.fixture(scope="module")
def from_csv(recorded: tuple[Path, Path, sim_core.Result]) -> dict[str, Any]:
    """pm1r identify run.csv --lane adrc --fix plant.R=2.23 --json, as printed."""
    capture = io.StringIO()
    with contextlib.redirect_stdout(capture):
        assert main(["identify", str(recorded[0]), *FIX, "--json"]) == 0
    data: dict[str, Any] = json.loads(capture.getvalue())
    return data


def test_identify_on_a_run_csv_gives_the_librarys_numbers(recorded: tuple[Path, Path, sim_core.Result],
                                                          from_csv: dict[str, Any]) -> None:
    _, _, result = recorded
    got = from_csv
    s = result.lanes["adrc"].signals
    assert s is not None
    want = identify(s["t"], s["u"], s["y"], sim_core.preset("demo"), fix={"plant.R": 2.23})
    assert set(got["parameters"]) == {"plant.J", "plant.f_v", "plant.f_c", "plant.M"}
    for path_, e in want.parameters.items():
        assert got["parameters"][path_]["value"] == e.value
        assert got["parameters"][path_]["ci95"] == list(e.ci95)
    for name, e in want.groups.items():
        assert got["groups"][name]["value"] == e.value
    assert got["suggested"] == want.suggested
    assert got["suggested"]["lanes.adrc.beta_hat"] == want.groups["gain"].value
    assert got["suggested"]["lanes.mfc.alpha_hat"] == pytest.approx(4 * want.groups["gain"].value)
    assert got["fixed"] == {"plant.R": 2.23} and got["overrides"]["plant.R"] == 2.23
    assert got["fit"]["nrmse_holdout"] == want.fit.nrmse_holdout and got["fit"]["lane"] == "adrc"
    assert got["parameters"]["plant.J"]["value"] == pytest.approx(0.1, rel=0.02)


def test_parquet_gives_what_csv_gives(recorded: tuple[Path, Path, sim_core.Result], from_csv: dict[str, Any],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert identify_json(capsys, str(recorded[1]), *FIX) == from_csv


def test_a_recording_gives_what_csv_gives_and_a_foreign_file_is_refused(
        recorded: tuple[Path, Path, sim_core.Result], from_csv: dict[str, Any], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    rrd = recorded[0].with_name("run.rrd")
    assert identify_json(capsys, str(rrd), *FIX) == from_csv
    capsys.readouterr()
    assert main(["identify", str(rrd), "--lane", "mfc"]) == 2  # (the run had no MFC lane)
    assert "--lane = 'mfc'" in capsys.readouterr().err
    foreign = tmp_path / "not.rrd"
    foreign.write_bytes(b"RRF2" + bytes(64))
    assert main(["identify", str(foreign)]) == 2
    err = capsys.readouterr().err
    assert str(foreign) in err and "not a Rerun recording" in err


def test_a_plain_csv_of_t_v_q_and_a_plot(tmp_path: Path, recorded: tuple[Path, Path, sim_core.Result],
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Named columns in any order, the aliases time, v, q; the text report and the plot."""
    s = recorded[2].lanes["adrc"].signals
    assert s is not None
    path = tmp_path / "rig.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["q", "v", "time"])
        w.writerows(zip(s["y"].tolist(), s["u"].tolist(), s["t"].tolist(), strict=True))
    capsys.readouterr()
    assert main(["identify", str(path), "--plot", str(tmp_path / "fit.png")]) == 0
    out = capsys.readouterr().out
    assert "plant.J" in out and "suggested: lanes.adrc.beta_hat=" in out and "apply: pm1r run --preset demo" in out
    assert (tmp_path / "fit.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _write(path: Path, header: list[str], rows: list[list[Any]]) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


@pytest.mark.parametrize(("what", "message"), [
    ("no_u", "u: no column named u or v or voltage (V); the file has t, y"),
    ("nan", "y[7] = nan: every sample must be a finite number"),
    ("text", "y[3] = 'oops': not a number"),
    ("few", "t: 50 samples; at least 200 are needed"),
    ("lanes", "--lane: "),
    ("unknown_lane", "--lane = 'mfc': not in"),
    ("missing", "no such file"),
    ("fix", "fix plant.omega = 3.0: not a parameter the groups are made of"),
])
def test_bad_input_exits_2_naming_the_field(tmp_path: Path, recorded: tuple[Path, Path, sim_core.Result],
                                            capsys: pytest.CaptureFixture[str], what: str, message: str) -> None:
    t = [i * 0.001 for i in range(300)]
    good = [[a, 0.0, 0.0] for a in t]
    args = {
        "no_u": [str(_write(tmp_path / "no_u.csv", ["t", "y"], [[a, 0.0] for a in t]))],
        "nan": [str(_write(tmp_path / "nan.csv", ["t", "u", "y"],
                           [[a, 0.0, "nan" if i == 7 else 0.0] for i, a in enumerate(t)]))],
        "text": [str(_write(tmp_path / "text.csv", ["t", "u", "y"],
                            [[a, 0.0, "oops" if i == 3 else 0.0] for i, a in enumerate(t)]))],
        "few": [str(_write(tmp_path / "few.csv", ["t", "u", "y"], good[:50]))],
        "lanes": [str(recorded[0])],
        "unknown_lane": [str(recorded[0]), "--lane", "mfc"],
        "missing": [str(tmp_path / "nothing.csv")],
        "fix": [str(recorded[0]), "--lane", "adrc", "--fix", "plant.omega=3"],
    }[what]
    capsys.readouterr()
    assert main(["identify", *args]) == 2
    err = capsys.readouterr().err
    assert message in err, err


def test_excite_writes_a_voltage_within_the_limit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "prbs.csv"
    assert main(["excite", "--signal", "prbs", "--duration", "2", "--out", str(out)]) == 0
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "u"] and len(rows) == 2001
    u = np.array([float(r[1]) for r in rows[1:]])
    assert set(np.unique(u).tolist()) == {-6.0, 6.0}  # half of the demo's 12 V, the default
    capsys.readouterr()
    assert main(["excite", "--amplitude", "13", "--out", str(out)]) == 2
    assert "--amplitude = 13.0 V: above the voltage limit plant.u_max = 12.0 V" in capsys.readouterr().err


def test_a_multisine_reference_runs_in_pm1r_as_written(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ref.csv"
    capsys.readouterr()
    assert main(["excite", "--signal", "multisine", "--reference", "--duration", "3", "--out", str(out)]) == 0
    said = capsys.readouterr().out.strip()
    command = shlex.split(said.removeprefix("run it in pm1r: pm1r "))
    sets = dict(sim_core.parse_assignment(v) for k, v in zip(command, command[1:], strict=False) if k == "--set")
    sc = sim_core.preset("demo", sets)
    with out.open() as fh:
        rows = list(csv.reader(fh))[1:]
    t = np.array([float(r[0]) for r in rows])
    q_ref = np.array([float(r[1]) for r in rows])
    np.testing.assert_allclose(evaluate(Reference.model_validate(sc.reference.model_dump()), t)[0], q_ref,
                               atol=1e-12)
    # scaled down so that its feed-forward voltage q_ref'' / gain takes half of the 12 V, no more
    peak_acc = float(np.max(np.abs(evaluate(sc.reference, t)[2])))
    assert peak_acc == pytest.approx(0.5 * 12.0 * sc.plant.gain, rel=1e-6)
    assert float(np.max(np.abs(q_ref))) < 0.5
    assert not sc.disturbance.enabled
