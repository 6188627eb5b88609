"""Rerun recordings, read back without a viewer (``rerun.chunk.RrdReader`` into Arrow record batches).

Checked against the run itself: ids, entity paths, both timelines with exact integer-nanosecond steps, sample
counts and values of every lane's signals, styles, the arm, events, metrics, the blueprint; and the live
stream: to an unreachable URL (the file is still complete, promptly, with a warning) and to a receiving Rerun
process on loopback.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from numpy.typing import NDArray
from rerun.chunk import RrdReader
from rerun.error_utils import RerunWarning
from support import free_port

import sim_core
from server.recording.blueprint import ARM_HZ, ARM_SPACING, DEFAULT_SIGNALS, GROUP_OF, entity
from server.recording.sink import FILE_BATCH_SAMPLES, RecordingSink, write_recording

RUN_ID = "0123456789abcdef"
LIVE_ID = "fedcba9876543210"
STEP_NS = 1_000_000  # ts = 1 ms
RERUN = Path(sys.executable).with_name("rerun")


@dataclass
class Recording:
    """What a file holds: its stores, and per entity its static values and its timed record batches."""

    recordings: list[tuple[str, str]]
    blueprints: list[tuple[str, str]]
    static: dict[str, dict[str, list[Any]]] = field(default_factory=dict)
    timed: dict[str, list[pa.RecordBatch]] = field(default_factory=dict)
    blueprint: dict[str, dict[str, list[Any]]] = field(default_factory=dict)

    def column(self, path: str, name: str) -> tuple[NDArray[np.int64], NDArray[np.int64], list[Any]]:
        """(sample, time [ns], values) of a component column of a timed entity, in sample order."""
        samples: list[Any] = []
        times: list[Any] = []
        values: list[Any] = []
        for rb in self.timed[f"/{path}"]:
            samples += rb.column("sample").to_pylist()
            times += rb.column("time").cast(pa.int64()).to_pylist()
            values += rb.column(name).to_pylist()
        order = np.argsort(samples, kind="stable")
        return (np.asarray(samples, dtype=np.int64)[order], np.asarray(times, dtype=np.int64)[order],
                [values[i] for i in order])

    def scalars(self, path: str) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
        k, t, v = self.column(path, "Scalars:scalars")
        assert all(len(row) == 1 for row in v)
        return k, t, np.array([row[0] for row in v], dtype=np.float64)


def _collect(stream: Any, into_static: dict[str, dict[str, list[Any]]],
             into_timed: dict[str, list[pa.RecordBatch]] | None) -> None:
    for chunk in stream:
        rb = chunk.to_record_batch()
        if chunk.is_static or into_timed is None:
            cols = into_static.setdefault(chunk.entity_path, {})
            for name in rb.schema.names:
                cols.setdefault(name, []).extend(rb.column(name).to_pylist())
        else:
            into_timed.setdefault(chunk.entity_path, []).append(rb)


def read(path: Path) -> Recording:
    reader = RrdReader(path)
    rec = Recording([(s.application_id, s.recording_id) for s in reader.recordings()],
                    [(s.application_id, s.recording_id) for s in reader.blueprints()])
    _collect(reader.stream(), rec.static, rec.timed)
    for store in reader.blueprints():
        _collect(reader.stream(store=store), rec.blueprint, None)
    return rec


def read_streamed(path: Path) -> Recording:
    """A file written by ``rerun --save``, which ends without an RRD footer when the process is stopped."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="RRD file has no footer", category=RerunWarning)
        return read(path)


def packed(color: str, alpha: int = 255) -> int:
    return int(color[1:], 16) << 8 | alpha


# ------------------------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def demo() -> sim_core.Result:
    return sim_core.simulate(sim_core.preset("demo", {"duration": 2.0}))


@pytest.fixture(scope="module")
def demo_rec(demo: sim_core.Result, tmp_path_factory: pytest.TempPathFactory) -> Recording:
    path = tmp_path_factory.mktemp("rrd") / "demo.rrd"
    assert write_recording(demo, path, RUN_ID, chunk_samples=700) == []  # chunks of 700, 700, 600 samples
    return read(path)


@dataclass
class Chunked:
    result: sim_core.Result
    rec: Recording
    retune_t: float


@pytest.fixture(scope="module")
def chunked(tmp_path_factory: pytest.TempPathFactory) -> Chunked:
    """A resumable run in chunks of 250 samples, retuned live at t = 1 s, logged chunk by chunk."""
    path = tmp_path_factory.mktemp("rrd") / "chunked.rrd"
    run = sim_core.Run(sim_core.preset("demo", {"duration": 2.0}))
    with RecordingSink(path, LIVE_ID) as sink:
        sink.start(run.scenario)
        while not run.done:
            if run.k == 1000:
                new = run.retune({"lanes.adrc.omega": 80.0, "plant.u_max": 10.0})
                sink.log_event(run.t, "retune lanes.adrc.omega=80 plant.u_max=10", scenario=new)
            sink.log_chunk(run.advance(250))
        assert sink.finish(run.metrics()) == []
    return Chunked(run.result(), read(path), 1.0)


# ------------------------------------------------------------------------------------------------ contents


def test_ids_and_stores(demo_rec: Recording) -> None:
    assert demo_rec.recordings == [("pm1r", RUN_ID)]
    assert [app for app, _ in demo_rec.blueprints] == ["pm1r"]


def test_every_signal_of_every_lane_is_an_entity(demo: sim_core.Result, demo_rec: Recording) -> None:
    assert set(DEFAULT_SIGNALS) == {"q_ref", "q", "y", "u", "u_cmd", "e", "e_true", "d_hat", "d_true", "d_total"}
    for lane in demo.lanes:
        for sig in sim_core.SIGNALS:
            if sig != "t":  # the sample time is the `time` timeline
                assert (f"/{entity(lane, sig)}" in demo_rec.timed) == (sig in DEFAULT_SIGNALS), sig
        for path in ("control/u_max", "control/u_min", "arm/link", "arm/reference"):
            assert f"/lanes/{lane}/{path}" in demo_rec.timed
        assert f"/lanes/{lane}/arm/pivot" in demo_rec.static
        assert f"/lanes/{lane}/metrics" in demo_rec.static
    assert entity("adrc", "q") == "lanes/adrc/output/q" and entity("pd", "d_hat") == "lanes/pd/disturbance/d_hat"
    assert {"/scenario", "/metrics"} <= set(demo_rec.static)


def test_timelines_are_exact_and_counts_and_values_equal_the_run(demo: sim_core.Result, demo_rec: Recording
                                                                 ) -> None:
    for lane, res in demo.lanes.items():
        assert res.signals is not None
        n = res.signals["t"].shape[0]
        for sig in DEFAULT_SIGNALS:
            k, t_ns, values = demo_rec.scalars(entity(lane, sig))
            assert k.tolist() == list(range(n)), sig
            assert np.array_equal(t_ns, k * STEP_NS)  # integer nanoseconds, no 999999/1000001 steps
            assert set(np.diff(t_ns).tolist()) == {STEP_NS}
            np.testing.assert_array_equal(values, res.signals[sig], err_msg=f"{lane} {sig}")
    for rb in demo_rec.timed[f"/{entity('adrc', 'u')}"]:
        assert rb.schema.field("time").type == pa.duration("ns")
        assert rb.schema.field("sample").type == pa.int64()


def test_the_recorded_signals_can_be_chosen(demo: sim_core.Result, tmp_path: Path) -> None:
    write_recording(demo, tmp_path / "all.rrd", RUN_ID, signals=tuple(GROUP_OF))
    rec = read(tmp_path / "all.rrd")
    signals = demo.lanes["mfc"].signals
    assert signals is not None
    for sig in ("energy", "q_link", "current"):
        np.testing.assert_array_equal(rec.scalars(entity("mfc", sig))[2], signals[sig])
    with pytest.raises(ValueError, match="signals: nope unknown"):
        RecordingSink(tmp_path / "bad.rrd", RUN_ID, signals=("q", "nope"))


def test_saturation_limits_span_the_run(demo: sim_core.Result, demo_rec: Recording) -> None:
    u_max = demo.scenario.plant.u_max
    assert u_max is not None
    k, _, v = demo_rec.scalars("lanes/mfc/control/u_max")
    assert k[0] == 0 and k[-1] == demo.scenario.n_samples - 1 and np.all(v == u_max)
    assert np.all(demo_rec.scalars("lanes/mfc/control/u_min")[2] == -u_max)


def test_series_are_styled_once_per_entity_in_lane_colours(demo_rec: Recording) -> None:
    style = demo_rec.static
    for lane, color in (("adrc", "#1f77b4"), ("mfc", "#ff7f0e"), ("pd", "#883300")):
        u = style[f"/{entity(lane, 'u')}"]
        assert u["SeriesLines:names"] == [[f"{lane} u"]]
        assert u["SeriesLines:colors"] == [[packed(color)]]
        d_hat = style[f"/{entity(lane, 'd_hat')}"]["SeriesLines:colors"]
        d_true = style[f"/{entity(lane, 'd_true')}"]["SeriesLines:colors"]
        assert d_hat == [[packed(color)]] and d_true != d_hat  # estimate and truth told apart
        assert style[f"/{entity(lane, 'd_true')}"]["SeriesLines:names"] == [[f"{lane} d_true"]]
        assert style[f"/{entity(lane, 'q_ref')}"]["SeriesLines:colors"] != style[f"/{entity(lane, 'q')}"][
            "SeriesLines:colors"]


def test_scenario_document_and_metrics(demo: sim_core.Result, demo_rec: Recording) -> None:
    doc = demo_rec.static["/scenario"]
    assert doc["TextDocument:media_type"] == [["text/markdown"]]
    match = re.search(r"```json\n(.*)\n```", doc["TextDocument:text"][0][0], re.S)
    assert match is not None and json.loads(match.group(1)) == demo.scenario.to_data()
    table = demo_rec.static["/metrics"]["TextDocument:text"][0][0]
    assert "iae [rad s]" in table and f"| pd | {demo.lanes['pd'].metrics['iae']:.6g} |" in table
    for lane, res in demo.lanes.items():
        values = demo_rec.static[f"/lanes/{lane}/metrics"]
        for name, value in res.metrics.items():
            assert values[name] == [[value]], (lane, name)


def test_the_arm_swings_at_a_decimated_rate(demo: sim_core.Result, demo_rec: Recording) -> None:
    sc = demo.scenario
    stride = round(1.0 / (ARM_HZ * sc.ts))
    length = sc.plant.L
    for i, lane in enumerate(demo.lanes):
        sig = demo.lanes[lane].signals
        assert sig is not None
        k, t_ns, strips = demo_rec.column(f"lanes/{lane}/arm/link", "LineStrips2D:strips")
        assert k.tolist() == list(range(0, sc.n_samples, stride)) and np.array_equal(t_ns, k * STEP_NS)
        pts = np.array([row[0] for row in strips])  # one strip of two points per frame
        x0 = i * ARM_SPACING * length
        np.testing.assert_allclose(pts[:, 0], [[x0, 0.0]] * len(k), atol=1e-6)
        q = sig["q_link"][k]
        # q_link = 0 hangs down; Rerun's 2D y points down, so the physical (L sin q, -L cos q) is logged y-negated
        np.testing.assert_allclose(pts[:, 1, 0], x0 + length * np.sin(q), atol=1e-6)
        np.testing.assert_allclose(pts[:, 1, 1], length * np.cos(q), atol=1e-6)
        _, _, ghost = demo_rec.column(f"lanes/{lane}/arm/reference", "LineStrips2D:strips")
        q_ghost = sig["q_ref"][k] * sc.plant.eta / sc.plant.out_gain
        np.testing.assert_allclose(np.array([row[0] for row in ghost])[:, 1, 0], x0 + length * np.sin(q_ghost),
                                   atol=1e-6)
        _, _, colors = demo_rec.column(f"lanes/{lane}/arm/reference", "LineStrips2D:colors")
        assert all(c[0] & 0xFF < 255 for c in colors)  # the ghost is translucent


def test_the_blueprint_has_linked_time_series_and_the_arm(demo_rec: Recording) -> None:
    bp = demo_rec.blueprint
    views = {cols["ViewBlueprint:display_name"][0][0]: (path, cols["ViewBlueprint:class_identifier"][0][0])
             for path, cols in bp.items() if "ViewBlueprint:display_name" in cols}
    series = ["Output vs reference [rad]", "Control voltage [V]", "Disturbance estimate vs truth [rad/s^2]",
              "Tracking error [rad]"]
    for name in series:
        path, kind = views[name]
        assert kind == "TimeSeries"
        assert bp[f"{path}/TimeAxis"]["TimeAxis:link"] == [[2]]  # LinkAxis.LinkToGlobal
    assert views["Arm"][1] == "2D"
    queries = bp[f"{views['Output vs reference [rad]'][0]}/ViewContents"]["ViewContents:query"][0]
    assert queries == ["/lanes/adrc/output/**", "/lanes/mfc/output/**", "/lanes/pd/output/**"]
    assert bp["/time_panel"]["TimePanelBlueprint:timeline"] == [["time"]]


def test_a_chunked_run_with_a_live_retune(chunked: Chunked) -> None:
    rec, res = chunked.rec, chunked.result
    assert rec.recordings == [("pm1r", LIVE_ID)]
    for lane, lane_res in res.lanes.items():
        assert lane_res.signals is not None
        for sig in ("q", "u", "d_hat", "d_true", "e"):
            k, t_ns, values = rec.scalars(entity(lane, sig))
            assert k.tolist() == list(range(2000)) and np.array_equal(t_ns, k * STEP_NS)
            np.testing.assert_array_equal(values, lane_res.signals[sig])
    k, t_ns, text = rec.column("events", "TextLog:text")
    assert text == [["retune lanes.adrc.omega=80 plant.u_max=10"]]
    assert k.tolist() == [1000] and t_ns.tolist() == [1_000_000_000]
    k, _, u_max = rec.scalars("lanes/adrc/control/u_max")  # the limit lines follow the retune
    assert np.all(u_max[k < 1000] == 12.0) and np.all(u_max[k >= 1000] == 10.0)


@pytest.mark.parametrize("deferred", [False, True])
def test_a_live_run_in_frames_keeps_every_sample_in_few_file_chunks(tmp_path: Path, deferred: bool) -> None:
    """A worker hands the sink a frame of samples at a time (33 at 30 frames/s); the file gets them joined in
    batches of ``FILE_BATCH_SAMPLES``: every sample of every signal, the arm at ``ARM_HZ``, the limits whole.
    Deferred (a live worker's), a batch's calls are queued and made one at a time by ``work``: the same file."""
    run = sim_core.Run(sim_core.preset("demo", {"duration": 1.2 * FILE_BATCH_SAMPLES * 0.001}))  # (1 ms samples)
    frame = 33
    queued = 0
    with RecordingSink(tmp_path / "frames.rrd", LIVE_ID, deferred=deferred) as sink:
        sink.start(run.scenario)
        while not run.done:
            if run.k % 990 == 0:  # events come between chunks, as retunes do; joined in the file as well
                sink.log_event(run.t, f"note at sample {run.k}")
            sink.log_chunk(run.advance(frame))
            before = sink.queued
            queued = max(queued, before)
            assert sink.work() == (before > 0)  # (a call a frame, when one is queued)
        assert (queued > 10) == deferred, queued  # a batch's calls queued (one per entity), or made at once
        assert sink.finish(run.metrics()) == []
        with pytest.raises(sim_core.RunStateError, match="closed"):
            sink.log_chunk(sim_core.Chunk(run.k, np.zeros(0), {}, {}))
    rec = read(tmp_path / "frames.rrd")
    res, sc = run.result(), run.scenario
    n = sc.n_samples
    per_batch = -(-FILE_BATCH_SAMPLES // frame) * frame  # whole frames up to at least FILE_BATCH_SAMPLES
    assert n > per_batch  # the run spans more than one batch
    stride = round(1.0 / (ARM_HZ * sc.ts))
    for lane, lane_res in res.lanes.items():
        signals = lane_res.signals
        assert signals is not None
        for sig in DEFAULT_SIGNALS:
            k, t_ns, values = rec.scalars(entity(lane, sig))
            assert k.tolist() == list(range(n)) and np.array_equal(t_ns, k * STEP_NS), (lane, sig)
            np.testing.assert_array_equal(values, signals[sig], err_msg=f"{lane} {sig}")
            assert len(rec.timed[f"/{entity(lane, sig)}"]) == -(-n // per_batch)  # one file chunk a batch
        k, _, strips = rec.column(f"lanes/{lane}/arm/link", "LineStrips2D:strips")
        assert k.tolist() == list(range(0, n, stride))
        tips = np.array([row[0][1] for row in strips])
        x0 = list(res.lanes).index(lane) * ARM_SPACING * sc.plant.L
        np.testing.assert_allclose(tips[:, 0], x0 + sc.plant.L * np.sin(signals["q_link"][k]), atol=1e-6)
        k, _, u_max = rec.scalars(f"lanes/{lane}/control/u_max")
        assert k[0] == 0 and k[-1] == n - 1 and np.all(u_max == sc.plant.u_max)
    k, t_ns, text = rec.column("events", "TextLog:text")
    assert k.tolist() == list(range(0, n, 990)) and np.array_equal(t_ns, k * STEP_NS)
    assert text == [[f"note at sample {i}"] for i in k]


def test_a_diverged_lane_has_the_samples_its_result_keeps(tmp_path: Path) -> None:
    sc = sim_core.preset("C1-motor", {"duration": 1.0, "plant.u_max": None, "lanes.mfc.alpha_hat": 0.05})
    res = sim_core.simulate(sc)
    mfc = res.lanes["mfc"]
    assert mfc.status == "diverged" and mfc.signals is not None
    n_keep = mfc.signals["t"].shape[0]
    # the chunk the engine hands a live run: the lane NaN-filled after it diverged
    full = {lane: dict(r.signals) for lane, r in res.lanes.items() if r.signals is not None}
    for key, arr in full["mfc"].items():
        padded = full["adrc"][key].copy()
        if key not in ("t", "q_ref", "dq_ref", "ddq_ref"):
            padded[:] = np.nan
            padded[:n_keep] = arr
        full["mfc"][key] = padded
    chunk = sim_core.Chunk(0, full["adrc"]["t"], full, {"adrc": "completed", "mfc": "diverged"})
    with RecordingSink(tmp_path / "div.rrd", RUN_ID) as sink:
        sink.start(sc)
        sink.log_chunk(chunk)
        sink.finish(res.metrics(), res.message)
    rec = read(tmp_path / "div.rrd")
    assert rec.scalars(entity("mfc", "q"))[0].tolist() == list(range(n_keep))
    assert rec.scalars(entity("adrc", "q"))[0].tolist() == list(range(sc.n_samples))
    assert "/lanes/mfc/control/u_max" not in rec.timed  # plant.u_max = null: no limits to show
    assert "diverged at t" in rec.static["/metrics"]["TextDocument:text"][0][0]


# ------------------------------------------------------------------------------------------------ live


def test_an_unreachable_viewer_never_blocks_and_the_file_is_complete(tmp_path: Path, poll: Callable[..., Any]
                                                                    ) -> None:
    url = f"rerun+http://127.0.0.1:{free_port()}/proxy"
    run = sim_core.Run(sim_core.preset("demo", {"duration": 1.0}))
    start = time.monotonic()
    sink = RecordingSink(tmp_path / "down.rrd", LIVE_ID, grpc_url=url, live_timeout=2.0)
    sink.start(run.scenario)
    while not run.done:
        sink.log_chunk(run.advance(100))
    poll(lambda: sink.live_error, "the sink to notice the viewer is down", timeout=3.0)  # known during the run
    assert "ConnectionRefusedError" in str(sink.live_error)
    out = sink.finish(run.metrics())
    assert time.monotonic() - start < 4.0
    assert len(out) == 1 and url in out[0] and "the recording file is complete" in out[0]
    rec = read(tmp_path / "down.rrd")
    assert rec.scalars(entity("pd", "u"))[0].tolist() == list(range(1000))
    assert "/metrics" in rec.static


@pytest.fixture
def receiver(tmp_path: Path, poll: Callable[..., Any]) -> Iterator[tuple[str, Path]]:
    """The Rerun binary from the wheel, listening on loopback and saving what it receives to a file."""
    port = free_port()
    out = tmp_path / "received.rrd"
    # its own config/data directories: hermetic, and a first session sends no usage data
    env = {**os.environ, **{k: str(tmp_path / k) for k in ("XDG_CONFIG_HOME", "XDG_DATA_HOME", "XDG_CACHE_HOME")}}
    proc = subprocess.Popen([str(RERUN), "--bind", "127.0.0.1", "--port", str(port), "--save", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def listening() -> bool:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
        except OSError:
            return False
        return True

    try:
        poll(listening, "the Rerun receiver to listen", timeout=20.0)
        yield f"rerun+http://127.0.0.1:{port}/proxy", out
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_a_live_run_streams_to_a_viewer_on_loopback(tmp_path: Path, receiver: tuple[str, Path],
                                                    poll: Callable[..., Any]) -> None:
    url, received = receiver
    run = sim_core.Run(sim_core.preset("demo", {"duration": 1.0}))
    with RecordingSink(tmp_path / "live.rrd", LIVE_ID, grpc_url=url) as sink:
        sink.start(run.scenario)
        while not run.done:
            sink.log_chunk(run.advance(100))
        sink.log_event(run.t, "stopped")
        assert sink.finish(run.metrics()) == []

    def arrived() -> Recording | None:
        try:
            rec = read_streamed(received)
            k, _, u = rec.scalars(entity("adrc", "u"))
        except (OSError, RuntimeError, KeyError):
            return None  # not (all) written yet: missing, ends mid-message, or lacks the entity
        return rec if k.size == 1000 and "/metrics" in rec.static else None

    rec = poll(arrived, "the live stream to reach the receiver", timeout=20.0)
    assert rec.recordings == [("pm1r", LIVE_ID)] and rec.blueprints
    result = run.result().lanes["adrc"].signals
    assert result is not None
    np.testing.assert_array_equal(rec.scalars(entity("adrc", "u"))[2], result["u"])
