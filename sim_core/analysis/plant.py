"""The plant of eqs. (1)-(3) linearised about a rest point and held over each sample (zero-order hold), and
what that view leaves out."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..scenario import Scenario
from .types import Array, OperatingPoint


@dataclass(frozen=True)
class _Plant:
    A: Array  # continuous (2, 2) about the rest point, state [qm, qm']
    b_v: Array  # (2,) per volt
    b_tau: Array  # (2,) per Nm of load torque
    Ad: Array  # exp(A ts)
    bd: Array  # zero-order-hold input vector
    out_gain: float
    ss: Any  # control.StateSpace: the ZOH plant, voltage -> [y, y', y''] (see _controller_ss)


def operating_point(scenario: Scenario, q_rest: float | None = None) -> OperatingPoint:
    """The rest point: the controlled output at ``q_rest`` [rad] (default: where the plant starts)."""
    p = scenario.plant
    qm = p.qm0 if q_rest is None else q_rest / p.out_gain
    mgl = p.M * p.G * p.L
    slope = p.eta * p.eta * mgl * math.cos(p.eta * qm) / p.J
    damping = (p.k_i / p.R * p.emf_sign * p.k_e - p.f_v) / p.J
    u_rest = p.eta * mgl * math.sin(p.eta * qm) * p.R / p.k_i
    return OperatingPoint(qm, p.out_gain * qm, u_rest, slope, damping, p.gain)


@functools.lru_cache(maxsize=64)
def _zoh(slope: float, damping: float, gain: float, ts: float) -> tuple[Array, Array]:
    """The plant's zero-order-hold discretisation, [qm, qm'] under a held voltage: (Ad, bd).

    Cached: the panel asks again at every move of a gain, the plant stays. SciPy's matrix exponential inside
    ``control.sample_system`` wakes SciPy's own OpenBLAS thread pool, which on a loaded 2-core machine spins
    beside numpy's and costs many times the arithmetic (benchmarks/bench_analysis.py --cold; the figure:
    docs/performance.md)."""
    import control as ct  # here, not at the top: importing python-control takes seconds, sim_core must not

    A = np.array([[0.0, 1.0], [-slope, damping]])
    sysd = ct.sample_system(ct.ss(A, [[0.0], [gain]], [[1.0, 0.0]], 0.0), ts, method="zoh")
    Ad = np.array(sysd.A, dtype=np.float64)
    bd = np.array(sysd.B, dtype=np.float64)[:, 0]
    Ad.flags.writeable = bd.flags.writeable = False  # shared by every caller of the cache
    return Ad, bd


def _plant(scenario: Scenario, op: OperatingPoint) -> _Plant:
    import control as ct

    p = scenario.plant
    g = p.out_gain
    A = np.array([[0.0, 1.0], [-op.gravity_slope_1_s2, op.damping_1_s]])
    b_v = np.array([0.0, p.k_i / (p.R * p.J)])
    b_tau = np.array([0.0, -p.eta / p.J])
    Ad, bd = _zoh(op.gravity_slope_1_s2, op.damping_1_s, float(b_v[1]), scenario.ts)
    # for the loop's poles: the state [qm, qm', u(n-1)], the outputs y, y' and y'' (what the exact estimator reads:
    # the acceleration at t_n under the voltage held since t_n-1)
    A3 = np.zeros((3, 3))
    A3[:2, :2] = Ad
    B3 = np.array([[bd[0]], [bd[1]], [1.0]])
    C3 = np.array([[g, 0.0, 0.0], [0.0, g, 0.0], [g * A[1, 0], g * A[1, 1], g * b_v[1]]])
    sys3 = ct.ss(A3, B3, C3, np.zeros((3, 1)), scenario.ts)
    return _Plant(A, b_v, b_tau, Ad, bd, g, sys3)



def neglected(scenario: Scenario) -> tuple[str, ...]:
    """What the linear view of this scenario leaves out, in words."""
    p = scenario.plant
    out = []
    if p.f_c > 0:
        out.append(f"Coulomb friction f_c = {p.f_c:g} Nm (nonlinear: left out)")
    if p.u_max is not None:
        out.append(f"voltage saturation |u| <= {p.u_max:g} V (left out: the view holds while u stays inside)")
    if scenario.measurement.quantization > 0:
        out.append(f"quantisation {scenario.measurement.quantization:g} rad (left out)")
    out.append("gravity's sin(eta qm) linearised about the rest point")
    return tuple(out)


