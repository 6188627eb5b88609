"""The FastAPI app: settings, store, run and sweep managers in the lifespan, middleware, routers."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import gc
import logging
import secrets
import sys
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI

import sim_core
from server import lessons
from server.api import errors
from server.api.credentials import Access, BackOff, Tickets, Token, digest
from server.api.main import api_router
from server.api.web_proxy import ViewerProxy
from server.config import Settings
from server.middleware import BodyLimit, BrowserGuard, SecurityHeaders, ServerTiming, SettingsCORS
from server.recording.viewer import BundledViewer
from server.services.analysis import OneInFlight
from server.services.class_watch import Watchers
from server.services.classes import Roster
from server.services.identifications import SUPERSEDED as IDENTIFICATION_SUPERSEDED
from server.services.runs import RunManager
from server.services.shares import Shares
from server.services.sweeps import SweepManager
from server.services.tunes import TuneManager
from server.store import ClassStore, Store
from server.web import mount as mount_web
from sim_core.analysis import preload as preload_analysis

log = logging.getLogger("pm1r")
SWITCH_INTERVAL_S = 0.0005
M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter
MMAP_THRESHOLD_BYTES = 128 * 1024  # glibc's default, held fixed


def _settle_memory() -> None:
    """What the process holds once it has started, out of the garbage collector's way, and large buffers given
    back to the system when they are freed.

    A full collection walks every object the process holds, and the imports (pydantic's schemas, numba, pyarrow)
    leave many, in whichever thread allocated the object that set it off, holding the GIL while the loop waits
    (the figures: docs/performance.md, figures behind the code's choices): ``gc.freeze`` leaves the objects of
    the start-up out of every collection.
    glibc raises its threshold for mapping a buffer each time a mapped one is freed (up to 32 MB), after which
    the buffers of an export (tens of megabytes, in a thread's own arena) stay resident once freed; held at its
    default, each large buffer is mapped and given back when freed.
    """
    gc.collect()
    gc.freeze()
    if sys.platform == "linux":
        try:
            ctypes.CDLL(None).mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES)
        except (OSError, AttributeError):  # a C library without mallopt: its own policy stays
            pass


def made_teacher_token(settings: Settings, classes: ClassStore, say: Callable[[str], None]) -> bytes:
    """Class mode without a teacher token: the one made at an earlier start (its SHA-256, in the data directory),
    or a new one (192 bits), whose link is said this once (the fragment after ``#`` never reaches a server)."""
    kept = classes.teacher_digest()
    if kept is not None:
        say(f"class mode: the teacher token is the one shown at the first start (its SHA-256 is in "
            f"{classes.teacher_token_path}; delete that file for a new one, or set PM1R_TEACHER_TOKEN)")
        return kept
    token = secrets.token_urlsafe(24)
    classes.keep_teacher_digest(digest(token))
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::") else settings.host
    say(f"class mode: the teacher's link, shown this once (keep it: it is the teacher's password; the server keeps "
        f"only its SHA-256):\n    http://{host}:{settings.port}/#teacher={token}\n"
        f"  (scripts: Authorization: Bearer {token})")
    return digest(token)


def create_app(settings: Settings | None = None, on_ready: Callable[[], None] | None = None,
               say: Callable[[str], None] = log.warning) -> FastAPI:
    """The app; ``settings`` for tests and the CLI, else built from PM1R_* variables in the lifespan;
    ``on_ready`` is called once it has started (the CLI says "serving" then, not before); ``say`` tells the one
    who started it what they must know (the teacher's link)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # the loop hands work to threads (exports, sweeps being built, saves); a thread computing holds the GIL for
        # up to the switch interval each time the loop wants it back, several times per request: 5 ms by default
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        chosen = settings or Settings()
        class_mode = chosen.class_mode
        app.state.backoff = BackOff(chosen.auth_failures_per_minute)
        # wrong join codes on a count of their own: a class behind one address (a NAT, a proxy) whose students
        # mistype the code is held back from joining, not locked out of the runs it has
        app.state.join_backoff = BackOff(chosen.auth_failures_per_minute, what="join codes")
        app.state.tickets = Tickets()
        app.state.share_backoff = BackOff(chosen.auth_failures_per_minute, what="share links")
        app.state.class_watchers = Watchers()  # consoles watching each class (at most MAX_WATCHERS)
        app.state.analyses = OneInFlight()  # a student's analyses: one computing, the newest waiting
        app.state.identifications = OneInFlight(IDENTIFICATION_SUPERSEDED)  # and identifications, the same way
        teacher = Token(chosen.teacher_token)
        # the token's SHA-256 only, from here on: nothing the app holds keeps the plain token
        chosen = chosen.model_copy(update={"teacher_token": None, "mode": "class" if class_mode else "solo"})
        app.state.viewer = viewer = BundledViewer(chosen.rerun_port, chosen.rerun_web_port, chosen.data_dir) \
            if chosen.rerun else None
        # solo: live runs stream into it as well; class: not (its proxy would send every run to every viewer, and
        # 32 live runs logging to it take more CPU than the class has): a live run is followed by its recording
        if viewer is not None and not class_mode:
            chosen = chosen.model_copy(update={"rerun_url": viewer.grpc_url, "rerun_viewer_url": viewer.web_url})
        app.state.settings = chosen
        app.state.lessons = lessons.load(chosen.lessons_dir)  # refused files are logged
        app.state.store = store = Store(chosen.data_dir)
        if class_mode and not teacher.required:
            teacher = Token.from_digest(made_teacher_token(chosen, store.classes, say))
        app.state.access = access = Access(class_mode, teacher, Roster(store.classes))
        app.state.shares = Shares(store.classes)
        app.state.manager = manager = RunManager(chosen, store.runs)
        # at /rerun/, for any browser; its files copied once into the data directory, sent at the bulk pace
        app.state.viewer_proxy = proxy = ViewerProxy(viewer, chosen.data_dir / "rerun" / "web", manager.bulk) \
            if viewer is not None else None
        # (its large files copied and compressed from the start, in a thread: not at the first student's request)
        prefetch = asyncio.create_task(proxy.prefetch() if proxy is not None else asyncio.sleep(0))
        # python-control's imports take seconds: in a thread from now on, not in a first analysis, and not before
        # the server answers (an analysis asked for sooner waits for the same import); what they leave in memory is
        # frozen out of the collector's way once they are done
        preload = asyncio.create_task(asyncio.to_thread(preload_analysis) if chosen.preload_analysis
                                      else asyncio.sleep(0))
        preload.add_done_callback(lambda _: gc.freeze())
        await manager.start()
        app.state.sweeps = sweeps = SweepManager(chosen, store.sweeps)
        app.state.tunes = tunes = TuneManager(chosen)
        manager.owner_name = sweeps.owner_name = tunes.owner_name = access.roster.name_of
        _settle_memory()
        if on_ready is not None:
            on_ready()
        try:
            yield
        finally:
            with contextlib.suppress(Exception):  # (a failed import is the first analysis's error to tell)
                await preload
            prefetch.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await prefetch
            await tunes.shutdown()
            await sweeps.shutdown()
            await manager.shutdown()
            store.close()
            if viewer is not None:
                await app.state.viewer_proxy.close()
                viewer.stop()
            gc.unfreeze()  # (an app in a test ends before the next one starts: what it held may be collected)

    app = FastAPI(title="pm1r", version=sim_core.__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Simulate the PM1R testbed under ADRC and MFC: batch and live runs, streams, store.")
    app.add_middleware(BodyLimit)
    app.add_middleware(SettingsCORS)  # a 413 carries the CORS headers too
    app.add_middleware(BrowserGuard)  # a foreign Host or a WebSocket's foreign Origin: refused before anything
    app.add_middleware(SecurityHeaders)  # every answer carries them, refusals included
    app.add_middleware(ServerTiming)  # outermost: the whole of the server's time
    errors.install(app)
    app.include_router(api_router)
    mount_web(app)
    return app
