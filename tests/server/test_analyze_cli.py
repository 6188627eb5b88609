"""``pm1r analyze`` in-process: the table, the tidy CSV, the Bode plot, and errors with exit code 2."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

import sim_core
from server.cli import main
from sim_core.analysis import INPUTS, analyze


def test_table_csv_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv_path, png = tmp_path / "c3.csv", tmp_path / "c3.png"
    argv = ["analyze", "--preset", "C3", "--set", "lanes.adrc.n_ext=2", "--omega", "1:100:5", "--csv",
            str(csv_path), "--plot", str(png)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    core = analyze(sim_core.preset("C3", {"lanes.adrc.n_ext": 2}), np.geomspace(1, 100, 5))
    assert f"adrc (adrc): {'stable' if core.lanes['adrc'].stable else 'UNSTABLE'}" in out
    assert "adrc |e/d|" in out and "mfc |u/n|" in out
    # the 12 rad/s row is not asked for; the 100 rad/s row's |e/d| is the core's
    last = out.strip().splitlines()[-1].split()
    assert float(last[0]) == pytest.approx(100.0)
    assert float(last[1]) == pytest.approx(core.lanes["adrc"].response("output_disturbance", "e").magnitude[-1],
                                           rel=1e-3)
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["lane", "input", "output", "omega", "magnitude", "phase_deg"]
    assert {r["input"] for r in rows} == set(INPUTS)
    assert {r["output"] for r in rows} == {"y", "e", "u", "d_hat"}
    assert len(rows) == 2 * len(INPUTS) * 4 * 5
    row = next(r for r in rows if r["lane"] == "mfc" and r["input"] == "noise" and r["output"] == "u"
               and float(r["omega"]) == pytest.approx(10.0))
    fr = core.lanes["mfc"].response("noise", "u")
    assert float(row["magnitude"]) == pytest.approx(fr.magnitude[2], rel=1e-12)
    assert float(row["phase_deg"]) == pytest.approx(fr.phase_deg[2], rel=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("argv", "said"), [
    (["--omega", "0:10:5"], "--omega = '0:10:5': needs 0 < a < b"),
    (["--omega", "1:x:5"], "give a:b:n"),
    (["--omega", "1,5000"], "omega = 5000 rad/s: allowed 0 < omega < pi/ts"),
    (["--set", "lanes.mfc.alpha_hat=0"], "lanes.mfc.alpha_hat = 0"),
    (["--preset", "C9"], "C9"),
])
def test_errors_exit_2_naming_the_value(argv: list[str], said: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyze", "--preset", "C3", *argv]) == 2
    assert said in capsys.readouterr().err
