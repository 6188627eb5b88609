"""The event loop never waits on work: while a hostile client sends every operation of the schema
(schemathesis, valid and invalid requests), extreme values chosen by hand (the largest sweep allowed, the longest
exports and histories, absurd numbers) and careless requests (a huge sweep, deep or oversized bodies, ...), a
probe asks ``GET /api/health`` over and over; every answer comes within 100 ms and the server's peak resident
memory stays within 300 MB of its idle size.

The bound is absolute, on the maximum, and holds on a machine shared with others as follows. Each answer's time
is split into what the machine's load cost it and the rest: the probe reads, before and after each answer, how
long the server's threads and its own thread have waited for a core (``/proc/<pid>/task/<tid>/schedstat``: time
runnable but not running). On an idle machine that wait is nil and the answer's time is the server's own; on a
loaded one (two cores shared by six test runs: the probe saw single answers of the idle server take 300 ms) it is
most of the answer's time, and it is not the server's doing. What is left is the time the loop computed, or
waited for the GIL held by a thread that was computing: what a server that blocks on work shows (the sweep built on
the loop that held it 19 s was 19 s of CPU), and what must stay under 100 ms, some fifty times an idle answer.
The wait of a thread holding the GIL counts as load too: a C call of a few milliseconds (the longest the server
makes in a thread) takes a hundred when the machine gives its thread a core one time slice in ten.

The raw answers are held to a looser bound as well, their p99 within 100 ms of the idle server's p99 in the same
run (a few seconds before and after the hostile traffic), on a machine with cores to spare: one whose load
average stayed at most twice its cores. On one more loaded than that (the suite's machine has seen 15 to 20 on
two cores) an answer's threads wait for a core for most of a second while they compute a few milliseconds, and
the raw times say how loaded the machine was, not what the server did; ``benchmarks/bench_loop_lag.py`` gives
the raw figures on an idle machine.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import schemathesis
from lag_harness import (
    Hostile,
    extreme_values,
    fuzz_every_operation,
    memory_kib,
    start,
    stop,
    the_careless_requests,
    wait_for_sweeps,
)

from server.config import Settings
from server.main import create_app

LAG_S = 0.100  # the longest an answer may take, less the waits for a core (the module's docstring says why)
LAG_P99_S = 0.100  # the raw answers' p99, above the idle p99, on a machine whose load average stays at most
SPARE_LOAD = 2  # this many times its cores
IDLE_S = 2.0  # the probe's idle windows, before and after the hostile traffic
IDLE_ANSWERS = 40  # at least, in the two idle windows (one every 10 to 50 ms)
MEMORY_BOUND_KIB = 300 * 1024  # above the idle server's resident size
FUZZ_BUDGET_S = 6.0  # then each operation left gets one case per generation mode
DURATION_S = 10.0  # of the finished run the exports are of (the benchmark's is the longest allowed, 30 s)
EXAMPLES = 3  # per operation and generation mode
SCHEMA = schemathesis.openapi.from_dict(create_app(Settings(data_dir=Path("unused"))).openapi())


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Hostile]:
    h = start(tmp_path_factory.mktemp("lag"), DURATION_S)
    time.sleep(IDLE_S)  # the idle window before: probe.phase is "idle"
    yield h
    stop(h)


def test_the_careless_requests(hostile: Hostile) -> None:
    the_careless_requests(hostile)


def test_extreme_values(hostile: Hostile) -> None:
    extreme_values(hostile)


def test_every_operation_fuzzed(hostile: Hostile) -> None:
    fuzz_every_operation(hostile, SCHEMA, EXAMPLES, FUZZ_BUDGET_S)


def test_the_loop_kept_answering_and_memory_stayed_bounded(hostile: Hostile) -> None:
    probe = hostile.probe
    assert hostile.sent >= 50, "the hostile tests above did not run (run the whole module)"
    wait_for_sweeps(hostile)
    probe.phase = "idle"
    time.sleep(IDLE_S)  # the idle window after
    probe.stop()
    got = probe.answers()
    times, own, phases = got.took, got.own, got.phases
    assert not got.bad, f"the probe had {len(got.bad)} answers that were not 200: {got.bad[:5]}"
    idle, busy = phases == "idle", phases != "idle"
    assert idle.sum() >= IDLE_ANSWERS and busy.sum() >= 100, \
        f"the probe answered {idle.sum()} idle, {busy.sum()} busy"

    def slowest(values: np.ndarray) -> str:
        worst = sorted(((float(values[phases == p].max()), p) for p in set(phases)), reverse=True)[:6]
        return "; ".join(f"{p}: {t * 1e3:.0f} ms" for t, p in worst)

    worst = int(np.argmax(np.where(busy, own, -1.0)))
    assert own[worst] < LAG_S, (
        f"GET /api/health took {times[worst] * 1e3:.0f} ms, {own[worst] * 1e3:.0f} ms of it not waiting for a "
        f"core, while the hostile client sent {phases[worst]}; the slowest, less the waits: {slowest(own)}")
    p99, p99_idle = float(np.quantile(times[busy], 0.99)), float(np.quantile(times[idle], 0.99))
    loads = [*hostile.loads, os.getloadavg()[0]]
    probe.out.with_name("raw.txt").write_text(  # the figures, for a look after a run
        f"own max {own[busy].max() * 1e3:.0f} ms, p99 {np.quantile(own[busy], 0.99) * 1e3:.0f} ms; raw max "
        f"{times[busy].max() * 1e3:.0f} ms, p99 {p99 * 1e3:.0f} ms, idle p99 {p99_idle * 1e3:.0f} ms; load average "
        f"{', '.join(f'{x:.1f}' for x in loads)}\n")
    assert max(loads) > SPARE_LOAD * (os.cpu_count() or 1) or p99 < p99_idle + LAG_P99_S, (
        f"GET /api/health p99 {p99 * 1e3:.0f} ms (max {times[busy].max() * 1e3:.0f} ms) over {busy.sum()} answers, "
        f"idle {p99_idle * 1e3:.0f} ms; the slowest answer while sending: {slowest(times)}")
    grown = memory_kib(hostile.pid, "VmHWM") - hostile.idle_kib
    probe.out.with_name("memory.txt").write_text(f"idle {hostile.idle_kib} KiB, peak {grown} KiB above it\n")
    assert grown < MEMORY_BOUND_KIB, f"the server's peak resident memory rose {grown / 1024:.0f} MB above idle"
