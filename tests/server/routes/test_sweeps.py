"""/api/sweeps through the real app (TestClient, lifespan, the sweep worker process): create, follow, results
equal to ``run_sweep`` of the same Sweep, CSV/Parquet/JSON, the grid, cancel, delete, errors, a restart."""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from fastapi.testclient import TestClient
from support import wait_for

import sim_core
from server.config import Settings
from server.main import create_app
from server.store import Store, SweepRow
from sim_core.axes import parse_axis
from sim_core.monte_carlo import parse_monte_carlo
from sim_core.sweep import Sweep, SweepResult, run_sweep

pytestmark = pytest.mark.timeout(300)
FINISHED = ("completed", "cancelled", "failed", "interrupted")
ClientWith = Callable[..., contextlib.AbstractContextManager[TestClient]]

BODY: dict[str, Any] = {
    "preset": "C3", "overrides": {"duration": 0.2, "lanes.mfc.kp": 5},
    "axes": ["lanes.adrc.omega=100:300:3", {"path": "lanes.adrc.n_ext", "values": [1, 2]}],
    "monte_carlo": ["plant.J=rel:0.3"], "samples": 2, "seed": 5,
}
# long enough to be seen running and to be cancelled: 1200 runs of 2 s
LONG: dict[str, Any] = {"preset": "C3", "overrides": {"duration": 2},
                        "axes": ["lanes.adrc.omega=100:600:40", "lanes.adrc.n_ext=1,2,3"],
                        "monte_carlo": ["plant.J=rel:0.2"], "samples": 10}


def same_sweep() -> Sweep:
    """The Sweep BODY describes, made here with sim_core alone."""
    base = sim_core.with_overrides(sim_core.preset("C3"), BODY["overrides"])
    return Sweep(base, (parse_axis("lanes.adrc.omega=100:300:3"), parse_axis("lanes.adrc.n_ext=1,2")),
                 parse_monte_carlo("plant.J=rel:0.3"), samples=2, seed=5)


@pytest.fixture(scope="module")
def app_client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = Settings(data_dir=tmp_path_factory.mktemp("data"), workers=1, warm_workers=False, sweep_workers=1)
    app = create_app(settings)
    with TestClient(app) as c:
        yield c


def create(client: TestClient, body: dict[str, Any]) -> dict[str, Any]:
    r = client.post("/api/sweeps", json=body)
    assert r.status_code == 201, r.text
    data: dict[str, Any] = r.json()
    assert r.headers["location"] == f"/api/sweeps/{data['id']}" == data["links"]["self"]
    return data


def until(client: TestClient, sweep_id: str, statuses: tuple[str, ...] = FINISHED) -> dict[str, Any]:
    def check() -> dict[str, Any] | None:
        data: dict[str, Any] = client.get(f"/api/sweeps/{sweep_id}").json()
        return data if data["status"] in statuses else None

    result: dict[str, Any] = wait_for(check, f"sweep {sweep_id} to be {' or '.join(statuses)}", 180)
    return result


@pytest.fixture(scope="module")
def done_sweep(app_client: TestClient) -> dict[str, Any]:
    sweep = create(app_client, BODY)
    assert sweep["status"] in ("queued", "running") and sweep["total"] == 12 and sweep["n_configs"] == 6
    assert sweep["axes"][0] == {"path": "lanes.adrc.omega", "values": [100, 200, 300], "kind": "linear"}
    assert sweep["monte_carlo"] == [{"path": "plant.J", "distribution": "uniform", "mode": "rel", "spread": 0.3}]
    assert sweep["backend"] == "this process"  # a small sweep: no pool to start for it
    return until(app_client, sweep["id"])


@pytest.fixture(scope="module")
def expected() -> SweepResult:
    return run_sweep(same_sweep())


def test_a_sweep_completes_with_its_progress(done_sweep: dict[str, Any]) -> None:
    s = done_sweep
    assert s["status"] == "completed", s["message"]
    assert s["done"] == s["total"] == 12 and s["eta"] == 0 and s["elapsed"] > 0
    assert s["rate"] == pytest.approx(12 / s["elapsed"])
    assert s["lanes"] == {"adrc": "adrc", "mfc": "mfc"} and s["preset"] == "C3" and s["duration"] == 0.2
    assert s["created"] <= s["started"] <= s["finished"]
    assert set(s["links"]) == {"self", "cancel", "results", "grid"}


def test_results_equal_run_sweep_of_the_same_sweep(app_client: TestClient, done_sweep: dict[str, Any],
                                                   expected: SweepResult) -> None:
    want = expected.to_columns()
    data = app_client.get(f"/api/sweeps/{done_sweep['id']}/results").json()
    assert data["rows"] == 12 and list(data["columns"]) == list(want)
    for key, col in want.items():
        values = [None if isinstance(v, float) and math.isnan(v) else v for v in col.tolist()]
        assert data["columns"][key] == values, key  # the same numbers, to the last bit
    r = app_client.get(f"/api/sweeps/{done_sweep['id']}/results", params={"format": "parquet"})
    assert r.headers["content-type"] == "application/vnd.apache.parquet"
    table = pq.read_table(io.BytesIO(r.content))
    assert table.num_rows == 12 and table.column_names == list(want)
    for key, col in want.items():
        got = table.column(key).to_numpy(zero_copy_only=False)
        if col.dtype == object:
            assert got.tolist() == col.tolist(), key
        else:
            np.testing.assert_array_equal(got, col, err_msg=key)
    r = app_client.get(f"/api/sweeps/{done_sweep['id']}/results", params={"format": "csv"})
    assert r.headers["content-type"].startswith("text/csv")
    assert f"sweep-{done_sweep['id']}.csv" in r.headers["content-disposition"]
    rows = list(csv.reader(io.StringIO(r.text)))
    assert rows[0] == list(want) and len(rows) == 13
    assert float(rows[5][rows[0].index("adrc.iae")]) == want["adrc.iae"][4]


def test_json_results_come_in_pages(app_client: TestClient, done_sweep: dict[str, Any]) -> None:
    url = f"/api/sweeps/{done_sweep['id']}/results"
    whole = app_client.get(url).json()
    assert whole["rows"] == whole["total"] == 12 and whole["offset"] == 0
    page = app_client.get(url, params={"limit": 5, "offset": 3}).json()
    assert (page["rows"], page["total"], page["offset"]) == (5, 12, 3)
    assert page["columns"] == {key: col[3:8] for key, col in whole["columns"].items()}
    pages = [app_client.get(url, params={"limit": 5, "offset": k}).json() for k in (0, 5, 10)]
    assert [p["rows"] for p in pages] == [5, 5, 2]
    assert sum((p["columns"]["adrc.iae"] for p in pages), []) == whole["columns"]["adrc.iae"]
    assert app_client.get(url, params={"offset": 40}).json()["rows"] == 0  # past the end: an empty page
    r = app_client.get(url, params={"format": "csv", "limit": 5})
    assert r.status_code == 422 and "limit, offset: pages are for format = json" in r.json()["detail"]
    r = app_client.get(url, params={"limit": 0})
    assert r.status_code == 422 and "limit" in r.text


def test_grid_is_the_mean_over_samples_shaped_like_the_axes(app_client: TestClient, done_sweep: dict[str, Any],
                                                            expected: SweepResult) -> None:
    grid = app_client.get(f"/api/sweeps/{done_sweep['id']}/grid", params={"metric": "ise"}).json()
    assert grid["shape"] == [3, 2] and grid["samples"] == 2 and grid["metric"] == "ise" and grid["unit"] == "V^2 s"
    assert [a["path"] for a in grid["axes"]] == ["lanes.adrc.omega", "lanes.adrc.n_ext"]
    assert set(grid["lanes"]) == {"adrc", "mfc"}
    for lane in ("adrc", "mfc"):
        mean, low, high = expected.grid(lane, "ise")
        got = grid["lanes"][lane]
        assert np.array(got["z"]).shape == (3, 2) and got["z"] == mean.tolist()
        assert got["low"] == low.tolist() and got["high"] == high.tolist() and got["failed"] == 0
    one = app_client.get(f"/api/sweeps/{done_sweep['id']}/grid", params={"lane": "mfc"}).json()
    assert list(one["lanes"]) == ["mfc"] and one["metric"] == "iae"


def test_failed_cells_are_null_in_the_grid(app_client: TestClient) -> None:
    # alpha_hat = 0.05 makes MFC's F loop diverge on C1-motor without a voltage limit
    body = {"preset": "C1-motor", "overrides": {"duration": 0.5, "plant.u_max": None},
            "axes": [{"path": "lanes.mfc.alpha_hat", "values": [0.05, 1.0]}]}
    sweep = until(app_client, create(app_client, body)["id"])
    assert sweep["status"] == "completed"
    grid = app_client.get(f"/api/sweeps/{sweep['id']}/grid").json()
    mfc = grid["lanes"]["mfc"]
    assert grid["shape"] == [2] and mfc["z"][0] is None and mfc["z"][1] > 0 and mfc["failed"] == 1
    assert None not in grid["lanes"]["adrc"]["z"]
    table = app_client.get(f"/api/sweeps/{sweep['id']}/results").json()["columns"]
    assert table["mfc.status"] == ["diverged", "completed"] and table["mfc.diverged_at"][0] > 0


def test_list_filter_and_delete(app_client: TestClient, done_sweep: dict[str, Any]) -> None:
    page = app_client.get("/api/sweeps").json()
    assert done_sweep["id"] in [s["id"] for s in page["items"]] and page["total"] >= 1
    assert all(s["scenario"] is None for s in page["items"])
    assert app_client.get("/api/sweeps", params={"status": "running"}).json()["items"] == []  # all ended
    completed = app_client.get("/api/sweeps", params={"status": "completed"}).json()["items"]
    assert all(s["status"] == "completed" for s in completed)
    extra = until(app_client, create(app_client, {**BODY, "axes": ["lanes.adrc.omega=100,200"]})["id"])
    path = Path(app_client.app.state.store.sweeps.path(extra["id"]))  # type: ignore[attr-defined]
    assert path.exists()
    assert app_client.delete(f"/api/sweeps/{extra['id']}").status_code == 204
    assert app_client.get(f"/api/sweeps/{extra['id']}").status_code == 404 and not path.exists()


def test_progress_moves_and_a_running_sweep_cancels(app_client: TestClient) -> None:
    sweep = create(app_client, LONG)
    assert sweep["total"] == 1200
    seen = wait_for(lambda: (lambda s: s if s["status"] == "running" and 0 < s["done"] < s["total"] else None)(
        app_client.get(f"/api/sweeps/{sweep['id']}").json()), "the sweep to be part done", 180)
    assert seen["rate"] > 0 and seen["eta"] > 0 and seen["elapsed"] > 0
    assert app_client.get(f"/api/sweeps/{sweep['id']}/results").status_code == 409  # not yet
    assert app_client.delete(f"/api/sweeps/{sweep['id']}").status_code == 409  # cancel it first
    # the sweep runs in niced worker processes, below the live runs
    procs = app_client.app.state.sweeps.backend._executor._processes  # type: ignore[attr-defined]
    parent, settings = os.getpriority(os.PRIO_PROCESS, 0), app_client.app.state.settings
    assert settings.sweep_nice > settings.worker_nice
    assert procs and all(os.getpriority(os.PRIO_PROCESS, pid) == min(19, parent + settings.sweep_nice) for pid in procs)
    r = app_client.post(f"/api/sweeps/{sweep['id']}/cancel")
    assert r.status_code == 200, r.text
    data = until(app_client, sweep["id"])
    assert data["status"] == "cancelled" and seen["done"] <= data["done"] < 1200
    assert data["message"] == (f"cancelled after {data['done']} of 1200 runs; the table has their results (the "
                               "other runs' status is 'cancelled')")
    assert app_client.post(f"/api/sweeps/{sweep['id']}/cancel").status_code == 409

    # the runs it finished are kept: each row as the engine gives that run alone; the others only say so
    assert set(data["links"]) == {"self", "cancel", "results", "grid"}
    table = app_client.get(f"/api/sweeps/{sweep['id']}/results").json()
    assert table["total"] == 1200
    cols = table["columns"]
    ran = [i for i, st in enumerate(cols["adrc.status"]) if st != "cancelled"]
    assert len(ran) == data["done"] and all(cols["mfc.status"][i] != "cancelled" for i in ran)
    assert all(cols["adrc.iae"][i] is None and cols["mfc.status"][i] == "cancelled"
               for i in set(range(1200)) - set(ran))
    base = sim_core.with_overrides(sim_core.preset("C3"), LONG["overrides"])
    full = Sweep(base, tuple(parse_axis(a) for a in LONG["axes"]), parse_monte_carlo("plant.J=rel:0.2"),
                 samples=10, seed=sweep["seed"])
    picked = ran[:: max(1, len(ran) // 4)]
    for i, result in zip(picked, sim_core.simulate_many([full.scenario(i) for i in picked]), strict=True):
        assert cols["adrc.status"][i] == "completed"
        assert cols["adrc.iae"][i] == pytest.approx(result.lanes["adrc"].metrics["iae"], rel=1e-12)
        assert cols["mfc.ise"][i] == pytest.approx(result.lanes["mfc"].metrics["ise"], rel=1e-12)
    grid = app_client.get(f"/api/sweeps/{sweep['id']}/grid").json()["lanes"]["adrc"]
    unfinished = {i // 10 for i in set(range(1200)) - set(ran)}  # configurations with a sample not run
    assert grid["cancelled"] == len(unfinished) and grid["failed"] == 0
    assert sum(v is None for row in grid["z"] for v in row) == len(unfinished)
    assert app_client.delete(f"/api/sweeps/{sweep['id']}").status_code == 204


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"axes": ["lanes.adrc.omega=50:600"]}, "axis lanes.adrc.omega = '50:600': not a range; allowed: a:b:n"),
        ({"axes": ["lanes.adrc.omgea=1,2"]}, "axis lanes.adrc.omgea = 1: "),
        ({"axes": ["lanes.adrc.n_ext=1,7"]}, "axis lanes.adrc.n_ext = 7: "),
        ({"axes": [{"path": "lanes.adrc.omega", "start": 50, "stop": 600}]},
         "axes[0] (lanes.adrc.omega): give values, or start, stop and num"),
        ({"axes": [{"path": "lanes.adrc.omega", "start": 0, "stop": 600, "num": 3, "scale": "log"}]},
         "log range needs a > 0"),
        ({"monte_carlo": ["plant.J=rel"]}, "Monte Carlo plant.J = 'rel': not a spread"),
        ({"axes": [], "monte_carlo": ["lanes.adrc.n_ext=rel:0.1"]},
         "Monte Carlo lanes.adrc.n_ext: the base value 1 is not a real number"),
        ({"monte_carlo": [], "samples": 5}, "samples = 5: Monte Carlo samples need"),
        ({"preset": "C9"}, "C9"),
        ({"overrides": {"duration": -1}}, "duration"),
        ({"samples": 200_000}, "runs = 1200000 (3 x 2 configuration(s) x 200000 sample(s)): allowed <= 1000000 "
                               "(server limit max_sweep_runs, PM1R_MAX_SWEEP_RUNS)"),
    ],
)
def test_bad_sweeps_are_422_naming_the_problem(app_client: TestClient, change: dict[str, Any], needle: str) -> None:
    before = app_client.get("/api/sweeps").json()["total"]
    r = app_client.post("/api/sweeps", json={**BODY, **change})
    assert r.status_code == 422, r.text
    assert needle in r.json()["detail"]
    assert app_client.get("/api/sweeps").json()["total"] == before  # nothing was queued


def test_request_model_422s(app_client: TestClient) -> None:
    for change, field in (({"samples": 0}, "samples"), ({"seed": -1}, "seed"), ({"nope": 1}, "nope"),
                          ({"monte_carlo": [{"path": "plant.J", "spread": -1}]}, "spread")):
        r = app_client.post("/api/sweeps", json={**BODY, **change})
        assert r.status_code == 422 and field in r.text, r.text


def test_grid_and_results_422_and_404(app_client: TestClient, done_sweep: dict[str, Any]) -> None:
    base = f"/api/sweeps/{done_sweep['id']}"
    r = app_client.get(f"{base}/grid", params={"metric": "nope"})
    assert r.status_code == 422 and "metric = 'nope': unknown; metrics: iae" in r.json()["detail"]
    r = app_client.get(f"{base}/grid", params={"lane": "pd"})
    assert r.status_code == 422 and "lane = 'pd': not a lane of this sweep; lanes: adrc, mfc" in r.json()["detail"]
    assert app_client.get(f"{base}/results", params={"format": "xlsx"}).status_code == 422
    missing = "/api/sweeps/0123456789abcdef"
    for method, url in (("GET", missing), ("GET", f"{missing}/results"), ("GET", f"{missing}/grid"),
                        ("POST", f"{missing}/cancel"), ("DELETE", missing)):
        r = app_client.request(method, url)
        assert r.status_code == 404 and "no such sweep" in r.json()["detail"], (method, url)
    assert app_client.get("/api/sweeps/not-an-id").status_code == 422


def test_queue_limit_then_a_restart_interrupts_the_running_sweep(client_with: ClientWith) -> None:
    with client_with(sweep_workers=1, max_queued_sweeps=1) as c:
        sweep = create(c, LONG)
        r = c.post("/api/sweeps", json=BODY)
        assert r.status_code == 429 and "max_queued_sweeps = 1" in r.json()["detail"]
        wait_for(lambda: c.get(f"/api/sweeps/{sweep['id']}").json()["done"] > 0, "some runs done", 180)
    # the server stopped while it ran: interrupted, it says how far it got, and it keeps the runs done
    with client_with(sweep_workers=1, max_queued_sweeps=1) as c:
        data = c.get(f"/api/sweeps/{sweep['id']}").json()
        assert data["status"] == "interrupted" and 0 < data["done"] < 1200
        assert data["message"].startswith(f"the server stopped after {data['done']} of 1200 runs; the table has")
        status = c.get(f"/api/sweeps/{sweep['id']}/results").json()["columns"]["adrc.status"]
        assert len(status) == 1200 and sum(st == "completed" for st in status) == data["done"]
        assert set(status) == {"completed", "cancelled"}


def test_a_sweep_the_index_still_holds_as_running_is_interrupted_at_start(tmp_path: Path) -> None:
    store = Store(tmp_path)
    for i, status in enumerate(("queued", "running", "completed")):
        store.sweeps.insert(SweepRow(id=f"{i:016x}", created="2026-01-01T00:00:00", status=status, spec={}, total=10))
    store.sweeps.update(f"{1:016x}", done=4)
    store.close()
    again = Store(tmp_path)
    assert again.recovered_sweeps == 2
    statuses = {row.id: (row.status, row.message) for row in again.sweeps.list()[0]}
    assert statuses[f"{0:016x}"][0] == statuses[f"{1:016x}"][0] == "interrupted"
    assert statuses[f"{1:016x}"][1] == "the server stopped while the sweep was running (4 of 10 runs done)"
    assert statuses[f"{2:016x}"] == ("completed", "")
    again.close()


def test_with_a_dask_address_the_chunks_run_on_the_cluster(client_with: ClientWith, dask_cluster: Any,
                                                           expected: SweepResult) -> None:
    with client_with(dask_address=dask_cluster.scheduler_address) as c:
        sweep = create(c, BODY)
        assert sweep["backend"] == f"the Dask scheduler at {dask_cluster.scheduler_address}"
        assert until(c, sweep["id"])["status"] == "completed"
        columns = c.get(f"/api/sweeps/{sweep['id']}/results").json()["columns"]
    for key, col in expected.to_columns().items():
        assert columns[key] == [None if isinstance(v, float) and math.isnan(v) else v for v in col.tolist()], key
