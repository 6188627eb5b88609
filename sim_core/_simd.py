"""Let LLVM use the whole width of AVX-512 for the block kernel's lane loops.

On CPUs with AVX-512, LLVM's default tuning prefers 256-bit vectors (``prefer-256-bit``: older Xeons lower
their clock for 512-bit code). The block kernel (``_block.py``) is bound by arithmetic once vectorised and
runs faster with 512-bit vectors (measured in ``benchmarks/bench_engine.py``, see docs/performance.md), so pm1r
asks numba for the host's features without that preference, before anything is compiled. The results are
the same bits: the lanes are independent and every operation is the same elementwise operation at any width.

Left alone: when ``NUMBA_CPU_FEATURES`` is set, when numba's CPU features were set by other code, when the
CPU has no AVX-512, or with ``PM1R_VECTOR_BITS=256``. This is process-wide: numba has one target machine
per process.
"""

from __future__ import annotations

import os
from typing import Any


def prefer_full_width() -> str | None:
    """Set numba's CPU features to the host's minus ``prefer-256-bit``; returns them, or None if left alone."""
    from numba.core import config as numba_config

    config: Any = numba_config  # its settings are set at run time, so mypy cannot see them
    if os.environ.get("NUMBA_CPU_FEATURES") or config.CPU_FEATURES is not None:
        return None
    if os.environ.get("PM1R_VECTOR_BITS", "").strip() == "256":
        return None
    import llvmlite.binding as ll

    features = ll.get_host_cpu_features()
    if not features.get("avx512f", False):
        return None
    flat = f"{features.flatten()},-prefer-256-bit"
    config.CPU_FEATURES = flat
    return flat


prefer_full_width()  # on import, before any kernel is compiled or loaded from numba's cache
