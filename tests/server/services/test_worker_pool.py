"""The batch pool's bookkeeping and how a worker's exit is told."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest

from server.workers.pool import MAX_FAILED_STARTS, BatchPool, WorkerHandle, describe_exit


def test_exit_reasons() -> None:
    assert describe_exit(-9) == "the worker process was killed by SIGKILL"
    assert describe_exit(-15) == "the worker process was killed by SIGTERM"
    assert describe_exit(3) == "the worker process exited with code 3"
    assert "did not exit" in describe_exit(None)


class FakeWorker:
    def __init__(self, ready: bool) -> None:
        self.ready = ready
        self.alive = True
        self.run_id: str | None = None


def test_pool_replaces_dead_workers_but_gives_up_on_ones_that_never_start(monkeypatch: pytest.MonkeyPatch) -> None:
    loop = asyncio.new_event_loop()
    try:
        pool = BatchPool(2, loop, lambda w, m: None, lambda w, r: None)
        spawned: list[FakeWorker] = []

        def spawn(self: BatchPool) -> Any:
            worker = FakeWorker(ready=not spawned or len(spawned) < 2)
            spawned.append(worker)
            self.workers.append(worker)  # type: ignore[arg-type]
            return worker

        monkeypatch.setattr(BatchPool, "_spawn", spawn)
        pool.ensure_started()
        assert len(pool.workers) == 2 and pool.idle() == pool.workers
        first: Any = pool.workers[0]
        pool.replace(first, "killed")  # a worker that ran: replaced
        assert pool.replaced == 1 and pool.broken is None and len(pool.workers) == 2
        for _ in range(MAX_FAILED_STARTS):
            dead: WorkerHandle = next(w for w in pool.workers if not w.ready)
            pool.replace(dead, "exited with code 1")
        assert pool.broken is not None and "died while starting" in pool.broken and "code 1" in pool.broken
        count = len(spawned)
        pool.ensure_started()
        assert pool.state()["broken"] == pool.broken and len(spawned) == count  # no more tries
    finally:
        loop.close()
