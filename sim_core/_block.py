"""The batch twin of the lane kernel: blocks of lanes of the same structure, the lanes of a block in SIMD.

``_kernel._lane`` runs one lane at a time: its sample loop is a chain of dependent operations, so a core
spends most of its time waiting for results (which is why the lane kernel gets its stage sines by adding
angles, ``_kernel.shifted``, a short chain). Here a block of ``LB``
lanes that share everything structural (Butcher table, sub-steps, controller kind, derivative estimator
and window, horizon) advances sample by sample together, each step a loop over the block's lanes that LLVM
vectorises: the lanes' state lives in the rows of one flat array ``W[row * LB + lane]``, parameters in
``PB[row * LB + lane]``, the sine is a full branch-free polynomial at every stage (``_kernel.sin``: bound by
throughput, the blocks gain nothing from adding angles), branches are selects, every Butcher table runs padded
to six stages (zero rows add nothing) through the lane kernel's own ``_rk6``, and the sums run in the lane
kernel's order. A lane that goes non-finite is frozen where the lane kernel would have stopped it. The results
agree with the lane kernel's to rounding (about 1e-15 relative; more where a loop near instability amplifies
it), and do not depend on which other lanes share the block. Lanes with tanh friction or with disturbances
at the input or the load run in the lane kernel.

Only for one-shot batches without signals (sweeps, ``simulate_many``): no signals are recorded and the
y history is not written back. ``tests/sim_core/test_block.py`` holds it equal to the lane kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from . import _kernel as kn

LB = 32  # lanes per block: four AVX-512 registers of doubles, eight of AVX2
NOBS = 5  # ESO states, padded
CH = 64  # samples per chunk of gathered inputs

_FAST = kn._FAST

# parameter rows: PB[row * LB + lane]
(B_TS, B_H, B_OUTG, B_UMAX, B_QUANT, B_KP, B_KD, B_KINT, B_BH, B_SETTLE, B_GROUP, B_NOISE, B_EMFKE, B_INVR,
 B_ETA, B_KV, B_BETA, B_GAMMA, B_DELTA) = range(19)
B_PHI = 19  # 25 rows: PHI[j, m] at B_PHI + 5 j + m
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

_NO_TERMS = np.zeros((1, 6))


# What LLVM's loop vectoriser needs to run a lane loop in SIMD (checked with -pass-remarks=loop-vectorize;
# each point cost a factor of 2-10 where it was missed):
# - one straight body: no calls (an inlined helper that takes arrays leaves reference counting in the loop),
#   no inner loops (small ones written out: a loop over the ESO's rows turned every access into a gather),
#   branches as selects, loads hoisted out of the ternaries;
# - rows of a few flat arrays at offsets that differ by multiples of LB, so that it can prove them apart;
# - no gathers: the inputs (reference, output disturbance, noise) are gathered by lane group into BUF a
#   chunk at a time beforehand, because a gather inside the loop leaves it unable to bound what it reads.
# The plant's loop is bound by arithmetic then, which is why ``_simd`` lets it use 512-bit vectors.


@njit(cache=True, inline="always")
def _cst(PB, ln):  # type: ignore[no-untyped-def]
    """Lane ln's plant constants in ``kn.C_*`` order: exact-sign friction and no input/load terms as literals,
    so that the lane kernel's branches on them fold away."""
    return (PB[B_EMFKE * LB + ln], PB[B_INVR * LB + ln], 0.0, 1.0, PB[B_ETA * LB + ln], PB[B_KV * LB + ln], 0.0,
            PB[B_BETA * LB + ln], PB[B_GAMMA * LB + ln], PB[B_DELTA * LB + ln])


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always", fastmath=_FAST)
def _measure(nl, PB, BUF, j, W, HB, pos):  # type: ignore[no-untyped-def]
    """y = q + output disturbance + noise, quantised, into W and the history."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        q = PB[B_OUTG * LB + ln] * W[W_QM * LB + ln]
        y = q + BUF[o + I_D0 * LB] + BUF[o + I_NZ * LB]
        qu = PB[B_QUANT * LB + ln]
        y = qu * np.floor(y / qu + 0.5) if qu > 0.0 else y
        W[W_Q * LB + ln] = q
        W[W_Y * LB + ln] = y
        HB[pos * LB + ln] = y


@njit(cache=True, inline="always", fastmath=_FAST)
def _score(nl, PB, BUF, j, k, W):  # type: ignore[no-untyped-def]
    """``_lane``'s metric accumulators at sample k (left Riemann sums), only while the lane is alive. A loop
    of its own: a helper taking arrays inside a lane loop leaves reference counting in it, which stops the
    vectoriser."""
    for ln in range(nl):
        alive = W[W_ALIVE * LB + ln] == 1.0
        r = BUF[j * NIN * LB + ln + I_R * LB]
        e = r - W[W_Y * LB + ln]
        u = W[W_U * LB + ln]
        u_cmd = W[W_UCMD * LB + ln]
        u_prev = W[W_UPREV * LB + ln]
        ts = PB[B_TS * LB + ln]
        t = k * ts
        ae = abs(e)
        aet = abs(r - W[W_Q * LB + ln])
        a = W_ACC * LB + ln
        maxe = W[a + kn.A_MAXE * LB]
        maxe_t = W[a + kn.A_MAXE_T * LB]
        W[a + kn.A_IAE * LB] += ae * ts if alive else 0.0
        W[a + kn.A_IAE_T * LB] += aet * ts if alive else 0.0
        W[a + kn.A_ISE * LB] += u * u * ts if alive else 0.0
        W[a + kn.A_ITAE * LB] += t * ae * ts if alive else 0.0
        W[a + kn.A_ISE_E * LB] += e * e * ts if alive else 0.0
        late = alive and t >= PB[B_SETTLE * LB + ln]
        W[a + kn.A_MAXE * LB] = max(maxe, ae) if late else maxe
        W[a + kn.A_MAXE_T * LB] = max(maxe_t, aet) if late else maxe_t
        W[a + kn.A_TV * LB] += abs(u - u_prev) if (alive and k > 0) else 0.0
        W[a + kn.A_NSAT * LB] += 1.0 if (alive and u != u_cmd) else 0.0
        W[a + kn.A_N * LB] += 1.0 if alive else 0.0
        W[W_UPREV * LB + ln] = u if alive else u_prev


@njit(cache=True, inline="always", fastmath=_FAST)
def _adrc(nl, PB, BUF, j, k, W):  # type: ignore[no-untyped-def]
    """Observer correction, control law eqs. (9)/(19), saturation, observer prediction."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        alive = W[W_ALIVE * LB + ln] == 1.0
        y = W[W_Y * LB + ln]
        r = BUF[o + I_R * LB]
        e = r - y
        xo = W_XH * LB + ln
        lc = B_LC * LB + ln
        innov = y - W[xo]
        x0 = W[xo] + PB[lc] * innov
        x1 = W[xo + LB] + PB[lc + LB] * innov
        x2 = W[xo + 2 * LB] + PB[lc + 2 * LB] * innov
        x3 = W[xo + 3 * LB] + PB[lc + 3 * LB] * innov
        x4 = W[xo + 4 * LB] + PB[lc + 4 * LB] * innov
        u_cmd = (BUF[o + I_DDR * LB] + PB[B_KP * LB + ln] * e + PB[B_KD * LB + ln] * (BUF[o + I_DR * LB] - x1)
                 - x2) / PB[B_BH * LB + ln]
        umax = PB[B_UMAX * LB + ln]
        u = min(max(u_cmd, -umax), umax)
        innov = y - x0
        gu = B_GAM * LB + ln
        lp = B_LP * LB + ln
        ph = B_PHI * LB + ln
        n0 = PB[gu + 0 * LB] * u + PB[lp + 0 * LB] * innov + PB[ph + 0 * LB] * x0 + PB[ph + 1 * LB] * x1 \
            + PB[ph + 2 * LB] * x2 + PB[ph + 3 * LB] * x3 + PB[ph + 4 * LB] * x4
        n1 = PB[gu + 1 * LB] * u + PB[lp + 1 * LB] * innov + PB[ph + 5 * LB] * x0 + PB[ph + 6 * LB] * x1 \
            + PB[ph + 7 * LB] * x2 + PB[ph + 8 * LB] * x3 + PB[ph + 9 * LB] * x4
        n2 = PB[gu + 2 * LB] * u + PB[lp + 2 * LB] * innov + PB[ph + 10 * LB] * x0 + PB[ph + 11 * LB] * x1 \
            + PB[ph + 12 * LB] * x2 + PB[ph + 13 * LB] * x3 + PB[ph + 14 * LB] * x4
        n3 = PB[gu + 3 * LB] * u + PB[lp + 3 * LB] * innov + PB[ph + 15 * LB] * x0 + PB[ph + 16 * LB] * x1 \
            + PB[ph + 17 * LB] * x2 + PB[ph + 18 * LB] * x3 + PB[ph + 19 * LB] * x4
        n4 = PB[gu + 4 * LB] * u + PB[lp + 4 * LB] * innov + PB[ph + 20 * LB] * x0 + PB[ph + 21 * LB] * x1 \
            + PB[ph + 22 * LB] * x2 + PB[ph + 23 * LB] * x3 + PB[ph + 24 * LB] * x4
        # the new estimate (x_{k+1} = Phi x + Gamma u + L_p (y - x0); padding rows are zero)
        W[xo + 0 * LB] = n0 if alive else W[xo + 0 * LB]
        W[xo + 1 * LB] = n1 if alive else W[xo + 1 * LB]
        W[xo + 2 * LB] = n2 if alive else W[xo + 2 * LB]
        W[xo + 3 * LB] = n3 if alive else W[xo + 3 * LB]
        W[xo + 4 * LB] = n4 if alive else W[xo + 4 * LB]
        W[W_U * LB + ln] = u
        W[W_UCMD * LB + ln] = u_cmd


@njit(cache=True, inline="always", fastmath=_FAST)
def _law(nl, PB, BUF, j, k, W, HB, p1, p2, ctrl, der):  # type: ignore[no-untyped-def]
    """MFC eqs. (24)/(17) or PID, from the derivative estimate ``der`` (a constant where this is inlined, so
    that the branches on it fold before the vectoriser sees them), saturation, anti-windup."""
    for ln in range(nl):
        o = j * NIN * LB + ln
        alive = W[W_ALIVE * LB + ln] == 1.0
        y = W[W_Y * LB + ln]
        r = BUF[o + I_R * LB]
        e = r - y
        ts = PB[B_TS * LB + ln]
        u_prev = W[W_UPREV * LB + ln]
        if der == kn.DER_EXACT:
            outg = PB[B_OUTG * LB + ln]
            dqm = W[W_DQM * LB + ln]
            a_prev, _pw = kn._accel(W[W_QM * LB + ln], dqm, u_prev, 0.0, _cst(PB, ln))
            dy = outg * dqm + BUF[o + I_D1 * LB]
            ddy = outg * a_prev + BUF[o + I_D2 * LB]
        elif der == kn.DER_DIFF:
            y1 = HB[p1 * LB + ln]
            dy = (y - y1) / ts
            ddy = (y - 2.0 * y1 + HB[p2 * LB + ln]) / (ts * ts)
        else:
            dy = W[W_DY * LB + ln]
            ddy = W[W_DDY * LB + ln]
        bh = PB[B_BH * LB + ln]
        ddr = BUF[o + I_DDR * LB]
        pd = PB[B_KP * LB + ln] * e + PB[B_KD * LB + ln] * (BUF[o + I_DR * LB] - dy)
        if ctrl == kn.CTRL_MFC:
            d_hat = ddy - bh * u_prev  # eq. (24)
            u_cmd = (ddr + pd - d_hat) / bh  # eq. (17)
        else:
            u_cmd = (ddr + pd + W[W_INT * LB + ln]) / bh
        umax = PB[B_UMAX * LB + ln]
        u = min(max(u_cmd, -umax), umax)
        saturated = u != u_cmd
        grow = ctrl == kn.CTRL_PD and alive and not (saturated and e * u_cmd > 0.0)
        W[W_INT * LB + ln] += PB[B_KINT * LB + ln] * e * ts if grow else 0.0
        W[W_U * LB + ln] = u
        W[W_UCMD * LB + ln] = u_cmd


@njit(cache=True, inline="always", fastmath=_FAST)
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


@njit(cache=True, inline="always", fastmath=_FAST)
def _plant(nl, PB, T, nsub, k, W):  # type: ignore[no-untyped-def]
    """Every lane's plant over one sample's interval (``nsub`` steps, the voltage held), then the lanes that
    went non-finite are frozen at sample k. Returns how many lanes are alive. The block's lanes share the step
    h, and ``T`` holds h A and h B (``step_table``): the products ``_rk6`` forms as ``h * A[i, j]``, so the
    same bits, without 27 multiplications per lane and step."""
    n_alive = 0
    for sub in range(nsub):
        last = sub == nsub - 1
        for ln in range(nl):
            alive = W[W_ALIVE * LB + ln] == 1.0
            qm0 = W[W_QM * LB + ln]
            dqm0 = W[W_DQM * LB + ln]
            en0 = W[W_EN * LB + ln]
            qm, dqm, en, _a0, _sc = kn._rk6(qm0, dqm0, en0, W[W_U * LB + ln], 0.0, 1.0, T, _NO_TERMS, 0,
                                             _cst(PB, ln))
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
            if _plant(nl, PB, T, nsub, k, W) == 0:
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
    """The Butcher tables flat, as ``kn._rk6`` reads them: (solvers, 48), A padded to 6 x 6 row by row, then
    B, then C."""
    T = np.zeros((TA.shape[0], 8, 6))
    T[:, :6, :] = TA
    T[:, 6, :] = TB
    T[:, 7, :] = TC
    return T.reshape(TA.shape[0], 48)


def step_table(flat: np.ndarray, h: float) -> tuple[float, ...]:
    """One flat table with A and B times the step h (C as it is), as the block kernel's ``_rk6`` takes it."""
    return tuple(h * float(v) for v in flat[:42]) + tuple(float(v) for v in flat[42:])
