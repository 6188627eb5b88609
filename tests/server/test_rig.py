"""The rig protocol, pm1r rig and pm1r run --rig: codecs, the lockstep loop equal to the simulation, real time
with latency and jitter, the watchdog, the voltage limit, and bad input on either end."""

from __future__ import annotations

import csv
import math
import re
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from support import Rig

import sim_core
from server.cli import main
from server.rig import protocol as pr
from server.rig.link import UdpLink
from server.rig.virtual import RigOptions, VirtualRig, _Backlash

REPO = Path(__file__).resolve().parents[2]
KEYS = ("y", "u", "u_cmd", "d_hat")


# ------------------------------------------------------------------------------------------------ codecs


MESSAGES = [
    pr.Open(0.001),
    pr.Sample(0, 0.0, 0.0, 0.0, math.nan, pr.Flag(0)),
    pr.Sample(4_000_000_000, 1234.567, -0.1 / 3, 11.999999999999998, 3.1e-4, pr.Flag.WATCHDOG | pr.Flag.CLAMPED),
    pr.Voltage(7, -12.0),
    pr.Voltage(2**32 - 1, 5e-324),
    pr.Close(99),
    pr.Refusal("busy: a session with 127.0.0.1:5000 is open"),
]


def _same(a: pr.Message, b: pr.Message) -> bool:
    if isinstance(a, pr.Sample) and isinstance(b, pr.Sample):  # NaN != NaN
        return (a.seq, a.t, a.q, a.u, a.flags) == (b.seq, b.t, b.q, b.u, b.flags) and (
            a.rtt == b.rtt or (math.isnan(a.rtt) and math.isnan(b.rtt)))
    return a == b


@pytest.mark.parametrize("msg", MESSAGES, ids=lambda m: type(m).__name__)
def test_every_message_reads_back_the_same_from_a_datagram_and_a_line(msg: pr.Message) -> None:
    assert _same(pr.decode(pr.encode(msg)), msg)
    line = pr.encode_line(msg)
    assert line.endswith(b"\n") and line.count(b"\n") == 1
    assert _same(pr.decode_line(line), msg)
    if isinstance(msg, pr.Voltage):  # what a controller's NumPy arithmetic hands over reads back the same
        assert pr.decode_line(pr.encode_line(pr.Voltage(msg.seq, np.float64(msg.u)))) == msg


def test_the_datagram_layout_is_the_documented_one() -> None:
    # docs/rig.md: "PR", version 1, kind, then little-endian fields
    data = pr.encode(pr.Voltage(258, 1.5))
    assert data == b"PR\x01U" + (258).to_bytes(4, "little") + np.float64(1.5).tobytes()
    sample = pr.encode(pr.Sample(1, 0.001, 0.25, -3.0, 2e-4, pr.Flag.WATCHDOG))
    assert len(sample) == 44 and sample[:4] == b"PR\x01S" and sample[8:10] == b"\x01\x00"
    assert np.frombuffer(sample[12:], dtype="<f8").tolist() == [0.001, 0.25, -3.0, 2e-4]
    assert pr.encode_line(pr.Voltage(3, 0.1)) == b"U 3 0.1\n"


GARBAGE = [
    (b"", "shorter than the 4-byte header"),
    (b"XX\x01U" + bytes(12), "magic b'XX'"),
    (b"PR\x02U" + bytes(12), "version 2"),
    (b"PR\x01Z" + bytes(12), "kind b'Z': unknown"),
    (b"PR\x01U" + bytes(11), "a U datagram of 15 bytes: it has 16"),
    (pr.encode(pr.Voltage(1, 1.0))[:8] + np.float64(math.nan).tobytes(), "u = nan: must be a finite number"),
    (pr.encode(pr.Sample(0, 0.0, 0.0, 0.0, 0.0))[:8] + b"\x00\x01" + bytes(34), "flags = 0x100: unknown bits"),
    (b"PR\x01E\x05\x00abc", "a refusal of 9 bytes: its head announces 11"),
]


@pytest.mark.parametrize(("data", "why"), GARBAGE)
def test_a_datagram_that_is_no_message_is_refused_saying_why(data: bytes, why: str) -> None:
    with pytest.raises(pr.ProtocolError, match=re.escape(why)):
        pr.decode(data)


@pytest.mark.parametrize(("line", "why"), [
    (b"U 1\n", "a U line has 2 fields"),
    (b"U -1 2.0\n", "seq = '-1': not a non-negative integer"),
    (b"U 1 volts\n", "u = 'volts': not a number"),
    (b"U 1 inf\n", "u = inf: must be a finite number"),
    (b"O 0\n", "ts = 0.0: must be a finite number of seconds > 0"),
    (b"HELLO\n", "unknown kind 'HELLO'"),
    (b"S 1 \xff\n", "not ASCII"),
])
def test_a_line_that_is_no_message_is_refused_saying_why(line: bytes, why: str) -> None:
    with pytest.raises(pr.ProtocolError, match=re.escape(why)):
        pr.decode_line(line)


def test_backlash_holds_the_measured_angle_until_the_gap_is_closed() -> None:
    play = _Backlash(0.2, 0.0)
    # the drive moves 0.3 up, back 0.15, up again: the output moves only beyond the half-gap 0.1 either side
    seen = [play(q) for q in (0.05, 0.1, 0.3, 0.25, 0.15, 0.2, 0.35)]
    assert seen == pytest.approx([0.0, 0.0, 0.2, 0.2, 0.2, 0.2, 0.25])


# ----------------------------------------------------------------------------------------- rigs to drive


@pytest.fixture(scope="module")
def lockstep() -> Iterator[Rig]:
    rig = Rig("--udp", "127.0.0.1:0", "--preset", "C2", "--lockstep", "--timeout", "2")
    yield rig
    rig.close()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def _column(rows: list[dict[str, str]], key: str) -> np.ndarray:
    return np.array([float(r[key]) for r in rows])


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(["run", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize(("preset", "lane", "overrides"), [
    ("C2", "adrc", []),
    ("C2", "mfc", []),
    ("C2", "pd", ["--set", 'lanes.pd={"controller": "pd", "ki": 2.0, "derivative": "algebraic"}']),
])
def test_a_lane_against_the_ideal_rig_in_lockstep_gives_the_simulated_run(
        lockstep: Rig, tmp_path: Path, capsys: pytest.CaptureFixture[str], preset: str, lane: str,
        overrides: list[str]) -> None:
    out = tmp_path / "rig.csv"
    code, text, err = _run(capsys, "--preset", preset, "--lane", lane, *overrides, "--duration", "1",
                           "--rig", lockstep.address, "--csv", str(out))
    assert code == 0, err
    assert "1000 of 1000 samples" in text and "deadline misses: 0" in text and "round trip" in text
    rows = _rows(out)
    assert {r["lane"] for r in rows} == {lane} and len(rows) == 1000
    assert list(rows[0]) == ["lane", "t", "q_ref", "y", "e", "u", "u_cmd", "d_hat", "rtt", "u_rig", "t_rig", "flags"]
    sc = sim_core.preset(preset, {"duration": 1.0} | ({"lanes.pd": {"controller": "pd", "ki": 2.0,
                                                                     "derivative": "algebraic"}} if overrides else {}))
    sim = sim_core.simulate(sc).lanes[lane].signals
    assert sim is not None
    for key in KEYS:
        np.testing.assert_allclose(_column(rows, key), sim[key], rtol=0, atol=1e-9, err_msg=key)
    np.testing.assert_array_equal(_column(rows, "t"), sim["t"])
    np.testing.assert_array_equal(_column(rows, "t_rig"), sim["t"])
    np.testing.assert_array_equal(_column(rows, "u_rig"), _column(rows, "u"))  # the rig applied what was sent
    assert np.all(_column(rows, "flags") == 0) and np.all(np.isfinite(_column(rows, "rtt")))
    assert np.abs(sim["u"]).max() == 12.0  # the limit was reached: the law saturated as the simulation's did


def _session(address: str, answer: float, n: int, ts: float = 0.001) -> list[pr.Sample]:
    """A session by hand: open, answer ``n`` samples with ``answer`` volts, take the next, close."""
    host, port = address.removeprefix("udp://").rsplit(":", 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.connect((host, int(port)))
        link = UdpLink(sock)
        link.send(pr.Open(ts))
        samples: list[pr.Sample] = []
        while len(samples) <= n:
            got = link.receive(5.0)
            assert got is not None, "the rig went silent"
            assert isinstance(got.message, pr.Sample), got.message
            samples.append(got.message)
            if len(samples) <= n:
                link.send(pr.Voltage(got.message.seq, answer))
        link.send(pr.Close(n - 1))
    return samples


def test_the_rig_clamps_to_its_limit_and_says_so_and_keeps_serving_after_garbage(lockstep: Rig) -> None:
    host, port = lockstep.address.removeprefix("udp://").rsplit(":", 1)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.sendto(b"hello rig", (host, int(port)))
        sock.sendto(b"PR\x01U" + bytes(3), (host, int(port)))
    samples = _session(lockstep.address, 100.0, 3)
    assert [s.seq for s in samples] == [0, 1, 2, 3]
    assert samples[0].u == 0.0 and samples[0].flags == pr.Flag(0)  # nothing applied before the first answer
    assert all(s.u == 12.0 and s.flags == pr.Flag.CLAMPED for s in samples[1:])  # C2's u_max
    assert samples[1].q > samples[0].q  # and it was applied: the arm moves up
    assert any("ignored bytes from" in line and "magic b'he'" in line for line in lockstep.lines)


def test_a_controller_with_another_sampling_time_is_refused(lockstep: Rig, capsys: pytest.CaptureFixture[str]) -> None:
    code, _out, err = _run(capsys, "--preset", "C2", "--lane", "adrc", "--set", "ts=0.002", "--duration", "0.1",
                           "--rig", lockstep.address)
    assert code == 1
    assert "refused: this rig samples at ts = 0.001 s, the controller at 0.002 s" in err


# ------------------------------------------------------------------------------------------------ real time


def test_with_latency_and_jitter_the_misses_and_round_trips_are_reported_and_the_run_completes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # ts = 2 ms; a voltage must take effect within 0.8 ms of its sample, and each way takes 0.1 to 0.5 ms: more
    # than 0.6 ms both ways one time in eight at least, less than 0.45 ms more than half the time
    rig = Rig("--udp", "127.0.0.1:0", "--preset", "C1", "--set", "ts=0.002", "--latency", "0.1", "--jitter", "0.4",
              "--deadline", "0.8", "--seed", "3")
    try:
        out = tmp_path / "late.csv"
        code, text, err = _run(capsys, "--preset", "C1", "--lane", "adrc", "--set", "ts=0.002", "--duration", "0.6",
                               "--rig", rig.address, "--csv", str(out), "--rig-timeout", "5")
    finally:
        rig.close()
    assert code == 0, err
    rows = _rows(out)
    assert len(rows) == 300 and "300 of 300 samples" in text
    flags = _column(rows, "flags")
    missed = (np.nan_to_num(flags).astype(int) & int(pr.Flag.WATCHDOG)) != 0
    assert 0 < missed.sum() < 300
    assert f"deadline misses: {missed.sum()} " in text
    assert np.all(_column(rows, "u_rig")[missed] == 0.0)  # the watchdog's 0 V
    rtt = _column(rows, "rtt")
    assert np.all(rtt[np.isfinite(rtt)] >= 0.2e-3)  # at least the two latencies
    assert np.all(rtt[np.isfinite(rtt) & ~missed] <= 0.8e-3)  # in time: within the deadline
    assert "round trip (sample taken to voltage in effect, the rig's clock): median" in text
    assert any(line.startswith("session with ") and "deadline misses" in line for line in rig.lines)


def test_the_watchdog_applies_0_V_and_says_so_when_the_controller_stops_answering() -> None:
    sc = sim_core.preset("C1", {"ts": 0.01, "lanes.adrc.omega": 100})
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server:
        server.bind(("127.0.0.1", 0))
        rig = VirtualRig(sc, RigOptions(timeout=0.3), lambda line: None)
        thread = threading.Thread(target=rig.serve, args=(UdpLink(server), 0.05), daemon=True)
        thread.start()
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.connect(server.getsockname())
                link = UdpLink(sock)
                link.send(pr.Open(0.01))
                samples: list[pr.Sample] = []
                while True:
                    got = link.receive(2.0)
                    if got is None:  # the rig ended the session: no answer for 0.3 s
                        break
                    assert isinstance(got.message, pr.Sample)
                    samples.append(got.message)
                    if got.message.seq < 20:  # answers the first 20 samples, then stops
                        link.send(pr.Voltage(got.message.seq, 3.0))
        finally:
            rig.stop()
            thread.join(5)
    answered = [s for s in samples if 1 <= s.seq <= 20]
    # answered in 10 ms mostly (a loaded machine may delay a few past their deadline)
    assert sum(s.u == 3.0 and not s.flags & pr.Flag.WATCHDOG for s in answered) >= 5
    silent = [s for s in samples if s.seq > 20]
    assert len(silent) >= 20  # 0.3 s of 10 ms samples before the session ends
    assert all(s.u == 0.0 and s.flags & pr.Flag.WATCHDOG for s in silent)
    assert rig.reports[-1].misses >= len(silent) and "no answer in time for 0.3 s" in rig.reports[-1].ended


def test_an_encoder_rounds_the_measured_angle_to_its_counts() -> None:
    sc = sim_core.preset("C1", {"disturbance.enabled": False})
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server:
        server.bind(("127.0.0.1", 0))
        rig = VirtualRig(sc, RigOptions(lockstep=True, encoder_counts=1000), lambda line: None)
        thread = threading.Thread(target=rig.serve, args=(UdpLink(server), 0.05), daemon=True)
        thread.start()
        try:
            samples = _session("udp://{}:{}".format(*server.getsockname()), 12.0, 300)
        finally:
            rig.stop()
            thread.join(5)
    counts = np.array([s.q for s in samples]) / (2 * math.pi / 1000)
    assert np.allclose(counts, np.round(counts), rtol=0, atol=1e-9) and counts[-1] >= 2


# -------------------------------------------------------------------------------------------- serial line


def test_a_lane_against_the_rig_on_a_pseudo_terminal_gives_the_simulated_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rig = Rig("--serial", "--preset", "C3", "--lockstep")
    try:
        assert rig.address.startswith("serial:/dev/")
        out = tmp_path / "serial.csv"
        code, text, err = _run(capsys, "--preset", "C3", "--lane", "mfc", "--duration", "0.5", "--rig", rig.address,
                               "--csv", str(out))
    finally:
        rig.close()
    assert code == 0, err
    sim = sim_core.simulate(sim_core.preset("C3", {"duration": 0.5})).lanes["mfc"].signals
    assert sim is not None
    rows = _rows(out)
    for key in KEYS:
        np.testing.assert_allclose(_column(rows, key), sim[key], rtol=0, atol=1e-9, err_msg=key)


# ---------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(("args", "why"), [
    (["--lane", "nope", "--rig", "udp://127.0.0.1:9"], "--lane 'nope': not a lane of C2 (lanes: adrc, mfc)"),
    (["--rig", "udp://127.0.0.1:9"], "--rig runs one lane: name it with --lane (lanes: adrc, mfc)"),
    (["--lane", "adrc"], "--lane names the lane run against a rig: give the rig with --rig ADDRESS"),
    (["--lane", "mfc", "--set", "lanes.mfc.derivative=exact", "--rig", "udp://127.0.0.1:9"],
     "lanes.mfc.derivative = 'exact': reads the plant's true derivatives"),
    (["--lane", "adrc", "--rig", "tcp://127.0.0.1:9"], "expected udp://HOST:PORT or serial:PATH"),
    (["--lane", "adrc", "--rig", "udp://127.0.0.1"], "expected HOST:PORT with a port 0 .. 65535"),
    (["--lane", "adrc", "--rig", "udp://127.0.0.1:0"], "port 0 is no rig's"),
])
def test_bad_rig_options_are_refused_with_exit_2(capsys: pytest.CaptureFixture[str], args: list[str],
                                                 why: str) -> None:
    code, _out, err = _run(capsys, "--preset", "C2", *args)
    assert code == 2
    assert why in err


@pytest.mark.parametrize(("args", "why"), [
    (["--udp", "127.0.0.1:0", "--lockstep", "--latency", "1"], "--lockstep has no clock"),
    (["--udp", "127.0.0.1:0", "--deadline", "2"], "--deadline 2 ms: allowed 0 < MS <= the sample time ts = 1 ms"),
    (["--udp", "nohost"], "expected HOST:PORT"),
    (["--udp", "256.1.1.1:5"], "--udp 256.1.1.1:5: cannot listen there"),
    (["--udp", "127.0.0.1:0", "--jitter", "-1"], "allowed 0 <= MS <= 10000"),
    (["--serial", "--encoder-counts", "0"], "allowed 1 <= N <= 2^31 counts per turn"),
])
def test_bad_rig_command_lines_are_refused_with_exit_2(capsys: pytest.CaptureFixture[str], args: list[str],
                                                       why: str) -> None:
    code = main(["rig", *args])
    assert code == 2
    assert why in capsys.readouterr().err


def _fake_rig(reply: bytes | None) -> tuple[socket.socket, threading.Thread]:
    """A socket that answers every datagram with ``reply`` (None: never)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.1)

    def serve() -> None:
        while sock.fileno() >= 0:
            try:
                _data, peer = sock.recvfrom(512)
            except (TimeoutError, OSError):
                continue
            if reply is not None:
                for _ in range(3):
                    sock.sendto(reply, peer)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return sock, thread


@pytest.mark.parametrize(("reply", "why"), [
    (b"\x00garbage", "sent no sample within 0.5 s; it sent 3 datagrams or lines that are not the rig protocol v1 "
                     "(the first: magic b'\\x00g': not a pm1r rig datagram"),
    (None, "sent no sample within 0.5 s"),
])
def test_a_rig_that_sends_garbage_or_nothing_times_out_with_a_clear_message(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, reply: bytes | None, why: str) -> None:
    sock, thread = _fake_rig(reply)
    try:
        host, port = sock.getsockname()
        code, _out, err = _run(capsys, "--preset", "C2", "--lane", "adrc", "--rig", f"udp://{host}:{port}",
                               "--rig-timeout", "0.5", "--csv", str(tmp_path / "none.csv"))
    finally:
        sock.close()
        thread.join(2)
    assert code == 1
    assert f"error: the rig at udp://{host}:{port} {why}" in err
    assert not (tmp_path / "none.csv").exists()  # no sample, no rows: nothing written


def test_a_rig_that_is_not_there_is_said_at_once(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]  # free once closed
    t0 = time.monotonic()
    code, _out, err = _run(capsys, "--preset", "C2", "--lane", "adrc", "--rig", f"udp://127.0.0.1:{port}")
    assert code == 1 and f"nothing listens at udp://127.0.0.1:{port}" in err
    assert time.monotonic() - t0 < 1.5  # the port's refusal, not the 2 s timeout


def test_a_rig_that_stops_mid_run_loses_none_of_the_samples_done(capsys: pytest.CaptureFixture[str],
                                                                 tmp_path: Path) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))

    def serve() -> None:  # samples 0 .. 5 in lockstep, then silence
        link = UdpLink(sock)
        seq = 0
        while seq <= 5:
            got = link.receive(5.0)
            if got is None:
                return
            link.send(pr.Sample(seq, seq * 0.001, 0.001 * seq, 0.0 if seq == 0 else 1.0, 1e-4), got.peer)
            seq += 1

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    host, port = sock.getsockname()
    out = tmp_path / "part.csv"
    try:
        code, _out, err = _run(capsys, "--preset", "C2", "--lane", "adrc", "--rig", f"udp://{host}:{port}",
                               "--rig-timeout", "0.5", "--csv", str(out))
    finally:
        thread.join(5)
        sock.close()
    assert code == 1 and "sent no sample after sample 5 within 0.5 s" in err
    rows = _rows(out)
    assert [float(r["t"]) for r in rows] == pytest.approx([0.0, 0.001, 0.002, 0.003, 0.004])
    assert all(float(r["rtt"]) == 1e-4 and float(r["u_rig"]) == 1.0 for r in rows)
