"""The API as a REST user sees it through a client generated from its schema: operation ids that name the
client's functions (``runs-create`` gives ``api.runs.runs_create``), and an experiment run with that client against
a real ``pm1r serve``: a batch run created, polled until it has finished, its signals fetched."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support import FINISHED, Served, served, wait_for

from server.main import create_app

OPERATION_ID = re.compile(r"^[a-z]+(-[a-z]+)+$")  # <resource>-<verb>[-<what>]
PACKAGE = "pm1r_client"


def _operation_ids(schema: dict[str, Any]) -> list[str]:
    return [op["operationId"] for ops in schema["paths"].values() for op in ops.values()]


def test_every_operation_id_is_a_resource_and_a_verb_and_unique() -> None:
    ids = _operation_ids(create_app().openapi())
    assert ids and all(OPERATION_ID.match(i) for i in ids), [i for i in ids if not OPERATION_ID.match(i)]
    assert [i for i, n in Counter(ids).items() if n > 1] == []
    schema = create_app().openapi()
    tags = {op["operationId"]: op["tags"] for ops in schema["paths"].values() for op in ops.values()}
    assert all(i.split("-")[0] == tags[i][0] for i in ids), tags  # the resource first: the client's module


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("generated-client"))
    try:
        yield srv
    finally:
        srv.stop()


@pytest.fixture(scope="module")
def client_package(server: Served, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The package ``openapi-python-client`` generates from the schema the running server serves, imported."""
    root = tmp_path_factory.mktemp("client")
    schema = root / "openapi.json"
    schema.write_text(json.dumps(server.http.get("/openapi.json").raise_for_status().json()))
    config = root / "config.json"  # no post-hooks: formatting the generated code is not what is tested
    config.write_text(json.dumps({"package_name_override": PACKAGE, "project_name_override": PACKAGE,
                                  "post_hooks": []}))
    generator = Path(sys.executable).with_name("openapi-python-client")
    done = subprocess.run([str(generator), "generate", "--path", str(schema), "--config", str(config), "--meta",
                           "none", "--output-path", str(root / PACKAGE)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    sys.path.insert(0, str(root))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(root))
        for name in [n for n in sys.modules if n == PACKAGE or n.startswith(PACKAGE + ".")]:
            del sys.modules[name]


def test_the_generated_client_runs_an_experiment(server: Served, client_package: Any) -> None:
    """Create a batch run, poll it until it has finished and fetch its signals, each through the function the
    client names after the operation's id; the signals are the ones the server gives any HTTP client."""
    api = importlib.import_module(f"{PACKAGE}.api.runs")
    models = importlib.import_module(f"{PACKAGE}.models")
    runs_create, runs_get, runs_get_signals = (importlib.import_module(f"{api.__name__}.{name}") for name in
                                               ("runs_create", "runs_get", "runs_get_signals"))
    with client_package.Client(base_url=server.base, raise_on_unexpected_status=True) as client:
        body = models.RunCreate(preset="C1", overrides=models.RunCreateOverrides.from_dict({"duration": 0.2}),
                                mode=models.RunCreateMode.BATCH)
        created = runs_create.sync(client=client, body=body)
        assert isinstance(created, models.RunOut), created
        assert created.mode == "batch" and created.preset == "C1" and created.duration == 0.2

        def finished() -> Any:
            run = runs_get.sync(created.id, client=client)
            assert isinstance(run, models.RunOut), run
            return run if run.status in FINISHED and run.saved else None

        run = wait_for(finished, f"run {created.id} to finish")
        assert run.status == "completed", run.message
        signals = runs_get_signals.sync(created.id, client=client)
    assert signals == server.http.get(f"/api/runs/{created.id}/signals").json()
    assert signals["run"] == created.id and set(signals["lanes"]) == set(run.lanes.to_dict())
    for lane in signals["lanes"].values():
        t = lane["t"]
        assert set(lane) == set(signals["columns"]) and all(len(v) == len(t) for v in lane.values())
        assert len(t) > 1 and t[0] == 0.0 and t[-1] <= run.duration + 1e-9 < t[-1] + 2 * (t[1] - t[0])
