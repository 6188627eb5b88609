"""The compiled hot loop: every lane of every run, sample by sample (numba, arrays in, arrays out).

This is the fast twin of the readable model (``plant.rhs``, ``solvers.rk_step``, the controller classes and
``engine.simulate_readable``); ``tests/sim_core/test_engine.py`` holds the two equal. The engine packs a
validated scenario into the flat arrays below; nothing here validates anything.

Per lane, at sample n (t = n T_s): measure y, run the controller, saturate, record, then integrate the plant
over [t, t + T_s] with the voltage held (zero-order hold) by ``substeps`` steps of the lane's Butcher table.
The loop is a chain of dependent operations, so it is written for a short chain: six-stage steps take their
stage sines from the step's start by adding angles (``shifted``), sin and cos of the link angle are carried
from step to step, and the controller's sums take their latest input last.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# parameters P[lane, :]
P_TS, P_SUB, P_TAB = 0, 1, 2
P_J, P_FC, P_FV, P_ETA, P_MGL, P_KI, P_KE, P_R, P_EMF, P_FRIC, P_FEPS, P_OUTG, P_UMAX = range(3, 16)
P_QUANT, P_CTRL, P_KP, P_KD, P_KINT, P_B, P_NOBS, P_DERIV, P_WIN, P_SETTLE, P_NDIST = range(16, 27)
P_GROUP, P_NOISE = 27, 28
P_CST = 29  # NC plant constants (C_* order), derived by ``constants`` when the row is filled
NP = P_CST + 10

# state X[lane, :]
X_QM, X_DQM, X_E, X_UPREV, X_INT, X_HPOS, X_OBS = 0, 1, 2, 3, 4, 5, 6
X_SIN, X_COS, X_SQM, X_SETA = X_OBS + 5, X_OBS + 6, X_OBS + 7, X_OBS + 8  # sin, cos of eta qm, for which qm, eta
NX = X_OBS + 9
RESYNC = 64  # samples between full sines of the lane kernel's carried sin and cos of eta qm

# metric accumulators ACC[lane, :]
A_IAE, A_IAE_T, A_ISE, A_ITAE, A_ISE_E, A_MAXE, A_MAXE_T, A_TV, A_NSAT, A_N = range(10)
NA = 10

# recorded signals OUT[lane, :, i]
O_Q, O_DQ, O_Y, O_U, O_UCMD, O_DHAT, O_DTRUE, O_DTOT, O_QM, O_DQM, O_E = range(11)
O_ERR, O_ERR_T, O_QL, O_I = range(11, 15)  # derived in the loop, where they cost no latency: e, e_true, eta qm, i
NO = 15

# plant constants derived once per lane
C_EMFKE, C_INVR, C_FRIC, C_INVEPS, C_ETA, C_KV, C_KT, C_BETA, C_GAMMA, C_DELTA = range(10)
NC = 10

# contract (FMA), reassociation and reciprocals, but no assumptions about NaN/inf: divergence must be seen
_FAST = {"contract", "nsz", "arcp"}

CTRL_ADRC, CTRL_MFC, CTRL_PD = 0, 1, 2
DER_EXACT, DER_DIFF, DER_ALG = 0, 1, 2
STATUS_OK, STATUS_DIVERGED = 0, 1


@njit(cache=True, inline="always", fastmath=_FAST)
def _reduced(x):  # type: ignore[no-untyped-def]
    """sin and cos of x reduced to [-pi/4, pi/4], and x's quadrant 0..3: a three-part Cody-Waite reduction by
    pi/2 (fdlibm's 33-bit parts, exact products for |x| < 1e6), then fdlibm's kernel polynomials."""
    k = np.floor(x * 0.6366197723675814 + 0.5)  # np: a float; math.floor returns an int (two conversions)
    r = ((x - k * 1.57079632673412561417e+00) - k * 6.07710050630396597660e-11) - k * 2.02226624871116645580e-21
    # beyond |x| ~ 1e15 the reduction is meaningless; keep the result in [-1, 1] as libm's is (a diverging
    # lane must go non-finite when its state does, not when its angle passes 1e16 rad)
    r = math.copysign(0.8, r) if abs(r) > 0.8 else r
    z = r * r
    s = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (
        -1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
            -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))))
    c = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * (
        2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 + z * (
            2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))))
    return s, c, k - 4.0 * np.floor(k * 0.25)


@njit(cache=True, inline="always", fastmath=_FAST)
def sin(x):  # type: ignore[no-untyped-def]
    """sin(x), branch-free (``_reduced``, the polynomial chosen by the quadrant). Within one ulp of glibc's
    sin for |x| < 1e4 (tested)."""
    s, c, q = _reduced(x)
    v = c if (q == 1.0 or q == 3.0) else s
    return (-v if q >= 2.0 else v) + (x - x)  # x - x: NaN for a non-finite x, whatever the selects did


@njit(cache=True, inline="always", fastmath=_FAST)
def sincos(x):  # type: ignore[no-untyped-def]
    """sin(x) and cos(x) from one reduction: within one ulp of glibc's for |x| <= 7, two up to 1e4 (tested)."""
    s, c, q = _reduced(x)
    odd = q == 1.0 or q == 3.0
    vs = c if odd else s
    vc = s if odd else c
    nan = x - x
    return (-vs if q >= 2.0 else vs) + nan, (-vc if (q == 1.0 or q == 2.0) else vc) + nan


@njit(cache=True, fastmath=_FAST)
def sine_wave(t, a, w, phase, out):  # type: ignore[no-untyped-def]
    """out[:, i] = a sin(w t_i + phase) and its first two time derivatives: a sine reference at many
    samples (SIMD, about 20x NumPy's sin and cos, which are scalar libm calls for float64)."""
    aw = a * w
    aww = -a * w * w
    for i in range(t.shape[0]):
        s, c = sincos(w * t[i] + phase)
        out[0, i] = a * s
        out[1, i] = aw * c
        out[2, i] = aww * s


SHIFT_MAX = 0.0625  # |d| up to which ``shifted`` adds angles; beyond, it takes the full sine and cosine
SHIFT_SHORT = 0.00390625  # |d| up to which shorter polynomials do (a link below 3.9 rad/s at h = 1 ms)


@njit(cache=True, inline="always", fastmath=_FAST)
def shifted(s0, c0, d, x):  # type: ignore[no-untyped-def]
    """sin(x) and cos(x) for x = x0 + d, given s0 = sin x0 and c0 = cos x0: sin x0 + cos x0 sin d + sin x0
    (cos d - 1) and its cosine twin, with Taylor polynomials of sin d and cos d - 1. Their first omitted terms
    stay below 5e-18 (a fiftieth of an ulp of 1): up to d^5 and d^4 for |d| <= 1/256, up to d^9 and d^8 for
    |d| <= 1/16. Far shorter than a full sine, which matters where the sine is on the chain of dependent
    operations (a Runge-Kutta stage's angle is its step's start plus a small d); the sums are ordered so that
    d's terms come last. Beyond ``SHIFT_MAX`` (a very fast link, or a diverging one) it is ``sincos(x)``."""
    ad = abs(d)
    if ad > SHIFT_MAX:
        return sincos(x)
    z = d * d
    if ad <= SHIFT_SHORT:
        sd = d + (d * z) * (-1.66666666666666666667e-01 + z * 8.33333333333333333333e-03)
        cm = z * (-0.5 + z * 4.16666666666666666667e-02)
    else:
        sd = d + (d * z) * (-1.66666666666666666667e-01 + z * (8.33333333333333333333e-03 + z * (
            -1.98412698412698412698e-04 + z * 2.75573192239858906526e-06)))
        cm = z * (-0.5 + z * (4.16666666666666666667e-02 + z * (-1.38888888888888888889e-03 + z * (
            2.48015873015873015873e-05))))
    return (s0 + c0 * sd) + s0 * cm, (c0 - s0 * sd) + c0 * cm


@njit(cache=True, inline="always")
def _inputs(D, nd, t):  # type: ignore[no-untyped-def]
    """Input-voltage and load-torque disturbances at time t (terms: kind, a, w, phase, t0, where)."""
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


@njit(cache=True, inline="always", fastmath=_FAST)
def _accel_s(sn, dqm, v, tau_d, c, u_late=0.0, late=False):  # type: ignore[no-untyped-def]
    """qm'' [rad/s^2] and electrical power v i [W]: eqs. (1)-(3), with the lane's constants ``c`` and
    sn = sin(eta qm).

    Written as qm'' = (k_i v / R - eta tau_d) / J + beta qm' - gamma sign(qm') - delta sin(eta qm) so that the
    chain of dependent operations from the stage's velocity to its acceleration is three multiply-adds long
    (the loop is latency-bound); ``c`` is a tuple so that the constants stay in registers. With ``late``
    the voltage's part ``u_late`` (a step's first stage: the new u, the end of the chain through the
    controller) comes in with the last multiply-add.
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


@njit(cache=True, inline="always", fastmath=_FAST)
def _accel(qm, dqm, v, tau_d, c):  # type: ignore[no-untyped-def]
    """``_accel_s`` at the motor angle qm."""
    return _accel_s(sin(c[C_ETA] * qm), dqm, v, tau_d, c)


@njit(cache=True, inline="always", fastmath=_FAST)
def _stage(s0, s1, d, sc, u, t, Dl, nd, cst, shift):  # type: ignore[no-untyped-def]
    """One stage's acceleration and power at (s0, s1): with ``shift`` (the lane kernel), the stage's sine
    comes from its step's start sc = (sin, cos) and the stage's angle offset d (``shifted``); without
    (the block kernel, where the loop is bound by throughput, not latency), from a full sine."""
    vin, tau = _inputs(Dl, nd, t)
    x = cst[C_ETA] * s0
    return _accel_s(shifted(sc[0], sc[1], d, x)[0] if shift else sin(x), s1, u + vin, tau, cst)


@njit(cache=True, inline="always", fastmath=_FAST)
def _rk6(qm, dqm, en, u, t0, h, T, Dl, nd, cst, shift=False, sc=(0.0, 1.0)):  # type: ignore[no-untyped-def]
    """One step of a six-stage table (ode5) in straight lines: the sums of the stage loop in ``_lane`` in its
    order (``s += h A[st, m] K[m]``), so the same bits, with the stages in registers. ``T`` is the table
    flat (A row by row, then B, then C; an array here, a tuple in the block kernel, where constant indices
    into it keep the lane loop free of memory the vectoriser would have to prove apart). With ``shift``
    (the lane kernel) the stages' sines are shifted from sc = (sin, cos) of eta qm at the step's start
    (``_stage``), the stage angle's offset d = eta (s0 - qm) summed on its own, and the step's sc is carried
    to its end the same way: no full sine on the chain at all. Returns the new state, the first stage's
    acceleration and the new sc (sc as given without ``shift``)."""
    eh = cst[C_ETA] * h
    vin, tau = _inputs(Dl, nd, t0 + T[42] * h)
    if shift:
        a0, p0 = _accel_s(sc[0], dqm, vin, tau, cst, u, True)
    else:
        a0, p0 = _accel_s(sin(cst[C_ETA] * qm), dqm, u + vin, tau, cst)
    k00 = dqm
    s0 = qm
    s1 = dqm
    s0 += h * T[6] * k00
    s1 += h * T[6] * a0
    d = eh * T[6] * k00
    a1, p1 = _stage(s0, s1, d, sc, u, t0 + T[43] * h, Dl, nd, cst, shift)
    k10 = s1
    s0 = qm
    s1 = dqm
    s0 += h * T[12] * k00
    s1 += h * T[12] * a0
    s0 += h * T[13] * k10
    s1 += h * T[13] * a1
    d = eh * T[12] * k00 + eh * T[13] * k10
    a2, p2 = _stage(s0, s1, d, sc, u, t0 + T[44] * h, Dl, nd, cst, shift)
    k20 = s1
    s0 = qm
    s1 = dqm
    s0 += h * T[18] * k00
    s1 += h * T[18] * a0
    s0 += h * T[19] * k10
    s1 += h * T[19] * a1
    s0 += h * T[20] * k20
    s1 += h * T[20] * a2
    d = eh * T[18] * k00 + eh * T[19] * k10 + eh * T[20] * k20
    a3, p3 = _stage(s0, s1, d, sc, u, t0 + T[45] * h, Dl, nd, cst, shift)
    k30 = s1
    s0 = qm
    s1 = dqm
    s0 += h * T[24] * k00
    s1 += h * T[24] * a0
    s0 += h * T[25] * k10
    s1 += h * T[25] * a1
    s0 += h * T[26] * k20
    s1 += h * T[26] * a2
    s0 += h * T[27] * k30
    s1 += h * T[27] * a3
    d = eh * T[24] * k00 + eh * T[25] * k10 + eh * T[26] * k20 + eh * T[27] * k30
    a4, p4 = _stage(s0, s1, d, sc, u, t0 + T[46] * h, Dl, nd, cst, shift)
    k40 = s1
    s0 = qm
    s1 = dqm
    s0 += h * T[30] * k00
    s1 += h * T[30] * a0
    s0 += h * T[31] * k10
    s1 += h * T[31] * a1
    s0 += h * T[32] * k20
    s1 += h * T[32] * a2
    s0 += h * T[33] * k30
    s1 += h * T[33] * a3
    s0 += h * T[34] * k40
    s1 += h * T[34] * a4
    d = eh * T[30] * k00 + eh * T[31] * k10 + eh * T[32] * k20 + eh * T[33] * k30 + eh * T[34] * k40
    a5, p5 = _stage(s0, s1, d, sc, u, t0 + T[47] * h, Dl, nd, cst, shift)
    k50 = s1
    x0 = qm
    x1 = dqm
    x2 = en
    x0 += h * T[36] * k00
    x1 += h * T[36] * a0
    x2 += h * T[36] * p0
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
        sc = shifted(sc[0], sc[1], d, cst[C_ETA] * x0)
    return x0, x1, x2, a0, sc


def constants(p: np.ndarray) -> None:
    """Fill the row's plant constants (products and reciprocals ``_accel`` uses, by C_* index) from its plant
    parameters: once per row, in plain IEEE arithmetic, so that every kernel reads the same bits."""
    inv_j = 1.0 / float(p[P_J])
    inv_r = 1.0 / float(p[P_R])
    emf_ke = float(p[P_EMF]) * float(p[P_KE])
    c = p[P_CST:]
    c[C_EMFKE] = emf_ke
    c[C_INVR] = inv_r
    c[C_FRIC] = p[P_FRIC]
    c[C_INVEPS] = 1.0 / float(p[P_FEPS])
    c[C_ETA] = p[P_ETA]
    c[C_KV] = float(p[P_KI]) * inv_r * inv_j  # acceleration per volt
    c[C_KT] = float(p[P_ETA]) * inv_j  # per unit of load torque
    c[C_BETA] = (float(p[P_KI]) * inv_r * emf_ke - float(p[P_FV])) * inv_j  # back-EMF and viscous damping
    c[C_GAMMA] = float(p[P_FC]) * inv_j  # Coulomb friction
    c[C_DELTA] = float(p[P_ETA]) * float(p[P_MGL]) * inv_j  # gravity


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _lane(lane, k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples k0 .. k0 + n - 1 of one lane. The state lives in local scalars during the loop and goes back
    to X, HIST and ACC at the end, so that the compiler can keep it in registers."""
    if STATUS[lane, 0] != STATUS_OK:
        return
    store = OUT.shape[2] > 0
    p = P[lane]
    o = P_CST
    cst = (p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6], p[o + 7], p[o + 8], p[o + 9])
    hist = HIST[lane]
    g = int(p[P_GROUP])
    ts = p[P_TS]
    tab = int(p[P_TAB])
    stages = TS[tab]
    A = TA[tab]
    B = TB[tab]
    C = TC[tab]
    Tf = np.zeros(48)  # the table flat, for _rk6
    Tf[:36] = A.ravel()
    Tf[36:42] = B
    Tf[42:] = C
    nd = int(p[P_NDIST])
    Dl = D[lane]
    ctrl = int(p[P_CTRL])
    der = int(p[P_DERIV])
    win = int(p[P_WIN])
    hlen = hist.shape[0]
    umax = p[P_UMAX]
    outg = p[P_OUTG]
    bh = p[P_B]
    kp = p[P_KP]
    kd = p[P_KD]
    kint = p[P_KINT]
    quant = p[P_QUANT]
    settle = p[P_SETTLE]
    nsub = int(p[P_SUB])
    h = ts / nsub
    noise_id = int(p[P_NOISE])
    o_q, o_dq, o_y, o_u, o_ucmd = OUT[lane, O_Q], OUT[lane, O_DQ], OUT[lane, O_Y], OUT[lane, O_U], OUT[lane, O_UCMD]
    o_dhat, o_dtrue, o_dtot = OUT[lane, O_DHAT], OUT[lane, O_DTRUE], OUT[lane, O_DTOT]
    o_qm, o_dqm, o_e = OUT[lane, O_QM], OUT[lane, O_DQM], OUT[lane, O_E]
    o_err, o_err_t, o_ql, o_i = OUT[lane, O_ERR], OUT[lane, O_ERR_T], OUT[lane, O_QL], OUT[lane, O_I]
    K0 = np.zeros(6)
    K1 = np.zeros(6)
    K2 = np.zeros(6)
    # the observer in scalars, padded to five states with zero gains (as the block kernel: the same sums)
    lc0, lc1, lc2, lc3, lc4 = LC[lane, 0], LC[lane, 1], LC[lane, 2], LC[lane, 3], LC[lane, 4]
    lp0, lp1, lp2, lp3, lp4 = LP[lane, 0], LP[lane, 1], LP[lane, 2], LP[lane, 3], LP[lane, 4]
    g0, g1, g2, g3, g4 = GAM[lane, 0], GAM[lane, 1], GAM[lane, 2], GAM[lane, 3], GAM[lane, 4]
    F = PHI[lane]
    x0, x1, x2, x3, x4 = X[lane, X_OBS], X[lane, X_OBS + 1], X[lane, X_OBS + 2], X[lane, X_OBS + 3], X[lane, X_OBS + 4]
    inv_ts = 1.0 / ts
    inv_ts2 = 1.0 / (ts * ts)
    g_innov = kd * lc1 + lc2  # what the correction adds to u per unit of innovation, times b_hat
    inv_bh = 1.0 / bh
    qm = X[lane, X_QM]
    dqm = X[lane, X_DQM]
    eta = cst[C_ETA]
    # sin and cos of eta qm, carried from step to step by _rk6 and made anew by a full sincos every RESYNC
    # samples (by the sample's index, so that chunks do not matter), or when they are not this state's
    sc = (X[lane, X_SIN], X[lane, X_COS])
    synced = X[lane, X_SQM] == qm and X[lane, X_SETA] == eta  # a new lane's X_SETA is 0, eta > 0
    en = X[lane, X_E]
    u_prev = X[lane, X_UPREV]
    integ = X[lane, X_INT]
    pos = int(X[lane, X_HPOS])
    a_iae = ACC[lane, A_IAE]
    a_iae_t = ACC[lane, A_IAE_T]
    a_ise = ACC[lane, A_ISE]
    a_itae = ACC[lane, A_ITAE]
    a_ise_e = ACC[lane, A_ISE_E]
    a_maxe = ACC[lane, A_MAXE]
    a_maxe_t = ACC[lane, A_MAXE_T]
    a_tv = ACC[lane, A_TV]
    a_nsat = ACC[lane, A_NSAT]
    a_n = ACC[lane, A_N]
    for i in range(n):
        k = k0 + i
        t = k * ts
        if stages == 6 and (k % RESYNC == 0 or not synced):
            sc = sincos(eta * qm)
            synced = True
        q = outg * qm
        dq = outg * dqm
        # measurement
        y = q + DOUT[g, 0, i]
        if noise_id >= 0:
            y += NOISE[noise_id, i]
        if quant > 0.0:
            y = quant * np.floor(y / quant + 0.5)
        r = REF[g, 0, i]
        dr = REF[g, 1, i]
        ddr = REF[g, 2, i]
        # derivative estimates for MFC / PD (history holds y(n-1), y(n-2), ...; zeros before t = 0)
        hist[pos] = y
        dy = 0.0
        ddy = 0.0
        if ctrl != CTRL_ADRC:
            if der == DER_EXACT:
                vin, tau = _inputs(Dl, nd, t)
                a_prev, _pw = _accel(qm, dqm, u_prev + vin, tau, cst)
                dy = dq + DOUT[g, 1, i]
                ddy = outg * a_prev + DOUT[g, 2, i]
            elif der == DER_DIFF:
                p1 = pos - 1 if pos >= 1 else pos - 1 + hlen
                p2 = pos - 2 if pos >= 2 else pos - 2 + hlen
                y1 = hist[p1]
                y2 = hist[p2]
                dy = (y - y1) * inv_ts
                ddy = (y - 2.0 * y1 + y2) * inv_ts2
            else:
                first = pos - (win - 1)
                if first < 0:
                    first += hlen
                for j in range(win):
                    idx = first + j
                    yj = hist[idx if idx < hlen else idx - hlen]
                    dy += W1[lane, j] * yj
                    ddy += W2[lane, j] * yj
        pos = pos + 1 if pos + 1 < hlen else 0
        e = r - y
        # control law
        if ctrl == CTRL_ADRC:
            innov = y - x0
            # eqs. (9), (19) with the corrected x1, x2: ddr + kp e + kd (dr - x1 - lc1 innov) - x2 - lc2 innov,
            # summed so that y's terms come last (y is where the chain from the plant's new angle to its next
            # acceleration passes: what comes before it is ready in time)
            u_cmd = (((ddr + kp * r + kd * (dr - x1) - x2) - kp * y) - g_innov * innov) * inv_bh
            x0 += lc0 * innov
            x1 += lc1 * innov
            x2 += lc2 * innov
            x3 += lc3 * innov
            x4 += lc4 * innov
            d_hat = x2
        elif ctrl == CTRL_MFC:
            d_hat = ddy - bh * u_prev  # eq. (24)
            u_cmd = (ddr + kp * e + kd * (dr - dy) - d_hat) * inv_bh  # eq. (17)
        else:
            d_hat = 0.0
            u_cmd = (ddr + kp * e + kd * (dr - dy) + integ) * inv_bh
        u = min(max(u_cmd, -umax), umax)
        saturated = u != u_cmd
        if ctrl == CTRL_ADRC:
            innov = y - x0
            n0 = g0 * u + lp0 * innov + F[0, 0] * x0 + F[0, 1] * x1 + F[0, 2] * x2 + F[0, 3] * x3 + F[0, 4] * x4
            n1 = g1 * u + lp1 * innov + F[1, 0] * x0 + F[1, 1] * x1 + F[1, 2] * x2 + F[1, 3] * x3 + F[1, 4] * x4
            n2 = g2 * u + lp2 * innov + F[2, 0] * x0 + F[2, 1] * x1 + F[2, 2] * x2 + F[2, 3] * x3 + F[2, 4] * x4
            n3 = g3 * u + lp3 * innov + F[3, 0] * x0 + F[3, 1] * x1 + F[3, 2] * x2 + F[3, 3] * x3 + F[3, 4] * x4
            n4 = g4 * u + lp4 * innov + F[4, 0] * x0 + F[4, 1] * x1 + F[4, 2] * x2 + F[4, 3] * x3 + F[4, 4] * x4
            x0, x1, x2, x3, x4 = n0, n1, n2, n3, n4
        elif ctrl == CTRL_PD:
            if not (saturated and e * u_cmd > 0.0):
                integ += kint * e * ts
        if store:
            o_q[i] = q
            o_dq[i] = dq
            o_y[i] = y
            o_u[i] = u
            o_ucmd[i] = u_cmd
            o_dhat[i] = d_hat
            o_qm[i] = qm
            o_dqm[i] = dqm
            o_e[i] = en
            o_err[i] = e
            o_err_t[i] = r - q
            o_ql[i] = eta * qm
            v0, _tau = _inputs(Dl, nd, t)
            o_i[i] = (u + v0 + cst[C_EMFKE] * dqm) * cst[C_INVR]
        # metrics (left Riemann sums over [0, T): exact for the held voltage)
        ae = abs(e)
        aet = abs(r - q)
        a_iae += ae * ts
        a_iae_t += aet * ts
        a_ise += u * u * ts
        a_itae += t * ae * ts
        a_ise_e += e * e * ts
        if t >= settle:
            a_maxe = max(a_maxe, ae)
            a_maxe_t = max(a_maxe_t, aet)
        if k > 0:
            a_tv += abs(u - u_prev)
        if saturated:
            a_nsat += 1.0
        a_n += 1.0
        u_prev = u
        # plant over [t, t + T_s], u held
        for sub in range(nsub):
            t0 = t + sub * h
            if stages == 6:
                qm, dqm, en, a_s, sc = _rk6(qm, dqm, en, u, t0, h, Tf, Dl, nd, cst, True, sc)
                if store and sub == 0:
                    d_true = outg * a_s - bh * u
                    o_dtrue[i] = d_true
                    o_dtot[i] = d_true + DOUT[g, 2, i]
                continue
            z0 = qm
            z1 = dqm
            z2 = en
            for st in range(stages):
                s0 = qm
                s1 = dqm
                for m in range(st):
                    s0 += h * A[st, m] * K0[m]
                    s1 += h * A[st, m] * K1[m]
                vin, tau = _inputs(Dl, nd, t0 + C[st] * h)
                a_s, pw = _accel(s0, s1, u + vin, tau, cst)
                K0[st] = s1
                K1[st] = a_s
                K2[st] = pw
                if store and sub == 0 and st == 0:
                    # the first stage is the acceleration at t_n+ with the new u: the lumped disturbance's
                    # truth, q'' - b_hat u, to compare the estimate with
                    d_true = outg * a_s - bh * u
                    o_dtrue[i] = d_true
                    o_dtot[i] = d_true + DOUT[g, 2, i]
            for st in range(stages):
                z0 += h * B[st] * K0[st]
                z1 += h * B[st] * K1[st]
                z2 += h * B[st] * K2[st]
            qm = z0
            dqm = z1
            en = z2
            synced = False  # sc is the six-stage step's
        # NaN if any is NaN or infinite, else 0
        probe = qm * 0.0 + dqm * 0.0 + u_cmd * 0.0 + x0 * 0.0 + x1 * 0.0 + x2 * 0.0 + x3 * 0.0 + x4 * 0.0
        if probe != 0.0:
            STATUS[lane, 0] = STATUS_DIVERGED
            STATUS[lane, 1] = k
            break
    X[lane, X_QM] = qm
    X[lane, X_DQM] = dqm
    X[lane, X_SIN], X[lane, X_COS], X[lane, X_SQM], X[lane, X_SETA] = sc[0], sc[1], qm, eta if synced else 0.0
    X[lane, X_E] = en
    X[lane, X_UPREV] = u_prev
    X[lane, X_INT] = integ
    X[lane, X_HPOS] = float(pos)
    X[lane, X_OBS], X[lane, X_OBS + 1], X[lane, X_OBS + 2], X[lane, X_OBS + 3], X[lane, X_OBS + 4] = x0, x1, x2, x3, x4
    ACC[lane, A_IAE] = a_iae
    ACC[lane, A_IAE_T] = a_iae_t
    ACC[lane, A_ISE] = a_ise
    ACC[lane, A_ITAE] = a_itae
    ACC[lane, A_ISE_E] = a_ise_e
    ACC[lane, A_MAXE] = a_maxe
    ACC[lane, A_MAXE_T] = a_maxe_t
    ACC[lane, A_TV] = a_tv
    ACC[lane, A_NSAT] = a_nsat
    ACC[lane, A_N] = a_n


@njit(cache=True)
def run_serial(k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT):  # type: ignore[no-untyped-def]  # noqa: E501
    """Every lane over samples k0 .. k0 + n - 1, one after the other (for live runs: one core each)."""
    for lane in range(P.shape[0]):
        _lane(lane, k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT)
    return 0


# A separate function, not a second decoration of the same one: numba's cache is keyed by the function, so the
# two would share (and overwrite) one cache entry.
@njit(cache=True, parallel=True)
def run_parallel(k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT):  # type: ignore[no-untyped-def]  # noqa: E501
    """Every lane over samples k0 .. k0 + n - 1, lanes spread over the cores (for batches)."""
    for lane in prange(P.shape[0]):
        _lane(lane, k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT)
    return 0
