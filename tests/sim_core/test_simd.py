"""sim_core._simd: 512-bit vectors for the block kernel where the CPU has them, and the user's choice kept."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import llvmlite.binding as ll

PROBE = "import json, sim_core; from numba.core import config; print(json.dumps(config.CPU_FEATURES))"


def _features(**env: str) -> str | None:
    base = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", "PM1R_VECTOR_BITS")}
    out = subprocess.run([sys.executable, "-c", PROBE], env={**base, **env}, capture_output=True, text=True,
                         check=True, timeout=120)
    value: str | None = json.loads(out.stdout.strip().splitlines()[-1])
    return value


def test_the_host_features_without_the_256_bit_preference_where_there_is_avx512() -> None:
    host = ll.get_host_cpu_features()
    got = _features()
    if host.get("avx512f", False):
        assert got == f"{host.flatten()},-prefer-256-bit"
    else:
        assert got is None  # numba's own default: nothing to widen


def test_the_users_choice_is_left_alone() -> None:
    assert _features(NUMBA_CPU_FEATURES="+sse2,+avx2") == "+sse2,+avx2"
    assert _features(PM1R_VECTOR_BITS="256") is None
