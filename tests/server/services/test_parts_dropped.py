"""A finished live run's checkpoint parts leave the disk once its file is written, not once every other run that
ended with it is saved too: 32 runs of 30 minutes ended at once kept all their parts (26 GB) until the last of
their files (26 GB more) was written, and filled the disk."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable
from typing import Any

from conftest import FINISHED, wait_status
from support import wait_for


def test_a_saved_runs_parts_go_while_another_runs_save_waits(client_with: Callable[..., Any]) -> None:
    with client_with(live_window_mb=1, record=False) as c:
        manager = c.app.state.manager
        store = manager.store
        real = store.write_signal_pieces
        second_queued, second_go = threading.Event(), threading.Event()
        order: list[str] = []  # the runs in the order their saves reach the (one) saves' thread

        def write(run_id: str, pieces: Iterable[Any]) -> str:
            order.append(run_id)
            if len(order) == 1:  # the first save waits until the other is queued behind it in the same thread
                wait_for(lambda: manager._background._work_queue.qsize() >= 1, "the second save to be queued", 60)
                second_queued.set()
            else:
                assert second_go.wait(60), "the second save was never let go"
            name: str = real(run_id, pieces)
            return name

        store.write_signal_pieces = write
        # (the shorter run usually ends and is saved first, but a loaded machine may end them in either order)
        body = {"preset": "demo", "mode": "live", "realtime_factor": 10}
        ids = [c.post("/api/runs", json={**body, "overrides": {"duration": d}}).json()["id"] for d in (5.0, 10.0)]
        wait_for(lambda: all(store.parts(run_id) for run_id in ids), "both runs to write parts")
        for run_id in ids:
            wait_status(c, run_id, FINISHED)
        assert second_queued.wait(60)
        first, second = order[0], next(run_id for run_id in ids if run_id != order[0])
        try:
            # the first is saved; the second's save holds the saves' thread: the first's parts are gone all the
            # same, the second's are there
            wait_for(lambda: store.get(first).signals and not store.parts(first),
                     "the first run's parts to leave the disk while the second's save waits")
            assert store.parts(second)
        finally:
            second_go.set()
        wait_for(lambda: not store.parts(second), "the second run's parts to leave once it is saved")
        assert sorted(order) == sorted(ids)
