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
C_EMFKE, C_INVR, C_FRIC, C_INVEPS, C_ETA, C_KV, C_KT, C_BETA, C_GAMMA, C_DELTA = range(10)
NC = 10

# contract (FMA), reassociation and reciprocals, but no assumptions about NaN/inf: divergence must be seen
_FAST = {"contract", "nsz", "arcp"}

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
    """qm'' [rad/s^2] and electrical power v i [W]: eqs. (1)-(3), with the lane's constants ``c``.

    Written as qm'' = (k_i v / R - eta tau_d) / J + beta qm' - gamma sign(qm') - delta sin(eta qm) so that the
    chain of dependent operations from the stage's velocity to its acceleration is three multiply-adds long
    (the loop is latency-bound); ``c`` is a tuple so that the constants stay in registers.
    """
    if c[C_FRIC] == 0.0:
        coulomb = 0.0 if dqm == 0.0 else math.copysign(1.0, dqm)
    else:
        coulomb = math.tanh(dqm * c[C_INVEPS])
    ddqm = (c[C_KV] * v - c[C_KT] * tau_d) + c[C_BETA] * dqm - c[C_GAMMA] * coulomb - c[C_DELTA] * math.sin(
        c[C_ETA] * qm)
    return ddqm, v * ((v + c[C_EMFKE] * dqm) * c[C_INVR])


@njit(cache=True, inline="always")
def _constants(p):  # type: ignore[no-untyped-def]
    """The plant's constants as ``_accel`` uses them (products and reciprocals), by C_* index."""
    inv_j = 1.0 / p[P_J]
    inv_r = 1.0 / p[P_R]
    emf_ke = p[P_EMF] * p[P_KE]
    return (
        emf_ke, inv_r, p[P_FRIC], 1.0 / p[P_FEPS], p[P_ETA],
        p[P_KI] * inv_r * inv_j,  # C_KV: acceleration per volt
        p[P_ETA] * inv_j,  # C_KT: per unit of load torque
        (p[P_KI] * inv_r * emf_ke - p[P_FV]) * inv_j,  # C_BETA: back-EMF and viscous damping
        p[P_FC] * inv_j,  # C_GAMMA: Coulomb friction
        p[P_ETA] * p[P_MGL] * inv_j,  # C_DELTA: gravity
    )


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _lane(lane, k0, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, HIST, ACC, STATUS, OUT):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples k0 .. k0 + n - 1 of one lane. The state lives in local scalars during the loop and goes back
    to X, HIST and ACC at the end, so that the compiler can keep it in registers."""
    if STATUS[lane, 0] != STATUS_OK:
        return
    store = OUT.shape[2] > 0
    p = P[lane]
    cst = _constants(p)
    hist = HIST[lane]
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
    K0 = np.zeros(6)
    K1 = np.zeros(6)
    K2 = np.zeros(6)
    xh = np.zeros(5)
    tmp = np.zeros(5)
    for j in range(nobs):
        xh[j] = X[lane, X_OBS + j]
    qm = X[lane, X_QM]
    dqm = X[lane, X_DQM]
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
        q = outg * qm
        dq = outg * dqm
        # measurement
        y = q + DOUT[g, 0, i]
        if noise_id >= 0:
            y += NOISE[noise_id, i]
        if quant > 0.0:
            y = quant * math.floor(y / quant + 0.5)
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
                dy = (y - y1) / ts
                ddy = (y - 2.0 * y1 + y2) / (ts * ts)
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
            innov = y - xh[0]
            for j in range(nobs):
                xh[j] += LC[lane, j] * innov
            d_hat = xh[2]
            u_cmd = (ddr + kp * e + kd * (dr - xh[1]) - d_hat) / bh  # eqs. (9), (19)
        elif ctrl == CTRL_MFC:
            d_hat = ddy - bh * u_prev  # eq. (24)
            u_cmd = (ddr + kp * e + kd * (dr - dy) - d_hat) / bh  # eq. (17)
        else:
            d_hat = 0.0
            u_cmd = (ddr + kp * e + kd * (dr - dy) + integ) / bh
        u = min(max(u_cmd, -umax), umax)
        saturated = u != u_cmd
        if ctrl == CTRL_ADRC:
            innov = y - xh[0]
            for j in range(nobs):
                acc_j = GAM[lane, j] * u + LP[lane, j] * innov
                for m in range(nobs):
                    acc_j += PHI[lane, j, m] * xh[m]
                tmp[j] = acc_j
            for j in range(nobs):
                xh[j] = tmp[j]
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
            x0 = qm
            x1 = dqm
            x2 = en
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
                x0 += h * B[st] * K0[st]
                x1 += h * B[st] * K1[st]
                x2 += h * B[st] * K2[st]
            qm = x0
            dqm = x1
            en = x2
        probe = qm * 0.0 + dqm * 0.0 + u_cmd * 0.0  # NaN if any is NaN or infinite, else 0
        for j in range(nobs):
            probe += xh[j] * 0.0
        if probe != 0.0:
            STATUS[lane, 0] = STATUS_DIVERGED
            STATUS[lane, 1] = k
            break
    X[lane, X_QM] = qm
    X[lane, X_DQM] = dqm
    X[lane, X_E] = en
    X[lane, X_UPREV] = u_prev
    X[lane, X_INT] = integ
    X[lane, X_HPOS] = float(pos)
    for j in range(nobs):
        X[lane, X_OBS + j] = xh[j]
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


# ------------------------------------------------------------------------------------------ batch blocks
#
# For batches the same arithmetic runs on blocks of LB lanes that share everything but their numbers
# (controller kind, derivative estimator, solver, sampling time, reference, disturbance, noise). Every loop
# over the lanes of a block has a constant trip count, no branches and no opaque calls (the sine is
# libm's sine), so the processor can overlap the lanes. Metrics only; no signals are stored.

LB = 8


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _block(start, L, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, ACC, STATUS):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples 0 .. n - 1 of lanes start .. start + L - 1 (L <= LB; the rest of the block repeats the last lane)."""
    p0 = P[start]
    g = int(p0[P_GROUP])
    ts = p0[P_TS]
    tab = int(p0[P_TAB])
    stages = TS[tab]
    A = TA[tab]
    B = TB[tab]
    C = TC[tab]
    nd = int(p0[P_NDIST])
    D0 = D[start]
    ctrl = int(p0[P_CTRL])
    nobs = int(p0[P_NOBS])
    der = int(p0[P_DERIV])
    win = int(p0[P_WIN])
    nsub = int(p0[P_SUB])
    h = ts / nsub
    noise_id = int(p0[P_NOISE])
    tanh_friction = p0[P_FRIC] != 0.0
    hlen = max(win, 3)
    emfke = np.empty(LB)
    invr = np.empty(LB)
    inveps = np.empty(LB)
    eta = np.empty(LB)
    kv = np.empty(LB)
    kt = np.empty(LB)
    beta = np.empty(LB)
    gamma = np.empty(LB)
    delta = np.empty(LB)
    kp = np.empty(LB)
    kd = np.empty(LB)
    kint = np.empty(LB)
    bh = np.empty(LB)
    umax = np.empty(LB)
    outg = np.empty(LB)
    quant = np.empty(LB)
    settle = np.empty(LB)
    qm = np.empty(LB)
    dqm = np.empty(LB)
    en = np.empty(LB)
    uprev = np.empty(LB)
    integ = np.empty(LB)
    xh = np.zeros((5, LB))
    tmp = np.zeros((5, LB))
    phi = np.zeros((5, 5, LB))
    gam = np.zeros((5, LB))
    lp = np.zeros((5, LB))
    lc = np.zeros((5, LB))
    w1 = np.zeros((hlen, LB))
    w2 = np.zeros((hlen, LB))
    hist = np.zeros((hlen, LB))
    acc = np.zeros((NA, LB))
    alive = np.ones(LB, dtype=np.bool_)
    for j in range(LB):
        lane = start + min(j, L - 1)
        p = P[lane]
        c = _constants(p)
        emfke[j] = c[C_EMFKE]
        invr[j] = c[C_INVR]
        inveps[j] = c[C_INVEPS]
        eta[j] = c[C_ETA]
        kv[j] = c[C_KV]
        kt[j] = c[C_KT]
        beta[j] = c[C_BETA]
        gamma[j] = c[C_GAMMA]
        delta[j] = c[C_DELTA]
        kp[j] = p[P_KP]
        kd[j] = p[P_KD]
        kint[j] = p[P_KINT]
        bh[j] = p[P_B]
        umax[j] = p[P_UMAX]
        outg[j] = p[P_OUTG]
        quant[j] = p[P_QUANT]
        settle[j] = p[P_SETTLE]
        qm[j] = X[lane, X_QM]
        dqm[j] = X[lane, X_DQM]
        en[j] = X[lane, X_E]
        uprev[j] = X[lane, X_UPREV]
        integ[j] = X[lane, X_INT]
        for a in range(5):
            xh[a, j] = X[lane, X_OBS + a]
            gam[a, j] = GAM[lane, a]
            lp[a, j] = LP[lane, a]
            lc[a, j] = LC[lane, a]
            for b in range(5):
                phi[a, b, j] = PHI[lane, a, b]
        for m in range(win):
            w1[m, j] = W1[lane, m]
            w2[m, j] = W2[lane, m]
    y = np.zeros(LB)
    dy = np.zeros(LB)
    ddy = np.zeros(LB)
    u = np.zeros(LB)
    ucmd = np.zeros(LB)
    s0 = np.zeros(LB)
    s1 = np.zeros(LB)
    x0 = np.zeros(LB)
    x1 = np.zeros(LB)
    x2 = np.zeros(LB)
    K0 = np.zeros((6, LB))
    K1 = np.zeros((6, LB))
    K2 = np.zeros((6, LB))
    pos = 0
    any_quant = False
    for j in range(LB):
        any_quant = any_quant or quant[j] > 0.0
    for i in range(n):
        t = i * ts
        r = REF[g, 0, i]
        dr = REF[g, 1, i]
        ddr = REF[g, 2, i]
        d0 = DOUT[g, 0, i]
        nz = NOISE[noise_id, i] if noise_id >= 0 else 0.0
        for j in range(LB):
            y[j] = outg[j] * qm[j] + d0 + nz
        if any_quant:
            for j in range(LB):
                if quant[j] > 0.0:
                    y[j] = quant[j] * math.floor(y[j] / quant[j] + 0.5)
        for j in range(LB):
            hist[pos, j] = y[j]
        if ctrl != CTRL_ADRC:
            if der == DER_EXACT:
                vin, tau = _inputs(D0, nd, t)
                for j in range(LB):
                    v = uprev[j] + vin
                    coul = math.tanh(dqm[j] * inveps[j]) if tanh_friction else (
                        (1.0 if dqm[j] > 0.0 else 0.0) - (1.0 if dqm[j] < 0.0 else 0.0))
                    a_prev = ((kv[j] * v - kt[j] * tau) + beta[j] * dqm[j] - gamma[j] * coul
                              - delta[j] * math.sin(eta[j] * qm[j]))
                    dy[j] = outg[j] * dqm[j] + DOUT[g, 1, i]
                    ddy[j] = outg[j] * a_prev + DOUT[g, 2, i]
            elif der == DER_DIFF:
                i1 = (pos - 1) % hlen
                i2 = (pos - 2) % hlen
                for j in range(LB):
                    dy[j] = (y[j] - hist[i1, j]) / ts
                    ddy[j] = (y[j] - 2.0 * hist[i1, j] + hist[i2, j]) / (ts * ts)
            else:
                for j in range(LB):
                    dy[j] = 0.0
                    ddy[j] = 0.0
                for m in range(win):
                    im = (pos - (win - 1) + m) % hlen
                    for j in range(LB):
                        dy[j] += w1[m, j] * hist[im, j]
                        ddy[j] += w2[m, j] * hist[im, j]
        pos = (pos + 1) % hlen
        if ctrl == CTRL_ADRC:
            for a in range(nobs):
                for j in range(LB):
                    xh[a, j] += lc[a, j] * (y[j] - xh[0, j]) if a > 0 else 0.0
            for j in range(LB):  # the first state last: the others' corrections used its old value
                xh[0, j] += lc[0, j] * (y[j] - xh[0, j])
            for j in range(LB):
                ucmd[j] = (ddr + kp[j] * (r - y[j]) + kd[j] * (dr - xh[1, j]) - xh[2, j]) / bh[j]
                u[j] = min(max(ucmd[j], -umax[j]), umax[j])
            for a in range(nobs):
                for j in range(LB):
                    tmp[a, j] = gam[a, j] * u[j] + lp[a, j] * (y[j] - xh[0, j])
                for b in range(nobs):
                    for j in range(LB):
                        tmp[a, j] += phi[a, b, j] * xh[b, j]
            for a in range(nobs):
                for j in range(LB):
                    xh[a, j] = tmp[a, j]
        elif ctrl == CTRL_MFC:
            for j in range(LB):
                ucmd[j] = (ddr + kp[j] * (r - y[j]) + kd[j] * (dr - dy[j]) - (ddy[j] - bh[j] * uprev[j])) / bh[j]
                u[j] = min(max(ucmd[j], -umax[j]), umax[j])
        else:
            for j in range(LB):
                e = r - y[j]
                ucmd[j] = (ddr + kp[j] * e + kd[j] * (dr - dy[j]) + integ[j]) / bh[j]
                u[j] = min(max(ucmd[j], -umax[j]), umax[j])
                hold = u[j] != ucmd[j] and e * ucmd[j] > 0.0
                integ[j] += 0.0 if hold else kint[j] * e * ts
        after = t >= settle[0]
        for j in range(LB):
            e = r - y[j]
            ae = abs(e)
            aet = abs(r - outg[j] * qm[j])
            live = alive[j]
            acc[A_IAE, j] += ae * ts if live else 0.0
            acc[A_IAE_T, j] += aet * ts if live else 0.0
            acc[A_ISE, j] += u[j] * u[j] * ts if live else 0.0
            acc[A_ITAE, j] += t * ae * ts if live else 0.0
            acc[A_ISE_E, j] += e * e * ts if live else 0.0
            acc[A_MAXE, j] = max(acc[A_MAXE, j], ae) if (live and after) else acc[A_MAXE, j]
            acc[A_MAXE_T, j] = max(acc[A_MAXE_T, j], aet) if (live and after) else acc[A_MAXE_T, j]
            acc[A_TV, j] += abs(u[j] - uprev[j]) if (live and i > 0) else 0.0
            acc[A_NSAT, j] += 1.0 if (live and u[j] != ucmd[j]) else 0.0
            acc[A_N, j] += 1.0 if live else 0.0
            uprev[j] = u[j]
        for sub in range(nsub):
            t0 = t + sub * h
            for j in range(LB):
                x0[j] = qm[j]
                x1[j] = dqm[j]
                x2[j] = en[j]
            for st in range(stages):
                vin, tau = _inputs(D0, nd, t0 + C[st] * h)
                for j in range(LB):
                    s0[j] = x0[j]
                    s1[j] = x1[j]
                for m in range(st):
                    am = h * A[st, m]
                    for j in range(LB):
                        s0[j] += am * K0[m, j]
                        s1[j] += am * K1[m, j]
                for j in range(LB):
                    v = u[j] + vin
                    cur = (v + emfke[j] * s1[j]) * invr[j]
                    if tanh_friction:
                        coul = math.tanh(s1[j] * inveps[j])
                    else:
                        coul = (1.0 if s1[j] > 0.0 else 0.0) - (1.0 if s1[j] < 0.0 else 0.0)
                    K0[st, j] = s1[j]
                    K1[st, j] = ((kv[j] * v - kt[j] * tau) + beta[j] * s1[j] - gamma[j] * coul
                                 - delta[j] * math.sin(eta[j] * s0[j]))
                    K2[st, j] = v * cur
            for st in range(stages):
                bs = h * B[st]
                for j in range(LB):
                    x0[j] += bs * K0[st, j]
                    x1[j] += bs * K1[st, j]
                    x2[j] += bs * K2[st, j]
            for j in range(LB):
                qm[j] = x0[j]
                dqm[j] = x1[j]
                en[j] = x2[j]
        any_alive = False
        for j in range(L):
            if alive[j]:
                bad = not (math.isfinite(qm[j]) and math.isfinite(dqm[j]) and math.isfinite(ucmd[j]))
                if ctrl == CTRL_ADRC:
                    for a in range(nobs):
                        bad = bad or not math.isfinite(xh[a, j])
                if bad:
                    alive[j] = False
                    STATUS[start + j, 0] = STATUS_DIVERGED
                    STATUS[start + j, 1] = i
                else:
                    any_alive = True
        if not any_alive:
            break
    for j in range(L):
        for m in range(NA):
            ACC[start + j, m] = acc[m, j]
        X[start + j, X_E] = en[j]


@njit(cache=True, parallel=True)
def run_blocks(BS, BN, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, ACC, STATUS):  # type: ignore[no-untyped-def]  # noqa: E501
    """Every block (lanes BS[b] .. BS[b] + BN[b] - 1) over samples 0 .. n - 1, blocks spread over the cores."""
    for b in prange(BS.shape[0]):
        _block(BS[b], BN[b], n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, ACC, STATUS)
    return 0


@njit(cache=True)
def run_blocks_serial(BS, BN, n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, ACC, STATUS):  # type: ignore[no-untyped-def]  # noqa: E501
    """``run_blocks`` on one core."""
    for b in range(BS.shape[0]):
        _block(BS[b], BN[b], n, P, TA, TB, TC, TS, D, REF, DOUT, NOISE, PHI, GAM, LP, LC, W1, W2, X, ACC, STATUS)
    return 0
