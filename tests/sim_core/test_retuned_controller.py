"""A readable controller retuned mid-run (``stepper.retuned_controller``, what a rig's lane does on a change)
carries on as the compiled run does after ``Run.apply``: the same voltages, sample for sample."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import sim_core
from sim_core.batch import sample_inputs, sample_times
from sim_core.controllers.mfc import MFCController
from sim_core.run import retuned
from sim_core.stepper import PlantStepper, lane_controller, retuned_controller, voltage_limit

AT = 150  # the sample the change applies from


def _readable(sc: sim_core.Scenario, new: sim_core.Scenario, lane: str) -> dict[str, np.ndarray]:
    """u and d_hat of ``lane``, stepped by its readable controller, retuned at sample AT."""
    n = sc.n_samples
    ref, _ = sample_inputs(sc, sample_times(0, n, sc.ts))
    plant = PlantStepper(sc)
    ctrl = lane_controller(sc.lanes[lane], sc.ts)
    u_max = voltage_limit(sc)
    us, ys, ds = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        if k == AT:
            ctrl = retuned_controller(ctrl, new.lanes[lane], new.ts, float(us[k - 1]), ys[:k])
        ys[k] = y = plant.measure()
        r, dr, ddr = ref[:, k]
        us[k], _u_cmd, ds[k] = ctrl.step(y, r, dr, ddr, u_max)
        plant.step(us[k])
    return {"u": us, "d_hat": ds}


@pytest.mark.parametrize(("preset", "lane", "change"), [
    ("C1", "adrc", {"lanes.adrc.beta_hat": 2.5, "lanes.adrc.omega": 150.0, "lanes.adrc.n_ext": 2}),
    ("demo", "mfc", {"lanes.mfc.alpha_hat": 0.5, "lanes.mfc.window": 31, "lanes.mfc.kp": 9.0}),
    ("demo", "pd", {"lanes.pd.ki": 3.0, "lanes.pd.kd": 5.0, "lanes.pd.window": 5}),
])
def test_a_retuned_readable_controller_goes_on_as_the_compiled_run_after_apply(
        preset: str, lane: str, change: dict[str, Any]) -> None:
    base = {"duration": 0.4, "lanes.pd.ki": 1.0} if preset == "demo" else {"duration": 0.4}
    sc = sim_core.preset(preset, base)
    new = retuned(sc, change)
    run = sim_core.Run(sc)
    run.advance(AT)
    run.apply(new, change)
    run.advance()
    compiled = run.result().lanes[lane].signals
    assert compiled is not None
    plain = sim_core.simulate(sc).lanes[lane].signals
    assert plain is not None
    got = _readable(sc, new, lane)
    for key in ("u", "d_hat"):
        np.testing.assert_allclose(got[key], compiled[key], rtol=0, atol=1e-9, err_msg=key)
    moved = max(np.abs(got[key][AT + 1:] - plain[key][AT + 1:]).max() for key in ("u", "d_hat"))
    assert moved > 1e-3  # (the change changed something)


def test_a_controller_is_not_retuned_as_another_kind() -> None:
    sc = sim_core.preset("C2")
    with pytest.raises(TypeError, match="cannot retune a MFCController as a ADRCController"):
        retuned_controller(MFCController(sc.lanes["mfc"], sc.ts), sc.lanes["adrc"], sc.ts, 0.0, np.zeros(0))
