"""The simulation in plain Python (``plant.rhs``, ``solvers.rk_step``, the controller objects): slow, readable,
and the reference the compiled kernel is held equal to (``tests/sim_core/test_engine.py``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import disturbances
from .batch import sample_inputs, sample_times
from .controllers import ADRC, MFC, PD
from .controllers.adrc import ADRCController
from .controllers.derivative import OutputDerivative
from .plant import rhs
from .scenario import Scenario
from .solvers import SOLVERS, rk_step

Array = NDArray[np.float64]


def simulate_readable(scenario: Scenario) -> dict[str, dict[str, Array]]:
    """The same simulation in plain Python (plant.rhs, solvers.rk_step, controller objects): slow, readable,
    and the reference the compiled kernel is tested against. Signals only, no divergence handling."""
    sc = scenario
    n = sc.n_samples
    table = SOLVERS[sc.solver]
    p = sc.plant
    u_max = math.inf if p.u_max is None else p.u_max
    ref, dout = sample_inputs(sc, sample_times(0, n, sc.ts))
    noise = np.random.default_rng(sc.measurement.seed).standard_normal(n) * sc.measurement.noise_std
    terms = sc.disturbance.plant_terms()

    def inputs(t: float) -> tuple[float, float]:
        v = tau = 0.0
        for term in terms:
            dist = disturbances.Disturbance(**term.model_dump())
            val = float(disturbances.evaluate(dist, np.array([t]), term.where)[0, 0])
            if term.where == "input":
                v += val
            else:
                tau += val
        return v, tau

    out: dict[str, dict[str, Array]] = {}
    for name, lane in sc.lanes.items():
        x = np.array([p.qm0, p.dqm0, 0.0])
        cols = {key: np.zeros(n) for key in ("q", "y", "u", "u_cmd", "d_hat", "d_true", "qm", "dqm", "energy")}
        ctrl: Any = ADRCController(lane, sc.ts) if isinstance(lane, ADRC) else None
        deriv = None if isinstance(lane, ADRC) else OutputDerivative(lane.derivative, lane.window, sc.ts)
        u_prev = 0.0
        integral = 0.0
        b_hat = lane.b_hat
        for k in range(n):
            t = k * sc.ts
            q = p.out_gain * x[0]
            y = q + dout[0, k] + noise[k]
            if sc.measurement.quantization > 0:
                y = sc.measurement.quantization * math.floor(y / sc.measurement.quantization + 0.5)
            r, dr, ddr = ref[:, k]
            if ctrl is not None:
                u, u_cmd, d_hat = ctrl.step(y, r, dr, ddr, u_max)
            else:
                assert deriv is not None
                v_in, tau = inputs(t)
                a_prev = p.out_gain * rhs(t, x, np.array([u_prev + v_in, tau]), p)[1]
                dy, ddy = deriv.update(y, exact=(p.out_gain * x[1] + dout[1, k], a_prev + dout[2, k]))
                e = r - y
                if isinstance(lane, MFC):
                    d_hat = ddy - b_hat * u_prev  # eq. (24)
                    u_cmd = (ddr + lane.kp * e + lane.kd * (dr - dy) - d_hat) / b_hat  # eq. (17)
                else:
                    d_hat = 0.0
                    u_cmd = (ddr + lane.kp * e + lane.kd * (dr - dy) + integral) / b_hat
                u = min(max(u_cmd, -u_max), u_max)
                if isinstance(lane, PD) and not (u != u_cmd and e * u_cmd > 0):
                    integral += lane.ki * e * sc.ts
            v_in, tau = inputs(t)
            acc_now = p.out_gain * rhs(t, x, np.array([u + v_in, tau]), p)[1]
            for key, val in (("q", q), ("y", y), ("u", u), ("u_cmd", u_cmd), ("d_hat", d_hat),
                             ("d_true", acc_now - b_hat * u), ("qm", x[0]), ("dqm", x[1]), ("energy", x[2])):
                cols[key][k] = val
            h = sc.ts / sc.substeps
            for sub in range(sc.substeps):
                def f(tt: float, xx: Array, u: float = u) -> Array:
                    v_in, tau = inputs(tt)
                    return rhs(tt, xx, np.array([u + v_in, tau]), p)

                x = rk_step(f, t + sub * h, x, h, table)
            u_prev = u
        cols["t"] = np.arange(n, dtype=np.float64) * sc.ts
        cols["q_ref"] = ref[0]
        out[name] = cols
    return out


__all__ = ["simulate_readable"]
