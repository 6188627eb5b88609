"""POST /api/identifications: an uploaded record gives what the library and the CLI give, its overrides make a
scenario of the fitted plant, bad records are 422s naming the column, and a student may identify too."""

from __future__ import annotations

import contextlib
import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import sim_core
from server.cli import main
from sim_core.identify import identify

OVERRIDES = {"duration": 3, "disturbance.enabled": False, "plant.J": 0.1, "measurement.noise_std": 1e-4,
             "reference.frequency": 2.5, "reference.amplitude": 0.05, "lanes.mfc": None}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, sim_core.Result, Path]:
    """A run's signals as pm1r run --csv writes them (two lanes, every signal: 2 MB, over the body limit), the
    columns an upload needs of it (lane, t, u, y: 0.4 MB) as text, the result and the file."""
    sc = sim_core.preset("demo", OVERRIDES)
    path = tmp_path_factory.mktemp("rec") / "run.csv"
    sets = [a for k, v in OVERRIDES.items() for a in ("--set", f"{k}={json.dumps(v)}")]
    assert main(["run", "--preset", "demo", *sets, "--csv", str(path)]) == 0
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["lane", "t", "u", "y"])
    writer.writerows([r["lane"], r["t"], r["u"], r["y"]] for r in rows)
    return out.getvalue(), sim_core.simulate(sc), path


def test_an_upload_gives_what_the_library_and_the_cli_give(client: TestClient,
                                                             recorded: tuple[str, sim_core.Result, Path]) -> None:
    text, result, path = recorded
    r = client.post("/api/identifications", json={"csv": text, "lane": "adrc", "fix": {"plant.R": 2.23}})
    assert r.status_code == 200, r.text
    got = r.json()
    s = result.lanes["adrc"].signals
    assert s is not None
    want = identify(s["t"], s["u"], s["y"], sim_core.preset("demo"), fix={"plant.R": 2.23})
    for name, e in want.parameters.items():
        assert got["parameters"][name]["value"] == e.value and got["parameters"][name]["ci95"] == list(e.ci95)
    assert got["suggested"] == want.suggested and got["fit"]["lane"] == "adrc"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["identify", str(path), "--lane", "adrc", "--fix", "plant.R=2.23", "--json"]) == 0
    assert json.loads(out.getvalue()) == got
    # the overrides make the fitted plant a scenario: a run of it is accepted as it is
    fitted = sim_core.preset("demo", got["overrides"])
    assert fitted.plant.J == pytest.approx(0.1, rel=0.02) and fitted.plant.R == 2.23
    assert fitted.lanes["adrc"].b_hat == pytest.approx(fitted.plant.gain, rel=1e-6)
    r = client.post("/api/runs", json={"preset": "demo", "overrides": {**got["overrides"], "duration": 0.05}})
    assert r.status_code in (200, 201, 202), r.text


@pytest.mark.parametrize(("body", "message"), [
    ({"csv": "t,y\n0,0\n0.001,0\n"}, "u: no column named u or v or voltage (V); the file has t, y"),
    ({"csv": "t,u,y\n" + "".join(f"{i / 1000},0,0\n" for i in range(50))}, "t: 50 samples; at least 200"),
    ({"csv": "t,u,y\n0,0,x\n"}, "y[0] = 'x': not a number"),
    ({"csv": "t,u,y\n0,0\n"}, "csv line 2: 2 fields, the header has 3"),
    ({"csv": "lane,t,u,y\na,0,0,0\nb,0,0,0\n"}, "lane: csv holds lanes a, b; pick one"),
    ({"csv": "t,u,y\n0,0,0\n", "lane": "adrc"}, "lane = 'adrc': csv has no lane column"),
    ({"csv": "t,u,y\n0,0,0\n", "fix": {"plant.omega": 1}}, "fix plant.omega = 1.0"),
    ({"csv": "t,u,y\n0,0,0\n", "holdout": 0.9}, "holdout"),
])
def test_a_bad_record_is_a_422_naming_the_field(client: TestClient, body: dict[str, Any], message: str) -> None:
    r = client.post("/api/identifications", json=body)
    assert r.status_code == 422, r.text
    assert message in r.json()["detail"], r.json()


def test_too_many_samples_are_refused_before_the_fit(client_with: Callable[..., Any]) -> None:
    rows = "".join(f"{i / 1000},0,0\n" for i in range(3000))
    with client_with(max_samples=2000) as c:
        r = c.post("/api/identifications", json={"csv": "t,u,y\n" + rows, "overrides": {"duration": 1}})
    assert r.status_code == 422 and "t: 3000 samples; at most 2000 in one identification" in r.json()["detail"]


def test_a_student_identifies_too(client_with: Callable[..., Any], recorded: tuple[str, sim_core.Result, Path]) -> None:
    teacher = {"Authorization": "Bearer the-teachers-token"}
    with client_with(teacher_token="the-teachers-token") as c:
        assert c.post("/api/identifications", json={"csv": "t,u,y\n"}).status_code == 401
        klass = c.post("/api/classes", json={"name": "2B"}, headers=teacher).json()
        token = c.post("/api/join", json={"code": klass["code"], "name": "Ada"}).json()["token"]
        r = c.post("/api/identifications", json={"csv": recorded[0], "lane": "pd"},
                   headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 200, r.text
    assert set(r.json()["parameters"]) == {"plant.J", "plant.f_v", "plant.f_c", "plant.M"}


def test_a_record_has_a_body_limit_of_its_own(client_with: Any) -> None:
    """A record is data: past max_body_bytes up to max_record_bytes, and refused beyond it, naming that limit;
    every other route keeps max_body_bytes."""
    with client_with(max_body_bytes=4096, max_record_bytes=64 << 10) as c:
        rows = "".join(f"{k * 0.001:.3f},0.0,0.0\n" for k in range(1000))  # about 14 kB: over 4 kB, under 64 kB
        r = c.post("/api/identifications", json={"csv": "t,u,y\n" + rows})
        assert r.status_code != 413, r.text  # (answered on its merits: a record without motion is a 422)
        big = c.post("/api/identifications", json={"csv": "t,u,y\n" + rows * 6})
        assert big.status_code == 413 and "max_record_bytes = 65536 (PM1R_MAX_RECORD_BYTES)" in big.text
        other = c.post("/api/analysis", json={"preset": "demo", "overrides": {"name": "x" * 5000}})
        assert other.status_code == 413 and "max_body_bytes = 4096" in other.text
