"""``OffLoopRoute`` against FastAPI's own ``APIRoute``: the same routes on both give the same answers, statuses,
headers and errors, byte for byte, while a large body and every answer are handled in a thread, not on the loop's.
"""

from __future__ import annotations

import asyncio
import csv
import io
import threading
import warnings
from typing import Annotated, Any

import numpy as np
import orjson
import pyarrow as pa
import pytest
from fastapi import APIRouter, FastAPI, Response
from fastapi import Body as BodyParam
from fastapi.exceptions import ResponseValidationError
from fastapi.routing import APIRoute
from pydantic import BaseModel, ConfigDict, Field, field_validator
from support import DEADLINE_S, wait_for

from server.api import errors
from server.api.offloop import BODY_IN_THREAD, OffLoopRoute, Pieces
from server.services.sweeps import tables as sweeps_service

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

SEEN: dict[str, str] = {}  # what ran in which thread: "body" and "answer"


class Item(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str
    value: Annotated[float, Field(ge=0)]


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")
    items: list[Item]
    note: str = ""

    @field_validator("items")
    @classmethod
    def _seen(cls, v: list[Item]) -> list[Item]:
        SEEN["body"] = threading.current_thread().name
        return v


class Answer(BaseModel):
    count: int
    items: list[Item]
    total: float

    @field_validator("items")
    @classmethod
    def _seen(cls, v: list[Item]) -> list[Item]:
        SEEN["answer"] = threading.current_thread().name
        return v


def _router(route_class: type[APIRoute]) -> APIRouter:
    router = APIRouter(prefix="/x", route_class=route_class)

    @router.post("", status_code=201, response_model=Answer)
    async def create(body: Body, response: Response) -> dict[str, Any]:
        SEEN["endpoint"] = threading.current_thread().name  # the loop's thread
        response.headers["Location"] = "/x/1"
        return {"count": len(body.items), "items": [i.model_dump() for i in body.items],
                "total": sum(i.value for i in body.items), "ignored": "not in the model"}

    @router.post("/embedded", status_code=201, response_model=Answer)
    async def embedded(body: Annotated[Body, BodyParam(embed=True)]) -> dict[str, Any]:
        SEEN["endpoint"] = threading.current_thread().name
        return {"count": len(body.items), "items": [i.model_dump() for i in body.items], "total": 0.0}

    @router.post("/two", status_code=201, response_model=Answer)
    async def two(body: Body, count: Annotated[int, BodyParam()]) -> dict[str, Any]:
        SEEN["endpoint"] = threading.current_thread().name
        return {"count": count, "items": [i.model_dump() for i in body.items], "total": 0.0}

    @router.get("/{n}", response_model=Answer)
    async def read(n: int) -> dict[str, Any]:
        items = [{"name": f"item {k}", "value": k / 7} for k in range(n)]
        return {"count": n, "items": items, "total": sum(i["value"] for i in items)}

    @router.get("/{n}/accepted", response_model=Answer)
    async def accepted(n: int, response: Response) -> dict[str, Any]:
        response.status_code = 202
        return {"count": n, "items": [], "total": 0.0}

    @router.get("/{n}/broken", response_model=Answer)
    async def broken(n: int) -> dict[str, Any]:
        return {"count": "many", "items": [], "total": 0.0}

    @router.get("/{n}/pieces", response_model=None)
    async def pieces(n: int) -> Response:
        parts = [b'{"values":['] + [(b"," if k else b"") + str(k / 7).encode() for k in range(n)] + [b"]}"]
        if route_class is APIRoute:  # FastAPI's own: the answer whole
            return Response(b"".join(parts), media_type="application/json", headers={"X-Seen": "1"})
        return Pieces(parts, media_type="application/json", headers={"X-Seen": "1"})

    return router


def _client(route_class: type[APIRoute]) -> TestClient:
    app = FastAPI()
    errors.install(app)
    app.include_router(_router(route_class))
    return TestClient(app)


@pytest.fixture(scope="module")
def both() -> tuple[TestClient, TestClient]:
    return _client(APIRoute), _client(OffLoopRoute)


def _items(n: int, bad: int | None = None) -> list[dict[str, Any]]:
    return [{"name": f"item {k}", "value": -1.0 if k == bad else k / 3} for k in range(n)]


BIG = 3 * BODY_IN_THREAD // 40  # items of about 40 bytes: a body three times the threshold
CASES: list[tuple[str, str, Any]] = [
    ("POST", "/x", {"json": {"items": _items(3)}}),
    ("POST", "/x", {"json": {"items": _items(BIG)}}),
    ("POST", "/x", {"json": {"items": _items(BIG, bad=BIG - 2)}}),  # 422: the item and its bound
    ("POST", "/x", {"json": {"items": _items(BIG), "surplus": 1}}),  # 422: unknown field
    ("POST", "/x", {"json": [_items(BIG)]}),  # 422: not an object
    ("POST", "/x", {"content": b'{"items": [' + b'{"name": "a", "value": 1},' * BIG + b"]}",
                    "headers": {"Content-Type": "application/json"}}),  # 422: not JSON at character N
    ("POST", "/x", {"content": b"[" * BODY_IN_THREAD + b"]" * BODY_IN_THREAD,
                    "headers": {"Content-Type": "application/json"}}),  # 400: nested too deeply
    ("POST", "/x", {"content": b'{"note": "\xff' + b"x" * BIG * 40 + b'", "items": []}',
                    "headers": {"Content-Type": "application/json"}}),  # 400: not UTF-8
    ("POST", "/x", {"content": b'{"items": []}' + b" " * BIG * 40, "headers": {"Content-Type": "text/plain"}}),
    ("POST", "/x", {"content": b'{"items": []}' + b" " * BIG * 40,
                    "headers": {"Content-Type": "application/vnd.pm1r+json"}}),
    # bodies FastAPI takes apart by name (one embedded parameter, two parameters): left to FastAPI
    ("POST", "/x/embedded", {"json": {"body": {"items": _items(BIG)}}}),
    ("POST", "/x/embedded", {"json": {"items": _items(BIG)}}),  # 422: the name is missing
    ("POST", "/x/two", {"json": {"body": {"items": _items(BIG)}, "count": 4}}),
    ("POST", "/x/two", {"json": {"body": {"items": _items(BIG, bad=3)}, "count": "four"}}),  # 422: both
    ("GET", "/x/0", {}),
    ("GET", "/x/5000", {}),
    ("GET", "/x/3/accepted", {}),
    ("GET", "/x/0/pieces", {}),
    ("GET", "/x/3000/pieces", {}),
]


@pytest.mark.parametrize(("method", "path", "kw"), CASES, ids=[f"{m} {p} {i}" for i, (m, p, _) in enumerate(CASES)])
def test_the_answers_are_fastapis_own(both: tuple[TestClient, TestClient], method: str, path: str,
                                      kw: dict[str, Any]) -> None:
    plain, offloop = (c.request(method, path, **kw) for c in both)
    assert offloop.status_code == plain.status_code, offloop.text[:300]
    assert offloop.content == plain.content
    assert offloop.headers == plain.headers


def test_an_answer_that_does_not_fit_its_model_fails_as_in_fastapi(both: tuple[TestClient, TestClient]) -> None:
    for client in both:
        with pytest.raises(ResponseValidationError, match="count"):
            client.get("/x/1/broken")


def test_a_large_body_and_every_answer_are_handled_in_a_thread(both: tuple[TestClient, TestClient]) -> None:
    def seen(client: TestClient, n: int) -> dict[str, str]:
        SEEN.clear()
        assert client.post("/x", json={"items": _items(n)}).status_code == 201
        return dict(SEEN)

    plain, offloop = both
    fastapi = seen(plain, BIG)
    assert fastapi["body"] == fastapi["answer"] == fastapi["endpoint"]  # FastAPI: all on the loop
    big, small = seen(offloop, BIG), seen(offloop, 3)
    assert big["body"] != big["endpoint"] and big["answer"] != big["endpoint"], big
    assert small["body"] == small["endpoint"] and small["answer"] != small["endpoint"], small


def test_a_body_taken_apart_by_name_is_left_to_fastapi(both: tuple[TestClient, TestClient]) -> None:
    """A body FastAPI takes apart by name (a parameter embedded under its name, or several) is not the validated
    whole the route class would hand it: FastAPI parses and validates it, on the loop, as without the class."""
    _, offloop = both
    for path, body in (("/x/embedded", {"body": {"items": _items(BIG)}}),
                       ("/x/two", {"body": {"items": _items(BIG)}, "count": 4})):
        SEEN.clear()
        assert offloop.post(path, json=body).status_code == 201
        assert SEEN["body"] == SEEN["endpoint"] and SEEN["answer"] != SEEN["endpoint"], SEEN


# ---------------------------------------------------------------------------------- the app's own routes


def _off_loop_calls(monkeypatch: pytest.MonkeyPatch, obj: object, name: str) -> list[bool]:
    """Wrap ``obj.name`` to record, for each call, whether it ran off the event loop (no loop in its thread)."""
    calls: list[bool] = []
    original = getattr(obj, name)

    def recorded(*args: Any, **kwargs: Any) -> Any:
        try:
            asyncio.get_running_loop()
            calls.append(False)
        except RuntimeError:
            calls.append(True)
        return original(*args, **kwargs)

    monkeypatch.setattr(obj, name, recorded)
    return calls


def test_health_answers_while_a_thread_holds_the_index(client: TestClient) -> None:
    """``GET /api/health`` shows the runs by status without a query: a write in a thread (which holds the index's
    lock) does not hold it up, nor the loop with it."""
    store = client.app.state.store  # type: ignore[attr-defined]
    assert client.post("/api/runs", json={"preset": "C1", "overrides": {"duration": 0.05}}).status_code == 201
    answers: list[dict[str, Any]] = []
    with store.db.lock:
        asker = threading.Thread(target=lambda: answers.append(client.get("/api/health").json()))
        asker.start()
        asker.join(DEADLINE_S)
        answered = not asker.is_alive()
    asker.join()
    assert answered, "GET /api/health waited for the index's lock"
    assert sum(answers[0]["store"]["runs"].values()) == sum(store.runs.counts().values()) >= 1


def test_lists_and_sweeps_read_and_write_the_index_off_the_loop(client: TestClient,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A page of runs or sweeps parses each row's JSON (500 rows of long events or of 4096 axis values: a second
    or more of CPU), and a sweep's spec is encoded as it is saved: in a thread, not on the loop."""
    store = client.app.state.store  # type: ignore[attr-defined]
    runs = _off_loop_calls(monkeypatch, store.runs, "list")
    sweeps = _off_loop_calls(monkeypatch, store.sweeps, "list")
    inserted = _off_loop_calls(monkeypatch, store.sweeps, "insert")
    assert client.get("/api/runs", params={"limit": 500}).status_code == 200
    assert client.get("/api/sweeps", params={"limit": 500}).status_code == 200
    r = client.post("/api/sweeps", json={"preset": "C1", "overrides": {"duration": 0.01},
                                         "axes": ["lanes.adrc.omega=100:300:2"]})
    assert r.status_code == 201, r.text
    assert runs == sweeps == inserted == [True]
    wait_for(lambda: client.get(f"/api/sweeps/{r.json()['id']}").json()["status"] == "completed", "the sweep")


def test_a_sweep_table_is_sent_in_pieces_that_join_to_the_whole() -> None:
    """The table's JSON and CSV, encoded piece by piece as they are sent, are the table: the JSON equals orjson's
    encoding of the whole (pages too), the CSV the csv module's, and no piece held is much over ``SENT`` bytes."""
    rng = np.random.default_rng(3)
    n = 30_000
    iae = rng.random(n)
    iae[::7] = np.nan
    table = pa.table({"run": np.arange(n), "lanes.adrc.omega": rng.random(n) * 100, "adrc.iae": iae,
                      "adrc.status": pa.array(["ok", "diverged", "invalid"] * (n // 3))})
    whole = {"id": "ab" * 8, "rows": n, "total": n, "offset": 0,
             "columns": {k: [None if isinstance(v, float) and v != v else v for v in col]
                         for k, col in table.to_pydict().items()}}
    pieces = list(sweeps_service._gathered(sweeps_service._json_pieces("ab" * 8, table, None, 0), 64 * 1024))
    assert len(pieces) > 3 and orjson.loads(b"".join(pieces)) == whole
    assert b"".join(pieces) == orjson.dumps(whole)
    assert max(len(p) for p in pieces) < 64 * 1024 + 2 * sweeps_service.PIECE * 25  # at most a piece over
    page = b"".join(sweeps_service._json_pieces("ab" * 8, table, 100, n - 40))
    assert orjson.loads(page)["columns"]["run"] == list(range(n - 40, n)) and orjson.loads(page)["total"] == n
    text = io.StringIO()
    csv.writer(text).writerows([table.column_names, *zip(*table.to_pydict().values(), strict=True)])
    pieces = list(sweeps_service._gathered(sweeps_service._csv_pieces(table), 64 * 1024))
    assert len(pieces) > 3 and b"".join(pieces) == text.getvalue().encode()
    assert list(sweeps_service._gathered(sweeps_service._csv_pieces(table.slice(0, 0)))) == [b"run,lanes.adrc.omega,"
                                                                                           b"adrc.iae,adrc.status\r\n"]
