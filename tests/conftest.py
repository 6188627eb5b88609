"""The whole session's set-up: every compiled kernel in numba's cache before the first test.

A clean clone compiles them cold (about 35 s each for the lane kernel's serial and parallel forms and for the
block kernel on this machine). Without this, the first server test's worker process compiles the lane kernel
on its own while the test waits on a deadline, and other processes compile the same kernels beside it.
"""

from __future__ import annotations

import time

import pytest


def pytest_sessionstart(session: pytest.Session) -> None:
    import sim_core

    t0 = time.perf_counter()
    sc = sim_core.preset("demo", overrides={"duration": 0.01})
    sim_core.simulate(sc)  # the lane kernel, serial: single and live runs
    sim_core.simulate_many([sc, sc], keep_signals=True)  # the lane kernel in parallel
    sim_core.simulate_many([sc, sc])  # the block kernel in parallel: batches and sweeps
    sim_core.simulate_many([sc, sc], parallel=False)  # and serial
    session.config.stash[_WARM] = time.perf_counter() - t0


_WARM = pytest.StashKey[float]()


def pytest_report_header(config: pytest.Config) -> str:
    return "pm1r: kernels are compiled or loaded from numba's cache before the first test"


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, config: pytest.Config) -> None:
    warm = config.stash.get(_WARM, None)
    if warm is not None:
        terminalreporter.write_line(f"pm1r: kernels compiled or loaded in {warm:.1f} s before the first test")
