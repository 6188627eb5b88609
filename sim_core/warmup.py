"""Compile the kernels, or load them from numba's cache, before anyone waits for them.

``warm_up()`` runs a few samples through every compiled entry point (the lane kernel that single runs, live
runs and batches with signals use, and the SIMD block kernel of batches and sweeps), so that the first real
run starts at once. ``make run``, ``make test`` and the Docker image call it right after installing
(``pm1r warmup``, which says what it is doing and how long it took).
"""

from __future__ import annotations

import time

from .engine import simulate, simulate_many
from .presets import preset


def warm_up() -> float:
    """Compile (or load) every kernel entry point; returns the seconds it took."""
    t0 = time.perf_counter()
    short = {"duration": 0.01}
    simulate(preset("demo", short))  # the lane kernel: single and live runs (and batches with signals)
    simulate_many([preset("C1", short)], parallel=False)  # the block kernel: batches and sweeps
    return time.perf_counter() - t0
