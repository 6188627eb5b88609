"""``pm1r serve``: the REST/WebSocket server under uvicorn, configured by options or PM1R_* variables."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

from .errors import CliError

DESCRIPTION = """\
    Start the pm1r server (FastAPI under uvicorn): batch and live runs in worker processes, live changes,
    WebSocket streams, and a store of every finished run. Every option is also an environment variable
    (PM1R_HOST, PM1R_PORT, PM1R_DATA_DIR, PM1R_WORKERS; PM1R_WEB_DIR, PM1R_TEACHER_TOKEN, PM1R_MODE,
    PM1R_CORS_ORIGINS and the limits PM1R_MAX_LIVE_RUNS, PM1R_MAX_QUEUED_BATCH, PM1R_MAX_LANES,
    PM1R_MAX_DURATION, PM1R_MAX_SAMPLES, PM1R_MAX_BODY_BYTES).
    On loopback it is solo (one person, nothing to log in to); with --host beyond loopback, or a teacher token,
    it is a class: the teacher makes classes, students join with the class's code and own their runs.
    API docs at /docs once it runs."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.description = textwrap.dedent(DESCRIPTION)
    p.add_argument("--host", metavar="ADDR", help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, metavar="PORT", help="TCP port (default 8000)")
    p.add_argument("--data-dir", type=Path, metavar="PATH",
                   help="where runs are kept (default $XDG_DATA_HOME/pm1r or ~/.local/share/pm1r)")
    p.add_argument("--workers", type=int, metavar="N", help="processes in the batch pool")
    p.add_argument("--rerun", action="store_true",
                   help="also start the Rerun viewer that ships with rerun-sdk, on 127.0.0.1 only: a gRPC proxy "
                        "(--rerun-port, default 9876) that live runs stream to, and its web viewer "
                        "(--rerun-web-port, default 9090); stopped with the server")
    p.add_argument("--rerun-port", type=int, metavar="PORT", help="the bundled viewer's gRPC port (9876)")
    p.add_argument("--rerun-web-port", type=int, metavar="PORT", help="the bundled web viewer's port (9090)")
    p.add_argument("--rerun-url", metavar="URL",
                   help="a Rerun viewer or gRPC proxy live runs also stream to, e.g. "
                        "rerun+http://127.0.0.1:9876/proxy (PM1R_RERUN_URL); a viewer that is down never blocks "
                        "or fails a run")
    p.add_argument("--dask", metavar="ADDRESS",
                   help="run sweeps on this Dask scheduler, e.g. tcp://scheduler:8786 (PM1R_DASK_ADDRESS); "
                        "by default on a local process pool")


def startup_message(host: str, port: int, class_mode: bool) -> str:
    """The line that says where the server listens, who can reach it, and in which mode."""
    import sim_core
    from server.access import is_loopback

    url = f"http://{'[' + host + ']' if ':' in host else host}:{port}"
    where = "this machine only (use --host to share it with a class)" if is_loopback(host) else \
        f"every machine that can reach {host}"
    mode = ("; class mode: students join a class with its code (the teacher makes classes with the teacher token)"
            if class_mode else "")
    return f"pm1r {sim_core.__version__} serving {url} (API docs {url}/docs), reachable from {where}{mode}"


def port_in_use(host: str, port: int) -> str | None:
    """Why ``host:port`` cannot be listened on (another server holds it, the address is not this machine's), or
    None: said before the slow start rather than after it."""
    import socket

    if port == 0:
        return None
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except OSError as exc:
        return str(exc)
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds: TIME_WAIT is no obstacle
        try:
            sock.bind(address)
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


def command(args: argparse.Namespace) -> int:
    import pydantic
    import uvicorn

    import sim_core
    from server.config import Settings
    from server.errors import StorageError
    from server.main import create_app
    from server.store import check_data_dir
    from server.web import dashboard_missing

    given = {"host": args.host, "port": args.port, "data_dir": args.data_dir, "workers": args.workers,
             "rerun_url": args.rerun_url, "rerun": args.rerun or None, "rerun_port": args.rerun_port,
             "rerun_web_port": args.rerun_web_port, "dask_address": args.dask}
    try:
        settings = Settings(**{k: v for k, v in given.items() if v is not None})
    except pydantic.ValidationError as exc:
        raise sim_core.ScenarioError(
            "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())) from None
    try:
        check_data_dir(settings.data_dir)
    except StorageError as exc:
        raise CliError(f"{exc}; not starting (choose another with --data-dir or PM1R_DATA_DIR)") from None
    busy = port_in_use(settings.host, settings.port)
    if busy is not None:
        raise CliError(f"cannot listen on {settings.host}:{settings.port} ({busy}): is another server running there? "
                       "choose another with --port or PM1R_PORT")
    print(f"pm1r {sim_core.__version__}: starting the server (its worker processes and the store) ...",
          file=sys.stderr, flush=True)
    print(f"runs are kept in {settings.data_dir}", file=sys.stderr)
    missing = dashboard_missing(settings.web_dir)
    if missing is not None:
        print(f"warning: {missing}", file=sys.stderr)
    if settings.rerun:
        print(f"Rerun web viewer at http://127.0.0.1:{settings.rerun_web_port} (live runs stream to its gRPC "
              f"proxy, 127.0.0.1:{settings.rerun_port})", file=sys.stderr)
    elif settings.rerun_url:
        print(f"live runs also stream to the Rerun viewer at {settings.rerun_url}", file=sys.stderr)
    if settings.dask_address:
        print(f"sweeps run on the Dask scheduler at {settings.dask_address}", file=sys.stderr)
    # per-message deflate costs more CPU than a frame's JSON encoding to save half its bytes: off unless asked for
    message = startup_message(settings.host, settings.port, settings.class_mode)
    app = create_app(settings, on_ready=lambda: print(message, file=sys.stderr, flush=True),
                     say=lambda text: print(text, file=sys.stderr, flush=True))
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="warning",
                ws_per_message_deflate=settings.ws_compression)
    return 0
