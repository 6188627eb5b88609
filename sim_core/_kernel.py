"""The compiled hot loop: every lane of a run, sample by sample (numba, arrays in, arrays out).

This is the fast twin of the readable model (``plant.rhs``, ``solvers.rk_step``, the controller classes and
``readable.simulate_readable``); ``tests/sim_core/test_engine.py`` holds the two equal. The engine packs a
validated scenario into the arrays below, grouped in three named tuples (``Params``, ``Inputs``, ``State``);
nothing here validates anything. The laws themselves are in ``_laws``, shared with the block kernel.

Per lane, at sample n (t = n T_s), in named phases: measure y, estimate its derivatives (MFC, PD), run the
control law and the observer, saturate, record, score, then step the plant over [t, t + T_s] with the voltage
held (zero-order hold) by ``substeps`` steps of the lane's Butcher table. Every table runs as six stages (the
shorter ones padded with zero rows, which add exactly nothing): one straight step, one compiled kernel for
every solver. The loop is a chain of dependent operations, so it is written for a short chain: the stages take
their sines from the step's start by adding angles (``_trig.shifted``), sin and cos of the link angle are
carried from step to step, and the controller's sums take their latest input last.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from . import _laws as lw
from ._laws import C_BETA, C_DELTA, C_EMFKE, C_ETA, C_FRIC, C_GAMMA, C_INVEPS, C_INVR, C_KT, C_KV, NC  # noqa: F401
from ._trig import FAST, sincos

# parameters P[lane, :]
P_TS, P_SUB, P_TAB = 0, 1, 2
P_J, P_FC, P_FV, P_ETA, P_MGL, P_KI, P_KE, P_R, P_EMF, P_FRIC, P_FEPS, P_OUTG, P_UMAX = range(3, 16)
P_QUANT, P_CTRL, P_KP, P_KD, P_KINT, P_B, P_NOBS, P_DERIV, P_WIN, P_SETTLE, P_NDIST = range(16, 27)
P_GROUP, P_NOISE = 27, 28
P_CST = 29  # NC plant constants (C_* order), derived by ``constants`` when the row is filled
NP = P_CST + NC

# state X[lane, :]
X_QM, X_DQM, X_E, X_UPREV, X_INT, X_HPOS, X_OBS = 0, 1, 2, 3, 4, 5, 6
X_SIN, X_COS, X_SQM, X_SETA = X_OBS + 5, X_OBS + 6, X_OBS + 7, X_OBS + 8  # sin, cos of eta qm, for which qm, eta
NX = X_OBS + 9
RESYNC = 64  # samples between full sines of the lane kernel's carried sin and cos of eta qm

# metric accumulators ACC[lane, :]
A_IAE, A_IAE_T, A_ISE, A_ITAE, A_ISE_E, A_MAXE, A_MAXE_T, A_TV, A_NSAT, A_N = range(10)
NA = 10

# recorded signals OUT[lane, :, i], in the order of SIGNALS (from q on: a run copies them as one block of rows);
# e, e_true, q_link = eta qm and the current are derived in the loop, where they cost no latency
O_Q, O_DQ, O_Y, O_U, O_UCMD, O_ERR, O_ERR_T, O_DHAT, O_DTRUE, O_DTOT, O_QM, O_DQM, O_QL, O_I, O_E = range(15)
NO = 15

CTRL_ADRC, CTRL_MFC, CTRL_PD = 0, 1, 2
DER_EXACT, DER_DIFF, DER_ALG = 0, 1, 2
STATUS_OK, STATUS_DIVERGED = 0, 1

_FAST = FAST


class Params(NamedTuple):
    """Every lane's parameters: a new parameter is a column of P (or an array here), added in one place."""

    P: np.ndarray  # (lanes, NP): the scalars, P_* columns
    T: np.ndarray  # (solvers, 48): the Butcher tables flat (A 6 x 6 row by row, B, C), zero-padded
    D: np.ndarray  # (lanes, 9, 6): input and load disturbance terms (``disturbances.term_row``)
    PHI: np.ndarray  # (lanes, 5, 5): the ESO's Phi, zero-padded
    GAM: np.ndarray  # (lanes, 5): Gamma
    LP: np.ndarray  # (lanes, 5): L_p, the prediction's gain on the innovation
    LC: np.ndarray  # (lanes, 5): L_c, the correction's gain
    W1: np.ndarray  # (lanes, window): the algebraic estimator's weights for y'
    W2: np.ndarray  # (lanes, window): and for y''


class Inputs(NamedTuple):
    """What the lanes read at each sample i of the chunk, by their group g and noise row z."""

    REF: np.ndarray  # (groups, 3, n): q_ref, q_ref', q_ref''
    DOUT: np.ndarray  # (groups, 3, n): the output disturbance and its two derivatives
    NOISE: np.ndarray  # (rows, n): measurement noise [rad]


class State(NamedTuple):
    """What carries over from chunk to chunk."""

    X: np.ndarray  # (lanes, NX): plant and controller state, X_* columns
    HIST: np.ndarray  # (lanes, hist): y's history (a ring, X_HPOS its next slot)
    ACC: np.ndarray  # (lanes, NA): metric accumulators, A_* columns
    STATUS: np.ndarray  # (lanes, 2) int64: STATUS_* and the sample it diverged at


def constants(p: np.ndarray) -> None:
    """Fill the row's plant constants (products and reciprocals ``_laws.accel`` uses, by C_* index) from its
    plant parameters: once per row, in plain IEEE arithmetic, so that every kernel reads the same bits."""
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


@njit(cache=True, fastmath=FAST, error_model="numpy", nogil=True)
def run_serial(first, stop, k0, n, prm, inp, st, OUT):  # type: ignore[no-untyped-def]
    """Lanes first .. stop - 1 over samples k0 .. k0 + n - 1, one after the other. Each lane's state lives in
    local scalars during the loop and goes back to ``st`` at the end, so that the compiler can keep it in
    registers. OUT (lanes, NO, n) receives the signals, or nothing if its last axis is empty. It releases the
    GIL: a batch runs ranges of lanes in threads side by side (``_threads``)."""
    store = OUT.shape[2] > 0
    X, HIST, ACC, STATUS = st.X, st.HIST, st.ACC, st.STATUS
    REF, DOUT, NOISE = inp.REF, inp.DOUT, inp.NOISE
    for lane in range(first, stop):
        if STATUS[lane, 0] != STATUS_OK:
            continue
        p = prm.P[lane]
        o = P_CST
        c = (p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6], p[o + 7], p[o + 8], p[o + 9])
        hist = HIST[lane]
        hlen = hist.shape[0]
        g = int(p[P_GROUP])
        noise_id = int(p[P_NOISE])
        ts = p[P_TS]
        nsub = int(p[P_SUB])
        h = ts / nsub
        tab = int(p[P_TAB])
        T6 = to_fixed_tuple(prm.T[tab], 48)  # type: ignore[call-arg,var-annotated]  # the tuple rk6_step takes
        D = prm.D[lane]
        nd = int(p[P_NDIST])
        ctrl = int(p[P_CTRL])
        der = int(p[P_DERIV])
        win = int(p[P_WIN])
        W1 = prm.W1[lane]
        W2 = prm.W2[lane]
        umax, outg, bh, kp, kd, kint = p[P_UMAX], p[P_OUTG], p[P_B], p[P_KP], p[P_KD], p[P_KINT]
        quant, settle, eta = p[P_QUANT], p[P_SETTLE], c[C_ETA]
        inv_ts = 1.0 / ts
        inv_ts2 = 1.0 / (ts * ts)
        inv_bh = 1.0 / bh
        # the observer, padded to five states with zero gains (as in the block kernel: the same sums)
        LC, LP, GAM, PHI = prm.LC[lane], prm.LP[lane], prm.GAM[lane], prm.PHI[lane]
        lc = (LC[0], LC[1], LC[2], LC[3], LC[4])
        lp = (LP[0], LP[1], LP[2], LP[3], LP[4])
        gam = (GAM[0], GAM[1], GAM[2], GAM[3], GAM[4])
        F = (PHI[0, 0], PHI[0, 1], PHI[0, 2], PHI[0, 3], PHI[0, 4], PHI[1, 0], PHI[1, 1], PHI[1, 2], PHI[1, 3],
             PHI[1, 4], PHI[2, 0], PHI[2, 1], PHI[2, 2], PHI[2, 3], PHI[2, 4], PHI[3, 0], PHI[3, 1], PHI[3, 2],
             PHI[3, 3], PHI[3, 4], PHI[4, 0], PHI[4, 1], PHI[4, 2], PHI[4, 3], PHI[4, 4])
        g_innov = kd * lc[1] + lc[2]  # what the correction adds to u per unit of innovation, times b_hat
        xs = X[lane]
        x = (xs[X_OBS], xs[X_OBS + 1], xs[X_OBS + 2], xs[X_OBS + 3], xs[X_OBS + 4])
        qm, dqm, en = xs[X_QM], xs[X_DQM], xs[X_E]
        u_prev, integ, pos = xs[X_UPREV], xs[X_INT], int(xs[X_HPOS])
        # sin and cos of eta qm, carried from step to step by rk6_step and made anew by a full sincos every
        # RESYNC samples (by the sample's index, so that chunks do not matter), or when they are not this state's
        sc = (xs[X_SIN], xs[X_COS])
        synced = xs[X_SQM] == qm and xs[X_SETA] == eta  # a new lane's X_SETA is 0, eta > 0
        a = ACC[lane]
        acc = (a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9])
        a_first = 0.0
        for i in range(n):
            k = k0 + i
            t = k * ts
            if k % RESYNC == 0 or not synced:
                sc = sincos(eta * qm)
                synced = True
            q = outg * qm
            # measure
            y = lw.measure(q, DOUT[g, 0, i], NOISE[noise_id, i] if noise_id >= 0 else 0.0, quant)
            r, dr, ddr = REF[g, 0, i], REF[g, 1, i], REF[g, 2, i]
            e = r - y
            # estimate y' and y'' (MFC, PD; the history holds y(n-1), y(n-2), ...: zeros before t = 0)
            hist[pos] = y
            dy = 0.0
            ddy = 0.0
            if ctrl != CTRL_ADRC:
                if der == DER_EXACT:
                    vin, tau = lw.disturbance_inputs(D, nd, t)
                    dy, ddy = lw.exact_derivatives(qm, dqm, u_prev + vin, tau, c, outg, DOUT[g, 1, i],
                                                   DOUT[g, 2, i])
                elif der == DER_DIFF:
                    dy, ddy = lw.difference_derivatives(y, hist[pos - 1 if pos >= 1 else pos - 1 + hlen],
                                                        hist[pos - 2 if pos >= 2 else pos - 2 + hlen], inv_ts,
                                                        inv_ts2)
                else:  # the algebraic window's sums, oldest sample first
                    j0 = pos - (win - 1)
                    j0 = j0 + hlen if j0 < 0 else j0
                    for j in range(win):
                        idx = j0 + j
                        yj = hist[idx if idx < hlen else idx - hlen]
                        dy += W1[j] * yj
                        ddy += W2[j] * yj
            pos = pos + 1 if pos + 1 < hlen else 0
            # control
            if ctrl == CTRL_ADRC:
                u_cmd = lw.adrc_law(y, r, dr, ddr, x[0], x[1], x[2], kp, kd, g_innov, inv_bh)
                x = lw.eso_correct(y, x, lc)
                d_hat = x[2]
            elif ctrl == CTRL_MFC:
                u_cmd, d_hat = lw.mfc_law(e, dr, ddr, dy, ddy, u_prev, kp, kd, bh, inv_bh)
            else:
                d_hat = 0.0
                u_cmd = lw.pid_law(e, dr, ddr, dy, integ, kp, kd, inv_bh)
            u, saturated = lw.saturate(u_cmd, umax)
            if ctrl == CTRL_ADRC:
                x = lw.eso_predict(u, y, x, gam, lp, F)
            elif ctrl == CTRL_PD:
                integ = lw.pid_integral(integ, kint, e, ts, saturated, u_cmd)
            # record
            if store:
                o_ = OUT[lane]
                o_[O_Q, i] = q
                o_[O_DQ, i] = outg * dqm
                o_[O_Y, i] = y
                o_[O_U, i] = u
                o_[O_UCMD, i] = u_cmd
                o_[O_DHAT, i] = d_hat
                o_[O_QM, i] = qm
                o_[O_DQM, i] = dqm
                o_[O_E, i] = en
                o_[O_ERR, i] = e
                o_[O_ERR_T, i] = r - q
                o_[O_QL, i] = eta * qm
                v0, _tau = lw.disturbance_inputs(D, nd, t)
                o_[O_I, i] = (u + v0 + c[C_EMFKE] * dqm) * c[C_INVR]
            # score
            acc = lw.score(acc, e, r - q, u, u_prev, t, ts, t >= settle, k == 0, saturated)
            u_prev = u
            # step the plant over [t, t + T_s], u held
            for sub in range(nsub):
                qm, dqm, en, a_s, sc = lw.rk6_step(qm, dqm, en, u, t + sub * h, h, T6, D, nd, c, True, sc)
                if sub == 0:
                    a_first = a_s
            if store:
                # the first stage is the acceleration at t_n+ with the new u: the lumped disturbance's truth,
                # q'' - b_hat u, to compare the estimate with
                d_true = outg * a_first - bh * u
                OUT[lane, O_DTRUE, i] = d_true
                OUT[lane, O_DTOT, i] = d_true + DOUT[g, 2, i]
            # NaN if any is NaN or infinite, else 0
            probe = qm * 0.0 + dqm * 0.0 + u_cmd * 0.0 + x[0] * 0.0 + x[1] * 0.0 + x[2] * 0.0 + x[3] * 0.0 \
                + x[4] * 0.0
            if probe != 0.0:
                STATUS[lane, 0] = STATUS_DIVERGED
                STATUS[lane, 1] = k
                break
        xs[X_QM], xs[X_DQM], xs[X_E], xs[X_UPREV], xs[X_INT], xs[X_HPOS] = qm, dqm, en, u_prev, integ, float(pos)
        xs[X_SIN], xs[X_COS], xs[X_SQM], xs[X_SETA] = sc[0], sc[1], qm, eta
        xs[X_OBS], xs[X_OBS + 1], xs[X_OBS + 2], xs[X_OBS + 3], xs[X_OBS + 4] = x
        for j in range(NA):
            a[j] = acc[j]
    return 0
