"""Fixtures for the dashboard: a real ``pm1r serve`` on a free loopback port with its own data directory, and
headless Chromium (Debian's ``chromium``) driven by Playwright."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from support import DEADLINE_S, Served, free_port, served

REPO = Path(__file__).resolve().parents[2]
CHROMIUM = os.environ.get("PM1R_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def missing(what: str) -> None:
    """The browser tests must run wherever the suite runs: a missing browser is a failure, with its remedy."""
    pytest.fail(f"{what}; `make test` installs Debian's chromium when it runs as root (see docs/testing.md)")


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    if not (REPO / "web" / "node_modules" / "uplot" / "dist" / "uPlot.esm.js").exists():
        missing("uPlot is not installed: run `npm install` in web/")
    srv = served(tmp_path_factory.mktemp("served"))
    yield srv
    srv.stop()


TOKEN = "class-of-2026"


@pytest.fixture(scope="session")
def token_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """A second server that wants ``TOKEN`` for every change (PM1R_API_TOKEN)."""
    srv = served(tmp_path_factory.mktemp("token"), env={"PM1R_API_TOKEN": TOKEN})
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def rerun_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """A server that runs the Rerun viewer of the rerun-sdk wheel beside it (``pm1r serve --rerun``)."""
    srv = served(tmp_path_factory.mktemp("rerun"), env={
        "PM1R_RERUN": "true", "PM1R_RERUN_PORT": str(free_port()), "PM1R_RERUN_WEB_PORT": str(free_port()),
        "PM1R_WARM_WORKERS": "false"})  # one live run and no batch run: no pool to start
    yield srv
    srv.stop()


@pytest.fixture(scope="session")
def browser() -> Iterator[Any]:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing("Python Playwright is not installed (pip install playwright; never `playwright install`)")
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        missing(f"no Chromium at {CHROMIUM} (apt-get install -y chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


class Console:
    """What the page said on its console and what it threw."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, str]] = []
        self.page_errors: list[str] = []

    def errors(self) -> list[str]:
        return [text for kind, text in self.messages if kind == "error"] + self.page_errors


@pytest.fixture
def console() -> Console:
    return Console()


def opened(browser: Any, console: Console, url: str, timeout_s: float, **context: Any) -> Iterator[Any]:
    """A fresh page (its own storage) on ``url``, loaded and ready, its console kept; closed after."""
    ctx = browser.new_context(**context)
    ctx.set_default_timeout(timeout_s * 1000)
    pg = ctx.new_page()
    pg.on("console", lambda m: console.messages.append((m.type, m.text)))
    pg.on("pageerror", lambda e: console.page_errors.append(str(e)))
    pg.goto(url)
    pg.wait_for_selector("body[data-ready='1']")
    yield pg
    ctx.close()


@pytest.fixture
def page(browser: Any, server: Served, console: Console) -> Iterator[Any]:
    """A fresh page (its own storage) on the dashboard, loaded and ready."""
    # (a run's first samples may wait for a worker to load the kernel)
    yield from opened(browser, console, server.base + "/", DEADLINE_S, viewport={"width": 1600, "height": 1000},
                      accept_downloads=True)


@pytest.fixture
def sweep_page(browser: Any, server: Served, console: Console) -> Iterator[Any]:
    """A fresh page on the sweep page, loaded and ready."""
    yield from opened(browser, console, server.base + "/sweep.html", 20.0, viewport={"width": 1500, "height": 1000})
