"""The resident warm ``pm1r`` process: a command handed over to it prints, writes and exits as it does when it
runs in a process of its own; Ctrl-C reaches it; a stale resident is not asked; nothing is left running.

Each test's resident has a socket directory of its own (``PM1R_RESIDENT_DIR``), and is stopped at its end; no
process whose environment names that directory may be left (the resident, a keeper or a command)."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import pytest

from server.cli import main, resident

REPO = Path(__file__).resolve().parents[2]
PM1R = [sys.executable, "-m", "server.cli"]
SWEEP = ["sweep", "--preset", "C1", "--duration", "1", "--axis", "lanes.adrc.omega=100:300:3",
         "--axis", "lanes.adrc.n_ext=1,2"]
CUT = ["sweep", "--preset", "C3", "--duration", "2", "--axis", "lanes.adrc.omega=100:600:40",
       "--axis", "lanes.adrc.n_ext=1,2,3", "--monte-carlo", "plant.J=rel:0.2", "--samples", "10", "--chunk", "10",
       "--workers", "0"]  # 1200 runs, in the command's process, a chunk of 10 at a time


def wait_for(ok: Callable[[], bool], what: str, within: float = 60.0) -> None:
    deadline = time.monotonic() + within
    while not ok():
        if time.monotonic() > deadline:
            raise AssertionError(f"no {what} after {within:g} s")
        time.sleep(0.1)


class Pm1r:
    """``pm1r`` commands with a socket directory of their own, through its resident or not."""

    def __init__(self, where: Path) -> None:
        self.where = where
        self.env = {**os.environ, "PYTHONPATH": str(REPO), "PM1R_RESIDENT": "1", "PM1R_RESIDENT_DIR": str(where)}

    def __call__(self, *args: str, cwd: Path, resident: bool = True, **env: str) -> subprocess.CompletedProcess[bytes]:
        return subprocess.run([*PM1R, *args], cwd=cwd, capture_output=True, timeout=300,
                              env={**self.env, "PM1R_RESIDENT": "1" if resident else "0", **env})

    def popen(self, *args: str, cwd: Path, prefix: Sequence[str] = (), **env: str) -> subprocess.Popen[str]:
        """As at a terminal: a process group of its own (Ctrl-C goes to the group), output read as it comes."""
        return subprocess.Popen([*prefix, *PM1R, *args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env={**self.env, **env}, start_new_session=True)

    def residents(self) -> list[tuple[int, int]]:
        """Pid and commands served of each resident answering in the directory."""
        out = subprocess.run([*PM1R, "resident", "status"], capture_output=True, text=True, env=self.env,
                             check=True, timeout=60).stdout
        return [(int(pid), int(n)) for pid, n in re.findall(r"pid (\d+) .*?(\d+) command\(s\) served", out)]

    def answering(self) -> int:
        """Sockets in the directory a resident answers on (asked here: polling with pm1r processes costs)."""
        n = 0
        for path in self.where.glob("*.sock") if self.where.is_dir() else ():
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
                try:
                    conn.connect(str(path))
                except OSError:
                    continue
                n += 1
        return n

    def start(self, **env: str) -> int:
        subprocess.run([*PM1R, "resident", "start", "--wait", "240"], check=True, env={**self.env, **env},
                       capture_output=True, timeout=300)
        return self.served()

    def served(self) -> int:
        """Commands served by this install's resident."""
        out = subprocess.run([*PM1R, "resident", "status"], capture_output=True, text=True, env=self.env,
                             check=True, timeout=60).stdout
        m = re.search(r"\(this install\): .*? (\d+) command\(s\) served", out)
        assert m is not None, out
        return int(m.group(1))

    def left_running(self) -> list[int]:
        """Processes whose environment names this directory: a resident, a keeper, a command."""
        mark = f"PM1R_RESIDENT_DIR={self.where}\0".encode()
        found = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit() and int(entry.name) != os.getpid():
                try:
                    if mark in (entry / "environ").read_bytes() + b"\0":
                        found.append(int(entry.name))
                except OSError:
                    pass
        return [pid for pid in found if _alive(pid)]


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return False


def _stopped(tool: Pm1r) -> None:
    subprocess.run([*PM1R, "resident", "stop"], env=tool.env, capture_output=True, timeout=60)
    wait_for(lambda: not tool.left_running(), "end of every resident process")


@pytest.fixture(scope="module")
def shared(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Pm1r]:
    """One resident for the tests that only use it (starting one takes seconds)."""
    tool = Pm1r(tmp_path_factory.mktemp("sockets"))
    try:
        tool.start()
        yield tool
    finally:
        _stopped(tool)


@pytest.fixture
def pm1r(shared: Pm1r) -> Pm1r:
    """The shared resident, with nothing of the test before left running."""
    wait_for(lambda: pm1r_idle(shared), "the resident's commands to end", 60)
    return shared


def pm1r_idle(tool: Pm1r) -> bool:
    return len(tool.left_running()) == 1  # the resident alone


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A temporary directory of a short path (under pytest-xdist's ``tmp_path``, a socket's path is too long)."""
    where = Path(tempfile.mkdtemp(prefix="pm1r-resident-"))
    try:
        yield where
    finally:
        shutil.rmtree(where, ignore_errors=True)


@pytest.fixture
def fresh(short_tmp: Path) -> Iterator[Pm1r]:
    """A socket directory with no resident yet; whatever the test starts is stopped at its end."""
    tool = Pm1r(short_tmp / "sockets")
    try:
        yield tool
    finally:
        _stopped(tool)


def alone(args: Sequence[str], cwd: Path, capfd: pytest.CaptureFixture[bytes],
          monkeypatch: pytest.MonkeyPatch) -> tuple[int, bytes, bytes]:
    """``pm1r ARGS`` run here, by the code a pm1r process without a resident runs: exit code, stdout, stderr."""
    monkeypatch.chdir(cwd)
    capfd.readouterr()
    code = main(list(args))
    out, err = capfd.readouterr()
    monkeypatch.undo()
    return code, out, err


def _dirs(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    return a, b


def test_run_through_the_resident_prints_and_writes_what_it_does_alone(pm1r: Pm1r, tmp_path: Path,
                                                                       capfdbinary: pytest.CaptureFixture[bytes],
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    served = pm1r.served()
    warm, cold = _dirs(tmp_path)
    args = ("run", "--duration", "0.5", "--csv", "out/c.csv")  # relative: written where the user is
    got, want = pm1r(*args, cwd=warm), pm1r(*args, cwd=cold, resident=False)  # (a process of its own)
    assert pm1r.served() == served + 1
    assert (got.returncode, got.stdout, got.stderr) == (want.returncode, want.stdout, want.stderr)
    assert got.returncode == 0 and b"wrote out/c.csv" in got.stderr
    assert (warm / "out/c.csv").read_bytes() == (cold / "out/c.csv").read_bytes()
    assert (warm / "out/c.csv").stat().st_mode == (cold / "out/c.csv").stat().st_mode  # the user's umask
    js = pm1r("run", "--duration", "0.2", "--json", cwd=warm)
    assert (js.returncode, js.stdout, js.stderr) == alone(["run", "--duration", "0.2", "--json"], cold,
                                                          capfdbinary, monkeypatch)
    assert js.stdout.startswith(b"{")


def test_a_small_sweep_through_the_resident_equals_the_direct_one(pm1r: Pm1r, tmp_path: Path,
                                                                  capfdbinary: pytest.CaptureFixture[bytes],
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    served = pm1r.served()
    warm, here = _dirs(tmp_path)
    got = pm1r(*SWEEP, "--csv", "s.csv", cwd=warm)
    code, out, err = alone([*SWEEP, "--csv", "s.csv"], here, capfdbinary, monkeypatch)
    assert pm1r.served() == served + 1
    assert got.returncode == code == 0
    assert got.stdout == out

    def steady(err: bytes) -> list[str]:  # the same lines but for the rates and times measured
        return [re.sub(r"[\d.]+ (s|runs/s)\b", "_", line) for line in err.decode().splitlines()]

    assert steady(got.stderr) == steady(err) and len(steady(err)) >= 4
    assert (warm / "s.csv").read_bytes() == (here / "s.csv").read_bytes()


@pytest.mark.parametrize("args", [
    ("run", "--set", "plant.J=-1"),
    ("run", "--no-such-option"),
    ("run", "--csv", "/proc/no/such/dir/c.csv", "--duration", "0.01"),
])
def test_bad_input_has_the_same_exit_code_and_message(pm1r: Pm1r, tmp_path: Path, args: tuple[str, ...],
                                                      capfdbinary: pytest.CaptureFixture[bytes],
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    served = pm1r.served()
    got = pm1r(*args, cwd=tmp_path)
    code, out, err = alone(args, tmp_path, capfdbinary, monkeypatch)
    assert pm1r.served() == served + 1
    assert got.returncode == code != 0
    assert got.stderr == err and b"error" in err and got.stdout == out


def test_ctrl_c_reaches_the_command_and_stops_the_sweep(pm1r: Pm1r, tmp_path: Path) -> None:
    """The sweep's first Ctrl-C (sent to the client's process group, as a terminal does) stops it after the
    chunk being simulated, with the runs done written; a second one quits at once."""
    served = pm1r.served()
    out = tmp_path / "cut.parquet"
    proc = pm1r.popen(*CUT, "--out", str(out), cwd=tmp_path)
    err = _until(proc, r"^sweep: \d+/1200 runs")
    os.killpg(proc.pid, signal.SIGINT)
    stdout, rest = proc.communicate(timeout=120)
    err += rest
    assert proc.returncode == 130, err
    assert "sweep: stopping after the chunks being simulated" in err and "Traceback" not in err
    m = re.search(r"sweep: cancelled after (\d+) of 1200 runs", err)
    assert m is not None and 0 < int(m.group(1)) < 1200, err
    assert f"wrote {out} (1200 rows)" in err and f"cancelled after {m.group(1)} runs" in stdout
    assert pm1r.served() == served + 1

    proc = pm1r.popen(*CUT, "--duration", "20", "--chunk", "200", cwd=tmp_path)
    _until(proc, r"^sweep: \d+/1200 runs")
    os.killpg(proc.pid, signal.SIGINT)
    _until(proc, "stopping after the chunks being simulated")
    os.killpg(proc.pid, signal.SIGINT)
    _, rest = proc.communicate(timeout=120)
    assert proc.returncode == 130 and rest.rstrip().endswith("interrupted") and "Traceback" not in rest, rest


def _until(proc: subprocess.Popen[str], pattern: str) -> str:
    """stderr of ``proc`` up to a line that matches ``pattern``."""
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if re.search(pattern, line):
            return "".join(seen)
    proc.kill()
    raise AssertionError(f"no line like {pattern!r} in: {''.join(seen)}")


def test_a_command_killed_by_a_signal_kills_the_client_alike(pm1r: Pm1r, tmp_path: Path) -> None:
    proc = pm1r.popen(*CUT, cwd=tmp_path)
    _until(proc, r"^sweep: \d+/1200 runs")
    proc.send_signal(signal.SIGTERM)  # to the client alone: it passes it on, and dies of it as the command did
    proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGTERM


def _nice(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[16])


def test_a_client_killed_takes_its_command_along(pm1r: Pm1r, tmp_path: Path) -> None:
    """... and the command runs as nice as its client (the resident and the keeper as they were)."""
    proc = pm1r.popen(*CUT, cwd=tmp_path, prefix=("nice", "-n", "7"))
    _until(proc, r"^sweep: \d+/1200 runs")
    running = pm1r.left_running()
    assert len(running) == 4  # the resident, the client, the keeper, the command
    base = _nice(os.getpid())
    assert sorted(_nice(pid) for pid in running) == [base, base, min(base + 7, 19), min(base + 7, 19)]
    proc.kill()  # SIGKILL: nothing to pass on; the keeper sees the socket close
    proc.communicate(timeout=60)
    wait_for(lambda: pm1r_idle(pm1r), "end of the command of a killed client", 60)


def test_two_commands_at_once_both_run(pm1r: Pm1r, tmp_path: Path, capfdbinary: pytest.CaptureFixture[bytes],
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    served = pm1r.served()
    runs = [["run", "--duration", "0.3", "--json"], ["run", "--preset", "C2", "--duration", "0.2"]]
    procs = [pm1r.popen(*args, cwd=tmp_path) for args in runs]
    outs = [p.communicate(timeout=120) for p in procs]
    assert [p.returncode for p in procs] == [0, 0]
    assert [out for out, _ in outs] == [alone(args, tmp_path, capfdbinary, monkeypatch)[1].decode() for args in runs]
    assert pm1r.served() == served + 2


def test_the_first_command_starts_a_detached_resident_and_a_stale_one_is_not_asked(fresh: Pm1r,
                                                                                    tmp_path: Path) -> None:
    """A command with no resident runs on its own, returns at once although it starts one (which holds none of
    its pipes: ``capture_output`` reads them to their end), and the next one is served by it; a resident of
    another key (here, another environment read at import) is not asked."""
    first = fresh("presets", cwd=tmp_path)  # (returns only once its stdout and stderr are closed by everyone)
    assert first.returncode == 0 and b"C1" in first.stdout
    wait_for(lambda: fresh.answering() == 1, "resident started by the first command", 240)
    assert fresh.residents()[0][1] == 0
    assert fresh("presets", cwd=tmp_path).stdout == first.stdout
    assert fresh.residents()[0][1] == 1
    [(pid, _)] = fresh.residents()
    assert sorted(os.listdir(f"/proc/{pid}/fd")) == ["0", "1", "2", "3", "4"]  # /dev/null x 3, its lock, its socket
    assert all(os.readlink(f"/proc/{pid}/fd/{n}") == os.devnull for n in (0, 1, 2))

    other = fresh("presets", cwd=tmp_path, PYTHONPM1RTEST="another key", PM1R_RESIDENT_IDLE="1")
    assert other.returncode == 0 and other.stdout == first.stdout
    assert dict(fresh.residents())[pid] == 1  # not asked: the command ran on its own, and started one of its key,
    wait_for(lambda: fresh.left_running() == [pid], "exit of the other key's resident once idle", 240)  # idle 1 s


def test_a_directory_too_long_for_a_socket_is_not_used(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A socket's path holds at most 107 bytes: past that, the command runs on its own (no resident that could
    never be bound), and up to it the directory is used."""
    fits = tmp_path / ("d" * (resident.SOCKET_PATH_MAX - len(os.fsencode(tmp_path)) - len("/") - len("/.sock") - 24))
    monkeypatch.setenv("PM1R_RESIDENT_DIR", str(fits))
    assert resident.directory() == fits
    assert len(os.fsencode(fits / ("0" * 24 + ".sock"))) == resident.SOCKET_PATH_MAX
    monkeypatch.setenv("PM1R_RESIDENT_DIR", str(fits) + "d")
    assert resident.directory() is None
    assert resident.start() is False


def test_the_key_follows_the_sources_and_the_environment(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    tree = tmp_path / "server"
    (tree / "cli").mkdir(parents=True)
    (tree / "cli" / "x.py").write_text("a = 1\n")
    monkeypatch.setattr(resident, "_pm1r_dirs", lambda: [str(tree)])
    k = resident.key()
    assert resident.key() == k
    (tree / "__pycache__").mkdir()
    (tree / "__pycache__" / "x.pyc").write_bytes(b"bytecode")  # not a source
    assert resident.key() == k
    (tree / "cli" / "x.py").write_text("a = 22\n")
    assert resident.key() != k
    k = resident.key()
    monkeypatch.setenv("NUMBA_OPT", "2")
    assert resident.key() != k
    monkeypatch.delenv("NUMBA_OPT")
    monkeypatch.setenv("PM1R_SOMETHING", "read at run time, not at import")
    assert resident.key() == k
    monkeypatch.setenv("PM1R_VECTOR_BITS", "256")  # read by sim_core at import
    assert resident.key() != k


def test_a_directory_not_this_users_alone_is_refused(short_tmp: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    shared = short_tmp / "shared"
    shared.mkdir(mode=0o755)
    shared.chmod(0o755)
    monkeypatch.setenv("PM1R_RESIDENT", "1")
    monkeypatch.setenv("PM1R_RESIDENT_DIR", str(shared))
    assert resident.directory() is None
    assert resident.handover(["presets"]) is None and resident.start() is False
    shared.chmod(0o700)
    assert resident.directory() == shared
    if os.getuid() == 0:  # (only root can give a directory away)
        os.chown(shared, 65534, 65534)
        assert resident.directory() is None
    monkeypatch.setenv("PM1R_RESIDENT", "0")
    assert resident.handover(["presets"]) is None and resident.start() is False


def test_without_a_resident_the_client_loads_no_simulator(tmp_path: Path) -> None:
    code = ("import sys; from server.cli import resident; print(resident.handover(['run']), "
            "sorted(m for m in ('numpy', 'numba', 'sim_core', 'dataclasses') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(REPO), "PM1R_RESIDENT": "1",
                              "PM1R_RESIDENT_DIR": str(tmp_path / "none")}).stdout
    assert out.strip() == "None []"
