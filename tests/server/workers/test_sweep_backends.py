"""The sweep backends: a local process pool and a real Dask cluster (processes on loopback) give the table
``run_sweep`` gives, column by column, Monte Carlo included; progress, cancellation, a lost Dask worker."""

from __future__ import annotations

import os
import signal
import threading
from typing import Any

import numpy as np
import pytest

import sim_core
from server.workers.sweep_backends import (
    INLINE_MAX_LANE_SAMPLES,
    Control,
    DaskCluster,
    InProcess,
    LocalPool,
    SweepCancelled,
    SweepFailed,
    auto_chunk,
    backend_for,
    lane_samples,
    runs_inline,
)
from sim_core.axes import parse_axis
from sim_core.monte_carlo import parse_monte_carlo
from sim_core.sweep import Sweep, SweepResult, run_sweep

pytestmark = pytest.mark.timeout(240)  # a cluster or a pool that stops answering fails the test, never hangs it


def small_sweep(samples: int = 2) -> Sweep:
    return Sweep(sim_core.preset("C3", {"duration": 0.2}),
                 (parse_axis("lanes.adrc.omega=100:400:3"), parse_axis("lanes.adrc.n_ext=1,3")),
                 parse_monte_carlo("plant.J=rel:0.3,plant.f_c=normal:rel:0.5"), samples=samples, seed=7)


def assert_same_table(got: SweepResult, want: SweepResult) -> None:
    a, b = got.to_columns(), want.to_columns()
    assert list(a) == list(b)
    for key, col in b.items():
        if col.dtype == object:
            assert a[key].tolist() == col.tolist(), key
        else:
            assert a[key].dtype == col.dtype, key
            np.testing.assert_array_equal(a[key], col, err_msg=key)  # identical, not close
    assert got.lanes == want.lanes and got.invalid == want.invalid


class Seen:
    """Progress calls, from whichever thread the backend calls them."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, int]] = []

    def __call__(self, done: int, total: int) -> None:
        self.calls.append((done, total))


def check_progress(seen: Seen, total: int, chunks: int) -> None:
    assert len(seen.calls) == chunks
    done = [d for d, _ in seen.calls]
    assert done == sorted(done) and done[-1] == total and all(t == total for _, t in seen.calls)


def test_auto_chunk_and_backend_choice() -> None:
    assert auto_chunk(10_000, 2) == 1000 and auto_chunk(12, 2) == 2 and auto_chunk(1, 8) == 1
    assert auto_chunk(100, 1, largest=10) == 10
    assert isinstance(backend_for(None, 0), InProcess)
    assert isinstance(backend_for(None, 2), LocalPool) and backend_for(None, 2).describe() == "2 local process(es)"
    assert isinstance(backend_for("tcp://127.0.0.1:1"), DaskCluster)


def test_a_sweep_runs_inline_up_to_the_threshold_of_its_work() -> None:
    base = sim_core.preset("C1", {"duration": 10})  # 10 000 samples, two lanes: 20 000 lane-samples per run
    per_run = base.n_samples * len(base.lanes)
    fit = INLINE_MAX_LANE_SAMPLES // per_run
    small = Sweep(base, (parse_axis(f"lanes.adrc.omega=50:600:{fit}"),))
    large = Sweep(base, (parse_axis(f"lanes.adrc.omega=50:600:{fit + 1}"),))
    assert lane_samples(small) == fit * per_run <= INLINE_MAX_LANE_SAMPLES < lane_samples(large)
    assert runs_inline(small) and not runs_inline(large)


def assert_partial_table(cut: SweepCancelled, want: SweepResult) -> list[int]:
    """A cancelled sweep's table: the runs it finished as in the whole sweep's table, the others with their
    inputs, status ``cancelled`` in every lane and no metrics; returns the runs it finished."""
    got = cut.partial
    assert got.not_run is not None
    ran = [int(i) for i in np.flatnonzero(~got.not_run)]
    assert got.done == len(ran) and str(cut) == f"cancelled after {len(ran)} of {want.sweep.n_runs} runs"
    a, b = got.to_columns(), want.to_columns()
    if not ran:  # no lane seen: only the inputs
        assert got.lanes == {} and list(a) == list(want.inputs)
        b = {k: b[k] for k in want.inputs}
    else:
        assert list(a) == list(b) and got.lanes == want.lanes
    for key, col in b.items():
        if key in want.inputs:
            np.testing.assert_array_equal(a[key], col, err_msg=key)
        elif key.endswith(".status"):
            assert a[key][ran].tolist() == col[ran].tolist() and set(a[key][got.not_run]) <= {"cancelled"}
        else:
            np.testing.assert_array_equal(a[key][ran], col[ran], err_msg=key)
            assert np.isnan(a[key][got.not_run]).all(), key
    return ran


def test_in_process_and_local_pool_equal_run_sweep() -> None:
    sweep = small_sweep()
    want = run_sweep(sweep, chunk=5)
    seen = Seen()
    assert_same_table(InProcess().run(sweep, 5, seen), want)
    check_progress(seen, 12, 3)
    # cancelled after its first chunk: that chunk's runs are kept
    control = Control()
    with pytest.raises(SweepCancelled) as cut:
        InProcess().run(sweep, 5, lambda done, total: control.cancel(), control)
    assert assert_partial_table(cut.value, want) == [0, 1, 2, 3, 4]
    pool = LocalPool(2)
    try:
        seen = Seen()
        assert_same_table(pool.run(sweep, 3, seen), want)  # chunks done in two processes, in any order
        check_progress(seen, 12, 4)
        control = Control()
        control.cancel()
        with pytest.raises(SweepCancelled, match="cancelled after 0 of 12 runs") as cut:
            pool.run(sweep, 1, None, control)
        assert assert_partial_table(cut.value, want) == []
        control = Control()  # cancelled at the first chunk done: the chunks done by then, in whichever order
        with pytest.raises(SweepCancelled) as cut:
            pool.run(small_sweep(4), 1, lambda done, total: control.cancel(), control)
        assert 1 <= len(assert_partial_table(cut.value, run_sweep(small_sweep(4)))) < 24
        # a worker that dies fails the sweep with a message, and the next sweep gets new processes
        procs = list(pool._pool()._processes.values())  # the executor's processes, to kill them

        def kill(done: int, total: int) -> None:
            if done < total:
                for p in procs:
                    os.kill(p.pid, signal.SIGKILL)
        with pytest.raises(SweepFailed, match="a local worker process died"):
            pool.run(small_sweep(4), 1, kill)
        assert_same_table(pool.run(sweep, 6), want)
    finally:
        pool.close()


def test_dask_cluster_gives_the_local_table(dask_cluster: Any) -> None:
    sweep = small_sweep()
    want = run_sweep(sweep, chunk=5)
    seen = Seen()
    got = DaskCluster(dask_cluster.scheduler_address, timeout=30).run(sweep, 2, seen)
    assert_same_table(got, want)
    check_progress(seen, 12, 6)
    pool = LocalPool(1)
    try:
        assert_same_table(pool.run(sweep, 4), got)
    finally:
        pool.close()


def test_dask_reruns_the_chunks_of_a_lost_worker(dask_cluster: Any) -> None:
    from distributed import Client

    sweep = small_sweep(samples=4)  # 24 runs, one per task
    want = run_sweep(sweep)
    killed: list[int] = []
    with Client(dask_cluster.scheduler_address, timeout=30, set_as_default=False) as watcher:
        seen = Seen()

        def kill_a_busy_worker(done: int, total: int) -> None:
            seen(done, total)
            if killed or done >= total:
                return
            # a worker running a chunk, or holding finished chunks the sweep has not fetched yet: either way
            # its chunks are lost with it, and the scheduler must run them again
            busy = {w for w, keys in watcher.processing().items() if keys} | \
                {w for w, keys in watcher.has_what().items() if keys}
            for nanny in dask_cluster.workers.values():
                if nanny.worker_address in busy and nanny.pid:
                    killed.append(nanny.pid)
                    os.kill(nanny.pid, signal.SIGKILL)
                    return

        got = DaskCluster(dask_cluster.scheduler_address, retries=2, timeout=30).run(sweep, 1, kill_a_busy_worker)
    assert killed, "no worker had a chunk to lose"
    assert_same_table(got, want)
    assert seen.calls[-1] == (24, 24)


def test_dask_cancel_and_unreachable_scheduler(dask_cluster: Any) -> None:
    sweep = small_sweep(samples=4)
    control = Control()

    def cancel_early(done: int, total: int) -> None:
        control.cancel()

    with pytest.raises(SweepCancelled, match="cancelled after") as cut:
        DaskCluster(dask_cluster.scheduler_address, timeout=30).run(sweep, 1, cancel_early, control)
    # the chunk that called progress, and any others done by then, are kept
    assert 1 <= len(assert_partial_table(cut.value, run_sweep(sweep))) < 24
    closed = DaskCluster("tcp://127.0.0.1:9", timeout=2)
    with pytest.raises(SweepFailed, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        closed.run(sweep)
    assert threading.active_count() < 50
