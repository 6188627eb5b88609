"""The ``pm1r`` command line: run, reproduce, presets, help and errors (``main([...])`` in-process)."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import recorded_lanes

import sim_core
from server.cli import main
from sim_core import paper

SIGNAL_COLUMNS = {"lane", "t", "q_ref", "q", "y", "u", "e", "d_hat", "d_true", "qm", "dqm"}
TABLE_METRICS = ("iae", "iae_true", "ise", "itae", "max_e", "tv_u", "sat_frac", "energy")


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    assert main(["run", "--json", *args]) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    return data


def fails(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 2) -> str:
    assert main(argv) == code
    captured = capsys.readouterr()
    assert captured.err.startswith("error: ")
    assert "Traceback" not in captured.err
    return captured.err


# ------------------------------------------------------------------------------------------------- run


def test_run_json_default_preset(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, "--duration", "1")
    scenario = sim_core.preset(sim_core.DEFAULT_PRESET)
    assert data["scenario"]["name"] == scenario.name
    assert data["scenario"]["duration"] == 1.0
    assert set(data["lanes"]) == set(scenario.lanes)
    for lane in data["lanes"].values():
        assert lane["status"] == "completed"
        assert lane["diverged_at"] is None
        for key in TABLE_METRICS:
            assert isinstance(lane[key], float) and math.isfinite(lane[key])


def test_run_set_changes_scenario_and_metrics(capsys: pytest.CaptureFixture[str]) -> None:
    base = run_json(capsys, "--preset", "C3", "--duration", "1")
    changed = run_json(capsys, "--preset", "C3", "--duration", "1", "--set", "lanes.adrc.omega=200")
    assert base["scenario"]["lanes"]["adrc"]["omega"] == 300.0
    assert changed["scenario"]["lanes"]["adrc"]["omega"] == 200
    assert changed["lanes"]["adrc"]["iae"] != base["lanes"]["adrc"]["iae"]
    assert changed["lanes"]["mfc"] == base["lanes"]["mfc"]  # the other lane is untouched


def test_run_set_values_are_json(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, "--preset", "C1", "--duration", "0.5", "--set", "solver=ode4",
                    "--set", "plant.u_max=null", "--set", 'lanes.pd={"controller": "pd", "kp": 10}')
    sc = data["scenario"]
    assert sc["solver"] == "ode4"
    assert sc["plant"]["u_max"] is None
    assert sc["lanes"]["pd"]["kp"] == 10
    assert set(data["lanes"]) == {"adrc", "mfc", "pd"}


def test_duration_is_sugar_for_set(capsys: pytest.CaptureFixture[str]) -> None:
    a = run_json(capsys, "--preset", "C2", "--duration", "0.7")
    b = run_json(capsys, "--preset", "C2", "--set", "duration=0.7")
    assert a == b
    # --duration wins over --set duration=...
    c = run_json(capsys, "--preset", "C2", "--set", "duration=5", "--duration", "0.7")
    assert c == a


def test_run_matches_the_python_api(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, "--preset", "C2", "--duration", "1", "--set", "lanes.adrc.n_ext=2")
    result = sim_core.simulate(sim_core.preset("C2", overrides={"duration": 1, "lanes.adrc.n_ext": 2}))
    for name, lane in result.lanes.items():
        assert data["lanes"][name]["iae"] == lane.metrics["iae"]
        assert data["lanes"][name]["ise"] == lane.metrics["ise"]


def test_controller_filters_lanes(capsys: pytest.CaptureFixture[str]) -> None:
    assert set(run_json(capsys, "--preset", "demo", "--duration", "0.5", "--controller", "mfc")["lanes"]) == {"mfc"}
    data = run_json(capsys, "--preset", "demo", "--duration", "0.5", "--controller", "adrc,pd")
    assert set(data["lanes"]) == {"adrc", "pd"}
    assert set(data["scenario"]["lanes"]) == {"adrc", "pd"}


def test_controller_adds_missing_lane_with_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    data = run_json(capsys, "--preset", "C1", "--duration", "0.5", "--controller", "adrc, pd")
    assert set(data["lanes"]) == {"adrc", "pd"}
    pd_lane = data["scenario"]["lanes"]["pd"]
    assert pd_lane["controller"] == "pd"
    assert pd_lane["kp"] == sim_core.Scenario.model_validate({"lanes": {"pd": {"controller": "pd"}}}).lanes["pd"].kp
    # --set can tune the lane --controller added
    data = run_json(capsys, "--preset", "C1", "--duration", "0.5", "--controller", "pd", "--set", "lanes.pd.kp=9")
    assert data["scenario"]["lanes"]["pd"]["kp"] == 9


def test_run_prints_a_metrics_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--preset", "C1", "--duration", "1"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    header = next(line for line in lines if line.startswith("lane"))
    for key in TABLE_METRICS:
        assert f"{key} [{sim_core.UNITS[key]}]" in header
    assert "status" in header
    rows = [line for line in lines if line.startswith(("adrc", "mfc"))]
    assert len(rows) == 2 and all(row.endswith("completed") for row in rows)


def test_run_reports_divergence(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--preset", "C1", "--duration", "1", "--controller", "mfc", "--set", "plant.u_max=null",
            "--set", "lanes.mfc.kp=1e8", "--set", "lanes.mfc.kd=1e5"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "diverged at t=" in out
    data = run_json(capsys, *argv[1:])
    lane = data["lanes"]["mfc"]
    assert lane["status"] == "diverged" and 0 < lane["diverged_at"] <= 1
    json.dumps(data, allow_nan=False)  # non-finite metrics are null, so the output is strict JSON


# ---------------------------------------------------------------------------------------------- files


def test_csv_is_tidy_long_format(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "run.csv"
    assert main(["run", "--preset", "C2", "--duration", "1", "--csv", str(out)]) == 0
    assert "wrote" in capsys.readouterr().err
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    n_samples = round(1.0 / 0.001)
    assert len(rows) == 2 * n_samples
    assert SIGNAL_COLUMNS <= set(rows[0])
    assert [r["lane"] for r in rows] == ["adrc"] * n_samples + ["mfc"] * n_samples
    # floats are written at repr precision: they read back bit for bit
    result = sim_core.simulate(sim_core.preset("C2", overrides={"duration": 1}))
    for name in ("adrc", "mfc"):
        got = [r for r in rows if r["lane"] == name]
        signals = result.lanes[name].signals
        assert signals is not None
        for key in ("t", "u", "y", "d_hat"):
            np.testing.assert_array_equal([float(r[key]) for r in got], signals[key])


def test_parquet_has_the_same_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import pyarrow.parquet as pq  # a dependency of pm1r: no skip
    out = tmp_path / "run.parquet"
    csv_out = tmp_path / "run.csv"
    argv = ["run", "--preset", "C3", "--duration", "0.5", "--controller", "adrc,mfc"]
    assert main([*argv, "--parquet", str(out), "--csv", str(csv_out)]) == 0
    capsys.readouterr()
    table = pq.read_table(out)
    assert table.num_rows == 2 * 500
    assert SIGNAL_COLUMNS <= set(table.column_names)
    assert table.column("lane").to_pylist() == ["adrc"] * 500 + ["mfc"] * 500
    with csv_out.open(newline="") as fh:
        header = next(csv.reader(fh))
    assert header == table.column_names


def test_unwritable_output_is_an_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    err = fails(capsys, ["run", "--duration", "0.1", "--csv", str(blocker / "x.csv")], code=1)
    assert "cannot write" in err


@pytest.mark.parametrize("stop", [OSError(28, "No space left on device"), KeyboardInterrupt()])
def test_a_write_cut_short_leaves_no_file_and_keeps_the_one_there(tmp_path: Path, stop: BaseException) -> None:
    """Outputs are written beside their name and renamed once whole: a writer that fails, or a Ctrl-C in the
    middle, leaves the earlier file as it was and no half-written one."""
    from server.cli.errors import CliError
    from server.cli.files import write as _write

    path = tmp_path / "table.csv"
    path.write_text("the earlier table\n")

    def half(p: Path) -> int:
        p.write_text("lane,t\nadrc,")
        raise stop

    with pytest.raises(CliError if isinstance(stop, OSError) else KeyboardInterrupt) as got:
        _write("CSV", path, half)
    if isinstance(stop, OSError):
        assert str(got.value) == f"cannot write CSV {path}: No space left on device"
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"] and path.read_text() == "the earlier table\n"
    _write("CSV", path, lambda p: p.write_text("lane,t\n") and None)
    assert [p.name for p in tmp_path.iterdir()] == ["table.csv"] and path.read_text() == "lane,t\n"


# --------------------------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("sets", "named"),
    [
        (["lanes.adrc.omeg=4"], "omeg"),
        (["lanes.adrc.omega=-1"], "lanes.adrc.omega"),
        (["lanes.adrc.omega=fast"], "lanes.adrc.omega"),
        (["lanes.nolane.kp=1"], "nolane"),
        (["plant.J=0"], "plant.J"),
        (["duration"], "PATH=VALUE"),
        (["ts=0.5", "duration=0.1"], "ts"),
    ],
)
def test_bad_set_exits_2_naming_the_field(capsys: pytest.CaptureFixture[str], sets: list[str], named: str) -> None:
    argv = ["run", "--preset", "C1"]
    for assignment in sets:
        argv += ["--set", assignment]
    assert named in fails(capsys, argv)


def test_other_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert "unknown" in fails(capsys, ["run", "--preset", "C9"])
    assert "C1" in fails(capsys, ["run", "--preset", "C9"])  # the message lists what exists
    err = fails(capsys, ["run", "--preset", "C1", "--controller", "foo"])
    assert "lanes.foo" in err and "'pd'" in err
    assert "--controller" in fails(capsys, ["run", "--controller", ","])
    assert "no lane 'adrc'" in fails(capsys, ["run", "--controller", "mfc", "--set", "lanes.adrc.kp=1"])
    assert "duration" in fails(capsys, ["run", "--duration", "-1"])


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2
    assert main(["run", "--no-such-option"]) == 2
    assert main(["run", "--duration", "abc"]) == 2
    assert "usage:" in capsys.readouterr().err


# ------------------------------------------------------------------------------------------------ help


def test_help_explains_options_with_units(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("run", "reproduce", "presets"):
        assert command in out
    assert main(["run", "--help"]) == 0
    out = capsys.readouterr().out
    for option in ("--preset", "--controller", "--set", "--duration", "--csv", "--parquet", "--json"):
        assert option in out
    for unit in ("[s]", "[rad]", "[V]", "[rad/s]", "[rad s]", "[V^2 s]"):
        assert unit in out
    assert main(["reproduce", "--help"]) == 0
    out = capsys.readouterr().out
    assert "--out" in out and "--json" in out and "Table II" in out
    assert main(["presets", "--help"]) == 0


def test_presets_lists_every_preset(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["presets"]) == 0
    out = capsys.readouterr().out
    for name in sim_core.PRESETS:
        assert any(line.startswith(name + " ") for line in out.splitlines())
    assert "(default)" in out
    assert "Paper case C2" in out


# ------------------------------------------------------------------------------------------- reproduce


def check_reproduce_data(data: dict[str, Any]) -> None:
    assert list(data["cases"]) == list(paper.CASES)
    assert len(data["cases"]) == 6
    for case in data["cases"].values():
        assert set(case) == {"adrc", "mfc"}
        for lane in case.values():
            assert set(lane) == {"iae", "ise", "iae_true"}
            assert all(isinstance(v, float) and v > 0 for v in lane.values())
    assert data["paper"]["C1"]["adrc"] == {"iae": 1.33, "ise": 133.8}
    assert data["paper"]["C2"]["mfc"] == {"iae": 89.45, "ise": 168.6}
    assert data["paper"]["C3"]["mfc"] == {"iae": 1.43, "ise": 148.4}
    claims = data["claims"]
    assert len(claims) == 2 * len(paper.CLAIMS)
    for claim in claims:
        assert claim["case"] in ("C1", "C2", "C3")
        assert claim["reading"] in ("link", "motor")
        assert isinstance(claim["holds"], bool)
        assert claim["claim"] and claim["detail"]
    pairs = {(c["case"], c["reading"]) for c in claims}
    assert pairs == {(c, r) for c in ("C1", "C2", "C3") for r in ("link", "motor")}


def test_reproduce_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    check_reproduce_data(data)
    # the cases are the presets as they are: the same numbers as the Python API gives
    c2 = sim_core.simulate(sim_core.preset("C2-motor"))
    assert data["cases"]["C2-motor"]["mfc"]["iae"] == c2.lanes["mfc"].metrics["iae"]


def test_reproduce_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce"]) == 0
    out = capsys.readouterr().out
    verdicts = [line for line in out.splitlines() if line.startswith(("[holds]", "[fails]"))]
    assert len(verdicts) == 2 * len(paper.CLAIMS)
    assert all(" — " in line for line in verdicts)
    for value in ("1.33", "133.8", "49.76", "89.45", "148.4"):
        assert value in out
    assert "link reading" in out and "motor reading" in out


def test_run_rrd_writes_a_recording_of_every_lane(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    assert main(["run", "--duration", "1", "--rrd", str(path)]) == 0
    assert recorded_lanes(path) == {"adrc", "mfc", "pd"}


# ----------------------------------------------------------------------------------- sim_core.paper


def test_settling_time() -> None:
    t = np.linspace(0.0, 0.9, 10)
    assert paper.settling_time(t, np.array([1.0, 0.5, 0.2, 0.01, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.05) == t[5]
    assert paper.settling_time(t, np.zeros(10), 0.05) == 0.0
    assert paper.settling_time(t, np.r_[np.zeros(9), 1.0], 0.05) == math.inf
    assert paper.settling_time(t, np.r_[np.zeros(5), np.nan, np.zeros(4)], 0.05) == t[6]


def test_relative_difference() -> None:
    assert paper.relative_difference(1.0, 1.0) == 0.0
    assert paper.relative_difference(0.0, 0.0) == 0.0
    assert paper.relative_difference(3.0, 4.0) == pytest.approx(0.25)
    assert paper.relative_difference(0.0, 2.0) == 1.0


def test_claims_follow_the_numbers() -> None:
    result = sim_core.simulate(sim_core.preset("C3-motor", overrides={"duration": 2}))
    a, m = result.lanes["adrc"].metrics, result.lanes["mfc"].metrics
    assert paper.mfc_iae_below_adrc(result).holds == (m["iae"] < a["iae"])
    assert paper.mfc_iae_above_adrc(result).holds == (m["iae"] > a["iae"])
    assert paper.mfc_ise_above_adrc(result).holds == (m["ise"] > a["ise"])
    check = paper.similar_quality(result, tolerance=1.0)
    assert check.holds and "IAE" in check.detail and "ISE" in check.detail
    assert not paper.similar_quality(result, tolerance=0.0).holds
    # the same run as "extended" is no improvement
    assert not paper.more_states_help(result, result).holds
    verdicts = paper.evaluate("C3-motor", result, result)
    assert [v.claim for v in verdicts] == [c.text for c in paper.CLAIMS if c.case == "C3"]
    assert all(v.reading == "motor" and v.case == "C3" and v.preset == "C3-motor" for v in verdicts)
    with pytest.raises(ValueError, match="EXTENDED_OVERRIDES"):
        paper.evaluate("C3", result)


def test_claims_fail_on_a_diverged_lane() -> None:
    sc = sim_core.preset("C1", overrides={"duration": 1, "plant.u_max": None, "lanes.mfc.kp": 1e8,
                                          "lanes.mfc.kd": 1e5})
    result = sim_core.simulate(sc)
    assert not result.lanes["mfc"].success
    for fn in (paper.similar_quality, paper.mfc_iae_above_adrc, paper.adrc_settles_first):
        check = fn(result)
        assert not check.holds and "diverged" in check.detail


def test_paper_data() -> None:
    assert set(paper.TABLE_II) == {"C1", "C2", "C3"}
    assert paper.TABLE_II["C2"]["adrc"] == {"iae": 49.76, "ise": 124.5}
    assert paper.table_ii_data() == paper.TABLE_II
    assert {paper.PAPER_CASE[c] for c in paper.CASES} == {"C1", "C2", "C3"}
    assert [paper.reading_of(c) for c in paper.CASES] == ["link"] * 3 + ["motor"] * 3
    assert [c for c in paper.CASES if paper.needs_extended(c)] == ["C3", "C3-motor"]
    assert all(c in sim_core.PRESETS for c in paper.CASES)


# ---------------------------------------------------------------------------------------------- serve


def test_serve_help_lists_its_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    assert "serve" in capsys.readouterr().out
    assert main(["serve", "--help"]) == 0
    out = capsys.readouterr().out
    for option in ("--host", "--port", "--data-dir", "--workers", "PM1R_TEACHER_TOKEN", "127.0.0.1", "/docs"):
        assert option in out


def test_serve_dask_option_reaches_the_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    import uvicorn

    import server.main
    from server.config import Settings

    seen: dict[str, Any] = {}
    monkeypatch.setattr(server.main, "create_app", lambda settings, **kw: seen.setdefault("settings", settings))
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: seen.setdefault("app", app))
    assert main(["serve", "--data-dir", str(tmp_path), "--dask", "tcp://10.0.0.5:8786"]) == 0
    assert isinstance(seen["settings"], Settings) and seen["settings"].dask_address == "tcp://10.0.0.5:8786"
    assert seen["app"] is seen["settings"]  # what create_app returned is what uvicorn ran
    assert "Dask scheduler at tcp://10.0.0.5:8786" in capsys.readouterr().err


def test_serve_refuses_bad_options_before_starting(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "workers" in fails(capsys, ["serve", "--workers", "0", "--data-dir", str(tmp_path)])
    assert "port" in fails(capsys, ["serve", "--port", "70000", "--data-dir", str(tmp_path)])
    blocker = tmp_path / "file"
    blocker.write_text("")
    said = fails(capsys, ["serve", "--data-dir", str(blocker / "d")], code=1)
    assert f"the data directory {blocker / 'd'} cannot be written" in said and "not starting" in said


def test_serve_passes_its_settings_to_uvicorn(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    import uvicorn

    calls: list[dict[str, Any]] = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    monkeypatch.delenv("PM1R_WS_COMPRESSION", raising=False)
    monkeypatch.setenv("PM1R_WEB_DIR", str(tmp_path / "no-web"))
    assert main(["serve", "--port", "8123", "--data-dir", str(tmp_path / "data")]) == 0
    assert calls[-1]["port"] == 8123 and calls[-1]["ws_per_message_deflate"] is False
    err = capsys.readouterr().err
    assert f"warning: no dashboard at {tmp_path / 'no-web'}" in err and "PM1R_WEB_DIR" in err
    monkeypatch.setenv("PM1R_WS_COMPRESSION", "true")
    monkeypatch.delenv("PM1R_WEB_DIR")
    assert main(["serve", "--data-dir", str(tmp_path / "data")]) == 0
    assert calls[-1]["ws_per_message_deflate"] is True
    assert "warning" not in capsys.readouterr().err


def test_serve_refuses_a_port_in_use_before_it_starts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        said = fails(capsys, ["serve", "--port", str(port), "--data-dir", str(tmp_path)], code=1)
    assert f"127.0.0.1:{port}" in said and "--port" in said and "starting" not in said
    assert not (tmp_path / "runs").exists()  # nothing was set up


def test_serve_says_serving_only_once_it_answers(tmp_path: Path) -> None:
    """The line a newcomer waits for comes when the server listens, not before its (slow) start; a line before
    it says what it is doing meanwhile."""
    import subprocess

    import httpx
    from support import free_port, pm1r_command

    port = free_port()
    env = {**os.environ, "PM1R_WARM_WORKERS": "false", "PM1R_RECORD": "false"}
    with subprocess.Popen([*pm1r_command(), "serve", "--port", str(port), "--data-dir", str(tmp_path / "data")],
                          stderr=subprocess.PIPE, text=True, env=env) as proc:
        try:
            assert proc.stderr is not None
            lines: list[str] = []
            for line in proc.stderr:
                lines.append(line)
                if " serving http://" in line:
                    break
            answer = httpx.get(f"http://127.0.0.1:{port}/api/health", timeout=5.0)  # at once: no retry
            assert answer.status_code == 200
            assert "starting the server" in lines[0] and " serving http://" in lines[-1], lines
        finally:
            proc.terminate()
            proc.communicate(timeout=30)
