"""docker/Dockerfile and docker/compose.yml, checked without a Docker engine: the compose file parses and names the
image, ports, volume, health check and the dask profile; the Dockerfile's stages and install commands are the
Makefile's install steps; what it copies exists and is not left out of the build context; its health check and
kernel warm-up run here as they would in the image; and the same bits whatever BLAS kernels an install runs, on
which the check's comparison of the image's sweep with the host's rests."""

from __future__ import annotations

import contextlib
import fnmatch
import importlib.util
import os
import re
import shlex
import subprocess
import sys
import threading
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import uvicorn
import yaml
from support import free_port, wait_for

from server.config import Settings
from server.main import create_app

REPO = Path(__file__).resolve().parents[1]
DOCKER = REPO / "docker"


# ---------------------------------------------------------------------------------------- the Dockerfile


@dataclass
class Stage:
    base: str
    name: str
    instructions: list[tuple[str, str]] = field(default_factory=list)

    def args(self, keyword: str) -> list[str]:
        return [a for k, a in self.instructions if k == keyword]

    def env(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for line in self.args("ENV"):
            out.update(dict(item.split("=", 1) for item in shlex.split(line)))
        return out

    def runs(self) -> list[list[str]]:
        """Every RUN as its shell commands (split at ``&&``), each a list of words."""
        out = []
        for line in self.args("RUN"):
            for part in line.split("&&"):
                out.append(shlex.split(part))
        return out


def dockerfile(path: Path) -> list[Stage]:
    """The stages of a Dockerfile: continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n", "", path.read_text())
    stages: list[Stage] = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        keyword, _, rest = line.partition(" ")
        keyword = keyword.upper()
        if keyword == "FROM":
            words = rest.split()
            assert len(words) == 3 and words[1].upper() == "AS", f"every stage is named: FROM {rest}"
            stages.append(Stage(words[0], words[2]))
        else:
            assert stages, f"{keyword} before the first FROM"
            stages[-1].instructions.append((keyword, rest.strip()))
    return stages


def copies(stage: Stage) -> list[tuple[str | None, list[str], str]]:
    """(--from stage or None, sources, destination) of every COPY."""
    out = []
    for line in stage.args("COPY"):
        words = shlex.split(line)
        source = next((w.split("=", 1)[1] for w in words if w.startswith("--from=")), None)
        paths = [w for w in words if not w.startswith("--")]
        out.append((source, paths[:-1], paths[-1]))
    return out


def exec_form(text: str) -> list[str]:
    words = yaml.safe_load(text)  # a JSON array is YAML
    assert isinstance(words, list), f"exec form expected: {text}"
    return [str(w) for w in words]


# ------------------------------------------------------------------------------------------ the Makefile


def make_rules(path: Path) -> dict[str, tuple[list[str], list[str]]]:
    """target -> (prerequisites, recipe lines), with the Makefile's simple variables expanded."""
    variables: dict[str, str] = {}
    rules: dict[str, tuple[list[str], list[str]]] = {}
    current: str | None = None

    def expand(text: str) -> str:
        for _ in range(5):
            text = re.sub(r"\$\((\w+)\)", lambda m: variables.get(m.group(1), m.group(0)), text)
        return text

    for raw in path.read_text().splitlines():
        if raw.startswith("\t") and current is not None:
            rules[current][1].append(expand(raw.strip()))
            continue
        line = raw.split("#", 1)[0].rstrip()
        if m := re.match(r"^(\w+)\s*(\?=|:=|=)\s*(.*)$", line):
            variables[m.group(1)] = expand(m.group(3).strip())
            current = None
        elif m := re.match(r"^([^:=\s][^:=]*):(?!=)(.*)$", line):
            current = expand(m.group(1).strip())
            prereqs = expand(m.group(2)).replace("|", " ").split()
            rules[current] = (prereqs, [])
        else:
            current = None
    return rules


def install_steps(rules: dict[str, tuple[list[str], list[str]]], target: str) -> list[tuple[str, list[str]]]:
    """(rule, command words) of every shell command ``make target`` runs before its own recipe: the rules it
    depends on, depth first; ``cd`` steps dropped."""
    out: list[tuple[str, list[str]]] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        if name in seen or name not in rules:
            return
        seen.add(name)
        prereqs, recipe = rules[name]
        for p in prereqs:
            visit(p)
        if name != target:
            out.extend((name, shlex.split(part)) for line in recipe for part in line.split("&&")
                       if shlex.split(part)[:1] != ["cd"])

    visit(target)
    return out


def one(steps: list[tuple[str, list[str]]], match: Any, what: str) -> tuple[str, list[str]]:
    hits = [(rule, words) for rule, words in steps if match(words)]
    assert len(hits) == 1, f"one {what} among the Makefile's install steps, found {hits}"
    return hits[0]


@pytest.fixture(scope="module")
def stages() -> list[Stage]:
    return dockerfile(DOCKER / "Dockerfile")


@pytest.fixture(scope="module")
def rules() -> dict[str, tuple[list[str], list[str]]]:
    return make_rules(REPO / "Makefile")


def by_base(stages: list[Stage], prefix: str) -> list[Stage]:
    return [s for s in stages if s.base.startswith(prefix)]


def test_stages_node_then_a_slim_python_runtime(stages: list[Stage]) -> None:
    assert len({s.name for s in stages}) == len(stages)
    assert len(by_base(stages, "node:")) == 1, "one node stage for the npm install"
    runtime = stages[-1]
    assert re.fullmatch(r"python:3\.11(\.\d+)?-slim(-\w+)?", runtime.base), runtime.base
    assert stages.index(by_base(stages, "node:")[0]) < len(stages) - 1
    for stage in stages[:-1]:  # every earlier stage feeds the runtime
        assert any(src == stage.name for src, _, _ in copies(runtime)), f"stage {stage.name} is not used"


def test_npm_step_is_the_makefiles(stages: list[Stage], rules: dict[str, tuple[list[str], list[str]]]) -> None:
    rule, make_npm = one(install_steps(rules, "run"), lambda w: w[:1] == ["npm"], "npm command")
    (web,) = by_base(stages, "node:")
    npm_runs = [words for words in web.runs() if words[:1] == ["npm"]]
    # the image leaves out the devDependencies (axe-core: the browser tests'), and is otherwise the same install
    assert npm_runs == [make_npm[:2] + ["--omit=dev"] + make_npm[2:]]
    # the web stage copies exactly the files the Makefile's npm step depends on, into the folder npm runs in
    prereqs = rules[rule][0]
    (workdir,) = web.args("WORKDIR")
    ((_src, paths, dest),) = [c for c in copies(web) if c[0] is None]
    assert sorted(paths) == sorted(prereqs)
    assert Path(workdir).name == Path(os.path.commonpath(prereqs)).name and dest in ("./", ".", workdir + "/")


def test_pip_step_is_the_makefiles_without_the_editable_and_test_extras(
        stages: list[Stage], rules: dict[str, tuple[list[str], list[str]]]) -> None:
    steps = install_steps(rules, "run")
    _, make_deps = one(steps, lambda w: w[1:4] == ["-m", "pip", "install"] and "--require-hashes" in w,
                       "pip install of the lock")
    _, make_pip = one(steps, lambda w: w[1:4] == ["-m", "pip", "install"] and "-e" in w, "editable pip install")
    _, venv_make = one(steps, lambda w: w[1:3] == ["-m", "venv"], "venv")
    # the Makefile: <venv>/bin/python -m pip install --require-hashes -r <lock>, then --no-deps -e <project>; the
    # image: the same lock, then the same package, not editable
    assert make_pip[0] == make_deps[0] == f"{venv_make[3]}/bin/python"
    assert make_deps[4:6] == ["--require-hashes", "-r"] and len(make_deps) == 7
    lock = make_deps[6]
    make_target = [w for w in make_pip[4:] if not w.startswith("-")]
    assert len(make_target) == 1 and make_pip[4:6] == ["--no-deps", "-e"]
    project = make_target[0]
    pips = [(s, words) for s in stages for words in s.runs() if words[1:4] == ["-m", "pip", "install"]]
    assert len(pips) == 2 and pips[0][0] is pips[1][0], "the dependencies, then the package, in one stage"
    stage = pips[0][0]
    (deps, deps_i), (package, package_i) = ((words, runs_before(stage, words)) for _, words in pips)
    venvs = [words for words in stage.runs() if words[1:3] == ["-m", "venv"]]
    assert len(venvs) == 1 and all(pip[0] == f"{venvs[0][3]}/bin/python" for _, pip in pips)
    assert deps[4:] == make_deps[4:], "the image installs the dependencies from the Makefile's lock"
    assert package[4:] == ["--no-deps", project], "the image installs the package itself: not editable"
    # the image installs what pyproject.toml builds from: itself, its readme, its packages; the dependencies
    # from the lock alone (the code copied after them: a change to it does not install them again)
    (workdir,) = stage.args("WORKDIR")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    packages = [p.rstrip("*") for p in config["tool"]["setuptools"]["packages"]["find"]["include"]]
    needed = ["pyproject.toml", config["project"]["readme"], *packages]
    for name in needed:
        assert Path(workdir) / name in copied_before(stage, package_i), f"{name} is not copied before pip installs"
    assert copied_before(stage, deps_i) == {Path(workdir) / lock}
    # and the runtime gets that environment, on its PATH
    venv = venvs[0][3]
    runtime = stages[-1]
    assert (stage.name, [venv], venv) in copies(runtime)
    assert runtime.env()["PATH"].startswith(f"{venv}/bin:")


def runs_before(stage: Stage, words: list[str]) -> int:
    """The index in ``stage.instructions`` of the RUN with the command ``words``."""
    return next(i for i, (k, a) in enumerate(stage.instructions)
                if k == "RUN" and words in [shlex.split(part) for part in a.split("&&")])


def copied_before(stage: Stage, index: int) -> set[Path]:
    """What the stage's COPYs from the build context put in its WORKDIR before instruction ``index``."""
    (workdir,) = stage.args("WORKDIR")
    out = set()
    for k, a in stage.instructions[:index]:
        if k == "COPY" and "--from=" not in a:
            out.update(Path(workdir) / p for p in shlex.split(a)[:-1])
    return out


def dockerignore() -> list[str]:
    lines = [ln.strip() for ln in (REPO / ".dockerignore").read_text().splitlines()]
    patterns = [ln for ln in lines if ln and not ln.startswith("#")]
    assert not any(p.startswith("!") for p in patterns), "exceptions are beyond this simple matcher"
    return patterns


def ignored(path: str, patterns: list[str]) -> bool:
    parts = Path(path).parts
    prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
    return any(fnmatch.fnmatch(p, pat) or fnmatch.fnmatch(p, pat.removeprefix("**/"))
               for p in prefixes for pat in patterns)


def test_every_copied_path_exists_and_is_in_the_build_context(stages: list[Stage]) -> None:
    patterns = dockerignore()
    names = [s.name for s in stages]
    for i, stage in enumerate(stages):
        for src, paths, _dest in copies(stage):
            if src is not None:
                assert src in names[:i], f"COPY --from={src} in stage {stage.name}: no earlier stage of that name"
                continue
            for p in paths:
                assert (REPO / p).exists(), f"COPY {p}: not in the repository"
                assert not ignored(p.rstrip("/"), patterns), f"COPY {p}: left out by .dockerignore"
    # the build context leaves out the heavy and private things
    for p in (".git", ".venv", "web/node_modules", "data", "tests", "sim_core/__pycache__"):
        assert ignored(p, patterns), f"{p} should be left out of the build context"
    for p in ("README.md", "pyproject.toml", "server/web.py", "web/index.html"):
        assert not ignored(p, patterns)


def test_runtime_user_volume_port_and_the_web_dir(stages: list[Stage]) -> None:
    runtime = stages[-1]
    env = runtime.env()
    users = runtime.args("USER")
    assert users and users[-1] not in ("root", "0") and not users[-1].startswith("0:")
    assert any(words[:1] == ["useradd"] and words[-1] == users[-1] for words in runtime.runs())
    assert env["PM1R_HOST"] == "0.0.0.0"  # inside the container; compose publishes it on the host's loopback
    assert runtime.args("EXPOSE") == [env["PM1R_PORT"]]
    assert exec_form(runtime.args("VOLUME")[0]) == [env["PM1R_DATA_DIR"]]
    # the dashboard: web/ and the node stage's node_modules under PM1R_WEB_DIR
    web_dir = env["PM1R_WEB_DIR"].rstrip("/")
    (web,) = by_base(stages, "node:")
    (workdir,) = web.args("WORKDIR")
    assert (None, ["web/"], f"{web_dir}/") in copies(runtime)
    assert (web.name, [f"{workdir}/node_modules/"], f"{web_dir}/node_modules/") in copies(runtime)
    assert exec_form(runtime.args("CMD")[-1]) == ["pm1r", "serve"]


def healthcheck_command(runtime: Stage) -> list[str]:
    (line,) = runtime.args("HEALTHCHECK")
    options, _, command = line.partition("CMD ")
    assert re.search(r"--interval=\d+s", options) and re.search(r"--start-period=\d+s", options)
    words = exec_form(command)
    assert words[0] == "python", "slim images have no curl: the check is Python's"
    return words


def test_healthcheck_asks_api_health_of_the_running_server(stages: list[Stage], tmp_path: Path) -> None:
    words = healthcheck_command(stages[-1])
    assert "/api/health" in words[-1]
    port = free_port()
    command = [sys.executable, *words[1:]]
    env = {**os.environ, "PM1R_PORT": str(port)}
    nothing = subprocess.run(command, env=env, capture_output=True, timeout=60)
    assert nothing.returncode != 0, "a server that is not there is not healthy"
    app = create_app(Settings(data_dir=tmp_path / "data", port=port, workers=1, warm_workers=False))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, "the server to start")
        assert subprocess.run(command, env=env, capture_output=True, timeout=60).returncode == 0
    finally:
        server.should_exit = True
        thread.join(30)


def test_the_build_time_kernel_warm_up_runs(stages: list[Stage]) -> None:
    runtime = stages[-1]
    snippets = [words[2] for words in runtime.runs() if words[:2] == ["python", "-c"]]
    assert len(snippets) == 1 and "sim_core" in snippets[0]
    subprocess.run([sys.executable, "-c", snippets[0]], check=True, timeout=300, cwd=REPO)


# ------------------------------------------------------------------------------------------- compose.yml


def interpolate(text: str) -> str:
    """Compose's ${VAR:-default} with nothing set: the defaults."""
    return re.sub(r"\$\{\w+:-([^}]*)\}", r"\1", text)


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((DOCKER / "compose.yml").read_text())
    return data


def test_compose_service_image_port_volume(compose: dict[str, Any], stages: list[Stage],
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    env = stages[-1].env()
    server = compose["services"]["pm1r"]
    assert "profiles" not in server, "the server always starts"
    build = server["build"]
    assert (DOCKER / build["context"]).resolve() == REPO
    assert (REPO / build["dockerfile"]).resolve() == DOCKER / "Dockerfile"
    assert server["image"]
    (port,) = server["ports"]
    host, published, target = interpolate(port).split(":")
    assert host == "127.0.0.1", "published on the host's loopback unless told otherwise"
    assert target == env["PM1R_PORT"] and int(published) > 0
    (volume,) = server["volumes"]
    name, path = volume.split(":")
    assert name in compose["volumes"] and path == env["PM1R_DATA_DIR"]
    assert "healthcheck" not in server, "the server uses the image's health check"
    environment = server["environment"]
    token = environment["PM1R_TEACHER_TOKEN"]
    assert token == "${PM1R_TEACHER_TOKEN:-}", "the teacher's token passed on when it is given"
    assert interpolate(token) == "", "no token unless one is given (an empty one means none)"
    assert "PM1R_API_TOKEN" not in environment, "one name for the teacher's token in compose: PM1R_TEACHER_TOKEN"
    monkeypatch.delenv("PM1R_API_TOKEN", raising=False)
    monkeypatch.setenv("PM1R_TEACHER_TOKEN", interpolate(token))
    assert Settings().teacher_token is None, "the server reads compose's empty variable as no token"
    monkeypatch.setenv("PM1R_TEACHER_TOKEN", "given")
    assert Settings().teacher_token is not None and Settings().teacher_token.get_secret_value() == "given"


def test_compose_dask_profile(compose: dict[str, Any]) -> None:
    services = compose["services"]
    server = services["pm1r"]
    dask = {name: s for name, s in services.items() if "dask" in s.get("profiles", [])}
    assert set(dask) == {"scheduler", "worker"}
    for s in dask.values():
        assert s["image"] == server["image"] and s["build"] == server["build"], "the same image"
    scheduler, worker = dask["scheduler"], dask["worker"]
    assert scheduler["command"][:2] == ["dask", "scheduler"]
    assert worker["command"][:2] == ["dask", "worker"]
    address = worker["command"][2]
    host, port = re.fullmatch(r"tcp://(\w+):(\d+)", address).groups()  # type: ignore[union-attr]
    assert host == "scheduler" and port == "8786"
    assert worker["deploy"]["replicas"] == 2
    assert worker["depends_on"]["scheduler"]["condition"] == "service_healthy"
    assert f"'127.0.0.1', {port}" in " ".join(scheduler["healthcheck"]["test"])
    assert worker["healthcheck"] == {"disable": True}, "a worker serves no /api/health"
    # the server waits for the scheduler when the profile is on, and then (only then) is given its address
    assert server["depends_on"]["scheduler"] == {"condition": "service_healthy", "required": False}
    script = server["command"][-1]
    assert server["command"][:2] == ["sh", "-c"]
    assert f"getent hosts {host}" in script and f"export PM1R_DASK_ADDRESS={address}" in script
    assert script.rstrip().endswith("exec pm1r serve")


def networks_of(service: dict[str, Any]) -> set[str]:
    """A service's networks, given as a list or a mapping; compose puts one without any on ``default``."""
    return set(service.get("networks") or ["default"])


def dashboard_off_or_local(command: list[str]) -> bool:
    """A ``dask scheduler`` or ``dask worker`` command line that serves no dashboard, or serves it on loopback."""
    if "--no-dashboard" in command:
        return True
    address = next((w.split("=", 1)[1] for w in command if w.startswith("--dashboard-address=")), None)
    if address is None and "--dashboard-address" in command:
        address = command[command.index("--dashboard-address") + 1]
    return address is not None and address.rsplit(":", 1)[0] in ("127.0.0.1", "localhost", "[::1]")


def test_compose_publishes_the_server_only_and_keeps_dask_on_an_internal_network(compose: dict[str, Any],
                                                                                  stages: list[Stage]) -> None:
    """Dask's protocol has no authentication and no TLS: the scheduler and workers are on a network that is
    ``internal`` (no route out, nothing published), shared with the server alone; only the server's port is
    published, and the scheduler's dashboard is off."""
    services = compose["services"]
    declared = compose.get("networks") or {}
    internal = {name for name, net in declared.items() if (net or {}).get("internal") is True}
    assert internal, "an internal network for the Dask cluster"
    server = services["pm1r"]
    for name in ("scheduler", "worker"):
        service = services[name]
        assert "ports" not in service, f"{name} publishes {service.get('ports')}: nothing of Dask is published"
        assert "network_mode" not in service, f"{name}: network_mode {service.get('network_mode')!r}"
        assert networks_of(service) <= internal, f"{name} is on {sorted(networks_of(service))}, not only on " \
                                                 f"the internal {sorted(internal)}"
        assert dashboard_off_or_local(service["command"]), f"{name} serves a dashboard: {service['command']}"
    # the server: on the scheduler's network (to send it sweeps) and on one that is not internal (to be reached)
    assert networks_of(server) & networks_of(services["scheduler"]) & networks_of(services["worker"])
    assert networks_of(server) - internal, "the server needs a network that is not internal to publish its port"
    assert "network_mode" not in server
    published = {name: s["ports"] for name, s in services.items() if s.get("ports")}
    assert list(published) == ["pm1r"], f"only the server is published: {published}"
    (port,) = published["pm1r"]
    assert interpolate(port).rsplit(":", 1)[1] == stages[-1].env()["PM1R_PORT"]
    assert "8786" not in " ".join(str(p) for ports in published.values() for p in ports)


def test_the_dashboard_rule_tells_off_and_local_from_open() -> None:
    assert dashboard_off_or_local(["dask", "scheduler", "--no-dashboard"])
    assert dashboard_off_or_local(["dask", "scheduler", "--dashboard-address", "127.0.0.1:8787"])
    assert dashboard_off_or_local(["dask", "scheduler", "--dashboard-address=localhost:8787"])
    assert not dashboard_off_or_local(["dask", "scheduler"])  # dask's default: :8787 on every address
    assert not dashboard_off_or_local(["dask", "scheduler", "--dashboard-address", ":8787"])
    assert not dashboard_off_or_local(["dask", "scheduler", "--dashboard-address=0.0.0.0:8787"])


def test_compose_server_command_sets_the_address_only_when_the_scheduler_resolves(
        compose: dict[str, Any], tmp_path: Path) -> None:
    script = compose["services"]["pm1r"]["command"][-1].replace("exec pm1r serve", 'echo "[$PM1R_DASK_ADDRESS]"')
    fake = tmp_path / "bin"
    fake.mkdir()
    for answer in (0, 2):  # getent: 0 the name resolves, 2 it does not
        (fake / "getent").write_text(f"#!/bin/sh\nexit {answer}\n")
        (fake / "getent").chmod(0o755)
        env = {k: v for k, v in os.environ.items() if k != "PM1R_DASK_ADDRESS"}
        env["PATH"] = f"{fake}:{env['PATH']}"
        out = subprocess.run(["sh", "-c", script], env=env, capture_output=True, text=True, check=True).stdout
        assert out.strip() == ("[tcp://scheduler:8786]" if answer == 0 else "[]")


def test_dask_is_a_dependency_of_the_image() -> None:
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert any(re.match(r"dask\[[^\]]*distributed", d) for d in config["project"]["dependencies"]), \
        "the image's `dask scheduler` and `dask worker` come from dask[distributed]"


# ---------------------------------------------------------------------------------- docker/check.py's steps


@pytest.fixture(scope="module")
def check() -> Any:
    """docker/check.py as a module (docker/ is no package)."""
    spec = importlib.util.spec_from_file_location("docker_check", DOCKER / "check.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def test_the_checks_rest_steps_pass_against_the_server_run_here(check: Any, tmp_path: Path) -> None:
    port = free_port()
    app = create_app(Settings(data_dir=tmp_path / "data", port=port, workers=1, warm_workers=False))
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, "the server to start")
        api = check.Api(port)
        assert api.answers()
        batch = check.batch_run(api)
        live, _first, event = check.live_run(api)
        assert live["status"] == "completed" and event in live["events"]
        files = check.downloads(api, batch)
        assert files["rrd"] == app.state.manager.store.recording_path(batch["id"]).read_bytes()
        row, table = check.sweep(api)
        assert len(table) == row["total"] == row["n_configs"] * row["samples"] > 1
        assert check.same_tables(table, table) == list(table[0])
        # and pm1r sweep, as the check runs it outside the containers, gives the server's table
        pm1r = Path(sys.executable).with_name("pm1r")
        assert check.same_tables(table, check.cli_sweep(pm1r, tmp_path / "cli.csv")) == list(table[0])
    finally:
        server.should_exit = True
        thread.join(30)


@contextlib.contextmanager
def serving(settings: Settings, **app_options: Any) -> Iterator[None]:
    """``settings``' server in a thread of this process, on its port, until the block ends."""
    app = create_app(settings, **app_options)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=settings.port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, "the server to start")
        yield
    finally:
        server.should_exit = True
        thread.join(30)


def test_the_checks_class_mode_steps_pass_against_a_server_in_class_mode(check: Any, tmp_path: Path) -> None:
    """The check's class mode on a server run here with no teacher token: the link the server says once (what the
    check reads from the container's log), a class, a student's run; then a new server on the same data."""
    said: list[str] = []
    data = tmp_path / "data"
    first = Settings(data_dir=data, port=free_port(), workers=1, warm_workers=False, mode="class")
    with serving(first, say=said.append):
        (token,) = check.teachers_links("\n".join(said))
        made, joined, run = check.a_class(check.Api(first.port, token=token))
        assert run["status"] == "completed" and len(made["code"]) == 6
    said.clear()
    again = Settings(data_dir=data, port=free_port(), workers=1, warm_workers=False, mode="class")
    with serving(again, say=said.append):
        assert said and check.teachers_links("\n".join(said)) == [], "the link is shown at the first start only"
        check.the_class_kept(check.Api(again.port, token=token), made, joined, run)
        # and the step fails where it must: a token the server does not know
        with pytest.raises(check.CheckFailed, match="401, expected 200"):
            check.the_class_kept(check.Api(again.port, token="not-the-teacher"), made, joined, run)


def test_same_tables_names_the_first_column_and_row_that_differ(check: Any) -> None:
    a = [{"i": "0", "adrc.iae": "0.5", "mfc.iae": "0.25"}, {"i": "1", "adrc.iae": "0.75", "mfc.iae": "0.125"}]
    assert check.same_tables(a, [dict(r) for r in a]) == ["i", "adrc.iae", "mfc.iae"]
    b = [dict(r) for r in a]
    b[1]["mfc.iae"] = "0.12500000000000003"
    with pytest.raises(check.CheckFailed, match=r"column mfc\.iae differs first at row 1: 0\.125 / 0\.125000"):
        check.same_tables(a, b)
    b[0]["adrc.iae"] = "0.50000001"
    with pytest.raises(check.CheckFailed, match=r"adrc\.iae differs first at row 0: .*\(2 of 3 columns differ, by "
                                                r"up to 2e-08 relative: adrc\.iae, mfc\.iae\)"):
        check.same_tables(a, b)
    # across kinds of CPU: within a relative tolerance, text columns still as written
    assert check.same_tables(a, b, rtol=1e-7) == ["i", "adrc.iae", "mfc.iae"]
    with pytest.raises(check.CheckFailed, match=r"adrc\.iae differs first at row 0: .*\(1 of 3 columns differ by "
                                                r"more than 1e-09, by up to 2e-08 relative: adrc\.iae\)"):
        check.same_tables(a, b, rtol=1e-9)
    c = [dict(r, status="completed") for r in a]
    with pytest.raises(check.CheckFailed, match="column status differs first at row 1"):
        check.same_tables(c, [dict(r, status="completed" if r["i"] == "0" else "diverged") for r in a], rtol=1.0)
    with pytest.raises(check.CheckFailed, match="columns differ"):
        check.same_tables(a, [{"i": "0", "adrc.iae": "0.5"}, {"i": "1", "adrc.iae": "0.75"}])
    with pytest.raises(check.CheckFailed, match="have 2 and 1 rows"):
        check.same_tables(a, a[:1])


# ------------------------------------------------------------------ the same bits on every install of a CPU kind

# OpenBLAS kernels to switch to (``OPENBLAS_CORETYPE``: OpenBLAS picks its BLAS and LAPACK kernels at run time, by
# the CPU, unless told), the baseline ones first
OPENBLAS_CORES = {"x86_64": ["Prescott", "Sandybridge", "Haswell"], "aarch64": ["ARMV8", "NEOVERSEN1"]}
LAPACK_PROBE = ("import numpy as np\n"
                "s = np.arange(-9, 1) / 9.0\n"
                "print(np.linalg.pinv(np.stack([np.ones_like(s), s, s * s], axis=1)).tobytes().hex())\n")



def test_the_checks_sweep_is_the_same_bits_whatever_blas_kernels_openblas_picks(
        check: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check's sweep by ``pm1r sweep`` with OpenBLAS's kernels for this CPU and with others
    (``OPENBLAS_CORETYPE``): LAPACK's own results differ between the two (else this proves nothing), the
    table must not. What the
    kernels are given is worked out by code of ours, not by BLAS or LAPACK, whose last bits change with the
    kernels OpenBLAS picks for the CPU and the install (docs/docker.md: an AVX-512 machine's image and host
    differed so in every MFC and PD column)."""
    import platform

    def probe(core: str | None) -> str | None:
        """LAPACK's bits with OpenBLAS's kernels for this CPU or ``core``'s; None if the CPU cannot run them."""
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
        out = subprocess.run([sys.executable, "-c", LAPACK_PROBE], capture_output=True, text=True, timeout=60,
                             env=env if core is None else {**env, "OPENBLAS_CORETYPE": core})
        return out.stdout if out.returncode == 0 else None

    monkeypatch.delenv("OPENBLAS_CORETYPE", raising=False)
    here = probe(None)
    cores = OPENBLAS_CORES.get(platform.machine(), [])
    core = next((c for c in cores if probe(c) not in (None, here)), None)
    assert here is not None and core is not None, \
        f"none of OpenBLAS's kernels {cores} ({platform.machine()}) gives LAPACK other bits than this CPU's: " \
        "this test cannot tell here whether the kernels depend on them (is NumPy's BLAS not OpenBLAS?)"
    pm1r = Path(sys.executable).with_name("pm1r")
    native = check.cli_sweep(pm1r, tmp_path / "native.csv")
    monkeypatch.setenv("OPENBLAS_CORETYPE", core)
    baseline = check.cli_sweep(pm1r, tmp_path / "baseline.csv")
    assert check.same_tables(native, baseline) == list(native[0])
    assert any(c.startswith("mfc.") for c in native[0]) and any(c.startswith("adrc.") for c in native[0])


def test_the_kernels_cpu_target_is_what_numba_compiles_for(check: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check compares the host's table with the image's bit for bit where both compile the kernels for one
    CPU target, within CROSS_CPU_RTOL where not: the target as a process of this install sees it, and another
    one under numba's generic target."""
    import json

    import llvmlite.binding as ll

    monkeypatch.delenv("NUMBA_CPU_NAME", raising=False)
    monkeypatch.delenv("NUMBA_CPU_FEATURES", raising=False)
    here = check.target([sys.executable])
    assert check.target([sys.executable]) == here
    assert json.loads(here)[0] == ll.get_host_cpu_name()
    monkeypatch.setenv("NUMBA_CPU_NAME", "generic")
    assert json.loads(check.target([sys.executable])) == ["generic", ""]
    with pytest.raises(check.CheckFailed, match="the kernels' CPU target: exit 1"):
        check.target([sys.executable, "-S", "-I"])  # no site-packages: no sim_core to import
