"""The batch twin of the lane kernel: blocks of lanes of the same structure, the lanes of a block in SIMD.

``_kernel.run_serial`` runs one lane at a time: its sample loop is a chain of dependent operations, so a core
spends most of its time waiting for results (which is why the lane kernel gets its stage sines by adding
angles, ``_trig.shifted``, a short chain). Here a block of ``LB`` lanes that share everything structural
(Butcher table, sub-steps, controller kind, derivative estimator and window, horizon) advances sample by
sample together, each phase a loop over the block's lanes that LLVM vectorises: the lanes' state lives in the
rows of one flat array ``W[row * LB + lane]``, parameters in ``PB[row * LB + lane]``, the sine is a full
branch-free polynomial at every stage (``_trig.sin``: bound by throughput, the blocks gain nothing from adding
angles), branches are selects, and every Butcher table runs padded to six stages (zero rows add nothing).
The laws are the lane kernel's own (``_laws``), so the arithmetic is the same; a lane that goes non-finite is
frozen where the lane kernel would have stopped it. The results agree with the lane kernel's to rounding
(the lane kernel's stage sines come from added angles), and do not depend on which other lanes share the
block. Lanes with tanh friction or with disturbances at the input or the load run in the lane kernel.

Only for one-shot batches without signals (sweeps, ``simulate_many``): no signals are recorded and the
y history is not written back. ``tests/sim_core/test_block.py`` holds it equal to the lane kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import _kernel as kn
from . import _laws as lw
from ._trig import FAST

LB = 32  # lanes per block: four AVX-512 registers of doubles, eight of AVX2
NOBS = 5  # ESO states, padded
CH = 64  # samples per chunk of gathered inputs

_FAST = FAST

# parameter rows: PB[row * LB + lane]
(B_TS, B_H, B_OUTG, B_UMAX, B_QUANT, B_KP, B_KD, B_KINT, B_BH, B_SETTLE, B_GROUP, B_NOISE, B_EMFKE, B_INVR,
 B_ETA, B_KV, B_BETA, B_GAMMA, B_DELTA, B_INVBH) = range(20)
B_PHI = 20  # 25 rows: PHI[j, m] at B_PHI + 5 j + m
B_GAM = B_PHI + 25
B_LP = B_GAM + 5
B_LC = B_LP + 5
B_MASK = B_LC + 5  # 1 for the ESO's own states, 0 for padding
NPB = B_MASK + 5

# state rows: W[row * LB + lane]
(W_QM, W_DQM, W_EN, W_UPREV, W_INT, W_Y, W_Q, W_DY, W_DDY, W_U, W_UCMD, W_ALIVE, W_DIVK) = range(13)
W_XH = 13  # 5 rows
W_ACC = W_XH + 5  # kn.NA rows, in kn.A_* order
NW = W_ACC + kn.NA

# inputs of a chunk's sample j: BUF[(j * NIN + row) * LB + lane]
I_R, I_DR, I_DDR, I_D0, I_NZ, I_D1, I_D2 = range(7)
NIN = 7

# What LLVM's loop vectoriser needs to run a lane loop in SIMD (checked with -pass-remarks=loop-vectorize;
# each point, where it was missed, cost a large factor: docs/performance.md):
# - one straight body: no calls left once LLVM has inlined the scalar laws (``_laws``: floats and tuples in and
#   out; a helper that takes arrays would leave reference counting in the loop), no inner loops (small ones
#   written out: a loop over the ESO's rows turned every access into a gather), branches as selects, loads
#   hoisted out of the ternaries, the branches on the block's structure outside the lane loops;
# - rows of a few flat arrays at offsets that differ by multiples of LB, so that it can prove them apart;
# - no gathers: the inputs (reference, output disturbance, noise) are gathered by lane group into BUF a
#   chunk at a time beforehand, because a gather inside the loop leaves it unable to bound what it reads.
# The plant's loop is bound by arithmetic then, which is why ``_simd`` lets it use 512-bit vectors.


@njit(cache=True, forceinline=True)
def _cst(PB, ln):  # type: ignore[no-untyped-def]
    """Lane ln's plant constants in ``_laws.C_*`` order: exact-sign friction and no input/load terms as
    literals, so that the laws' branches on them fold away."""
    return (PB[B_EMFKE * LB + ln], PB[B_INVR * LB + ln], 0.0, 1.0, PB[B_ETA * LB + ln], PB[B_KV * LB + ln], 0.0,
            PB[B_BETA * LB + ln], PB[B_GAMMA * LB + ln], PB[B_DELTA * LB + ln])


@njit(cache=True, fastmath=_FAST, error_model="numpy", nogil=True)
def run_blocks(b0, b1, n, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, hlen):  # type: ignore[no-untyped-def]  # noqa: E501
    """Blocks b0 .. b1 - 1 (first axis of PB, W1, W2, W) over samples 0 .. n - 1, one after the other; it
    releases the GIL, so that threads run blocks side by side.

    One function, its phases lane loops written out in its body and calling the scalar laws: each loop is
    optimised (and vectorised) once, here, and the branches on the structure (``ctrl``, ``der``, the same for
    every lane of a block) stand outside the loops. The block's lanes share the step h, and ``T`` holds h A
    and h B (``step_table``): the products ``rk6_step`` forms as ``h * A[i, j]``, so the same bits."""
    nl = LB
    HB = np.zeros(hlen * LB)
    BUF = np.empty(CH * NIN * LB)
    D0 = np.zeros((1, 6))  # no input or load terms: the block kernel does not take lanes that have them
    mfc = ctrl == kn.CTRL_MFC
    for b in range(b0, b1):
        dead = False  # every lane of the block has diverged
        HB[:] = 0.0
        pb, w, w1, w2 = PB[b], W[b], W1[b], W2[b]
        pos = 0
        g0 = pb[B_GROUP * LB]
        z0 = pb[B_NOISE * LB]
        uniform = True  # every lane reads the same inputs (a sweep over gains, not over references)
        for ln in range(nl):
            uniform = uniform and pb[B_GROUP * LB + ln] == g0 and pb[B_NOISE * LB + ln] == z0
        for c0 in range(0, n, CH):
            m = min(CH, n - c0)
            # the inputs of this chunk's samples for every lane, by the lane's group and noise row (each value
            # stored to every lane where they all read the same: a loop that vectorises, where a gather is scalar)
            for j in range(m):
                i = c0 + j
                o = j * NIN * LB
                if uniform:
                    g, z = int(g0), int(z0)
                    r, dr, ddr = REF[g, 0, i], REF[g, 1, i], REF[g, 2, i]
                    d0, d1, d2, nz = DOUT[g, 0, i], DOUT[g, 1, i], DOUT[g, 2, i], NOISE[z, i]
                    for ln in range(nl):
                        BUF[o + I_R * LB + ln] = r
                        BUF[o + I_DR * LB + ln] = dr
                        BUF[o + I_DDR * LB + ln] = ddr
                        BUF[o + I_D0 * LB + ln] = d0
                        BUF[o + I_NZ * LB + ln] = nz
                        BUF[o + I_D1 * LB + ln] = d1
                        BUF[o + I_D2 * LB + ln] = d2
                else:
                    for ln in range(nl):
                        g = int(pb[B_GROUP * LB + ln])
                        BUF[o + I_R * LB + ln] = REF[g, 0, i]
                        BUF[o + I_DR * LB + ln] = REF[g, 1, i]
                        BUF[o + I_DDR * LB + ln] = REF[g, 2, i]
                        BUF[o + I_D0 * LB + ln] = DOUT[g, 0, i]
                        BUF[o + I_NZ * LB + ln] = NOISE[int(pb[B_NOISE * LB + ln]), i]
                        BUF[o + I_D1 * LB + ln] = DOUT[g, 1, i]
                        BUF[o + I_D2 * LB + ln] = DOUT[g, 2, i]
            for j in range(m):
                k = c0 + j
                o = j * NIN * LB
                # measure
                for ln in range(nl):
                    q = pb[B_OUTG * LB + ln] * w[W_QM * LB + ln]
                    y = lw.measure(q, BUF[o + I_D0 * LB + ln], BUF[o + I_NZ * LB + ln], pb[B_QUANT * LB + ln])
                    w[W_Q * LB + ln] = q
                    w[W_Y * LB + ln] = y
                    HB[pos * LB + ln] = y
                # control
                if ctrl == kn.CTRL_ADRC:
                    for ln in range(nl):
                        alive = w[W_ALIVE * LB + ln] == 1.0
                        y = w[W_Y * LB + ln]
                        xo = W_XH * LB + ln
                        lcb = B_LC * LB + ln
                        gu = B_GAM * LB + ln
                        lpb = B_LP * LB + ln
                        ph = B_PHI * LB + ln
                        x = (w[xo], w[xo + LB], w[xo + 2 * LB], w[xo + 3 * LB], w[xo + 4 * LB])
                        lc = (pb[lcb], pb[lcb + LB], pb[lcb + 2 * LB], pb[lcb + 3 * LB], pb[lcb + 4 * LB])
                        gam = (pb[gu], pb[gu + LB], pb[gu + 2 * LB], pb[gu + 3 * LB], pb[gu + 4 * LB])
                        lp = (pb[lpb], pb[lpb + LB], pb[lpb + 2 * LB], pb[lpb + 3 * LB], pb[lpb + 4 * LB])
                        F = (pb[ph], pb[ph + LB], pb[ph + 2 * LB], pb[ph + 3 * LB], pb[ph + 4 * LB], pb[ph + 5 * LB],
                             pb[ph + 6 * LB], pb[ph + 7 * LB], pb[ph + 8 * LB], pb[ph + 9 * LB], pb[ph + 10 * LB],
                             pb[ph + 11 * LB], pb[ph + 12 * LB], pb[ph + 13 * LB], pb[ph + 14 * LB],
                             pb[ph + 15 * LB], pb[ph + 16 * LB], pb[ph + 17 * LB], pb[ph + 18 * LB],
                             pb[ph + 19 * LB], pb[ph + 20 * LB], pb[ph + 21 * LB], pb[ph + 22 * LB],
                             pb[ph + 23 * LB], pb[ph + 24 * LB])
                        kd = pb[B_KD * LB + ln]
                        u_cmd = lw.adrc_law(y, BUF[o + I_R * LB + ln], BUF[o + I_DR * LB + ln],
                                            BUF[o + I_DDR * LB + ln], x[0], x[1], x[2], pb[B_KP * LB + ln], kd,
                                            kd * lc[1] + lc[2], pb[B_INVBH * LB + ln])
                        x = lw.eso_correct(y, x, lc)
                        u, _saturated = lw.saturate(u_cmd, pb[B_UMAX * LB + ln])
                        n0, n1, n2, n3, n4 = lw.eso_predict(u, y, x, gam, lp, F)
                        w[xo] = n0 if alive else w[xo]
                        w[xo + LB] = n1 if alive else w[xo + LB]
                        w[xo + 2 * LB] = n2 if alive else w[xo + 2 * LB]
                        w[xo + 3 * LB] = n3 if alive else w[xo + 3 * LB]
                        w[xo + 4 * LB] = n4 if alive else w[xo + 4 * LB]
                        w[W_U * LB + ln] = u
                        w[W_UCMD * LB + ln] = u_cmd
                else:
                    # y' and y'' by the block's estimator, into W_DY and W_DDY
                    if der == kn.DER_EXACT:
                        for ln in range(nl):
                            dy, ddy = lw.exact_derivatives(w[W_QM * LB + ln], w[W_DQM * LB + ln],
                                                           w[W_UPREV * LB + ln], 0.0, _cst(pb, ln),
                                                           pb[B_OUTG * LB + ln], BUF[o + I_D1 * LB + ln],
                                                           BUF[o + I_D2 * LB + ln])
                            w[W_DY * LB + ln] = dy
                            w[W_DDY * LB + ln] = ddy
                    elif der == kn.DER_DIFF:
                        p1 = pos - 1 if pos >= 1 else pos - 1 + hlen
                        p2 = pos - 2 if pos >= 2 else pos - 2 + hlen
                        for ln in range(nl):
                            ts = pb[B_TS * LB + ln]
                            dy, ddy = lw.difference_derivatives(w[W_Y * LB + ln], HB[p1 * LB + ln], HB[p2 * LB + ln],
                                                                1.0 / ts, 1.0 / (ts * ts))
                            w[W_DY * LB + ln] = dy
                            w[W_DDY * LB + ln] = ddy
                    else:  # the algebraic window's sums, oldest sample first (lane loop innermost)
                        for ln in range(nl):
                            w[W_DY * LB + ln] = 0.0
                            w[W_DDY * LB + ln] = 0.0
                        first = pos - (win - 1)
                        first = first + hlen if first < 0 else first
                        for jw in range(win):
                            idx = first + jw
                            idx = idx if idx < hlen else idx - hlen
                            for ln in range(nl):
                                w[W_DY * LB + ln] += w1[jw * LB + ln] * HB[idx * LB + ln]
                                w[W_DDY * LB + ln] += w2[jw * LB + ln] * HB[idx * LB + ln]
                    # MFC eqs. (24)/(17) or PID, saturation, anti-windup
                    for ln in range(nl):
                        alive = w[W_ALIVE * LB + ln] == 1.0
                        e = BUF[o + I_R * LB + ln] - w[W_Y * LB + ln]
                        dr = BUF[o + I_DR * LB + ln]
                        ddr = BUF[o + I_DDR * LB + ln]
                        dy = w[W_DY * LB + ln]
                        kp = pb[B_KP * LB + ln]
                        kd = pb[B_KD * LB + ln]
                        inv_bh = pb[B_INVBH * LB + ln]
                        integ = w[W_INT * LB + ln]
                        u_mfc, _d_hat = lw.mfc_law(e, dr, ddr, dy, w[W_DDY * LB + ln], w[W_UPREV * LB + ln], kp, kd,
                                                   pb[B_BH * LB + ln], inv_bh)
                        u_cmd = u_mfc if mfc else lw.pid_law(e, dr, ddr, dy, integ, kp, kd, inv_bh)
                        u, saturated = lw.saturate(u_cmd, pb[B_UMAX * LB + ln])
                        grown = lw.pid_integral(integ, pb[B_KINT * LB + ln], e, pb[B_TS * LB + ln], saturated, u_cmd)
                        w[W_INT * LB + ln] = grown if (alive and not mfc) else integ
                        w[W_U * LB + ln] = u
                        w[W_UCMD * LB + ln] = u_cmd
                # score (``_laws.score``), only while the lane is alive
                for ln in range(nl):
                    alive = w[W_ALIVE * LB + ln] == 1.0
                    r = BUF[o + I_R * LB + ln]
                    u = w[W_U * LB + ln]
                    u_prev = w[W_UPREV * LB + ln]
                    ts = pb[B_TS * LB + ln]
                    t = k * ts
                    a = W_ACC * LB + ln
                    acc = (w[a], w[a + LB], w[a + 2 * LB], w[a + 3 * LB], w[a + 4 * LB], w[a + 5 * LB],
                           w[a + 6 * LB], w[a + 7 * LB], w[a + 8 * LB], w[a + 9 * LB])
                    new = lw.score(acc, r - w[W_Y * LB + ln], r - w[W_Q * LB + ln], u, u_prev, t, ts,
                                   t >= pb[B_SETTLE * LB + ln], k == 0, u != w[W_UCMD * LB + ln])
                    w[a] = new[0] if alive else acc[0]
                    w[a + LB] = new[1] if alive else acc[1]
                    w[a + 2 * LB] = new[2] if alive else acc[2]
                    w[a + 3 * LB] = new[3] if alive else acc[3]
                    w[a + 4 * LB] = new[4] if alive else acc[4]
                    w[a + 5 * LB] = new[5] if alive else acc[5]
                    w[a + 6 * LB] = new[6] if alive else acc[6]
                    w[a + 7 * LB] = new[7] if alive else acc[7]
                    w[a + 8 * LB] = new[8] if alive else acc[8]
                    w[a + 9 * LB] = new[9] if alive else acc[9]
                    w[W_UPREV * LB + ln] = u if alive else u_prev
                pos = pos + 1 if pos + 1 < hlen else 0
                # step the plant over the sample's interval (``nsub`` steps, u held)
                for _sub in range(nsub):
                    for ln in range(nl):
                        alive = w[W_ALIVE * LB + ln] == 1.0
                        qm0 = w[W_QM * LB + ln]
                        dqm0 = w[W_DQM * LB + ln]
                        en0 = w[W_EN * LB + ln]
                        qm, dqm, en, _a0, _sc = lw.rk6_step(qm0, dqm0, en0, w[W_U * LB + ln], 0.0, 1.0, T, D0, 0,
                                                            _cst(pb, ln), False, (0.0, 1.0))
                        w[W_QM * LB + ln] = qm if alive else qm0
                        w[W_DQM * LB + ln] = dqm if alive else dqm0
                        w[W_EN * LB + ln] = en if alive else en0
                # freeze the lanes that went non-finite at sample k (the ESO's padding rows masked off)
                n_alive = 0
                for ln in range(nl):
                    alive = w[W_ALIVE * LB + ln] == 1.0
                    probe = w[W_QM * LB + ln] * 0.0 + w[W_DQM * LB + ln] * 0.0 + w[W_UCMD * LB + ln] * 0.0
                    x0 = w[W_XH * LB + ln] * 0.0
                    x1 = w[(W_XH + 1) * LB + ln] * 0.0
                    x2 = w[(W_XH + 2) * LB + ln] * 0.0
                    x3 = w[(W_XH + 3) * LB + ln] * 0.0
                    x4 = w[(W_XH + 4) * LB + ln] * 0.0
                    probe += x0 if pb[B_MASK * LB + ln] == 1.0 else 0.0
                    probe += x1 if pb[(B_MASK + 1) * LB + ln] == 1.0 else 0.0
                    probe += x2 if pb[(B_MASK + 2) * LB + ln] == 1.0 else 0.0
                    probe += x3 if pb[(B_MASK + 3) * LB + ln] == 1.0 else 0.0
                    probe += x4 if pb[(B_MASK + 4) * LB + ln] == 1.0 else 0.0
                    bad = alive and probe != 0.0
                    divk = w[W_DIVK * LB + ln]
                    w[W_DIVK * LB + ln] = k if bad else divk
                    w[W_ALIVE * LB + ln] = 1.0 if (alive and not bad) else 0.0
                    n_alive += 1 if (alive and not bad) else 0
                if n_alive == 0:
                    dead = True
                    break
            if dead:
                break
    return 0


def block_keys(P: np.ndarray) -> list[tuple[int, int, int, int, int, float] | None]:
    """What each lane (a row of the lane kernel's parameters P) must share with the others of its block, or
    None if the block kernel does not run it (tanh friction; disturbances at the input or the load). Read
    from P's columns at once: a batch asks for thousands."""
    ctrl = P[:, kn.P_CTRL].astype(np.int64)
    der = np.where(ctrl == kn.CTRL_ADRC, -1, P[:, kn.P_DERIV].astype(np.int64))
    win = np.where(der == kn.DER_ALG, P[:, kn.P_WIN].astype(np.int64), 0)
    nsub = P[:, kn.P_SUB].astype(np.int64)
    h = P[:, kn.P_TS] / nsub  # as the lane kernel's ts / nsub
    taken = ((P[:, kn.P_FRIC] == 0.0) & (P[:, kn.P_NDIST] == 0.0)).tolist()
    keys = zip(P[:, kn.P_TAB].astype(np.int64).tolist(), nsub.tolist(), ctrl.tolist(), der.tolist(), win.tolist(),
               h.tolist(), strict=True)
    return [key if ok else None for key, ok in zip(keys, taken, strict=True)]


def pack(idx: np.ndarray, P: np.ndarray, PHI: np.ndarray, GAM: np.ndarray, LP: np.ndarray,
         LC: np.ndarray, W1: np.ndarray, W2: np.ndarray, X: np.ndarray, ACC: np.ndarray, win: int,
         noise_zero_row: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The block kernel's arrays for the lanes ``idx`` of the lane kernel's arrays (padded with copies of the
    last lane to a multiple of LB), each block's rows flat: PB (blocks, NPB LB), W (blocks, NW LB), W1 and W2
    (blocks, win LB)."""
    n_blocks = -(-len(idx) // LB)
    full = np.concatenate([idx, np.full(n_blocks * LB - len(idx), idx[-1])])
    p = P[full]
    pb = np.zeros((len(full), NPB))
    for row, col in ((B_TS, kn.P_TS), (B_OUTG, kn.P_OUTG), (B_UMAX, kn.P_UMAX), (B_QUANT, kn.P_QUANT),
                     (B_KP, kn.P_KP), (B_KD, kn.P_KD), (B_KINT, kn.P_KINT), (B_BH, kn.P_B),
                     (B_SETTLE, kn.P_SETTLE), (B_GROUP, kn.P_GROUP), (B_NOISE, kn.P_NOISE), (B_ETA, kn.P_ETA)):
        pb[:, row] = p[:, col]
    pb[:, B_H] = p[:, kn.P_TS] / p[:, kn.P_SUB]
    pb[:, B_INVBH] = 1.0 / p[:, kn.P_B]  # as the lane kernel's 1.0 / b_hat
    pb[:, B_NOISE] = np.where(p[:, kn.P_NOISE] < 0, noise_zero_row, p[:, kn.P_NOISE])
    for row, col in ((B_EMFKE, lw.C_EMFKE), (B_INVR, lw.C_INVR), (B_KV, lw.C_KV), (B_BETA, lw.C_BETA),
                     (B_GAMMA, lw.C_GAMMA), (B_DELTA, lw.C_DELTA)):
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
    def rows(a: np.ndarray) -> np.ndarray:  # (lanes, rows) -> (blocks, rows * LB), row by row
        return np.ascontiguousarray(a.reshape(*blocks, a.shape[1]).transpose(0, 2, 1)).reshape(n_blocks, -1)

    return rows(pb), rows(w), rows(W1[full, :win]), rows(W2[full, :win])  # the window only: W1 is (lanes, 1001)


def unpack(idx: np.ndarray, wb: np.ndarray, X: np.ndarray, ACC: np.ndarray, STATUS: np.ndarray) -> None:
    """Write the block kernel's final state of the lanes ``idx`` back into the lane kernel's arrays."""
    w = wb.reshape(wb.shape[0], NW, LB).transpose(0, 2, 1).reshape(-1, NW)[: len(idx)]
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
    """The Butcher tables flat, as ``lw.rk6_step`` reads them: (solvers, 48), A padded to 6 x 6 row by row, then
    B, then C."""
    T = np.zeros((TA.shape[0], 8, 6))
    T[:, :6, :] = TA
    T[:, 6, :] = TB
    T[:, 7, :] = TC
    return T.reshape(TA.shape[0], 48)


def step_table(flat: np.ndarray, h: float) -> tuple[float, ...]:
    """One flat table with A and B times the step h (C as it is), as the block kernel's ``_laws.rk6_step`` takes it."""
    return tuple(h * float(v) for v in flat[:42]) + tuple(float(v) for v in flat[42:])
