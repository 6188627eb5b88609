"""Compile only what is used: each entry point of the kernels is compiled once, whatever the scenario.

Counted in a fresh process with an empty numba cache (so that everything it needs is compiled there, not
loaded): the compiled signatures of every numba dispatcher in the kernels' modules after each step. A new
signature of an entry point (an array of another layout or dtype, an optional argument left out) would be a
second compile of a whole kernel: this is where compile cost could creep back unseen. The laws may have two:
a kernel that passes them a constant flag (the block kernel's ``shift=False``, no disturbance terms) gets a
variant with the branches on it folded away.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

PROBE = r"""
import json
import sim_core
from sim_core import Run, preset, simulate, simulate_many
from sim_core import _block, _kernel, _laws, _trig

def compiled():
    out = {}
    for mod in (_kernel, _block, _laws, _trig):
        for name, obj in vars(mod).items():
            sigs = getattr(obj, "signatures", None)
            if sigs:
                out[mod.__name__.split(".")[-1] + "." + name] = len(sigs)
    return out

short = {"duration": 0.05}
every = [preset("C1", {**short, "solver": s}) for s in ("ode1", "ode2", "ode3", "ode4", "ode5")]
every += [preset("C1", {**short, "lanes.mfc.derivative": d, "lanes.adrc.n_ext": n})
          for d, n in (("exact", 2), ("algebraic", 3))]
every += [preset("C1", {**short, "lanes.mfc": None, "lanes.adrc.discretization": "zoh",
                        "lanes.pd": {"controller": "pd", "kp": 100.0, "kd": 20.0, "ki": 5.0}})]
every += [preset("demo", short), preset("C3", {**short, "measurement.noise_std": 1e-4}),
          preset("C1", {**short, "plant.friction": "tanh"})]
steps = {}
simulate(preset("C1", short))
steps["one run"] = compiled()
run = Run(preset("C1", {"duration": 0.1}))
run.advance(30)
run.retune({"lanes.adrc.omega": 120.0, "lanes.mfc.derivative": "algebraic"})
run.advance()
for sc in every:
    simulate(sc)
simulate_many(every, keep_signals=True)
simulate_many(every, keep_signals=True, parallel=False)
steps["every structure, live and with signals"] = compiled()
simulate_many(every)
simulate_many(every, parallel=False)
steps["batches"] = compiled()
print(json.dumps(steps))
"""


def test_each_kernel_is_compiled_once_and_only_when_it_is_used(tmp_path: Path) -> None:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=600, check=True,
                         env=env)
    steps = json.loads(out.stdout.strip().splitlines()[-1])
    one, every, batches = steps["one run"], steps["every structure, live and with signals"], steps["batches"]
    # a run needs the lane kernel alone, in one signature; the batch kernel is not compiled for it
    assert one.get("_kernel.run_serial") == 1, one
    assert "_block.run_blocks" not in one, one
    # every controller, estimator, solver, friction law and disturbance entry point, live retunes and batches
    # with signals (in threads or not) use that same compiled kernel
    assert every.get("_kernel.run_serial") == 1, every
    assert "_block.run_blocks" not in every, every
    # batches without signals add the SIMD block kernel, once for every structure
    assert batches.get("_kernel.run_serial") == 1, batches
    assert batches.get("_block.run_blocks") == 1, batches
    # each law, shared by both kernels, in at most one variant for each
    assert all(count <= 2 for count in batches.values()), batches
    assert batches.get("_laws.eso_predict") == 1 and batches.get("_laws.score") == 1, batches
