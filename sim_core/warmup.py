"""Compile the kernels, or load them from numba's cache, before anyone waits for them.

``warm_up()`` runs a few samples through every compiled entry point (the lane kernel that single runs, live
runs and batches with signals use, and the SIMD block kernel of batches and sweeps), so that the first real
run starts at once. ``make run``, ``make test`` and the Docker image call it right after installing
(``pm1r warmup``, which says what it is doing and how long it took).
"""

from __future__ import annotations

import time
from typing import Any

from . import _block, _kernel
from .batch import simulate_many
from .presets import preset
from .run import simulate

# what warm_up compiles; the rest is inlined into them
ENTRY_POINTS: tuple[Any, ...] = (_kernel.run_serial, _block.run_blocks)


def warm_up() -> float:
    """Compile (or load) every kernel entry point; returns the seconds it took."""
    t0 = time.perf_counter()
    short = {"duration": 0.01}
    simulate(preset("demo", short))  # the lane kernel: single and live runs (and batches with signals)
    simulate_many([preset("C1", short)], parallel=False)  # the block kernel: batches and sweeps
    return time.perf_counter() - t0


def kernels_cached() -> bool | None:
    """Whether numba's cache holds every kernel entry point compiled for this machine and this source (so the
    first run loads them in well under a second), False if one must be compiled, None if it cannot tell.

    It asks numba's own cache index, the lookup numba makes before it compiles: cheap (a small pickle per
    kernel), and wrong only if the cached files are unreadable.
    """
    try:
        for kernel in ENTRY_POINTS:
            cache = kernel._cache
            codegen = kernel.targetctx.codegen()
            index = cache._cache_file._load_index()
            if not any(cache._index_key(key[0], codegen) == key for key in index):
                return False
    except Exception:  # numba's private cache API changed, or the index is unreadable: do not guess
        return None
    return True
