"""The loop's two sides one sample at a time, in plain Python: the scenario's plant as its sensor sees it, and a
lane's controller. ``readable.simulate_readable`` closes the loop with them; a rig (``pm1r rig``) is the first
alone, and a controller driving a rig over a wire (``pm1r run --rig``) the second.

At sample n (t_n = n T_s): the plant is measured, y(n) = q(n) + output disturbance + noise, quantised
(``PlantStepper.measure``); the controller turns y(n) and the reference into the voltage u(n)
(``LaneController.step``); the plant is integrated over [t_n, t_n + T_s] with u(n) held, by ``substeps`` steps
of the scenario's solver (``PlantStepper.step``). Slow (tens of microseconds a sample) and readable: the
reference the compiled kernel is held equal to.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from . import _kernel, disturbances
from ._plant_step import plant_sample
from .batch import sample_inputs, sample_times
from .controllers import ADRC, MFC, PD
from .controllers.adrc import ADRCController
from .controllers.mfc import MFCController
from .controllers.pd import PDController
from .plant import rhs
from .scenario import Scenario
from .solvers import SOLVERS, rk_step

Array = NDArray[np.float64]

BLOCK = 1024  # samples of output disturbance and noise drawn at a time (the same values as all at once)


class LaneController(Protocol):
    """A lane's control law, stepped once per sample."""

    def step(self, y: float, r: float, dr: float, ddr: float, u_max: float) -> tuple[float, float, float]:
        """Measured y [rad] and reference r [rad], r' [rad/s], r'' [rad/s^2] at this sample: returns (u applied,
        saturated to |u| <= u_max [V]; u commanded [V]; the disturbance estimate d_hat [rad/s^2])."""
        ...


def lane_controller(lane: ADRC | MFC | PD, ts: float) -> ADRCController | MFCController | PDController:
    """The readable controller of ``lane`` at sampling time ``ts`` [s], in its initial state."""
    if isinstance(lane, ADRC):
        return ADRCController(lane, ts)
    if isinstance(lane, MFC):
        return MFCController(lane, ts)
    return PDController(lane, ts)


def retuned_controller(old: ADRCController | MFCController | PDController, lane: ADRC | MFC | PD, ts: float,
                       u_prev: float, y_past: Array) -> ADRCController | MFCController | PDController:
    """The readable controller of ``lane`` (the same kind as ``old``, new settings) that carries on from ``old``'s
    state, as ``Run.apply`` carries a compiled lane's: the ESO states both orders share, its D estimate
    re-expressed for a new beta_hat (``u_prev``: u(n-1) [V]); an integral kept; a derivative estimator's history
    refilled from ``y_past``, the measured outputs y(0) .. y(n-1) [rad] (zeros before t = 0)."""
    new = lane_controller(lane, ts)
    if isinstance(old, ADRCController) and isinstance(new, ADRCController):
        m = min(old.x.shape[0], new.x.shape[0])
        new.x[:m] = old.x[:m]
        new.x[2] += (old.cfg.beta_hat - new.cfg.beta_hat) * u_prev
    elif isinstance(old, MFCController) and isinstance(new, MFCController):
        new.u_prev = old.u_prev
    elif isinstance(old, PDController) and isinstance(new, PDController):
        new.integral = old.integral
    else:
        raise TypeError(f"cannot retune a {type(old).__name__} as a {type(new).__name__}")
    if not isinstance(new, ADRCController):
        hist = new.deriv.hist
        m = min(hist.shape[0], y_past.shape[0])
        hist[:] = 0.0
        if m:
            hist[-m:] = y_past[-m:]
    return new


def voltage_limit(scenario: Scenario) -> float:
    """The plant's voltage limit u_max [V]; infinite when the scenario has none."""
    return math.inf if scenario.plant.u_max is None else scenario.plant.u_max


class PlantStepper:
    """The scenario's plant from its initial state: ``measure`` it at sample ``k``, ``step`` it to the next.

    The state ``x = [qm, dqm, E]`` is ``plant.rhs``'s; input and load disturbances enter the integration, the
    output disturbance and the sensor's noise and quantisation the measurement, as in the simulation."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.plant = scenario.plant
        self.x: Array = np.array([self.plant.qm0, self.plant.dqm0, 0.0])
        self.k = 0
        self._table = SOLVERS[scenario.solver]
        self._terms = [(disturbances.Disturbance(**term.model_dump()), term.where)
                       for term in scenario.disturbance.plant_terms()]
        m = scenario.measurement
        self._rng = np.random.default_rng(m.seed) if m.noise_std > 0 else None
        self._k0 = 0  # the first sample of the block below
        self._dout: Array = np.zeros((3, 0))
        self._noise: Array = np.zeros(0)

    @property
    def t(self) -> float:
        """The time of sample k, t_k = k T_s [s]."""
        return self.k * self.scenario.ts

    @property
    def q(self) -> float:
        """The true controlled angle (link or motor, ``plant.output``) [rad]."""
        return float(self.plant.out_gain * self.x[0])

    def inputs(self, t: float) -> tuple[float, float]:
        """The input-voltage [V] and load-torque [Nm] disturbances at time ``t`` [s], summed term by term."""
        v = tau = 0.0
        for dist, where in self._terms:
            val = float(disturbances.evaluate(dist, np.array([t]), where)[0, 0])
            if where == "input":
                v += val
            else:
                tau += val
        return v, tau

    def _block(self) -> int:
        """The index of sample k in the current block of output disturbance and noise, drawn anew past its end
        (in order: the noise generator's stream is the same drawn in blocks as at once)."""
        i = self.k - self._k0
        if 0 <= i < self._noise.shape[0]:
            return i
        self._k0 = self.k
        _ref, self._dout = sample_inputs(self.scenario, sample_times(self.k, BLOCK, self.scenario.ts))
        std = self.scenario.measurement.noise_std
        self._noise = self._rng.standard_normal(BLOCK) * std if self._rng is not None else np.zeros(BLOCK)
        return 0

    def output_disturbance(self) -> tuple[float, float, float]:
        """The output disturbance and its first two derivatives at sample k [rad, rad/s, rad/s^2]."""
        i = self._block()
        return float(self._dout[0, i]), float(self._dout[1, i]), float(self._dout[2, i])

    def measure(self, q: float | None = None) -> float:
        """y(k) [rad]: the angle ``q`` (default the true one, ``self.q``) plus the output disturbance and the
        noise, rounded to the quantisation step if there is one."""
        i = self._block()
        y = (self.q if q is None else q) + float(self._dout[0, i]) + float(self._noise[i])
        step = self.scenario.measurement.quantization
        return step * math.floor(y / step + 0.5) if step > 0 else y

    def output_accel(self, v: float) -> float:
        """The controlled angle's acceleration [rad/s^2] at t_k with the voltage ``v`` [V] (plus the input
        disturbance) applied."""
        v_in, tau = self.inputs(self.t)
        return float(self.plant.out_gain * rhs(self.t, self.x, np.array([v + v_in, tau]), self.plant)[1])

    def exact_derivatives(self, u_prev: float) -> tuple[float, float]:
        """The measured output's true y' and y'' at t_k with u(k-1) still held: what the ``exact`` estimator
        reads (a simulation has them, a rig does not)."""
        _d0, d1, d2 = self.output_disturbance()
        return self.plant.out_gain * float(self.x[1]) + d1, self.output_accel(u_prev) + d2

    def step(self, u: float) -> None:
        """Integrate over [t_k, t_k + T_s] with the voltage ``u`` [V] held (zero-order hold); k becomes k + 1."""
        sc, p = self.scenario, self.plant
        t = self.t
        h = sc.ts / sc.substeps

        def f(tt: float, xx: Array) -> Array:
            v_in, tau = self.inputs(tt) if self._terms else (0.0, 0.0)
            return rhs(tt, xx, np.array([u + v_in, tau]), p)

        x = self.x
        for sub in range(sc.substeps):
            x = rk_step(f, t + sub * h, x, h, self._table)
        self.x = x
        self.k += 1


class CompiledPlant(PlantStepper):
    """The same plant, integrated by the compiled kernel's step (``_plant_step``): bit for bit the lane kernel's
    plant (``simulate``) where ``PlantStepper`` is the readable model's, and a few microseconds a sample rather
    than a hundred (what a rig in real time at 1 kHz needs). The kernel is compiled at the first use (cached)."""

    def __init__(self, scenario: Scenario) -> None:
        super().__init__(scenario)
        from . import batch

        name = next(iter(scenario.lanes))
        pack = batch.Pack([(scenario, name)], [0], [-1])
        self._p = pack.P[0].copy()
        self._d = pack.D[0].copy()
        self._nd = int(self._p[_kernel.P_NDIST])
        self._t = batch._TFLAT[int(self._p[_kernel.P_TAB])].copy()
        self._carried = np.zeros(2)

    def step(self, u: float) -> None:
        sc = self.scenario
        plant_sample(self.x, self._carried, self.k, u, sc.ts, sc.substeps, self._t, self._d, self._nd, self._p)
        self.k += 1


__all__ = ["BLOCK", "CompiledPlant", "LaneController", "PlantStepper", "lane_controller", "retuned_controller",
           "voltage_limit"]
