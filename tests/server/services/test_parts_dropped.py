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
        b_queued, b_go = threading.Event(), threading.Event()
        ids: dict[str, str] = {}

        def write(run_id: str, pieces: Iterable[Any]) -> str:
            if run_id == ids.get("a"):  # A's save waits until B's is queued behind it in the same thread
                wait_for(lambda: manager._background._work_queue.qsize() >= 1, "B's save to be queued", 60)
                b_queued.set()
            elif run_id == ids.get("b"):
                assert b_go.wait(60), "B's save was never let go"
            name: str = real(run_id, pieces)
            return name

        store.write_signal_pieces = write
        body = {"preset": "demo", "mode": "live", "realtime_factor": 10}  # (A ends first: 0.5 s of wall, B 1 s)
        ids["a"] = c.post("/api/runs", json={**body, "overrides": {"duration": 5.0}}).json()["id"]
        ids["b"] = c.post("/api/runs", json={**body, "overrides": {"duration": 10.0}}).json()["id"]
        wait_for(lambda: store.parts(ids["a"]) and store.parts(ids["b"]), "both runs to write parts")
        for run_id in ids.values():
            wait_status(c, run_id, FINISHED)
        assert b_queued.wait(60)
        try:
            # A is saved; B's save holds the saves' thread: A's parts are gone all the same, B's are there
            wait_for(lambda: store.get(ids["a"]).signals and not store.parts(ids["a"]),
                     "A's parts to leave the disk while B's save waits")
            assert store.parts(ids["b"])
        finally:
            b_go.set()
        wait_for(lambda: not store.parts(ids["b"]), "B's parts to leave once it is saved")
