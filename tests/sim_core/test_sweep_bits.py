"""The same sweep in two processes with different Python-level settings gives the same table, bit for bit.

Each process, a fresh interpreter, runs two sweeps of the demo's ADRC, MFC and PD lanes over an ADRC bandwidth
axis with a Monte Carlo over plant.J and a short horizon: issue 27's reproduction (its load torque keeps the
lanes in the lane kernel) and the same with the disturbance at the output (the block kernel's SIMD blocks take
those lanes), and writes their tables. The processes differ in what a Python-level setting can change: the
string hash seed (dict and set order), the threads a batch spreads its lanes over (``NUMBA_NUM_THREADS``, what
``sim_core._threads`` reads) and BLAS's (``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``), threaded or serial
lanes, and the chunking, which is also the batch's block (``run_chunk`` gives ``simulate_many`` a chunk as one
block): one chunk of every run, two SIMD blocks per controller, or chunks of three runs, so each lane meets
other company in its SIMD block and the blocks are padded differently. Every column of the tables must hold
the same bits: the float64 values compared as integers, not within a tolerance.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

# the child: the sweeps, run as a user would (sim_core's public API), and what they ran with: the threads, the
# hash seed's hash and how many lanes went to the SIMD blocks (counted, the blocks' arrays left as they are)
CHILD = """
import pickle, sys
from sim_core import _threads, batch, preset
from sim_core.axes import parse_axis
from sim_core.monte_carlo import parse_monte_carlo
from sim_core.sweep import Sweep, run_sweep

chunk, parallel, out = int(sys.argv[1]), sys.argv[2] == "threads", sys.argv[3]
packed = []
pack = batch.bk.pack
def counted(idx, *args):
    packed.append(len(idx))
    return pack(idx, *args)
batch.bk.pack = counted
tables, blocked = {}, {}
for name, overrides in BASES.items():
    packed.clear()
    sweep = Sweep(preset("demo", {"duration": 1.5, **overrides}), (parse_axis("lanes.adrc.omega=40:240:5"),),
                  parse_monte_carlo("plant.J=rel:0.2"), samples=8, seed=7)
    tables[name] = run_sweep(sweep, chunk=chunk, parallel=parallel).to_columns()
    blocked[name] = sum(packed)
with open(out, "wb") as f:
    pickle.dump({"tables": tables, "blocked": blocked, "threads": _threads.n_threads(), "hash": hash("pm1r")}, f)
"""
# the demo's load torque keeps its lanes in the lane kernel (the reproduction); at the output instead,
# within the horizon, its lanes run in the block kernel's SIMD blocks
BASES: dict[str, dict[str, Any]] = {
    "load disturbance": {},
    "output disturbance": {"disturbance.where": "output", "disturbance.extra": [], "disturbance.amplitude": 0.05,
                           "disturbance.t0": 0.5},
}
RUNS = 40  # 5 bandwidths x 8 samples: more lanes of a controller than a SIMD block holds (_block.LB)

SETTINGS: dict[str, dict[str, Any]] = {
    "one chunk, threaded, three threads": {
        "env": {"PYTHONHASHSEED": "4242", "NUMBA_NUM_THREADS": "3", "OMP_NUM_THREADS": "3",
                "OPENBLAS_NUM_THREADS": "3"},
        "chunk": RUNS, "parallel": "threads"},
    "chunks of 3, serial, one thread": {
        "env": {"PYTHONHASHSEED": "0", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"},
        "chunk": 3, "parallel": "serial"},
}
VARIED = ("PYTHONHASHSEED", "NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
          "OPENBLAS_CORETYPE")


def _run(label: str, setting: dict[str, Any], out: Path) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if k not in VARIED} | setting["env"]
    code = f"BASES = {BASES!r}\n{CHILD}"
    proc = subprocess.run([sys.executable, "-c", code, str(setting["chunk"]), setting["parallel"], str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{label}: exit {proc.returncode}\n{proc.stderr}"
    with out.open("rb") as f:
        got: dict[str, Any] = pickle.load(f)
    return got


def _differs(name: str, a: np.ndarray, b: np.ndarray) -> str | None:
    """None if the columns hold the same values with the same bits, else where and how they first differ."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return f"column {name}: {a.dtype}{a.shape} / {b.dtype}{b.shape}"
    if a.dtype == np.float64:
        same = a.view(np.uint64) == b.view(np.uint64)
    elif a.dtype == object:
        same = np.array([x == y for x, y in zip(a.tolist(), b.tolist(), strict=True)], dtype=bool)
    else:
        same = a == b
    if same.all():
        return None
    row = int(np.flatnonzero(~same)[0])
    x, y = a[row:row + 1].tolist()[0], b[row:row + 1].tolist()[0]  # Python values: repr without np.float64
    return f"column {name} differs first at row {row}: {x!r} / {y!r} ({int(np.count_nonzero(~same))} of {len(a)} rows)"


def test_a_sweep_gives_the_same_bits_in_processes_with_other_settings(tmp_path: Path) -> None:
    first, second = (_run(label, s, tmp_path / f"{i}.pickle") for i, (label, s) in enumerate(SETTINGS.items()))
    # the settings took effect: other threads, another hash seed; the lanes ran in the kernels said
    assert (first["threads"], second["threads"]) == (3, 1)
    assert first["hash"] != second["hash"]
    assert first["blocked"] == second["blocked"] == {"load disturbance": 0, "output disturbance": 3 * RUNS}
    assert list(first["tables"]) == list(second["tables"]) == list(BASES)
    differences = []
    for base in BASES:
        a, b = first["tables"][base], second["tables"][base]
        assert list(a) == list(b), base
        assert all(len(col) == RUNS for col in a.values()), base
        for lane in ("adrc", "mfc", "pd"):
            assert a[f"{lane}.status"].tolist() == ["completed"] * RUNS, (base, lane)
            assert np.all(np.isfinite(a[f"{lane}.iae"])), (base, lane)
        differences += [f"{base}: {d}" for name in a if (d := _differs(name, a[name], b[name])) is not None]
    assert not differences, "\n".join([f"{' / '.join(SETTINGS)}:", *differences])

