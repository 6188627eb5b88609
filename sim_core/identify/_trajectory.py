"""The identification model's trajectories and their sensitivities, compiled: segments of a record simulated
side by side, each from its own initial state, by the scenario's Runge-Kutta table with the voltage held over
each sample (as the plant is simulated, ``_laws.rk6_step``).

The model is the plant's eq. (1)-(3) divided by J, in the motor angle qm:

    qm'' = b v - a qm' - c phi(qm') - g sin(eta qm)

b = k_i/(J R), a = (f_v - s k_i k_e/R)/J, c = f_c/J, g = eta M G L/J, phi = sign or tanh(./eps). The
sensitivities dqm/dp, p = (b, a, c, g, qm0, dqm0), are the Runge-Kutta method applied to the variational
equations beside the state: for an explicit method (and a smooth phi) that is the exact derivative of the
discrete trajectory. phi = sign has no derivative to take: where the velocity reverses, and above all where the
link sticks and the fixed step dithers about qm' = 0 (by c h a step: ``plant``), the trajectory hardly moves
with the parameters, which phi' = 0 would not see (a fit's intervals came out three to eight times too narrow
on records that stick). So the sensitivities take phi' from tanh(qm'/(2 c h)), which holds them still in the
dither and gives a reversal its jump, while the state keeps the exact sign. ``trajectory_readable`` is the same
model through ``plant.rhs`` and ``solvers.rk_step``, the independent reference the kernel is tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ..plant import Plant, rhs
from ..solvers import ButcherTable, rk_step

Array = NDArray[np.float64]
NP = 6  # sensitivity columns: b, a, c, g, qm0, dqm0


@njit(cache=True, nogil=True)
def _run(u, x0, theta, eta, h, substeps, A, B, fric, inv_eps, stick, q_out, s_out):  # type: ignore[no-untyped-def]
    """Segments k = 0 .. nseg - 1 of ``u`` (nseg, L) [V] from x0[k] = (qm0, dqm0): q_out[k, j] = qm at sample
    j [rad], s_out[k, j] its sensitivities (NP). ``fric`` 0: sign, 1: tanh(qm' inv_eps)."""
    nseg, n = u.shape
    st = B.shape[0]
    b, a, c, g = theta[0], theta[1], theta[2], theta[3]
    inv_stick = 1.0 / (2.0 * abs(c) * h) if (c != 0.0 and stick) else 0.0
    kq = np.empty(st)
    kw = np.empty(st)
    ksq = np.empty((st, NP))
    ksw = np.empty((st, NP))
    sq = np.empty(NP)
    sw = np.empty(NP)
    zq = np.empty(NP)
    zw = np.empty(NP)
    for k in range(nseg):
        q = x0[k, 0]
        w = x0[k, 1]
        sq[:] = 0.0
        sw[:] = 0.0
        sq[4] = 1.0
        sw[5] = 1.0
        for j in range(n):
            q_out[k, j] = q
            for p in range(NP):
                s_out[k, j, p] = sq[p]
            v = u[k, j]
            for _ in range(substeps):
                for i in range(st):
                    qi = q
                    wi = w
                    for p in range(NP):
                        zq[p] = sq[p]
                        zw[p] = sw[p]
                    for m in range(i):
                        if A[i, m] != 0.0:
                            f = h * A[i, m]
                            qi += f * kq[m]
                            wi += f * kw[m]
                            for p in range(NP):
                                zq[p] += f * ksq[m, p]
                                zw[p] += f * ksw[m, p]
                    if fric == 0:
                        phi = 0.0 if wi == 0.0 else math.copysign(1.0, wi)
                        dphi = 0.0
                        if inv_stick != 0.0:  # sign's derivative for the sensitivities, smoothed over 2 c h
                            sm = math.tanh(wi * inv_stick)
                            dphi = (1.0 - sm * sm) * inv_stick
                    else:
                        phi = math.tanh(wi * inv_eps)
                        dphi = (1.0 - phi * phi) * inv_eps
                    sn = math.sin(eta * qi)
                    cs = math.cos(eta * qi)
                    kq[i] = wi
                    kw[i] = b * v - a * wi - c * phi - g * sn
                    dw = -(a + c * dphi)
                    dq = -g * eta * cs
                    for p in range(NP):
                        ksq[i, p] = zw[p]
                        ksw[i, p] = dw * zw[p] + dq * zq[p]
                    ksw[i, 0] += v
                    ksw[i, 1] -= wi
                    ksw[i, 2] -= phi
                    ksw[i, 3] -= sn
                for i in range(st):
                    if B[i] != 0.0:
                        f = h * B[i]
                        q += f * kq[i]
                        w += f * kw[i]
                        for p in range(NP):
                            sq[p] += f * ksq[i, p]
                            sw[p] += f * ksw[i, p]


def trajectories(u: Array, x0: Array, theta: Array, plant: Plant, table: ButcherTable, ts: float,
                 substeps: int = 1, stick: bool = True) -> tuple[Array, Array]:
    """The motor angle of every segment and its sensitivities.

    Parameters
    ----------
    u : ndarray (nseg, L), the voltage applied over each sample [V]
    x0 : ndarray (nseg, 2), each segment's initial motor angle [rad] and velocity [rad/s]
    theta : ndarray (4,), b [rad/(s^2 V)], a [1/s], c [rad/s^2], g [rad/s^2] (motor side)
    plant : the structure: eta, the Coulomb law and its friction_eps
    table : the Runge-Kutta method; ts : sample time [s]; substeps : steps per sample
    stick : with sign friction, the sensitivities' phi' from tanh(qm'/(2 c h)) (the module docstring); else 0

    Returns
    -------
    qm : ndarray (nseg, L) [rad] at the samples, and its sensitivities (nseg, L, 6) to b, a, c, g, qm0, dqm0.
    """
    u = np.ascontiguousarray(u, dtype=np.float64)
    q = np.empty(u.shape)
    s = np.empty((*u.shape, NP))
    _run(u, np.ascontiguousarray(x0, dtype=np.float64), np.ascontiguousarray(theta, dtype=np.float64),
         float(plant.eta), ts / substeps, int(substeps), np.ascontiguousarray(table.A),
         np.ascontiguousarray(table.B), 0 if plant.friction == "sign" else 1, 1.0 / plant.friction_eps, stick, q,
         s)
    return q, s


def trajectory_readable(u: Array, x0: Array, plant: Plant, table: ButcherTable, ts: float,
                        substeps: int = 1) -> Array:
    """One segment's motor angle [rad] at the samples through the plant's own ``rhs`` and ``rk_step``."""
    x = np.array([x0[0], x0[1], 0.0])
    out = np.empty(u.shape[0])
    h = ts / substeps
    for j, v in enumerate(u.tolist()):
        out[j] = x[0]
        inp = np.array([v, 0.0])

        def f(t: float, z: Array, inp: Array = inp) -> Array:
            return rhs(t, z, inp, plant)

        for _ in range(substeps):
            x = rk_step(f, 0.0, x, h, table)
    return out
