"""``make docker-check``: the image built and used for real, through its REST API, by a Docker engine.

Builds docker/Dockerfile, starts the server in a container on a named volume and waits for the image's health
check, then: a batch run, a live run (its first stream frame, a PATCH while it runs, the stream to its end), the
batch run's recording and signals (JSON, CSV, Parquet); the processes' user (not root); the container removed
and a new one started on the same volume (the runs and their signals still there), with ``--rerun`` (the bundled
viewer answers); class mode as compose starts it for a class (the teacher's link printed once, a class, a
student and their run, all kept on the volume across a restart); the Dask profile of docker/compose.yml (a
scheduler, two workers and a server pointed at it, from the same image) running a sweep whose table equals,
column by column, the same sweep run by the server on its own; ``pm1r reproduce`` in the image. It removes every
container and volume it started, keeps the image (the layer cache of the next build), and prints the build time,
the image size, start-to-healthy and POST-to-first-frame. ``--sizes`` prints what the image is made of instead.

Only the standard library and the ``docker`` command: it runs with any Python 3.11 on a machine with Docker.
Containers use the host's network (``--network host``: the engine of ../shared/tools/docker-here.sh has no
bridge), each on ports free on this machine.

    python3 docker/check.py [--image pm1r:check] [--no-build] [--no-cache] [--sizes]
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import csv
import io
import json
import os
import re
import secrets
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
SITE = "/opt/pm1r/lib/python3.11/site-packages"
HEALTHY_S = 240.0  # start-to-healthy allowed (the first start of a worker loads the cached kernels)
RUN_S = 240.0  # a run, a sweep, the reproduction
# the relative difference allowed between the image's table and the host's where their kernels are compiled for
# different CPUs (docs/docker.md: the same bits are promised for one kind of CPU only)
CROSS_CPU_RTOL = 1e-6
# the CPU numba compiles the kernels for, once sim_core is imported (sim_core._simd may set its features)
TARGET = ("import json, sim_core, llvmlite.binding as ll; from numba.core import config; "
          "print(json.dumps([config.CPU_NAME or ll.get_host_cpu_name(), config.CPU_FEATURES "
          "if config.CPU_FEATURES is not None else ll.get_host_cpu_features().flatten()]))")


class CheckFailed(Exception):
    """What the image did not do."""


def say(text: str) -> None:
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def docker(*args: str, check: bool = True, capture: bool = True, timeout: float | None = 600) -> str:
    proc = subprocess.run(["docker", *args], capture_output=capture, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        raise CheckFailed(f"docker {' '.join(args)}: exit {proc.returncode}\n{proc.stderr or ''}")
    return proc.stdout or ""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def wait_for(what: str, ready: Callable[[], Any], timeout: float, every: float = 0.05) -> Any:
    """Poll ``ready`` until it gives a true value; CheckFailed after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        value = ready()
        if value:
            return value
        if time.monotonic() > deadline:
            raise CheckFailed(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(every)


# ---------------------------------------------------------------------------------------------------- HTTP


@dataclass
class Api:
    port: int
    host: str = "127.0.0.1"
    token: str | None = None  # sent as Authorization: Bearer (class mode: the teacher's or a student's)

    def as_(self, token: str | None) -> Api:
        """The same server, asked with ``token`` (None: anonymously)."""
        return Api(self.port, self.host, token)

    def url(self, path: str) -> str:
        return f"http://{self.host}:{self.port}{path}"

    def request(self, method: str, path: str, body: Any = None, expect: int = 200) -> bytes:
        data = json.dumps(body).encode() if body is not None else None
        headers = {"content-type": "application/json"} if data else {}
        if self.token is not None:
            headers["authorization"] = f"Bearer {self.token}"
        req = urllib.request.Request(self.url(path), data=data, method=method, headers=headers)
        try:
            with urllib.request.urlopen(req, timeout=60) as resp:
                status, payload = resp.status, bytes(resp.read())
        except urllib.error.HTTPError as exc:
            status, payload = exc.code, exc.read()
        if status != expect:
            raise CheckFailed(f"{method} {path}: {status}, expected {expect}: {payload[:500]!r}")
        return payload

    def json(self, method: str, path: str, body: Any = None, expect: int = 200) -> Any:
        return json.loads(self.request(method, path, body, expect))

    def answers(self) -> bool:
        try:
            return bool(self.json("GET", "/api/health")["status"] == "ok")
        except (OSError, CheckFailed, ValueError):
            return False

    def finished(self, run_id: str) -> dict[str, Any] | None:
        run: dict[str, Any] = self.json("GET", f"/api/runs/{run_id}")
        if run["status"] in ("failed", "interrupted"):
            raise CheckFailed(f"run {run_id} ended {run['status']}: {run['message']}")
        return run if run["status"] not in ("queued", "running", "paused") and run["saved"] else None


# ---------------------------------------------------------------- a WebSocket client (RFC 6455, the client side)


class Socket:
    """Just enough of a WebSocket client to read a run's stream: the handshake, then text frames."""

    def __init__(self, host: str, port: int, path: str, timeout: float = 60.0) -> None:
        self.sock = socket.create_connection((host, port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
                           ).encode())
        self.buf = b""
        while b"\r\n\r\n" not in self.buf:
            self.buf += self._recv()
        head, self.buf = self.buf.split(b"\r\n\r\n", 1)
        if not head.startswith(b"HTTP/1.1 101"):
            raise CheckFailed(f"WS {path}: no upgrade: {head[:200]!r}")

    def _recv(self) -> bytes:
        data = self.sock.recv(65536)
        if not data:
            raise CheckFailed("the stream closed before its end frame")
        return data

    def _take(self, n: int) -> bytes:
        while len(self.buf) < n:
            self.buf += self._recv()
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def message(self) -> dict[str, Any]:
        """The next text message (fragments joined) as JSON."""
        payload = b""
        while True:
            b0, b1 = self._take(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                n = int.from_bytes(self._take(2), "big")
            elif n == 127:
                n = int.from_bytes(self._take(8), "big")
            data = self._take(n)  # a server's frames are not masked
            if opcode == 8:
                raise CheckFailed(f"the stream closed: {data[2:].decode(errors='replace')!r}")
            if opcode in (0, 1, 2):
                payload += data
                if b0 & 0x80:
                    message: dict[str, Any] = json.loads(payload)
                    return message

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendall(bytes([0x88, 0x80]) + os.urandom(4))  # a masked, empty close frame
        self.sock.close()


# ------------------------------------------------------------------------------------------- the containers


@dataclass
class Session:
    image: str
    tag: str = field(default_factory=lambda: secrets.token_hex(4))
    containers: list[str] = field(default_factory=list)
    volumes: list[str] = field(default_factory=list)

    def run(self, role: str, *args: str, env: dict[str, str] | None = None, volume: str | None = None,
            command: list[str] | None = None) -> str:
        name = f"pm1r-check-{self.tag}-{role}"
        opts = ["--network", "host", "--name", name, "--init"]
        for key, value in (env or {}).items():
            opts += ["-e", f"{key}={value}"]
        if volume is not None:
            opts += ["-v", f"{volume}:/data"]
        self.containers.append(name)
        docker("run", "-d", *opts, *args, self.image, *(command or []))
        return name

    def volume(self, role: str) -> str:
        name = f"pm1r-check-{self.tag}-{role}"
        docker("volume", "create", name)
        self.volumes.append(name)
        return name

    def remove(self, name: str) -> None:
        docker("rm", "-f", "-v", name, check=False)  # -v: the anonymous volumes too
        if name in self.containers:
            self.containers.remove(name)

    def cleanup(self) -> None:
        for name in list(self.containers):
            self.remove(name)
        for name in self.volumes:
            docker("volume", "rm", "-f", name, check=False)

    def logs(self) -> None:
        for name in self.containers:
            say(f"--- docker logs {name} (last 30 lines)")
            logs = subprocess.run(["docker", "logs", "--tail", "30", name], stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True, timeout=60)  # (the container's stderr too)
            say(logs.stdout)


def health(name: str) -> str:
    state = json.loads(docker("inspect", "-f", "{{json .State}}", name))
    if state["Status"] not in ("created", "running"):
        raise CheckFailed(f"container {name} is {state['Status']} (exit {state.get('ExitCode')})")
    return str(state.get("Health", {}).get("Status", "none"))


def start_server(session: Session, role: str, env: dict[str, str] | None = None, volume: str | None = None
                 ) -> tuple[str, Api, float, float]:
    """A server container; (name, its API, seconds from `docker run` to the API's answer, to `healthy`)."""
    api = Api(free_port())
    t0 = time.monotonic()
    name = session.run(role, env={"PM1R_HOST": api.host, "PM1R_PORT": str(api.port), **(env or {})}, volume=volume)
    wait_for(f"{name} to answer /api/health", lambda: health(name) and api.answers(), HEALTHY_S)
    answered = time.monotonic() - t0
    wait_for(f"{name}'s health check to say healthy", lambda: health(name) == "healthy", HEALTHY_S, 0.1)
    return name, api, answered, time.monotonic() - t0


def uids(name: str) -> dict[str, int]:
    """The real uid of every process in the container (command line -> uid), read from /proc."""
    script = ("import os, pathlib\n"
              "for p in pathlib.Path('/proc').iterdir():\n"
              "    if p.name.isdigit() and p.name != str(os.getpid()):\n"
              "        try: uid = (p / 'status').read_text().split('Uid:')[1].split()[0]; "
              "cmd = (p / 'cmdline').read_bytes().replace(b'\\0', b' ').decode()[:80]\n"
              "        except OSError: continue\n"
              "        print(uid, cmd)\n")
    out = docker("exec", "--user", "0", name, "python", "-c", script)  # as root: to see every process
    return {line.split(" ", 1)[1]: int(line.split(" ", 1)[0]) for line in out.splitlines() if line.strip()}


# ---------------------------------------------------------------------------------------------- the steps


DEMO: dict[str, Any] = {"preset": "demo", "overrides": {"duration": 4.0}}
SWEEP: dict[str, Any] = {"preset": "demo", "overrides": {"duration": 2.0}, "axes": ["lanes.adrc.omega=40:240:5"],
         "monte_carlo": ["plant.J=rel:0.2"], "samples": 4, "seed": 7}


def batch_run(api: Api) -> dict[str, Any]:
    run = api.json("POST", "/api/runs", DEMO, expect=201)
    done: dict[str, Any] = wait_for(f"batch run {run['id']} to finish", lambda: api.finished(run["id"]), RUN_S)
    if done["status"] != "completed" or not done["lanes"]:
        raise CheckFailed(f"batch run: {done['status']}, lanes {list(done['lanes'])}")
    return done


def live_run(api: Api) -> tuple[dict[str, Any], float, dict[str, Any]]:
    """A live run: (the run finished, seconds from its POST to its first chunk frame, the PATCH's event)."""
    t0 = time.monotonic()
    run = api.json("POST", "/api/runs", {**DEMO, "mode": "live", "realtime_factor": 2.0}, expect=201)
    ws = Socket(api.host, api.port, f"/api/runs/{run['id']}/stream?every=10&signals=q,u")
    try:
        while (frame := ws.message())["type"] != "chunk" or not frame["t"]:
            if frame["type"] == "end":
                raise CheckFailed(f"live run {run['id']} ended before its first frame: {frame}")
        first = time.monotonic() - t0
        patched = api.json("PATCH", f"/api/runs/{run['id']}", {"overrides": {"disturbance.amplitude": 2.0}})
        event = patched["event"]
        if event is None or event["overrides"] != {"disturbance.amplitude": 2.0}:
            raise CheckFailed(f"PATCH: no event of the change: {patched}")
        t_last = frame["t"][-1]
        while (frame := ws.message())["type"] != "end":
            if frame["t"] and frame["t"][0] < t_last:
                raise CheckFailed(f"stream went back in time: {frame['t'][0]} after {t_last}")
            t_last = frame["t"][-1] if frame["t"] else t_last
    finally:
        ws.close()
    if frame["status"] != "completed" or not any(e["overrides"] == event["overrides"] for e in frame["events"]):
        raise CheckFailed(f"live run's end frame: {frame['status']}, events {frame['events']}")
    done: dict[str, Any] = wait_for(f"live run {run['id']} to be saved", lambda: api.finished(run["id"]), RUN_S)
    return done, first, event


def downloads(api: Api, run: dict[str, Any]) -> dict[str, bytes]:
    """The run's recording and signals, checked against each other and against the run."""
    rid = run["id"]
    rrd = api.request("GET", f"/api/runs/{rid}/recording.rrd")
    if not rrd.startswith(b"RRF"):
        raise CheckFailed(f"recording.rrd: not a Rerun file ({rrd[:8]!r}, {len(rrd)} bytes)")
    data = api.json("GET", f"/api/runs/{rid}/signals")
    text = api.request("GET", f"/api/runs/{rid}/signals?format=csv")
    parquet = api.request("GET", f"/api/runs/{rid}/signals?format=parquet")
    if not (parquet.startswith(b"PAR1") and parquet.endswith(b"PAR1")):
        raise CheckFailed("signals?format=parquet: not a Parquet file")
    rows = list(csv.DictReader(io.StringIO(text.decode())))
    if set(data["lanes"]) != set(run["lanes"]):
        raise CheckFailed(f"signals: lanes {list(data['lanes'])}, the run's {list(run['lanes'])}")
    ts = run["scenario"]["ts"]
    n = round(run["duration"] / ts)  # the samples k ts, k = 0 .. n - 1
    for lane, signals in data["lanes"].items():
        mine = [r for r in rows if r["lane"] == lane]
        if not len(mine) == len(signals["t"]) == n or abs(float(mine[-1]["t"]) - (n - 1) * ts) > 1e-9:
            raise CheckFailed(f"signals of {lane}: {len(mine)} CSV rows, {len(signals['t'])} JSON samples, "
                              f"last t {mine[-1]['t'] if mine else None}; {n} samples of {ts} s expected")
        if [float(r["q"]) for r in mine] != signals["q"]:
            raise CheckFailed(f"signals of {lane}: q differs between CSV and JSON")
    return {"rrd": rrd, "csv": text, "parquet": parquet}


def sweep(api: Api, save: Path | None = None) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """SWEEP through /api/sweeps: (the sweep, its table as CSV rows); the CSV also written to ``save``."""
    sw = api.json("POST", "/api/sweeps", SWEEP, expect=201)

    def done() -> dict[str, Any] | None:
        row: dict[str, Any] = api.json("GET", f"/api/sweeps/{sw['id']}")
        if row["status"] in ("failed", "cancelled", "interrupted"):
            raise CheckFailed(f"sweep {sw['id']} ended {row['status']}: {row.get('message')}")
        return row if row["status"] == "completed" else None

    row: dict[str, Any] = wait_for(f"sweep {sw['id']}", done, RUN_S, 0.2)
    text = api.request("GET", f"/api/sweeps/{sw['id']}/results?format=csv").decode()
    if save is not None:
        save.parent.mkdir(parents=True, exist_ok=True)
        save.write_text(text)
    table = list(csv.DictReader(io.StringIO(text)))
    if len(table) != row["total"] or row["done"] != row["total"]:
        raise CheckFailed(f"sweep {sw['id']}: {len(table)} rows, {row['done']} of {row['total']} runs done")
    return row, table


def a_class(teacher: Api) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Class mode through REST: anonymous requests refused, a class made by the teacher, a student who joins
    with its code, the student's batch run (theirs, by name) and the teacher seeing it: (the class, the join's
    answer, the run)."""
    anonymous = teacher.as_(None)
    anonymous.request("GET", "/api/runs", expect=401)
    anonymous.request("POST", "/api/runs", DEMO, expect=401)
    made = teacher.json("POST", "/api/classes", {"name": "docker-check"}, expect=201)
    joined = anonymous.json("POST", "/api/join", {"code": made["code"], "name": "Ada"}, expect=201)
    student = teacher.as_(joined["token"])
    run = batch_run(student)
    if (run["owner_name"], run["owner"]) != ("Ada", f"student:{joined['student']['id']}"):
        raise CheckFailed(f"the student's run shows owner {run['owner']!r} ({run['owner_name']!r})")
    if run["id"] not in {r["id"] for r in teacher.json("GET", "/api/runs?limit=500")["items"]}:
        raise CheckFailed("the teacher does not see the student's run")
    return made, joined, run


def the_class_kept(teacher: Api, made: dict[str, Any], joined: dict[str, Any], run: dict[str, Any]) -> None:
    """After a restart on the same data: the teacher's and the student's tokens still valid, the class with its
    student, the run still the student's; anonymous requests still refused."""
    teacher.as_(None).request("GET", "/api/runs", expect=401)
    roster = teacher.json("GET", f"/api/classes/{made['id']}")
    if joined["student"]["id"] not in {s["id"] for s in roster["students"]}:
        raise CheckFailed(f"the class lost its student across the restart: {roster}")
    kept = teacher.as_(joined["token"]).json("GET", f"/api/runs/{run['id']}")
    if (kept["owner"], kept["status"]) != (run["owner"], run["status"]):
        raise CheckFailed(f"the student's run after the restart: {kept['owner']!r}, {kept['status']!r}")


def teachers_links(text: str) -> list[str]:
    """The teachers' tokens a server's log shows (in the link ``http://HOST:PORT/#teacher=<token>``)."""
    return re.findall(r"/#teacher=([\w-]+)", text)


def log_of(name: str) -> str:
    return subprocess.run(["docker", "logs", name], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=60).stdout


def class_mode(session: Session) -> str:
    """The image in class mode with no teacher token given, as compose starts it for a class: the server makes
    one, prints the teacher's link in its log once and keeps the token's SHA-256 in the volume; a class, a
    student and their run (``a_class``); a new container on the same volume shows no link and keeps all that."""
    volume = session.volume("class")
    # (PM1R_MODE=class on loopback: with --network host, 0.0.0.0 would open the port on the machine's network)
    env = {"PM1R_MODE": "class"}
    name, api, _, _ = start_server(session, "class-a", env=env, volume=volume)
    links = teachers_links(log_of(name))
    if len(links) != 1:
        raise CheckFailed(f"the teacher's link is in the log {len(links)} times, not once")
    teacher = api.as_(links[0])
    made, joined, run = a_class(teacher)
    session.remove(name)
    name, api, _, _ = start_server(session, "class-b", env=env, volume=volume)
    if teachers_links(log_of(name)):
        raise CheckFailed("a second start shows the teacher's link again")
    the_class_kept(api.as_(links[0]), made, joined, run)
    session.remove(name)
    return f"the teacher's link once, a class {made['code']}, a student's run; kept across a restart"


def relative(x: str, y: str) -> float:
    """|x - y| / max(|x|, |y|) of two values as written; inf if either is not a number."""
    try:
        u, v = float(x), float(y)
    except ValueError:
        return float("inf")
    if u == v:
        return 0.0
    return abs(u - v) / max(abs(u), abs(v))


def same_tables(a: list[dict[str, str]], b: list[dict[str, str]], rtol: float = 0.0) -> list[str]:
    """The columns compared, or CheckFailed naming the first that differs (values as written, full precision;
    with ``rtol``, numbers further apart than that, relative), with how many differ and by how much: the same
    bits are promised for one kind of CPU (docs/docker.md)."""
    if not a or not b or list(a[0]) != list(b[0]):
        raise CheckFailed(f"the tables' columns differ: {list(a[0]) if a else []} / {list(b[0]) if b else []}")
    if len(a) != len(b):
        raise CheckFailed(f"the tables have {len(a)} and {len(b)} rows")

    def apart(x: str, y: str) -> bool:
        return x != y and (rtol == 0.0 or not relative(x, y) <= rtol)

    differ = [col for col in a[0] if any(apart(x[col], y[col]) for x, y in zip(a, b, strict=True))]
    if differ:
        col = differ[0]
        i = next(i for i, (x, y) in enumerate(zip(a, b, strict=True)) if apart(x[col], y[col]))
        worst = max(relative(x[c], y[c]) for c in differ for x, y in zip(a, b, strict=True))
        raise CheckFailed(f"column {col} differs first at row {i}: {a[i][col]} / {b[i][col]} ({len(differ)} of "
                          f"{len(a[0])} columns differ{f' by more than {rtol:g}' if rtol else ''}, by up to "
                          f"{worst:.2g} relative: {', '.join(differ[:8])}" + (" ..." if len(differ) > 8 else "")
                          + ")")
    return list(a[0])


def target(python: list[str]) -> str:
    """The CPU (name and features) that numba compiles pm1r's kernels for, as ``python`` runs them."""
    proc = subprocess.run([*python, "-c", TARGET], capture_output=True, text=True, timeout=RUN_S)
    if proc.returncode:
        raise CheckFailed(f"{' '.join(python)}: the kernels' CPU target: exit {proc.returncode}\n"
                          f"{proc.stderr[-2000:]}")
    return proc.stdout.strip()


def dask_profile(session: Session, local_table: list[dict[str, str]]) -> tuple[int, list[str], str]:
    """docker/compose.yml's dask profile with host networking: (workers, columns compared, the backend)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    # compose's health checks: the scheduler's port answers; a worker has none (the image's asks /api/health)
    probe = f"import socket; socket.create_connection(('127.0.0.1', {port}), timeout=4).close()"
    scheduler = session.run("scheduler", "--health-cmd", f'python -c "{probe}"', "--health-interval", "10s",
                            "--health-start-period", "20s",
                            command=["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                     "--no-dashboard"])
    # compose: the workers and the server start once the scheduler is healthy
    wait_for("the scheduler's health check to say healthy", lambda: health(scheduler) == "healthy", HEALTHY_S, 0.2)
    for i in (1, 2):
        session.run(f"worker{i}", "--no-healthcheck",
                    command=["dask", "worker", address, "--host", "127.0.0.1", "--no-dashboard"])
    count = ("import sys; from distributed import Client\n"
             f"with Client('{address}', timeout=10) as c: print(len(c.nthreads()))")

    def workers() -> int:
        health(scheduler)
        out = docker("exec", scheduler, "python", "-c", count, check=False, timeout=60)
        return int(out.strip()) if out.strip().isdigit() and int(out.strip()) >= 2 else 0

    n = wait_for("two Dask workers at the scheduler", workers, HEALTHY_S, 2.0)  # (each look starts a Python)
    _, api, _, _ = start_server(session, "dask-server", env={"PM1R_DASK_ADDRESS": address})
    row, table = sweep(api, REPO / "build" / "docker-check-sweep-dask.csv")
    if "Dask" not in row["backend"]:
        raise CheckFailed(f"the sweep ran on {row['backend']}, not the Dask cluster")
    return int(n), same_tables(local_table, table), str(row["backend"])


def cli_sweep(pm1r: Path, out: Path = REPO / "build" / "docker-check-sweep-host.csv", *extra: str
              ) -> list[dict[str, str]]:
    """SWEEP with ``pm1r sweep`` of this machine's installation (the engine outside any container), its table
    also written to ``out``; ``extra``: more of the command's options (``--chunk N``)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    args = [str(pm1r), "sweep", "--preset", str(SWEEP["preset"]), "--samples", str(SWEEP["samples"]),
            "--seed", str(SWEEP["seed"]), "--csv", str(out)]
    for path, value in SWEEP["overrides"].items():
        args += ["--set", f"{path}={value}"]
    args += [w for axis in SWEEP["axes"] for w in ("--axis", axis)]
    args += [w for spread in SWEEP["monte_carlo"] for w in ("--monte-carlo", spread)]
    proc = subprocess.run([*args, *extra], capture_output=True, text=True, timeout=RUN_S, cwd=REPO)
    if proc.returncode:
        raise CheckFailed(f"{' '.join(args)}: exit {proc.returncode}\n{proc.stderr[-2000:]}")
    return list(csv.DictReader(io.StringIO(out.read_text())))


def build(image: str, no_cache: bool) -> float:
    log = REPO / "build" / "docker-check-build.log"
    log.parent.mkdir(exist_ok=True)
    t0 = time.monotonic()
    with log.open("w") as out:
        proc = subprocess.run(["docker", "build", "--network", "host", *(["--no-cache"] if no_cache else []),
                               "-f", "docker/Dockerfile", "-t", image, "."], cwd=REPO, stdout=out,
                              stderr=subprocess.STDOUT, timeout=3600)
    if proc.returncode != 0:
        raise CheckFailed(f"docker build failed (exit {proc.returncode}):\n"
                          + "\n".join(log.read_text().splitlines()[-40:]))
    return time.monotonic() - t0


def mb(n: float) -> str:
    return f"{n / 1e6:.0f} MB"


def sizes(image: str) -> None:
    """The image's layers, then the virtual environment's biggest parts, in MB (10^6 bytes)."""
    say(f"{image}: {mb(float(docker('image', 'inspect', '-f', '{{.Size}}', image)))}")
    for line in docker("history", "--no-trunc", "--format", "{{.Size}}\t{{.CreatedBy}}", image).splitlines():
        size, created = line.split("\t", 1)
        if size not in ("0B", "0"):
            say(f"  layer {size:>8}  {created[:110]}")
    script = ("import pathlib, sys\n"
              "def size(p): return sum(f.lstat().st_size for f in [p, *p.rglob('*')] if not f.is_dir())\n"
              "for root in sys.argv[1:]:\n"
              "    for p in pathlib.Path(root).iterdir(): print(size(p), p)\n")
    out = docker("run", "--rm", "--network", "none", "--entrypoint", "python", image, "-c", script, SITE, "/opt",
                 "/usr/lib", "/usr/share")
    parts = sorted(((int(n), p) for n, p in (line.split(" ", 1) for line in out.splitlines())), reverse=True)
    for n, p in parts:
        if n >= 2_000_000:
            say(f"  {mb(n):>7}  {p}")


@contextlib.contextmanager
def step(name: str) -> Iterator[None]:
    t0 = time.monotonic()
    yield
    say(f"ok    {name} ({time.monotonic() - t0:.1f} s)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--image", default="pm1r:check", help="the tag to build and check (default pm1r:check)")
    parser.add_argument("--no-build", action="store_true", help="check the image as it is")
    parser.add_argument("--no-cache", action="store_true", help="build without the layer cache (a cold build)")
    parser.add_argument("--sizes", action="store_true", help="print what the image is made of, and stop")
    parser.add_argument("--pm1r", type=Path, default=REPO / ".venv" / "bin" / "pm1r",
                        help="this machine's pm1r, whose `pm1r sweep` gives the table too, if it is there "
                             "(default .venv/bin/pm1r)")
    args = parser.parse_args(argv)
    figures: dict[str, str] = {}
    session = Session(args.image)
    try:
        if not args.no_build:
            with step("build"):
                figures["build"] = f"{build(args.image, args.no_cache):.1f} s" + (" (cold)" if args.no_cache else "")
        if args.sizes:
            sizes(args.image)
            return 0
        figures["image size"] = mb(float(docker("image", "inspect", "-f", "{{.Size}}", args.image)))
        volume = session.volume("data")
        with step("server started, healthy"):
            name, api, answered, healthy = start_server(session, "a", volume=volume)
            figures["start-to-healthy"] = f"{healthy:.1f} s (API answering after {answered:.1f} s)"
        with step("batch run"):
            batch = batch_run(api)
        with step("live run: first frame, PATCH, stream to the end"):
            live, first, _event = live_run(api)
            figures["POST-to-first-frame"] = f"{first * 1000:.0f} ms"
        with step("recording and signals (JSON, CSV, Parquet)"):
            files = downloads(api, batch)
        with step("every process runs as the image's user, not root"):
            procs = uids(name)
            root = {cmd: uid for cmd, uid in procs.items() if uid == 0}
            user = docker("image", "inspect", "-f", "{{.Config.User}}", args.image).strip()
            if root or not procs or user in ("", "root", "0"):
                raise CheckFailed(f"image user {user!r}; processes as root: {root or procs}")
        with step("sweep on the server's own processes"):
            local, local_table = sweep(api, REPO / "build" / "docker-check-sweep-local.csv")
        with step("the server shuts down on SIGTERM (docker stop), before it would be killed"):
            t0 = time.monotonic()
            docker("stop", "--time", "30", name, timeout=120)
            figures["docker stop"] = f"{time.monotonic() - t0:.1f} s"
            code = docker("inspect", "-f", "{{.State.ExitCode}}", name).strip()
            # 143 = 128 + SIGTERM: uvicorn raises the signal again once it has shut down; 137: killed after 30 s
            if code not in ("0", "143"):
                raise CheckFailed(f"docker stop: the server exited with status {code}, not 0 or 143")
        with step("a new container on the same volume keeps the runs; --rerun's viewer answers"):
            session.remove(name)
            web_port = free_port()
            name, api, _, _ = start_server(session, "b", volume=volume, env={
                "PM1R_RERUN": "true", "PM1R_RERUN_PORT": str(free_port()), "PM1R_RERUN_WEB_PORT": str(web_port)})
            kept = {r["id"]: r for r in api.json("GET", "/api/runs?limit=500")["items"]}
            for run in (batch, live):
                if kept.get(run["id"], {}).get("status") != run["status"]:
                    raise CheckFailed(f"run {run['id']} ({run['status']}) after the restart: {kept.get(run['id'])}")
            if downloads(api, batch) != files:
                raise CheckFailed("the batch run's recording or signals changed across the restart")
            if api.json("GET", f"/api/sweeps/{local['id']}")["status"] != "completed":
                raise CheckFailed("the sweep is not kept across the restart")
            rerun = api.json("GET", "/api/health")["rerun"]
            if not rerun:
                raise CheckFailed("--rerun: /api/health shows no viewer")
            with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=30) as resp:
                if resp.status != 200:
                    raise CheckFailed(f"the Rerun web viewer answers {resp.status}")
        session.remove(name)
        with step("class mode: the teacher's link in the log, a class, a student's run; kept on the volume"):
            figures["class mode"] = class_mode(session)
        with step("dask profile: scheduler, two workers, a server on it; its sweep table equals the local one"):
            workers, columns, backend = dask_profile(session, local_table)
            figures["dask"] = f"{workers} workers, {len(local_table)} rows x {len(columns)} columns equal " \
                              f"({local['backend']} / {backend})"
        for container in list(session.containers):
            session.remove(container)
        if args.pm1r.exists():
            with step(f"the same sweep with {args.pm1r} sweep, outside the containers: the same table"):
                # bits where the host's kernels are compiled for the image's CPU, else within CROSS_CPU_RTOL
                here = target([str(args.pm1r.with_name("python"))])
                there = target(["docker", "run", "--rm", "--network", "none", "--no-healthcheck", args.image,
                                "python"])
                rtol = 0.0 if here == there else CROSS_CPU_RTOL
                if rtol:
                    say(f"note  the host compiles the kernels for {here[:80]}..., the image for {there[:80]}...: "
                        f"the tables are compared within {rtol:g} relative, not bit for bit (docs/docker.md)")
                columns = same_tables(local_table, cli_sweep(args.pm1r), rtol)
                figures["dask"] += f"; {args.pm1r} sweep: the same {len(columns)} columns" \
                    + (f" (within {rtol:g}: another CPU target)" if rtol else "")
        else:
            say(f"skip  the sweep outside the containers: no {args.pm1r} (--pm1r)")
        with step("pm1r reproduce in the image"):
            reproduce = f"pm1r-check-{session.tag}-reproduce"
            session.containers.append(reproduce)
            out = docker("run", "--rm", "--name", reproduce, "--network", "none", "--no-healthcheck", args.image,
                         "sh", "-c", "pm1r reproduce --out /tmp/reproduce >/dev/null && ls /tmp/reproduce",
                         timeout=RUN_S * 4)
            made = out.split()
            if "report.md" not in made or not any(f.endswith(".png") for f in made) \
                    or not any(f.endswith(".rrd") for f in made):
                raise CheckFailed(f"pm1r reproduce wrote {made}")
    except (CheckFailed, subprocess.TimeoutExpired, OSError) as exc:
        session.logs()
        say(f"FAILED: {exc}")
        return 1
    finally:
        session.cleanup()
    say("")
    for key, value in figures.items():
        say(f"{key:>20}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
