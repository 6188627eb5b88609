"""The simulation in plain Python (``plant.rhs``, ``solvers.rk_step``, the controller objects, closed by
``stepper``): slow, readable, and the reference the compiled kernel is held equal to
(``tests/sim_core/test_engine.py``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .batch import sample_inputs, sample_times
from .controllers import ADRC
from .controllers.adrc import ADRCController
from .scenario import Scenario
from .stepper import PlantStepper, lane_controller, voltage_limit

Array = NDArray[np.float64]

KEYS = ("q", "y", "u", "u_cmd", "d_hat", "d_true", "qm", "dqm", "energy")


def simulate_readable(scenario: Scenario) -> dict[str, dict[str, Array]]:
    """The same simulation in plain Python (plant.rhs, solvers.rk_step, controller objects): slow, readable,
    and the reference the compiled kernel is tested against. Signals only, no divergence handling."""
    sc = scenario
    n = sc.n_samples
    u_max = voltage_limit(sc)
    ref, _dout = sample_inputs(sc, sample_times(0, n, sc.ts))
    out: dict[str, dict[str, Array]] = {}
    for name, lane in sc.lanes.items():
        plant = PlantStepper(sc)
        ctrl = lane_controller(lane, sc.ts)
        cols = {key: np.zeros(n) for key in KEYS}
        u_prev = 0.0
        for k in range(n):
            q = plant.q
            y = plant.measure()
            r, dr, ddr = ref[:, k]
            if isinstance(ctrl, ADRCController) or isinstance(lane, ADRC) or lane.derivative != "exact":
                u, u_cmd, d_hat = ctrl.step(y, r, dr, ddr, u_max)
            else:
                u, u_cmd, d_hat = ctrl.step(y, r, dr, ddr, u_max, exact=plant.exact_derivatives(u_prev))
            acc_now = plant.output_accel(u)
            for key, val in (("q", q), ("y", y), ("u", u), ("u_cmd", u_cmd), ("d_hat", d_hat),
                             ("d_true", acc_now - lane.b_hat * u), ("qm", plant.x[0]), ("dqm", plant.x[1]),
                             ("energy", plant.x[2])):
                cols[key][k] = val
            plant.step(u)
            u_prev = u
        cols["t"] = np.arange(n, dtype=np.float64) * sc.ts
        cols["q_ref"] = ref[0]
        out[name] = cols
    return out


__all__ = ["simulate_readable"]
