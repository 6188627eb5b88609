"""The live paths against a real ``pm1r serve`` subprocess on a free loopback port: streams, mid-run changes
and killed workers (a restarted server is in test_faults.py)."""

from __future__ import annotations

import base64
import gzip
import hashlib
import json
import os
import re
import signal
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from rerun.chunk import RrdReader
from support import DEADLINE_S, FINISHED, Served, free_port, receive_all, served, stitch, wait_for
from websockets.exceptions import ConnectionClosedOK

import sim_core


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    srv = served(tmp_path_factory.mktemp("served"))
    yield srv
    srv.stop()


# --------------------------------------------------------------------------------------------- streams


def test_stream_delivers_the_whole_run_and_closes_with_its_status(server: Served) -> None:
    overrides = {"duration": 1.5}
    run = server.create(preset="demo", mode="live", realtime_factor=3.0, overrides=overrides)
    expected = sim_core.simulate(sim_core.preset("demo", overrides=overrides))
    with server.stream(run["id"], "?history=true") as ws, \
            server.stream(run["id"], "?history=true&every=10&lanes=mfc&signals=u,y") as thin:
        start = time.monotonic()
        hello, chunks, end = receive_all(ws)
        wall = time.monotonic() - start
        assert ws.close_code == 1000 and ws.close_reason == "completed"
        _, thin_chunks, thin_end = receive_all(thin)
    assert hello["lanes"] == ["adrc", "mfc", "pd"] and hello["ts"] == 0.001
    assert end["status"] == "completed" and end["t_reached"] == pytest.approx(1.5)
    # every sample exactly once, in order, equal to the engine's own run bit for bit
    assert chunks[0]["k0"] == 0 and all(a["k1"] == b["k0"] for a, b in itertools_pairs(chunks))
    for lane, result in expected.lanes.items():
        assert result.signals is not None
        for key in ("u", "y", "d_hat", "q"):
            t, v = stitch(chunks, lane, key)
            np.testing.assert_array_equal(t, result.signals["t"])
            np.testing.assert_array_equal(v, result.signals[key])
        assert end["metrics"][lane] == result.metrics
    live = [c for c in chunks if not c["history"]]
    assert len(live) <= 30 * wall + 3  # at most ~30 frames per second
    assert chunks[-1]["metrics"]["adrc"]["iae"] == pytest.approx(expected.lanes["adrc"].metrics["iae"])
    # the decimated client: one lane, two signals, samples k with k % 10 == 0
    assert thin_end["status"] == "completed"
    assert set(thin_chunks[0]["lanes"]) == {"mfc"} and set(thin_chunks[0]["lanes"]["mfc"]) == {"u", "y"}
    t, u = stitch(thin_chunks, "mfc", "u")
    assert expected.lanes["mfc"].signals is not None
    np.testing.assert_array_equal(t, expected.lanes["mfc"].signals["t"][::10])
    np.testing.assert_array_equal(u, expected.lanes["mfc"].signals["u"][::10])


def itertools_pairs(items: list[dict[str, Any]]) -> list[tuple[dict[str, Any], dict[str, Any]]]:
    return list(zip(items, items[1:], strict=False))


def test_finished_run_streams_its_history_then_closes(server: Served) -> None:
    run = server.create(preset="C1", overrides={"duration": 0.3})
    server.until(run["id"], FINISHED)
    with server.stream(run["id"], "?history=true&signals=u") as ws:
        hello, chunks, end = receive_all(ws)
    assert hello["status"] == "completed" and end["status"] == "completed"
    t, _ = stitch(chunks, "adrc", "u")
    assert len(t) == 300


def test_patch_mid_run_shows_in_the_stream_from_its_time_on(server: Served) -> None:
    overrides = {"duration": 2.0}
    change = {"lanes.adrc.kp": 40.0, "lanes.adrc.kd": 14.0}
    # wall-clock pace: the patch, sent at t >= 0.5 s, has 1.5 s to arrive before the run ends
    run = server.create(preset="demo", mode="live", realtime_factor=1.0, overrides=overrides)
    events: list[dict[str, Any]] = []

    def maybe_patch(frame: dict[str, Any]) -> None:
        if not events and frame["t_reached"] >= 0.5:
            r = server.http.patch(f"/api/runs/{run['id']}", json={"overrides": change})
            assert r.status_code == 200, r.text
            # the answer says how long the worker took to apply it, within the server's own time
            timing = {m.split(";")[0].strip(): float(m.split("dur=")[1].split(";")[0])
                      for m in r.headers["server-timing"].split(",")}
            assert 0 < timing["worker"] <= timing["app"] < r.elapsed.total_seconds() * 1000 + 1, timing
            events.append(r.json()["event"])
            going = server.run(run["id"])  # the run as the page asks for it while it goes
            assert going["status"] == "running" and going["events"] == events, going

    with server.stream(run["id"], "?history=true&signals=u,q") as ws:
        _, chunks, end = receive_all(ws, maybe_patch)
    assert end["status"] == "completed" and len(events) == 1
    event = events[0]
    assert end["events"] == events and server.run(run["id"])["events"] == events
    assert any(e == event for c in chunks for e in c["events"])  # the stream says so too
    k = event["sample"]
    assert 500 <= k < 2000 and event["t"] == pytest.approx(k * 0.001)
    # what the engine gives for the same change at the same sample
    ref = sim_core.Run(sim_core.preset("demo", overrides=overrides))
    ref.advance(k)
    ref.retune(change)
    ref.advance()
    patched = ref.result().lanes["adrc"].signals
    plain = sim_core.simulate(sim_core.preset("demo", overrides=overrides)).lanes["adrc"].signals
    assert patched is not None and plain is not None
    _, u = stitch(chunks, "adrc", "u")
    np.testing.assert_array_equal(u, patched["u"])
    np.testing.assert_array_equal(u[:k], plain["u"][:k])  # before the patch: bit-identical to no patch
    assert u[k] != plain["u"][k]  # from the patch time on: the new gains act
    _, u_mfc = stitch(chunks, "mfc", "u")
    assert plain is not None
    mfc_plain = sim_core.simulate(sim_core.preset("demo", overrides=overrides)).lanes["mfc"].signals
    assert mfc_plain is not None
    np.testing.assert_array_equal(u_mfc, mfc_plain["u"])  # the other lanes are untouched


# ------------------------------------------------------------------------------------------- failures


def test_killed_live_worker_fails_its_run_only(server: Served) -> None:
    a = server.create(preset="demo", mode="live", overrides={"duration": 120})
    b = server.create(preset="demo", mode="live", overrides={"duration": 120})
    # (killed once it has samples: a run killed before its first one keeps none, which test_queued_changes reads)
    a = wait_for(lambda: (r := server.run(a["id"]))["worker_pid"] and r["status"] == "running" and r["t"] > 0
                 and r, "run a to have recorded samples")
    server.until(b["id"], ("running",))
    with server.stream(a["id"]) as ws:
        json.loads(ws.recv(timeout=DEADLINE_S))  # hello
        os.kill(a["worker_pid"], signal.SIGKILL)
        end = None
        while end is None:
            frame = json.loads(ws.recv(timeout=DEADLINE_S))
            end = frame if frame["type"] == "end" else None
        with pytest.raises(ConnectionClosedOK):
            ws.recv(timeout=DEADLINE_S)
        assert ws.close_code == 1000 and ws.close_reason == "failed"
    failed = server.until(a["id"], ("failed",))
    assert "SIGKILL" in failed["message"] and end["status"] == "failed" and "SIGKILL" in end["message"]
    # what it had recorded is kept; the recording it was writing is not left half-written
    answer = server.http.get(f"/api/runs/{a['id']}/signals", params={"lanes": "adrc"})
    if answer.status_code != 200:  # (the server logs a traceback just after it has answered)
        time.sleep(1)
        raise AssertionError((answer.status_code, answer.text[:2000], server.log.read_text()[-6000:]))
    kept = answer.json()["lanes"]["adrc"]
    assert 0 < len(kept["t"]) == round(failed["t"] / 0.001)
    assert not list((server.data_dir / "runs").glob(f"{a['id']}*.tmp")) and "recording" not in failed["links"]
    t_b = server.run(b["id"])["t"]
    wait_for(lambda: server.run(b["id"])["t"] > t_b, "run b to go on")
    assert server.run(b["id"])["status"] == "running"
    assert server.http.post(f"/api/runs/{b['id']}/stop").json()["status"] == "stopped"
    assert server.http.get("/api/health").json()["status"] == "ok"


def test_killed_batch_worker_fails_its_run_and_is_replaced(server: Served) -> None:
    slow = {"duration": 100, "substeps": 1000, "lanes.mfc": None}  # some seconds of engine time
    run = server.create(preset="C1", overrides=slow)
    info = wait_for(lambda: (r := server.run(run["id"]))["status"] == "running" and r["worker_pid"] and r,
                    "the batch run to start")
    os.kill(info["worker_pid"], signal.SIGKILL)
    failed = server.until(run["id"], ("failed",))
    assert "SIGKILL" in failed["message"]
    health = wait_for(lambda: (h := server.http.get("/api/health").json())["workers"]["batch"]["replaced"] and h,
                      "the pool to replace its worker")
    assert health["workers"]["batch"]["replaced"] == 1
    after = server.create(preset="C1", overrides={"duration": 0.2})
    assert server.until(after["id"], FINISHED)["status"] == "completed"


# ---------------------------------------------------------------------------------------------- streams


def test_late_joiner_gets_the_history_from_zero(server: Served) -> None:
    overrides = {"duration": 2.0}
    run = server.create(preset="demo", mode="live", realtime_factor=2.0, overrides=overrides)
    wait_for(lambda: server.run(run["id"])["t"] > 0.5, "the run to be under way")
    with server.stream(run["id"], "?history=true&signals=y") as ws:
        hello, chunks, end = receive_all(ws)
    assert hello["t_reached"] > 0.5 and chunks[0]["history"] and chunks[0]["k0"] == 0
    assert end["status"] == "completed"
    expected = sim_core.simulate(sim_core.preset("demo", overrides=overrides)).lanes["pd"].signals
    assert expected is not None
    t, y = stitch(chunks, "pd", "y")
    np.testing.assert_array_equal(t, expected["t"])
    np.testing.assert_array_equal(y, expected["y"])


def test_concurrent_batch_runs_each_complete_once(server: Served) -> None:
    omegas = [100.0 + 25 * i for i in range(12)]

    def post(omega: float) -> str:
        with httpx.Client(base_url=server.base, timeout=30) as http:
            r = http.post("/api/runs", json={"preset": "C3", "overrides": {"duration": 0.3, "lanes.adrc.omega": omega}})
            assert r.status_code == 201, r.text
            run_id: str = r.json()["id"]
            return run_id

    with ThreadPoolExecutor(6) as pool:
        ids = list(pool.map(post, omegas))
    assert len(set(ids)) == len(ids)
    runs = [server.until(run_id, FINISHED) for run_id in ids]
    expected = sim_core.simulate_many([sim_core.preset("C3", overrides={"duration": 0.3, "lanes.adrc.omega": w})
                                       for w in omegas])
    for run, result in zip(runs, expected, strict=True):
        assert run["status"] == "completed"
        assert run["lanes"]["adrc"]["metrics"]["iae"] == pytest.approx(result.lanes["adrc"].metrics["iae"], rel=1e-9)


def _listening_addresses(port: int) -> set[str]:
    """Local addresses that listen on TCP ``port`` (from /proc/net/tcp: no traffic sent anywhere)."""
    found = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, _remote, state = line.split()[1:4]
        addr, hex_port = local.split(":")
        if state == "0A" and int(hex_port, 16) == port:  # LISTEN
            found.add(".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


def test_serve_rerun_runs_the_bundled_viewer_on_loopback_and_streams_live_runs_to_it(
        tmp_path: Path) -> None:
    grpc_port, web_port = free_port(), free_port()
    srv = Served(tmp_path / "data", tmp_path / "server.log", env={
        "PM1R_RERUN": "true", "PM1R_RERUN_PORT": str(grpc_port), "PM1R_RERUN_WEB_PORT": str(web_port)}).start()
    try:
        rerun = srv.http.get("/api/health").json()["rerun"]
        assert rerun["running"] and rerun["grpc"] == f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        assert _listening_addresses(grpc_port) == {"127.0.0.1"} and _listening_addresses(web_port) == {"127.0.0.1"}
        direct = httpx.get(f"http://127.0.0.1:{web_port}/", timeout=10)  # the web viewer
        assert direct.status_code == 200
        # and the same viewer from the server's own address, for a browser on another machine
        assert rerun["web"] == "/rerun/" and srv.http.get("/api/health").json()["viewer"] == "/rerun/"
        page = srv.http.get("/rerun/")
        assert page.status_code == 200 and page.content == direct.content
        csp = page.headers["content-security-policy"]  # its inline scripts by their hashes, nothing else
        inline = re.findall(rb"<script>(.*?)</script>", page.content, re.S)
        assert inline and all(f"'sha256-{base64.b64encode(hashlib.sha256(x).digest()).decode()}'" in csp
                              for x in inline)
        assert "'unsafe-inline'" not in csp.split("script-src")[1].split(";")[0] and "connect-src 'self'" in csp
        assert srv.http.get("/rerun?url=x", follow_redirects=False).headers["location"] == "/rerun/?url=x"
        # the WebAssembly copied and compressed as the server started, before any browser asked for it
        cache = tmp_path / "data" / "rerun" / "web"
        deadline = time.time() + DEADLINE_S
        while not list(cache.rglob("re_viewer_bg.wasm.gz")) and time.time() < deadline:
            time.sleep(0.2)
        assert list(cache.rglob("re_viewer_bg.wasm.gz")), "the viewer's files were not prefetched"
        with srv.http.stream("GET", "/rerun/re_viewer_bg.wasm") as wasm:  # streamed, cached by the browser
            assert wasm.status_code == 200 and wasm.headers["content-type"] == "application/wasm"
            assert "max-age" in wasm.headers["cache-control"] and wasm.headers["etag"].startswith('"rerun-sdk-')
            assert next(wasm.iter_bytes())[:4] == b"\0asm"
            etag = wasm.headers["etag"]
            # compressed for a browser that takes gzip (every one): a third of the bytes, said in its length
            assert wasm.headers["content-encoding"] == "gzip" and wasm.headers["vary"] == "Accept-Encoding"
            sent = int(wasm.headers["content-length"])
        assert srv.http.get("/rerun/re_viewer_bg.wasm", headers={"If-None-Match": etag}).status_code == 304
        kept = list((tmp_path / "data" / "rerun" / "web").rglob("re_viewer_bg.wasm"))  # fetched once, then a file
        assert len(kept) == 1 and kept[0].read_bytes()[:4] == b"\0asm"
        assert srv.http.get("/rerun/re_viewer_bg.wasm").content == kept[0].read_bytes()
        packed = kept[0].with_name("re_viewer_bg.wasm.gz")
        assert gzip.decompress(packed.read_bytes()) == kept[0].read_bytes() and sent == packed.stat().st_size
        assert sent < kept[0].stat().st_size / 2
        plain = srv.http.get("/rerun/re_viewer_bg.wasm", headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in plain.headers and plain.content == kept[0].read_bytes()
        assert plain.headers["etag"] != etag  # (another representation, another tag: no 304 across them)
        assert srv.http.get("/rerun/re_viewer_bg.wasm", headers={"If-None-Match": etag,
                                                                 "Accept-Encoding": "identity"}).status_code == 200
        for bad in ("..%2Findex.html", "a%2F..%2F..%2Fetc", "nothing-here.js", ".hidden"):
            assert srv.http.get(f"/rerun/{bad}").status_code == 404, bad
        run = srv.create(preset="demo", mode="live", realtime_factor=5.0, overrides={"duration": 1.0})
        running = srv.until(run["id"], ("running", "completed"))
        if running["status"] == "running":
            assert running["links"]["viewer"] == rerun["viewer"]
        done = srv.until(run["id"], ("completed", "failed", "stopped", "diverged"))
        assert done["status"] == "completed"
        assert not [e for e in done["events"] if e.get("warning")]  # the viewer was there: nothing to warn of
    finally:
        srv.stop()
    pid = int(rerun["pid"])

    def gone() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        return False

    wait_for(gone, "the bundled viewer to stop with the server", timeout=15)
    # the viewer binary the wheel's script started stops too: nothing listens on its ports any more
    wait_for(lambda: not _listening_addresses(grpc_port) and not _listening_addresses(web_port),
             "the viewer binary to stop with the server", timeout=15)


def test_a_running_runs_recording_is_followed_as_it_is_written_and_ends_whole(server: Served,
                                                                              tmp_path: Path) -> None:
    """``recording.rrd?follow=true``: the bytes written so far while the run goes, then the rest; at the end they
    are the run's recording file, which holds that run alone."""
    run = server.create(preset="demo", mode="live", realtime_factor=2.0, overrides={"duration": 24.0})
    got = bytearray()
    while_running = 0
    with server.http.stream("GET", f"/api/runs/{run['id']}/recording.rrd", params={"follow": "true"},
                            timeout=120) as r:
        assert r.status_code == 200 and r.headers["cache-control"] == "no-store"
        for piece in r.iter_bytes():
            if not got or len(got) // (1 << 16) != (len(got) + len(piece)) // (1 << 16):
                while_running += server.run(run["id"])["status"] == "running"  # (looked at now and then)
            got += piece
    done = server.saved(run["id"])
    assert done["status"] == "completed"
    assert while_running >= 2  # it came as the run went, not all at its end
    whole = server.http.get(f"/api/runs/{run['id']}/recording.rrd")
    assert whole.status_code == 200 and bytes(got) == whole.content
    (tmp_path / "followed.rrd").write_bytes(got)
    assert {r.recording_id for r in RrdReader(tmp_path / "followed.rrd").recordings()} == {run["id"]}
    # without follow, a running run has none yet (404 saying so); a finished one's follow is its file
    other = server.create(preset="demo", mode="live", realtime_factor=1.0, overrides={"duration": 30.0})
    server.until(other["id"], ("running",))
    r = server.http.get(f"/api/runs/{other['id']}/recording.rrd")
    assert r.status_code == 404 and "written when it ends" in r.json()["detail"]
    server.http.post(f"/api/runs/{other['id']}/stop")
    assert server.http.get(f"/api/runs/{run['id']}/recording.rrd", params={"follow": "true"}).content == whole.content
