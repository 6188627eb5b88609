"""The batch twin of the lane kernel: blocks of lanes of the same structure, the lanes of a block in SIMD.

``_kernel._lane`` runs one lane at a time: its sample loop is a chain of dependent operations (six sines
per ode5 step among them), so a core spends most of its time waiting for results. Here a block of ``LB``
lanes that share everything structural (Butcher table, sub-steps, controller kind, derivative estimator
and window, horizon) advances sample by sample together, each step a loop over the block's lanes that LLVM
vectorises: the lanes' state lives in the rows of one array ``W[row, lane]``, parameters in
``PB[row, lane]``, the sine is a branch-free polynomial (``_kernel.sin``, the lane kernel's too), branches
are selects, every Butcher table runs padded to six stages (zero rows add nothing), and the sums run in the
lane kernel's order. A lane that goes non-finite is frozen where the lane kernel would have stopped it. The
results agree with the lane kernel's to rounding (about 1e-15 relative; more where a loop near instability
amplifies it), and do not depend on which other lanes share the block. Lanes with tanh friction or with
disturbances at the input or the load run in the lane kernel.

Only for one-shot batches without signals (sweeps, ``simulate_many``): no signals are recorded and the
y history is not written back. ``tests/sim_core/test_block.py`` holds it equal to the lane kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import _kernel as kn

LB = 8  # lanes per block: one AVX-512 register of doubles, two of AVX2
NOBS = 5  # ESO states, padded

_FAST = kn._FAST

# parameter rows PB[row, lane]
(B_TS, B_H, B_OUTG, B_UMAX, B_QUANT, B_KP, B_KD, B_KINT, B_BH, B_SETTLE, B_GROUP, B_NOISE, B_EMFKE, B_INVR,
 B_ETA, B_KV, B_BETA, B_GAMMA, B_DELTA) = range(19)
B_PHI = 19  # 25 rows: PHI[j, m] at B_PHI + 5 j + m
B_GAM = B_PHI + 25
B_LP = B_GAM + 5
B_LC = B_LP + 5
B_MASK = B_LC + 5  # 1 for the ESO's own states, 0 for padding
NPB = B_MASK + 5

# state rows W[row, lane]
(W_QM, W_DQM, W_EN, W_UPREV, W_INT, W_Y, W_Q, W_R, W_DR, W_DDR, W_DY, W_DDY, W_U, W_UCMD, W_ALIVE,
 W_DIVK) = range(16)
W_XH = 16  # 5 rows
W_ACC = W_XH + 5  # kn.NA rows, in kn.A_* order
NW = W_ACC + kn.NA



@njit(cache=True, inline="always", fastmath=_FAST)
def _accel(PB, ln, qm, dqm, v):  # type: ignore[no-untyped-def]
    """``_kernel._accel`` for lane ln of a block, exact-sign Coulomb friction (tanh lanes run the lane kernel)."""
    coulomb = (1.0 if dqm > 0.0 else 0.0) - (1.0 if dqm < 0.0 else 0.0)
    ddqm = PB[B_KV, ln] * v + PB[B_BETA, ln] * dqm - PB[B_GAMMA, ln] * coulomb \
        - PB[B_DELTA, ln] * kn.sin(PB[B_ETA, ln] * qm)
    return ddqm, v * ((v + PB[B_EMFKE, ln] * dqm) * PB[B_INVR, ln])


_NO_TERMS = np.zeros((1, 6))


@njit(cache=True, inline="always", fastmath=_FAST)
def _rk(PB, ln, T, qm, dqm, en, u):  # type: ignore[no-untyped-def]
    """One step of the padded table T from (qm, qm', energy), voltage u held: the lane kernel's ``_rk6``, with
    lane ln's constants (exact-sign friction, no input/load terms: literals, so the lane loop stays branch-free)."""
    cst = (PB[B_EMFKE, ln], PB[B_INVR, ln], 0.0, 1.0, PB[B_ETA, ln], PB[B_KV, ln], 0.0, PB[B_BETA, ln],
           PB[B_GAMMA, ln], PB[B_DELTA, ln])  # in kn.C_* order
    x0, x1, x2, _a0 = kn._rk6(qm, dqm, en, u, 0.0, PB[B_H, ln], T, T[6], T[7], _NO_TERMS, 0, cst)
    return x0, x1, x2


@njit(cache=True, inline="always", fastmath=_FAST)
def _metrics(W, PB, ln, k, e, u, u_cmd, alive):  # type: ignore[no-untyped-def]
    """``_lane``'s metric accumulators at sample k (left Riemann sums), only while the lane is alive."""
    ts = PB[B_TS, ln]
    t = k * ts
    ae = abs(e)
    aet = abs(W[W_R, ln] - W[W_Q, ln])
    a = W_ACC
    W[a + kn.A_IAE, ln] += ae * ts if alive else 0.0
    W[a + kn.A_IAE_T, ln] += aet * ts if alive else 0.0
    W[a + kn.A_ISE, ln] += u * u * ts if alive else 0.0
    W[a + kn.A_ITAE, ln] += t * ae * ts if alive else 0.0
    W[a + kn.A_ISE_E, ln] += e * e * ts if alive else 0.0
    late = alive and t >= PB[B_SETTLE, ln]
    W[a + kn.A_MAXE, ln] = max(W[a + kn.A_MAXE, ln], ae) if late else W[a + kn.A_MAXE, ln]
    W[a + kn.A_MAXE_T, ln] = max(W[a + kn.A_MAXE_T, ln], aet) if late else W[a + kn.A_MAXE_T, ln]
    W[a + kn.A_TV, ln] += abs(u - W[W_UPREV, ln]) if (alive and k > 0) else 0.0
    W[a + kn.A_NSAT, ln] += 1.0 if (alive and u != u_cmd) else 0.0
    W[a + kn.A_N, ln] += 1.0 if alive else 0.0
    W[W_UPREV, ln] = u if alive else W[W_UPREV, ln]


@njit(cache=True, inline="always", fastmath=_FAST)
def _exact(W, PB, DOUT, i, nl):  # type: ignore[no-untyped-def]
    """The exact derivatives of y at sample i (``DER_EXACT``)."""
    for ln in range(nl):
        g = int(PB[B_GROUP, ln])
        a_prev, _pw = _accel(PB, ln, W[W_QM, ln], W[W_DQM, ln], W[W_UPREV, ln])
        W[W_DY, ln] = PB[B_OUTG, ln] * W[W_DQM, ln] + DOUT[g, 1, i]
        W[W_DDY, ln] = PB[B_OUTG, ln] * a_prev + DOUT[g, 2, i]


@njit(cache=True, inline="always", fastmath=_FAST)
def _plant(W, PB, T, nl, nsub):  # type: ignore[no-untyped-def]
    """Every lane's plant over one sample's interval, ``nsub`` steps, the voltage held."""
    for _sub in range(nsub):
        for ln in range(nl):
            alive = W[W_ALIVE, ln] == 1.0
            qm, dqm, en = _rk(PB, ln, T, W[W_QM, ln], W[W_DQM, ln], W[W_EN, ln], W[W_U, ln])
            W[W_QM, ln] = qm if alive else W[W_QM, ln]
            W[W_DQM, ln] = dqm if alive else W[W_DQM, ln]
            W[W_EN, ln] = en if alive else W[W_EN, ln]


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _block(k0, n, nl, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, HB):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples k0 .. k0 + n - 1 of one block of ``nl`` lanes (``nl`` is a run-time value on purpose: with a
    compile-time trip count LLVM unrolls the lane loops before it can vectorise them)."""
    hlen = HB.shape[0]
    pos = 0
    for i in range(n):
        k = k0 + i
        # measurement and reference
        for ln in range(nl):
            g = int(PB[B_GROUP, ln])
            q = PB[B_OUTG, ln] * W[W_QM, ln]
            y = q + DOUT[g, 0, i] + NOISE[int(PB[B_NOISE, ln]), i]
            qu = PB[B_QUANT, ln]
            y = qu * math.floor(y / qu + 0.5) if qu > 0.0 else y
            W[W_Q, ln] = q
            W[W_Y, ln] = y
            W[W_R, ln] = REF[g, 0, i]
            W[W_DR, ln] = REF[g, 1, i]
            W[W_DDR, ln] = REF[g, 2, i]
            HB[pos, ln] = y
        # derivative estimates (MFC, PD)
        if ctrl != kn.CTRL_ADRC:
            if der == kn.DER_EXACT:
                _exact(W, PB, DOUT, i, nl)
            elif der == kn.DER_DIFF:
                p1 = pos - 1 if pos >= 1 else pos - 1 + hlen
                p2 = pos - 2 if pos >= 2 else pos - 2 + hlen
                for ln in range(nl):
                    ts = PB[B_TS, ln]
                    y = W[W_Y, ln]
                    W[W_DY, ln] = (y - HB[p1, ln]) / ts
                    W[W_DDY, ln] = (y - 2.0 * HB[p1, ln] + HB[p2, ln]) / (ts * ts)
            else:
                for ln in range(nl):
                    W[W_DY, ln] = 0.0
                    W[W_DDY, ln] = 0.0
                first = pos - (win - 1)
                if first < 0:
                    first += hlen
                for j in range(win):
                    idx = first + j
                    idx = idx if idx < hlen else idx - hlen
                    for ln in range(nl):
                        W[W_DY, ln] += W1[j, ln] * HB[idx, ln]
                        W[W_DDY, ln] += W2[j, ln] * HB[idx, ln]
        pos = pos + 1 if pos + 1 < hlen else 0
        # control law, observer, metrics
        if ctrl == kn.CTRL_ADRC:
            for ln in range(nl):
                alive = W[W_ALIVE, ln] == 1.0
                y = W[W_Y, ln]
                e = W[W_R, ln] - y
                innov = y - W[W_XH, ln]
                x0 = W[W_XH, ln] + PB[B_LC, ln] * innov
                x1 = W[W_XH + 1, ln] + PB[B_LC + 1, ln] * innov
                x2 = W[W_XH + 2, ln] + PB[B_LC + 2, ln] * innov
                x3 = W[W_XH + 3, ln] + PB[B_LC + 3, ln] * innov
                x4 = W[W_XH + 4, ln] + PB[B_LC + 4, ln] * innov
                u_cmd = (W[W_DDR, ln] + PB[B_KP, ln] * e + PB[B_KD, ln] * (W[W_DR, ln] - x1) - x2) / PB[B_BH, ln]
                umax = PB[B_UMAX, ln]
                u = min(max(u_cmd, -umax), umax)
                innov = y - x0
                for j in range(NOBS):
                    o = B_PHI + 5 * j
                    xj = PB[B_GAM + j, ln] * u + PB[B_LP + j, ln] * innov + PB[o, ln] * x0 + PB[o + 1, ln] * x1 \
                        + PB[o + 2, ln] * x2 + PB[o + 3, ln] * x3 + PB[o + 4, ln] * x4
                    W[W_XH + j, ln] = xj if alive else W[W_XH + j, ln]
                W[W_U, ln] = u
                W[W_UCMD, ln] = u_cmd
                _metrics(W, PB, ln, k, e, u, u_cmd, alive)
        else:
            for ln in range(nl):
                alive = W[W_ALIVE, ln] == 1.0
                e = W[W_R, ln] - W[W_Y, ln]
                dy = W[W_DY, ln]
                ddy = W[W_DDY, ln]
                bh = PB[B_BH, ln]
                if ctrl == kn.CTRL_MFC:
                    d_hat = ddy - bh * W[W_UPREV, ln]  # eq. (24)
                    u_cmd = (W[W_DDR, ln] + PB[B_KP, ln] * e + PB[B_KD, ln] * (W[W_DR, ln] - dy) - d_hat) / bh
                else:
                    u_cmd = (W[W_DDR, ln] + PB[B_KP, ln] * e + PB[B_KD, ln] * (W[W_DR, ln] - dy) + W[W_INT, ln]) / bh
                umax = PB[B_UMAX, ln]
                u = min(max(u_cmd, -umax), umax)
                saturated = u != u_cmd
                grow = ctrl == kn.CTRL_PD and alive and not (saturated and e * u_cmd > 0.0)
                W[W_INT, ln] += PB[B_KINT, ln] * e * PB[B_TS, ln] if grow else 0.0
                W[W_U, ln] = u
                W[W_UCMD, ln] = u_cmd
                _metrics(W, PB, ln, k, e, u, u_cmd, alive)
        # plant over [t, t + T_s], u held; a lane going non-finite is frozen there
        _plant(W, PB, T, nl, nsub)
        n_alive = 0.0
        for ln in range(nl):
            alive = W[W_ALIVE, ln] == 1.0
            probe = W[W_QM, ln] * 0.0 + W[W_DQM, ln] * 0.0 + W[W_UCMD, ln] * 0.0
            for j in range(NOBS):
                probe += W[W_XH + j, ln] * 0.0 if PB[B_MASK + j, ln] == 1.0 else 0.0
            bad = alive and probe != 0.0
            W[W_DIVK, ln] = k if bad else W[W_DIVK, ln]
            W[W_ALIVE, ln] = 0.0 if bad else W[W_ALIVE, ln]
            n_alive += W[W_ALIVE, ln]
        if n_alive == 0.0:
            break
    return pos


@njit(cache=True)
def run_blocks_serial(n, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, hlen):  # type: ignore[no-untyped-def]  # noqa: E501
    """Every block (first axis of PB, W1, W2, W) over samples 0 .. n - 1, one after the other."""
    HB = np.zeros((hlen, PB.shape[2]))
    for b in range(PB.shape[0]):
        HB[:] = 0.0
        _block(0, n, PB.shape[2], ctrl, der, win, nsub, T, PB[b], REF, DOUT, NOISE, W1[b], W2[b], W[b], HB)
    return 0


# a separate function, not a second decoration of one (numba's cache is keyed by the function)
@njit(cache=True, parallel=True)
def run_blocks(n, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, hlen):  # type: ignore[no-untyped-def]
    """Every block over samples 0 .. n - 1, blocks spread over the cores."""
    for b in prange(PB.shape[0]):
        HB = np.zeros((hlen, PB.shape[2]))
        _block(0, n, PB.shape[2], ctrl, der, win, nsub, T, PB[b], REF, DOUT, NOISE, W1[b], W2[b], W[b], HB)
    return 0


def block_key(p: np.ndarray) -> tuple[int, ...] | None:
    """What a lane (its lane-kernel parameter row ``p``) must share with the others of its block, or None if
    the block kernel does not run it (tanh friction; disturbances at the input or the load)."""
    if p[kn.P_FRIC] != 0.0 or p[kn.P_NDIST] != 0.0:
        return None
    ctrl = int(p[kn.P_CTRL])
    der = -1 if ctrl == kn.CTRL_ADRC else int(p[kn.P_DERIV])
    win = int(p[kn.P_WIN]) if der == kn.DER_ALG else 0
    return int(p[kn.P_TAB]), int(p[kn.P_SUB]), ctrl, der, win


def pack(idx: np.ndarray, P: np.ndarray, PHI: np.ndarray, GAM: np.ndarray, LP: np.ndarray,
         LC: np.ndarray, W1: np.ndarray, W2: np.ndarray, X: np.ndarray, ACC: np.ndarray, win: int,
         noise_zero_row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The block kernel's arrays for the lanes ``idx`` of the lane kernel's arrays (padded with copies of the
    last lane to a multiple of LB): PB (blocks, NPB, LB), W (blocks, NW, LB), W1 and W2 (blocks, win, LB)."""
    n_blocks = -(-len(idx) // LB)
    full = np.concatenate([idx, np.full(n_blocks * LB - len(idx), idx[-1])])
    p = P[full]
    pb = np.zeros((len(full), NPB))
    for row, col in ((B_TS, kn.P_TS), (B_OUTG, kn.P_OUTG), (B_UMAX, kn.P_UMAX), (B_QUANT, kn.P_QUANT),
                     (B_KP, kn.P_KP), (B_KD, kn.P_KD), (B_KINT, kn.P_KINT), (B_BH, kn.P_B),
                     (B_SETTLE, kn.P_SETTLE), (B_GROUP, kn.P_GROUP), (B_NOISE, kn.P_NOISE), (B_ETA, kn.P_ETA)):
        pb[:, row] = p[:, col]
    pb[:, B_H] = p[:, kn.P_TS] / p[:, kn.P_SUB]
    pb[:, B_NOISE] = np.where(p[:, kn.P_NOISE] < 0, noise_zero_row, p[:, kn.P_NOISE])
    for row, col in ((B_EMFKE, kn.C_EMFKE), (B_INVR, kn.C_INVR), (B_KV, kn.C_KV), (B_BETA, kn.C_BETA),
                     (B_GAMMA, kn.C_GAMMA), (B_DELTA, kn.C_DELTA)):
        pb[:, row] = p[:, kn.P_CST + col]
    m = PHI.shape[1]
    pb[:, B_PHI : B_PHI + 25].reshape(-1, 5, 5)[:, :m, :m] = PHI[full]
    pb[:, B_GAM : B_GAM + m] = GAM[full]
    pb[:, B_LP : B_LP + m] = LP[full]
    pb[:, B_LC : B_LC + m] = LC[full]
    pb[:, B_MASK : B_MASK + NOBS] = np.arange(NOBS)[None, :] < p[:, kn.P_NOBS, None]
    w = np.zeros((len(full), NW))
    x = X[full]
    w[:, W_QM] = x[:, kn.X_QM]
    w[:, W_DQM] = x[:, kn.X_DQM]
    w[:, W_EN] = x[:, kn.X_E]
    w[:, W_UPREV] = x[:, kn.X_UPREV]
    w[:, W_INT] = x[:, kn.X_INT]
    w[:, W_XH : W_XH + NOBS] = x[:, kn.X_OBS : kn.X_OBS + NOBS]
    w[:, W_ACC : W_ACC + kn.NA] = ACC[full]
    w[:, W_ALIVE] = 1.0
    blocks = (n_blocks, LB)
    pbb = np.ascontiguousarray(pb.reshape(*blocks, NPB).transpose(0, 2, 1))
    wb = np.ascontiguousarray(w.reshape(*blocks, NW).transpose(0, 2, 1))
    w1 = np.ascontiguousarray(W1[full][:, :win].reshape(*blocks, win).transpose(0, 2, 1))
    w2 = np.ascontiguousarray(W2[full][:, :win].reshape(*blocks, win).transpose(0, 2, 1))
    return pbb, wb, w1, w2


def unpack(idx: np.ndarray, wb: np.ndarray, X: np.ndarray, ACC: np.ndarray, STATUS: np.ndarray) -> None:
    """Write the block kernel's final state of the lanes ``idx`` back into the lane kernel's arrays."""
    w = wb.transpose(0, 2, 1).reshape(-1, NW)[: len(idx)]
    X[idx, kn.X_QM] = w[:, W_QM]
    X[idx, kn.X_DQM] = w[:, W_DQM]
    X[idx, kn.X_E] = w[:, W_EN]
    X[idx, kn.X_UPREV] = w[:, W_UPREV]
    X[idx, kn.X_INT] = w[:, W_INT]
    X[idx, kn.X_OBS : kn.X_OBS + NOBS] = w[:, W_XH : W_XH + NOBS]
    ACC[idx] = w[:, W_ACC : W_ACC + kn.NA]
    dead = w[:, W_ALIVE] == 0.0
    STATUS[idx[dead], 0] = kn.STATUS_DIVERGED
    STATUS[idx[dead], 1] = w[dead, W_DIVK].astype(np.int64)


def padded_tables(TA: np.ndarray, TB: np.ndarray, TC: np.ndarray) -> np.ndarray:
    """The Butcher tables as the block kernel reads them: (solvers, 8, 6), rows A (6), B, C."""
    T = np.zeros((TA.shape[0], 8, 6))
    T[:, :6, :] = TA
    T[:, 6, :] = TB
    T[:, 7, :] = TC
    return T
