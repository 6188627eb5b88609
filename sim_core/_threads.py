"""Ranges of independent work (lanes, blocks of lanes) spread over threads: the kernels release the GIL.

One pool for the process, made at its first use, as many threads as numba would use
(``NUMBA_NUM_THREADS``, by default the cores). Threads rather than numba's ``parallel=True``: the same
compiled serial kernel serves one run and a batch, so a batch compiles nothing more.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

PIECES_PER_THREAD = 4  # ranges per thread: lanes differ in cost (a diverging one stops early)


def n_threads() -> int:
    """Threads a batch uses."""
    from numba.core import config

    settings: Any = config  # set at run time: mypy cannot see its attributes
    return max(1, int(settings.NUMBA_NUM_THREADS))


_pools: dict[int, ThreadPoolExecutor] = {}


def _pool() -> ThreadPoolExecutor:
    """This process's pool (a child forked from a process with one has none: its threads did not come along)."""
    pid = os.getpid()
    pool = _pools.get(pid)
    if pool is None:
        pool = _pools[pid] = ThreadPoolExecutor(max_workers=n_threads(), thread_name_prefix="pm1r-kernel")
    return pool


def ranges(n: int, pieces: int) -> list[tuple[int, int]]:
    """[0, n) cut into at most ``pieces`` contiguous ranges of nearly equal length."""
    pieces = max(1, min(pieces, n))
    edges = [n * i // pieces for i in range(pieces + 1)]
    return [(a, b) for a, b in zip(edges, edges[1:], strict=False) if b > a]


def spread(fn: Callable[..., Any], n: int, parallel: bool, *args: Any) -> None:
    """fn(a, b, *args) for ranges [a, b) covering [0, n): in this thread, or in the pool's threads with
    ``parallel``."""
    if n <= 0:
        return
    threads = n_threads() if parallel else 1
    if threads == 1 or n == 1:
        fn(0, n, *args)
        return
    futures = [_pool().submit(fn, a, b, *args) for a, b in ranges(n, threads * PIECES_PER_THREAD)]
    for f in futures:
        f.result()
