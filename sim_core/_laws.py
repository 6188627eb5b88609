"""Each law of the loop once, as a small scalar compiled function: the plant's right-hand side and its
Runge-Kutta step, the measurement, the derivative estimators, the control laws, the observer and the metrics.

Both compiled kernels call these, the lane kernel (``_kernel``: one lane at a time, its state in registers)
and the block kernel (``_block``: lanes side by side in SIMD), so that the two compute the same arithmetic.
They take and return floats and tuples of floats only: LLVM inlines them into their callers
(``forceinline``: numba compiles each once and marks it ``alwaysinline``), and a lane loop that calls them
is still one straight body that its vectoriser can widen. The readable model (``plant.rhs``,
``solvers.rk_step``, the controller classes, ``readable.simulate_readable``) is the independent reference the
kernels are tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._trig import FAST, shifted, sin

# the plant constants of one lane, a tuple in this order (``_kernel.constants`` derives them once per lane)
C_EMFKE, C_INVR, C_FRIC, C_INVEPS, C_ETA, C_KV, C_KT, C_BETA, C_GAMMA, C_DELTA = range(10)
NC = 10

law = njit(cache=True, forceinline=True, fastmath=FAST)  # a law: compiled once, inlined by LLVM where called


# ------------------------------------------------------------------------------------------------ the plant


@law
def disturbance_inputs(D, nd, t):  # type: ignore[no-untyped-def]
    """Input-voltage [V] and load-torque [Nm] disturbances at time t (D's rows: kind, a, w, phase, t0,
    where)."""
    v = 0.0
    tau = 0.0
    for j in range(nd):
        kind = D[j, 0]
        if kind == 1.0:  # constant
            val = D[j, 1]
        elif t >= D[j, 4]:
            if kind == 2.0:  # step
                val = D[j, 1]
            else:  # sine
                val = D[j, 1] * sin(D[j, 2] * (t - D[j, 4]) + D[j, 3])
        else:
            val = 0.0
        if D[j, 5] == 1.0:
            v += val
        else:
            tau += val
    return v, tau


@law
def accel(sn, dqm, v, tau_d, c, u_late, late):  # type: ignore[no-untyped-def]
    """qm'' [rad/s^2] and electrical power v i [W]: eqs. (1)-(3), with the lane's constants ``c`` and
    sn = sin(eta qm).

    Written as qm'' = (k_i v / R - eta tau_d) / J + beta qm' - gamma sign(qm') - delta sin(eta qm) so that the
    chain of dependent operations from the stage's velocity to its acceleration is three multiply-adds long
    (the lane kernel is latency-bound). With ``late`` the voltage's part ``u_late`` (a step's first stage:
    the new u, the end of the chain through the controller) comes in with the last multiply-add.
    """
    if c[C_FRIC] == 0.0:
        coulomb = 0.0 if dqm == 0.0 else math.copysign(1.0, dqm)
    else:
        coulomb = math.tanh(dqm * c[C_INVEPS])
    ddqm = (c[C_KV] * v - c[C_KT] * tau_d) + c[C_BETA] * dqm - c[C_GAMMA] * coulomb - c[C_DELTA] * sn
    if late:  # the voltage is v + u_late, u_late's term added last (it arrives last)
        ddqm += c[C_KV] * u_late
        v += u_late
    return ddqm, v * ((v + c[C_EMFKE] * dqm) * c[C_INVR])


@law
def _stage(s0, s1, d, sc, u, t, D, nd, c, shift):  # type: ignore[no-untyped-def]
    """One stage's acceleration and power at (s0, s1): with ``shift`` (the lane kernel) the stage's sine
    comes from its step's start sc = (sin, cos) and the stage angle's offset d (``shifted``); without (the
    block kernel, bound by throughput rather than latency) from a full sine."""
    vin, tau = disturbance_inputs(D, nd, t)
    x = c[C_ETA] * s0
    return accel(shifted(sc[0], sc[1], d, x)[0] if shift else sin(x), s1, u + vin, tau, c, 0.0, False)


@law
def rk6_step(qm, dqm, en, u, t0, h, T, D, nd, c, shift, sc):  # type: ignore[no-untyped-def]
    """One step of a six-stage Butcher table (ode5; shorter tables padded with zero rows add nothing) over
    [t0, t0 + h] with the voltage u held, in straight lines: ``s += h A[st, m] K[m]`` in the stage loop's
    order, the stages in registers. ``T`` is the table flat, a tuple of 48: A row by row, then B, then C.
    State: motor angle qm [rad], velocity dqm [rad/s], electrical energy en [J].

    With ``shift`` (the lane kernel) the stages' sines are shifted from sc = (sin, cos) of eta qm at the
    step's start (``_stage``), the stage angle's offset d = eta (s0 - qm) summed on its own, and sc is carried
    to the step's end the same way: no full sine on the chain at all. Returns the new state, the first
    stage's acceleration (the lumped disturbance's truth at t_n+) and the new sc (as given without shift).
    """
    eh = c[C_ETA] * h
    vin, tau = disturbance_inputs(D, nd, t0 + T[42] * h)
    if shift:
        a0, p0 = accel(sc[0], dqm, vin, tau, c, u, True)
    else:
        a0, p0 = accel(sin(c[C_ETA] * qm), dqm, u + vin, tau, c, 0.0, False)
    k00 = dqm
    s0 = qm + h * T[6] * k00
    s1 = dqm + h * T[6] * a0
    d = eh * T[6] * k00
    a1, p1 = _stage(s0, s1, d, sc, u, t0 + T[43] * h, D, nd, c, shift)
    k10 = s1
    s0 = qm + h * T[12] * k00
    s1 = dqm + h * T[12] * a0
    s0 += h * T[13] * k10
    s1 += h * T[13] * a1
    d = eh * T[12] * k00 + eh * T[13] * k10
    a2, p2 = _stage(s0, s1, d, sc, u, t0 + T[44] * h, D, nd, c, shift)
    k20 = s1
    s0 = qm + h * T[18] * k00
    s1 = dqm + h * T[18] * a0
    s0 += h * T[19] * k10
    s1 += h * T[19] * a1
    s0 += h * T[20] * k20
    s1 += h * T[20] * a2
    d = eh * T[18] * k00 + eh * T[19] * k10 + eh * T[20] * k20
    a3, p3 = _stage(s0, s1, d, sc, u, t0 + T[45] * h, D, nd, c, shift)
    k30 = s1
    s0 = qm + h * T[24] * k00
    s1 = dqm + h * T[24] * a0
    s0 += h * T[25] * k10
    s1 += h * T[25] * a1
    s0 += h * T[26] * k20
    s1 += h * T[26] * a2
    s0 += h * T[27] * k30
    s1 += h * T[27] * a3
    d = eh * T[24] * k00 + eh * T[25] * k10 + eh * T[26] * k20 + eh * T[27] * k30
    a4, p4 = _stage(s0, s1, d, sc, u, t0 + T[46] * h, D, nd, c, shift)
    k40 = s1
    s0 = qm + h * T[30] * k00
    s1 = dqm + h * T[30] * a0
    s0 += h * T[31] * k10
    s1 += h * T[31] * a1
    s0 += h * T[32] * k20
    s1 += h * T[32] * a2
    s0 += h * T[33] * k30
    s1 += h * T[33] * a3
    s0 += h * T[34] * k40
    s1 += h * T[34] * a4
    d = eh * T[30] * k00 + eh * T[31] * k10 + eh * T[32] * k20 + eh * T[33] * k30 + eh * T[34] * k40
    a5, p5 = _stage(s0, s1, d, sc, u, t0 + T[47] * h, D, nd, c, shift)
    k50 = s1
    x0 = qm + h * T[36] * k00
    x1 = dqm + h * T[36] * a0
    x2 = en + h * T[36] * p0
    x0 += h * T[37] * k10
    x1 += h * T[37] * a1
    x2 += h * T[37] * p1
    x0 += h * T[38] * k20
    x1 += h * T[38] * a2
    x2 += h * T[38] * p2
    x0 += h * T[39] * k30
    x1 += h * T[39] * a3
    x2 += h * T[39] * p3
    x0 += h * T[40] * k40
    x1 += h * T[40] * a4
    x2 += h * T[40] * p4
    x0 += h * T[41] * k50
    x1 += h * T[41] * a5
    x2 += h * T[41] * p5
    if shift:
        d = eh * T[36] * k00 + eh * T[37] * k10 + eh * T[38] * k20 + eh * T[39] * k30 + eh * T[40] * k40 \
            + eh * T[41] * k50
        sc = shifted(sc[0], sc[1], d, c[C_ETA] * x0)
    return x0, x1, x2, a0, sc


# ----------------------------------------------------------------------------------- measurement, estimates


@law
def measure(q, d_out, noise, quant):  # type: ignore[no-untyped-def]
    """y [rad] = q + output disturbance + noise, rounded to the quantisation step (if any)."""
    y = (q + d_out) + noise
    return quant * np.floor(y / quant + 0.5) if quant > 0.0 else y


@law
def exact_derivatives(qm, dqm, v, tau, c, outg, d1, d2):  # type: ignore[no-untyped-def]
    """y' and y'' from the plant's true state (the "exact" estimator): the output disturbance's derivatives
    d1, d2 added, the acceleration at the voltage v held over the last sample (u(n-1) plus input terms)."""
    a, _pw = accel(sin(c[C_ETA] * qm), dqm, v, tau, c, 0.0, False)
    return outg * dqm + d1, outg * a + d2


@law
def difference_derivatives(y, y1, y2, inv_ts, inv_ts2):  # type: ignore[no-untyped-def]
    """y' and y'' by backward differences of y(n), y(n-1), y(n-2)."""
    return (y - y1) * inv_ts, (y - 2.0 * y1 + y2) * inv_ts2


# ------------------------------------------------------------------------------------------- control laws


@law
def saturate(u_cmd, umax):  # type: ignore[no-untyped-def]
    """The applied voltage [V] and whether the limit cut it."""
    u = min(max(u_cmd, -umax), umax)
    return u, u != u_cmd


@law
def adrc_law(y, r, dr, ddr, x0, x1, x2, kp, kd, g_innov, inv_bh):  # type: ignore[no-untyped-def]
    """u_cmd [V], eqs. (9), (19), from the ESO's prediction x (before its correction by y):
    ddr + kp e + kd (dr - x1 - lc1 innov) - x2 - lc2 innov over b_hat, with g_innov = kd lc1 + lc2. Summed so
    that y's terms come last (y is where the chain from the plant's new angle to its next acceleration
    passes: what comes before it is ready in time)."""
    innov = y - x0
    return (((ddr + kp * r + kd * (dr - x1) - x2) - kp * y) - g_innov * innov) * inv_bh


@law
def eso_correct(y, x, lc):  # type: ignore[no-untyped-def]
    """The ESO's corrected estimate x + L_c (y - x0) (five states, padding rows zero)."""
    innov = y - x[0]
    return (x[0] + lc[0] * innov, x[1] + lc[1] * innov, x[2] + lc[2] * innov, x[3] + lc[3] * innov,
            x[4] + lc[4] * innov)


@law
def eso_predict(u, y, x, gam, lp, F):  # type: ignore[no-untyped-def]
    """The ESO's next prediction Phi x + Gamma u + L_p (y - x0), from the corrected x (``eso_correct``):
    ``F`` is Phi row by row (25), ``gam`` and ``lp`` five each (padding zero)."""
    innov = y - x[0]
    x0, x1, x2, x3, x4 = x
    n0 = gam[0] * u + lp[0] * innov + F[0] * x0 + F[1] * x1 + F[2] * x2 + F[3] * x3 + F[4] * x4
    n1 = gam[1] * u + lp[1] * innov + F[5] * x0 + F[6] * x1 + F[7] * x2 + F[8] * x3 + F[9] * x4
    n2 = gam[2] * u + lp[2] * innov + F[10] * x0 + F[11] * x1 + F[12] * x2 + F[13] * x3 + F[14] * x4
    n3 = gam[3] * u + lp[3] * innov + F[15] * x0 + F[16] * x1 + F[17] * x2 + F[18] * x3 + F[19] * x4
    n4 = gam[4] * u + lp[4] * innov + F[20] * x0 + F[21] * x1 + F[22] * x2 + F[23] * x3 + F[24] * x4
    return n0, n1, n2, n3, n4


@law
def mfc_law(e, dr, ddr, dy, ddy, u_prev, kp, kd, bh, inv_bh):  # type: ignore[no-untyped-def]
    """u_cmd [V] and F [rad/s^2]: F(n) = y''(n) - alpha_hat u(n-1), eq. (24), then eq. (17)."""
    d_hat = ddy - bh * u_prev
    return (ddr + kp * e + kd * (dr - dy) - d_hat) * inv_bh, d_hat


@law
def pid_law(e, dr, ddr, dy, integ, kp, kd, inv_bh):  # type: ignore[no-untyped-def]
    """u_cmd [V] of the PD/PID baseline: (q_ref'' + kp e + kd (q_ref' - y') + integral) / b_hat."""
    return (ddr + kp * e + kd * (dr - dy) + integ) * inv_bh


@law
def pid_integral(integ, kint, e, ts, saturated, u_cmd):  # type: ignore[no-untyped-def]
    """The integral's next value: it stops growing while the limit cuts u and e pushes further (anti-windup)."""
    return integ if (saturated and e * u_cmd > 0.0) else integ + kint * e * ts


# ----------------------------------------------------------------------------------------------- metrics


@law
def score(acc, e, e_true, u, u_prev, t, ts, late, first, saturated):  # type: ignore[no-untyped-def]
    """The metric accumulators after sample t (left Riemann sums, exact for the held voltage), in
    ``_kernel.A_*`` order: IAE, IAE of the true error, ISE of u, ITAE, ISE of e, max |e| and max |e_true| (from
    the settling time on: ``late``), total variation of u (from the second sample: not ``first``), saturated
    samples, samples."""
    iae, iae_t, ise, itae, ise_e, maxe, maxe_t, tv, nsat, cnt = acc
    ae = abs(e)
    aet = abs(e_true)
    return (iae + ae * ts, iae_t + aet * ts, ise + u * u * ts, itae + t * ae * ts, ise_e + e * e * ts,
            max(maxe, ae) if late else maxe, max(maxe_t, aet) if late else maxe_t,
            tv if first else tv + abs(u - u_prev), nsat + 1.0 if saturated else nsat, cnt + 1.0)
