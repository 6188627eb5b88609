"""The compiled hot loop: every lane of every run, sample by sample (numba, arrays in, arrays out).

This is the fast twin of the readable model (``plant.rhs``, ``solvers.rk_step``, the controller classes and
``engine.simulate_readable``); ``tests/sim_core/test_kernel.py`` holds the two equal. The engine packs a
validated scenario into the flat arrays below; nothing here validates anything.

Per lane, at sample n (t = n T_s): measure y, run the controller, saturate, record, then integrate the plant
over [t, t + T_s] with the voltage held (zero-order hold) by ``substeps`` steps of the lane's Butcher table.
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
NP = 29

# state X[lane, :]
X_QM, X_DQM, X_E, X_UPREV, X_INT, X_HPOS, X_OBS = 0, 1, 2, 3, 4, 5, 6
NX = X_OBS + 5

# metric accumulators ACC[lane, :]
A_IAE, A_IAE_T, A_ISE, A_ITAE, A_ISE_E, A_MAXE, A_MAXE_T, A_TV, A_NSAT, A_N = range(10)
NA = 10

# recorded signals OUT[lane, :, i]
O_Q, O_DQ, O_Y, O_U, O_UCMD, O_DHAT, O_DTRUE, O_DTOT, O_QM, O_DQM, O_E = range(11)
NO = 11

# plant constants derived once per lane
C_EMFKE, C_INVR, C_FRIC, C_INVEPS, C_FC, C_FV, C_KI, C_ETAMGL, C_ETA, C_INVJ = range(10)
NC = 10

# contract (FMA), reassociation and reciprocals, but no assumptions about NaN/inf: divergence must be seen
_FAST = {"contract", "reassoc", "nsz", "arcp"}

CTRL_ADRC, CTRL_MFC, CTRL_PD = 0, 1, 2
DER_EXACT, DER_DIFF, DER_ALG = 0, 1, 2
STATUS_OK, STATUS_DIVERGED = 0, 1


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
                val = D[j, 1] * math.sin(D[j, 2] * (t - D[j, 4]) + D[j, 3])
        else:
            val = 0.0
        if D[j, 5] == 1.0:
            v += val
        else:
            tau += val
    return v, tau


@njit(cache=True, inline="always", fastmath=_FAST)
def _accel(qm, dqm, v, tau_d, c):  # type: ignore[no-untyped-def]
    """qm'' [rad/s^2] and electrical power v i [W]: eqs. (1)-(3), with the lane's constants ``c``."""
    current = (v + c[C_EMFKE] * dqm) * c[C_INVR]
    if c[C_FRIC] == 0.0:
        coulomb = 0.0 if dqm == 0.0 else math.copysign(1.0, dqm)
    else:
        coulomb = math.tanh(dqm * c[C_INVEPS])
    tau_f = c[C_FC] * coulomb + c[C_FV] * dqm
    ddqm = (c[C_KI] * current - tau_f - c[C_ETAMGL] * math.sin(c[C_ETA] * qm) - c[C_ETA] * tau_d) * c[C_INVJ]
    return ddqm, v * current


@njit(cache=True, inline="always")
def _constants(p):  # type: ignore[no-untyped-def]
    """The plant's constants in the form the right-hand side uses them (reciprocals, products)."""
    c = np.empty(NC)
    c[C_EMFKE] = p[P_EMF] * p[P_KE]
    c[C_INVR] = 1.0 / p[P_R]
    c[C_FRIC] = p[P_FRIC]
    c[C_INVEPS] = 1.0 / p[P_FEPS]
    c[C_FC] = p[P_FC]
    c[C_FV] = p[P_FV]
    c[C_KI] = p[P_KI]
    c[C_ETAMGL] = p[P_ETA] * p[P_MGL]
    c[C_ETA] = p[P_ETA]
    c[C_INVJ] = 1.0 / p[P_J]
    return c


@njit(cache=True, fastmath=_FAST)
def _lane(lane, k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples k0 .. k0 + n - 1 of one lane."""
    store = OUT.shape[2] > 0
    if STATUS[lane, 0] != STATUS_OK:
        return
    p = P[lane]
    cst = _constants(p)
    x = X[lane]
    hist = HIST[lane]
    acc = ACC[lane]
    g = int(p[P_GROUP])
    ts = p[P_TS]
    tab = int(p[P_TAB])
    stages = TS[tab]
    A = TA[tab]
    B = TB[tab]
    C = TC[tab]
    nd = int(p[P_NDIST])
    Dl = D[lane]
    ctrl = int(p[P_CTRL])
    nobs = int(p[P_NOBS])
    der = int(p[P_DERIV])
    win = int(p[P_WIN])
    hlen = hist.shape[0]
    umax = p[P_UMAX]
    outg = p[P_OUTG]
    bh = p[P_B]
    nsub = int(p[P_SUB])
    h = ts / nsub
    noise_id = int(p[P_NOISE])
    K = np.zeros((6, 3))
    xh = np.zeros(5)
    for i in range(n):
        k = k0 + i
        t = k * ts
        qm = x[X_QM]
        dqm = x[X_DQM]
        q = outg * qm
        dq = outg * dqm
        # measurement
        y = q + DOUT[g, 0, i]
        if noise_id >= 0:
            y += NOISE[noise_id, i]
        if p[P_QUANT] > 0.0:
            y = p[P_QUANT] * math.floor(y / p[P_QUANT] + 0.5)
        r = REF[g, 0, i]
        dr = REF[g, 1, i]
        ddr = REF[g, 2, i]
        u_prev = x[X_UPREV]
        # derivative estimates for MFC / PD (history holds y(n-1), y(n-2), ... ; zeros before t = 0)
        pos = int(x[X_HPOS])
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
                y1 = hist[(pos - 1) % hlen]
                y2 = hist[(pos - 2) % hlen]
                dy = (y - y1) / ts
                ddy = (y - 2.0 * y1 + y2) / (ts * ts)
            else:
                for j in range(win):
                    yj = hist[(pos - (win - 1) + j) % hlen]
                    dy += W1[lane, j] * yj
                    ddy += W2[lane, j] * yj
        x[X_HPOS] = float((pos + 1) % hlen)
        e = r - y
        # control law
        if ctrl == CTRL_ADRC:
            for j in range(nobs):
                xh[j] = x[X_OBS + j]
            innov = y - xh[0]
            for j in range(nobs):
                xh[j] += LC[lane, j] * innov
            d_hat = xh[2]
            u_cmd = (ddr + p[P_KP] * e + p[P_KD] * (dr - xh[1]) - d_hat) / bh
        elif ctrl == CTRL_MFC:
            d_hat = ddy - bh * u_prev  # eq. (24)
            u_cmd = (ddr + p[P_KP] * e + p[P_KD] * (dr - dy) - d_hat) / bh  # eq. (17)
        else:
            d_hat = 0.0
            u_cmd = (ddr + p[P_KP] * e + p[P_KD] * (dr - dy) + x[X_INT]) / bh
        u = min(max(u_cmd, -umax), umax)
        saturated = u != u_cmd
        if ctrl == CTRL_ADRC:
            innov = y - xh[0]
            for j in range(nobs):
                acc_j = GAM[lane, j] * u + LP[lane, j] * innov
                for m in range(nobs):
                    acc_j += PHI[lane, j, m] * xh[m]
                x[X_OBS + j] = acc_j
        elif ctrl == CTRL_PD:
            if not (saturated and e * u_cmd > 0.0):
                x[X_INT] += p[P_KINT] * e * ts
        # lumped disturbance truth at t+ (with the new u) for the estimate to be compared with
        vin, tau = _inputs(Dl, nd, t)
        a_now, _pw = _accel(qm, dqm, u + vin, tau, cst)
        d_true = outg * a_now - bh * u
        if store:
            OUT[lane, O_Q, i] = q
            OUT[lane, O_DQ, i] = dq
            OUT[lane, O_Y, i] = y
            OUT[lane, O_U, i] = u
            OUT[lane, O_UCMD, i] = u_cmd
            OUT[lane, O_DHAT, i] = d_hat
            OUT[lane, O_DTRUE, i] = d_true
            OUT[lane, O_DTOT, i] = d_true + DOUT[g, 2, i]
            OUT[lane, O_QM, i] = qm
            OUT[lane, O_DQM, i] = dqm
            OUT[lane, O_E, i] = x[X_E]
        # metrics (left Riemann sums over [0, T): exact for the held voltage)
        ae = abs(e)
        aet = abs(r - q)
        acc[A_IAE] += ae * ts
        acc[A_IAE_T] += aet * ts
        acc[A_ISE] += u * u * ts
        acc[A_ITAE] += t * ae * ts
        acc[A_ISE_E] += e * e * ts
        if t >= p[P_SETTLE]:
            acc[A_MAXE] = max(acc[A_MAXE], ae)
            acc[A_MAXE_T] = max(acc[A_MAXE_T], aet)
        if k > 0:
            acc[A_TV] += abs(u - u_prev)
        if saturated:
            acc[A_NSAT] += 1.0
        acc[A_N] += 1.0
        x[X_UPREV] = u
        # plant over [t, t + T_s], u held
        for sub in range(nsub):
            t0 = t + sub * h
            x0 = x[X_QM]
            x1 = x[X_DQM]
            x2 = x[X_E]
            for st in range(stages):
                s0 = x0
                s1 = x1
                for m in range(st):
                    s0 += h * A[st, m] * K[m, 0]
                    s1 += h * A[st, m] * K[m, 1]
                vin, tau = _inputs(Dl, nd, t0 + C[st] * h)
                a_s, pw = _accel(s0, s1, u + vin, tau, cst)
                K[st, 0] = s1
                K[st, 1] = a_s
                K[st, 2] = pw
            for st in range(stages):
                x0 += h * B[st] * K[st, 0]
                x1 += h * B[st] * K[st, 1]
                x2 += h * B[st] * K[st, 2]
            x[X_QM] = x0
            x[X_DQM] = x1
            x[X_E] = x2
        bad = not (math.isfinite(x[X_QM]) and math.isfinite(x[X_DQM]) and math.isfinite(u_cmd))
        if ctrl == CTRL_ADRC:
            for j in range(nobs):
                if not math.isfinite(x[X_OBS + j]):
                    bad = True
        if bad:
            STATUS[lane, 0] = STATUS_DIVERGED
            STATUS[lane, 1] = k
            break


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
