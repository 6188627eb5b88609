"""The whole session's set-up: every compiled kernel in numba's cache before the first test.

A clean clone compiles them cold (the lane kernel and the block kernel, 20-25 s of CPU in all on this machine).
Without this, the first server test's worker process compiles the lane kernel on its own while the test waits
on a deadline, and other processes compile the same kernels beside it.
"""

from __future__ import annotations

import os
import time

import pytest

# no test leaves a resident warm pm1r process behind: the `pm1r` processes tests start run each command
# themselves (tests/server/test_cli_resident.py turns it on for its own, and stops what it starts)
os.environ["PM1R_RESIDENT"] = "0"


def pytest_sessionstart(session: pytest.Session) -> None:
    import sim_core

    t0 = time.perf_counter()
    sim_core.warm_up()
    session.config.stash[_WARM] = time.perf_counter() - t0


_WARM = pytest.StashKey[float]()


def pytest_report_header(config: pytest.Config) -> str:
    return "pm1r: kernels are compiled or loaded from numba's cache before the first test"


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, config: pytest.Config) -> None:
    warm = config.stash.get(_WARM, None)
    if warm is not None:
        terminalreporter.write_line(f"pm1r: kernels compiled or loaded in {warm:.1f} s before the first test")
