"""The loop's sides one sample at a time: the compiled plant step is the lane kernel's plant, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from sim_core import preset, simulate
from sim_core.stepper import CompiledPlant

CASES = {
    "C1": ("C1", {"duration": 0.3}),
    "input-and-load-terms-ode3-substeps": (
        "C2-motor",
        {"duration": 0.3, "solver": "ode3", "substeps": 3, "plant.friction": "tanh",
         "disturbance.extra": [{"kind": "sine", "amplitude": 2.0, "frequency": 5.0, "t0": 0.1, "where": "input"},
                               {"kind": "step", "amplitude": 1.0, "t0": 0.2, "where": "load"}]},
    ),
    "noise": ("demo", {"duration": 0.3, "measurement.noise_std": 1e-4, "measurement.seed": 5}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_compiled_plant_fed_the_kernels_voltages_is_the_kernels_plant(case: str) -> None:
    sc = preset(*CASES[case])
    result = simulate(sc)
    for lane in sc.lanes:
        sig = result.lanes[lane].signals
        assert sig is not None
        plant = CompiledPlant(sc)
        qm, dqm, y = (np.empty(sc.n_samples) for _ in range(3))
        for k in range(sc.n_samples):
            qm[k], dqm[k], y[k] = plant.x[0], plant.x[1], plant.measure()
            plant.step(float(sig["u"][k]))
        np.testing.assert_array_equal(qm, sig["qm"], err_msg=lane)
        np.testing.assert_array_equal(dqm, sig["dqm"], err_msg=lane)
        np.testing.assert_array_equal(y, sig["y"], err_msg=lane)
