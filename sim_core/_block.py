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
from numba import njit, prange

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
# each point cost a factor of 2-10 where it was missed):
# - one straight body: no calls (an inlined helper that takes arrays leaves reference counting in the loop),
#   no inner loops (small ones written out: a loop over the ESO's rows turned every access into a gather),
#   branches as selects, loads hoisted out of the ternaries;
# - rows of a few flat arrays at offsets that differ by multiples of LB, so that it can prove them apart;
# - no gathers: the inputs (reference, output disturbance, noise) are gathered by lane group into BUF a
#   chunk at a time beforehand, because a gather inside the loop leaves it unable to bound what it reads.
# The plant's loop is bound by arithmetic then, which is why ``_simd`` lets it use 512-bit vectors.


@njit(cache=True, forceinline=True)
def _cst(PB, ln):  # type: ignore[no-untyped-def]
    """Lane ln's plant constants in ``_laws.C_*`` order: exact-sign friction and no input/load terms as literals,
    so that the lane kernel's branches on them fold away."""
    return (PB[B_EMFKE * LB + ln], PB[B_INVR * LB + ln], 0.0, 1.0, PB[B_ETA * LB + ln], PB[B_KV * LB + ln], 0.0,
            PB[B_BETA * LB + ln], PB[B_GAMMA * LB + ln], PB[B_DELTA * LB + ln])


@njit(cache=True, forceinline=True)
def _gather(i0, m, nl, PB, REF, DOUT, NOISE, BUF):  # type: ignore[no-untyped-def]
    """The inputs of samples i0 .. i0 + m - 1 for every lane, by the lane's group and noise row."""
    for j in range(m):
        i = i0 + j
        for ln in range(nl):
            g = int(PB[B_GROUP * LB + ln])
            o = j * NIN * LB + ln
            BUF[o + I_R * LB] = REF[g, 0, i]
            BUF[o + I_DR * LB] = REF[g, 1, i]
            BUF[o + I_DDR * LB] = REF[g, 2, i]
            BUF[o + I_D0 * LB] = DOUT[g, 0, i]
            BUF[o + I_NZ * LB] = NOISE[int(PB[B_NOISE * LB + ln]), i]
            BUF[o + I_D1 * LB] = DOUT[g, 1, i]
            BUF[o + I_D2 * LB] = DOUT[g, 2, i]


@njit(cache=True, forceinline=True)
def _spread(i0, m, nl, g, z, REF, DOUT, NOISE, BUF):  # type: ignore[no-untyped-def]
    """``_gather`` for a block whose lanes all read group g and noise row z: each value stored to every lane
    (a loop LLVM vectorises, where the gather by lane is scalar)."""
    for j in range(m):
        i = i0 + j
        o = j * NIN * LB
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


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _measure(nl, PB, BUF, j, W, HB, pos):  # type: ignore[no-untyped-def]
    """y = q + output disturbance + noise, quantised (``_laws.measure``), into W and the history."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        q = PB[B_OUTG * LB + ln] * W[W_QM * LB + ln]
        y = lw.measure(q, BUF[o + I_D0 * LB], BUF[o + I_NZ * LB], PB[B_QUANT * LB + ln])
        W[W_Q * LB + ln] = q
        W[W_Y * LB + ln] = y
        HB[pos * LB + ln] = y


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _score(nl, PB, BUF, j, k, W):  # type: ignore[no-untyped-def]
    """The metric accumulators at sample k (``_laws.score``), only while the lane is alive. A loop of its
    own, so that each lane loop stays one straight body the vectoriser can widen."""
    for ln in range(nl):
        alive = W[W_ALIVE * LB + ln] == 1.0
        r = BUF[j * NIN * LB + ln + I_R * LB]
        u = W[W_U * LB + ln]
        u_prev = W[W_UPREV * LB + ln]
        ts = PB[B_TS * LB + ln]
        t = k * ts
        a = W_ACC * LB + ln
        acc = (W[a], W[a + LB], W[a + 2 * LB], W[a + 3 * LB], W[a + 4 * LB], W[a + 5 * LB], W[a + 6 * LB],
               W[a + 7 * LB], W[a + 8 * LB], W[a + 9 * LB])
        new = lw.score(acc, r - W[W_Y * LB + ln], r - W[W_Q * LB + ln], u, u_prev, t, ts,
                       t >= PB[B_SETTLE * LB + ln], k == 0, u != W[W_UCMD * LB + ln])
        W[a] = new[0] if alive else acc[0]
        W[a + LB] = new[1] if alive else acc[1]
        W[a + 2 * LB] = new[2] if alive else acc[2]
        W[a + 3 * LB] = new[3] if alive else acc[3]
        W[a + 4 * LB] = new[4] if alive else acc[4]
        W[a + 5 * LB] = new[5] if alive else acc[5]
        W[a + 6 * LB] = new[6] if alive else acc[6]
        W[a + 7 * LB] = new[7] if alive else acc[7]
        W[a + 8 * LB] = new[8] if alive else acc[8]
        W[a + 9 * LB] = new[9] if alive else acc[9]
        W[W_UPREV * LB + ln] = u if alive else u_prev


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _adrc(nl, PB, BUF, j, k, W):  # type: ignore[no-untyped-def]
    """The ADRC law eqs. (9)/(19), saturation, the observer's correction and prediction (``_laws``)."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        alive = W[W_ALIVE * LB + ln] == 1.0
        y = W[W_Y * LB + ln]
        xo = W_XH * LB + ln
        lcb = B_LC * LB + ln
        gu = B_GAM * LB + ln
        lpb = B_LP * LB + ln
        ph = B_PHI * LB + ln
        x = (W[xo], W[xo + LB], W[xo + 2 * LB], W[xo + 3 * LB], W[xo + 4 * LB])
        lc = (PB[lcb], PB[lcb + LB], PB[lcb + 2 * LB], PB[lcb + 3 * LB], PB[lcb + 4 * LB])
        gam = (PB[gu], PB[gu + LB], PB[gu + 2 * LB], PB[gu + 3 * LB], PB[gu + 4 * LB])
        lp = (PB[lpb], PB[lpb + LB], PB[lpb + 2 * LB], PB[lpb + 3 * LB], PB[lpb + 4 * LB])
        F = (PB[ph + 0 * LB], PB[ph + 1 * LB], PB[ph + 2 * LB], PB[ph + 3 * LB], PB[ph + 4 * LB], PB[ph + 5 * LB],
             PB[ph + 6 * LB], PB[ph + 7 * LB], PB[ph + 8 * LB], PB[ph + 9 * LB], PB[ph + 10 * LB],
             PB[ph + 11 * LB], PB[ph + 12 * LB], PB[ph + 13 * LB], PB[ph + 14 * LB], PB[ph + 15 * LB],
             PB[ph + 16 * LB], PB[ph + 17 * LB], PB[ph + 18 * LB], PB[ph + 19 * LB], PB[ph + 20 * LB],
             PB[ph + 21 * LB], PB[ph + 22 * LB], PB[ph + 23 * LB], PB[ph + 24 * LB])
        kd = PB[B_KD * LB + ln]
        u_cmd = lw.adrc_law(y, BUF[o + I_R * LB], BUF[o + I_DR * LB], BUF[o + I_DDR * LB], x[0], x[1], x[2],
                            PB[B_KP * LB + ln], kd, kd * lc[1] + lc[2], PB[B_INVBH * LB + ln])
        x = lw.eso_correct(y, x, lc)
        u, _saturated = lw.saturate(u_cmd, PB[B_UMAX * LB + ln])
        n0, n1, n2, n3, n4 = lw.eso_predict(u, y, x, gam, lp, F)
        W[xo + 0 * LB] = n0 if alive else W[xo + 0 * LB]
        W[xo + 1 * LB] = n1 if alive else W[xo + 1 * LB]
        W[xo + 2 * LB] = n2 if alive else W[xo + 2 * LB]
        W[xo + 3 * LB] = n3 if alive else W[xo + 3 * LB]
        W[xo + 4 * LB] = n4 if alive else W[xo + 4 * LB]
        W[W_U * LB + ln] = u
        W[W_UCMD * LB + ln] = u_cmd


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _law(nl, PB, BUF, j, k, W, HB, p1, p2, ctrl, der):  # type: ignore[no-untyped-def]
    """MFC eqs. (24)/(17) or PID (``_laws``), from the derivative estimate ``der`` (a constant where this is
    called, so that the branches on it fold before the vectoriser sees them), saturation, anti-windup."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        alive = W[W_ALIVE * LB + ln] == 1.0
        y = W[W_Y * LB + ln]
        e = BUF[o + I_R * LB] - y
        ts = PB[B_TS * LB + ln]
        u_prev = W[W_UPREV * LB + ln]
        if der == kn.DER_EXACT:
            dy, ddy = lw.exact_derivatives(W[W_QM * LB + ln], W[W_DQM * LB + ln], u_prev, 0.0, _cst(PB, ln),
                                           PB[B_OUTG * LB + ln], BUF[o + I_D1 * LB], BUF[o + I_D2 * LB])
        elif der == kn.DER_DIFF:
            dy, ddy = lw.difference_derivatives(y, HB[p1 * LB + ln], HB[p2 * LB + ln], 1.0 / ts, 1.0 / (ts * ts))
        else:
            dy = W[W_DY * LB + ln]
            ddy = W[W_DDY * LB + ln]
        kp = PB[B_KP * LB + ln]
        kd = PB[B_KD * LB + ln]
        integ = W[W_INT * LB + ln]
        if ctrl == kn.CTRL_MFC:
            u_cmd, _d_hat = lw.mfc_law(e, BUF[o + I_DR * LB], BUF[o + I_DDR * LB], dy, ddy, u_prev, kp, kd,
                                       PB[B_BH * LB + ln], PB[B_INVBH * LB + ln])
        else:
            u_cmd = lw.pid_law(e, BUF[o + I_DR * LB], BUF[o + I_DDR * LB], dy, integ, kp, kd, PB[B_INVBH * LB + ln])
        u, saturated = lw.saturate(u_cmd, PB[B_UMAX * LB + ln])
        grown = lw.pid_integral(integ, PB[B_KINT * LB + ln], e, ts, saturated, u_cmd)
        W[W_INT * LB + ln] = grown if (ctrl == kn.CTRL_PD and alive) else integ
        W[W_U * LB + ln] = u
        W[W_UCMD * LB + ln] = u_cmd


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _window(nl, W1, W2, HB, pos, win, hlen, W):  # type: ignore[no-untyped-def]
    """The algebraic estimator's sums over the last ``win`` samples of y (lane loop innermost)."""
    for ln in range(nl):
        W[W_DY * LB + ln] = 0.0
        W[W_DDY * LB + ln] = 0.0
    first = pos - (win - 1)
    if first < 0:
        first += hlen
    for jw in range(win):
        idx = first + jw
        idx = idx if idx < hlen else idx - hlen
        for ln in range(nl):
            W[W_DY * LB + ln] += W1[jw * LB + ln] * HB[idx * LB + ln]
            W[W_DDY * LB + ln] += W2[jw * LB + ln] * HB[idx * LB + ln]


@njit(cache=True, forceinline=True, fastmath=_FAST)
def _plant(nl, PB, T, D0, nsub, k, W):  # type: ignore[no-untyped-def]
    """Every lane's plant over one sample's interval (``nsub`` steps, the voltage held), then the lanes that
    went non-finite are frozen at sample k. Returns how many lanes are alive. The block's lanes share the step
    h, and ``T`` holds h A and h B (``step_table``): the products ``_laws.rk6_step`` forms as ``h * A[i, j]``, so the
    same bits, without 27 multiplications per lane and step."""
    n_alive = 0
    for sub in range(nsub):
        last = sub == nsub - 1
        for ln in range(nl):
            alive = W[W_ALIVE * LB + ln] == 1.0
            qm0 = W[W_QM * LB + ln]
            dqm0 = W[W_DQM * LB + ln]
            en0 = W[W_EN * LB + ln]
            qm, dqm, en, _a0, _sc = lw.rk6_step(qm0, dqm0, en0, W[W_U * LB + ln], 0.0, 1.0, T, D0, 0,
                                                _cst(PB, ln), False, (0.0, 1.0))
            W[W_QM * LB + ln] = qm if alive else qm0
            W[W_DQM * LB + ln] = dqm if alive else dqm0
            W[W_EN * LB + ln] = en if alive else en0
        for ln in range(nl):
            alive = W[W_ALIVE * LB + ln] == 1.0
            qm = W[W_QM * LB + ln]
            dqm = W[W_DQM * LB + ln]
            # NaN if any state is NaN or infinite, else 0 (the ESO's padding rows masked off)
            probe = qm * 0.0 + dqm * 0.0 + W[W_UCMD * LB + ln] * 0.0
            x0 = W[W_XH * LB + ln] * 0.0
            x1 = W[(W_XH + 1) * LB + ln] * 0.0
            x2 = W[(W_XH + 2) * LB + ln] * 0.0
            x3 = W[(W_XH + 3) * LB + ln] * 0.0
            x4 = W[(W_XH + 4) * LB + ln] * 0.0
            probe += x0 if PB[B_MASK * LB + ln] == 1.0 else 0.0
            probe += x1 if PB[(B_MASK + 1) * LB + ln] == 1.0 else 0.0
            probe += x2 if PB[(B_MASK + 2) * LB + ln] == 1.0 else 0.0
            probe += x3 if PB[(B_MASK + 3) * LB + ln] == 1.0 else 0.0
            probe += x4 if PB[(B_MASK + 4) * LB + ln] == 1.0 else 0.0
            bad = last and alive and probe != 0.0
            divk = W[W_DIVK * LB + ln]
            W[W_DIVK * LB + ln] = k if bad else divk
            W[W_ALIVE * LB + ln] = 1.0 if (alive and not bad) else 0.0
            n_alive += 1 if (last and alive and not bad) else 0
    return n_alive


@njit(cache=True, fastmath=_FAST, error_model="numpy")
def _block(k0, n, nl, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, HB, BUF):  # type: ignore[no-untyped-def]  # noqa: E501
    """Samples k0 .. k0 + n - 1 of one block (``nl`` = LB lanes, a run-time value on purpose: with a
    compile-time trip count LLVM unrolls the small lane loops instead of vectorising them)."""
    hlen = HB.shape[0] // LB
    D0 = np.zeros((1, 6))  # no input or load terms: the block kernel does not take lanes that have them
    pos = 0
    g0 = PB[B_GROUP * LB]
    z0 = PB[B_NOISE * LB]
    uniform = True  # every lane reads the same inputs (a sweep over gains, not over references)
    for ln in range(nl):
        uniform = uniform and PB[B_GROUP * LB + ln] == g0 and PB[B_NOISE * LB + ln] == z0
    for c0 in range(0, n, CH):
        m = min(CH, n - c0)
        if uniform:
            _spread(c0, m, nl, int(g0), int(z0), REF, DOUT, NOISE, BUF)
        else:
            _gather(c0, m, nl, PB, REF, DOUT, NOISE, BUF)
        for j in range(m):
            k = k0 + c0 + j
            _measure(nl, PB, BUF, j, W, HB, pos)
            p1 = pos - 1 if pos >= 1 else pos - 1 + hlen
            p2 = pos - 2 if pos >= 2 else pos - 2 + hlen
            if ctrl == kn.CTRL_ADRC:
                _adrc(nl, PB, BUF, j, k, W)
            elif der == kn.DER_EXACT:
                _law(nl, PB, BUF, j, k, W, HB, p1, p2, ctrl, kn.DER_EXACT)
            elif der == kn.DER_DIFF:
                _law(nl, PB, BUF, j, k, W, HB, p1, p2, ctrl, kn.DER_DIFF)
            else:
                _window(nl, W1, W2, HB, pos, win, hlen, W)
                _law(nl, PB, BUF, j, k, W, HB, p1, p2, ctrl, kn.DER_ALG)
            _score(nl, PB, BUF, j, k, W)
            pos = pos + 1 if pos + 1 < hlen else 0
            if _plant(nl, PB, T, D0, nsub, k, W) == 0:
                return pos
    return pos


@njit(cache=True)
def run_blocks_serial(n, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, hlen):  # type: ignore[no-untyped-def]  # noqa: E501
    """Every block (first axis of PB, W1, W2, W) over samples 0 .. n - 1, one after the other."""
    HB = np.zeros(hlen * LB)
    BUF = np.empty(CH * NIN * LB)
    for b in range(PB.shape[0]):
        HB[:] = 0.0
        _block(0, n, LB, ctrl, der, win, nsub, T, PB[b], REF, DOUT, NOISE, W1[b], W2[b], W[b], HB, BUF)
    return 0


# a separate function, not a second decoration of one (numba's cache is keyed by the function)
@njit(cache=True, parallel=True)
def run_blocks(n, ctrl, der, win, nsub, T, PB, REF, DOUT, NOISE, W1, W2, W, hlen):  # type: ignore[no-untyped-def]
    """Every block over samples 0 .. n - 1, blocks spread over the cores."""
    for b in prange(PB.shape[0]):
        HB = np.zeros(hlen * LB)
        BUF = np.empty(CH * NIN * LB)
        _block(0, n, LB, ctrl, der, win, nsub, T, PB[b], REF, DOUT, NOISE, W1[b], W2[b], W[b], HB, BUF)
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
