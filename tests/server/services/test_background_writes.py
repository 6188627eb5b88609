"""The thread that writes checkpoint parts and finished runs' files runs at a lower priority than the event loop
and the live workers (Linux keeps a niceness per thread)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

from server.config import Settings
from server.services.runs import BACKGROUND_NICE, RunManager
from server.store import Store


def test_the_writing_thread_is_nicer_than_the_rest_of_the_server(tmp_path: Path) -> None:
    store = Store(tmp_path)
    manager = RunManager(Settings(data_dir=tmp_path), store.runs)
    try:
        def niceness() -> int:
            return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

        mine = niceness()
        got = manager._background.submit(niceness).result(10)
        assert got == BACKGROUND_NICE or got == mine > BACKGROUND_NICE  # (a process nicer already stays so)
        assert niceness() == mine and BACKGROUND_NICE > 0  # the calling thread's own is left as it was
    finally:
        manager._background.shutdown()
        store.close()
