"""Scenarios packed into the compiled kernel's arrays (``_kernel``, ``_block``), and many run at once.

``Pack`` fills the kernel's per-lane parameters from validated scenarios, a column at a time; the sample
inputs, initial state and metrics helpers here are shared with ``run.Run`` (one scenario, resumable) and
``readable`` (the plain-Python model). ``simulate_many`` is the batch path: every lane of every scenario in
one parallel kernel call per block.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel

from . import _block as bk
from . import _kernel as kn
from . import _threads, disturbances, references
from .controllers import ADRC, MFC, PD
from .controllers.adrc import N_MAX, discretize_many
from .controllers.derivative import DERIVATIVES, algebraic_weights
from .plant import Plant
from .results import SIGNALS, LaneResult, Result
from .scenario import Scenario
from .solvers import SOLVERS

Array = NDArray[np.float64]

SOLVER_ORDER = ("ode1", "ode2", "ode3", "ode4", "ode5")
_TA = np.zeros((5, 6, 6))
_TB = np.zeros((5, 6))
_TC = np.zeros((5, 6))
for _i, _name in enumerate(SOLVER_ORDER):
    _tab = SOLVERS[_name]
    _s = _tab.stages
    _TA[_i, :_s, :_s] = _tab.A
    _TB[_i, :_s] = _tab.B
    _TC[_i, :_s] = _tab.C

_TFLAT = bk.padded_tables(_TA, _TB, _TC)  # (solvers, 48), zero-padded to six stages, as both kernels read them
NO_NOISE = np.zeros((1, 1))
HIST_LEN = 1001  # y history per lane: room for the longest algebraic window, so it can be retuned live

OUT_COLS = {
    "q": kn.O_Q, "dq": kn.O_DQ, "y": kn.O_Y, "u": kn.O_U, "u_cmd": kn.O_UCMD, "d_hat": kn.O_DHAT,
    "d_true": kn.O_DTRUE, "d_total": kn.O_DTOT, "qm": kn.O_QM, "dqm": kn.O_DQM, "energy": kn.O_E,
    "e": kn.O_ERR, "e_true": kn.O_ERR_T, "q_link": kn.O_QL, "current": kn.O_I,
}


# --------------------------------------------------------------------------------------------- packing


def _plant_params(p: Plant, row: Array) -> None:
    row[kn.P_J] = p.J
    row[kn.P_FC] = p.f_c
    row[kn.P_FV] = p.f_v
    row[kn.P_ETA] = p.eta
    row[kn.P_MGL] = p.M * p.G * p.L
    row[kn.P_KI] = p.k_i
    row[kn.P_KE] = p.k_e
    row[kn.P_R] = p.R
    row[kn.P_EMF] = p.emf_sign
    row[kn.P_FRIC] = 0.0 if p.friction == "sign" else 1.0
    row[kn.P_FEPS] = p.friction_eps
    row[kn.P_OUTG] = p.out_gain
    row[kn.P_UMAX] = math.inf if p.u_max is None else p.u_max
    kn.constants(row)


_PLANT_COLS = np.r_[kn.P_J : kn.P_UMAX + 1, kn.P_CST : kn.NP]  # what _plant_params fills


class Pack:
    """The kernel's per-lane arrays for a list of (scenario, lane name) pairs.

    Filled a column at a time from lists of field values, the ESOs of one structure together
    (``discretize_many``), each distinct plant and algebraic window once: a batch packs thousands of lanes."""

    def __init__(self, items: Sequence[tuple[Scenario, str]], group_of: Sequence[int], noise_of: Sequence[int]):
        n = len(items)
        self.P = P = np.zeros((n, kn.NP))
        self.D = np.zeros((n, 9, 6))
        self.PHI = np.zeros((n, N_MAX, N_MAX))
        self.GAM = np.zeros((n, N_MAX))
        self.LP = np.zeros((n, N_MAX))
        self.LC = np.zeros((n, N_MAX))
        self.W1 = np.zeros((n, 1))  # algebraic weights, as wide as the longest window (_fill_derivatives)
        self.W2 = np.zeros((n, 1))
        self._plants: dict[tuple[Any, ...], int] = {}  # by a plant's field values: its row in _plant_cols
        scs = [sc for sc, _ in items]
        lanes = [sc.lanes[name] for sc, name in items]
        ts = [sc.ts for sc in scs]
        P[:, kn.P_TS] = ts
        P[:, kn.P_SUB] = [sc.substeps for sc in scs]
        P[:, kn.P_TAB] = [_SOLVER_INDEX[sc.solver] for sc in scs]
        P[:, _PLANT_COLS] = self._plant_cols(scs)
        P[:, kn.P_QUANT] = [sc.measurement.quantization for sc in scs]
        P[:, kn.P_KP] = [lane.kp for lane in lanes]
        P[:, kn.P_KD] = [lane.kd for lane in lanes]
        P[:, kn.P_B] = [lane.b_hat for lane in lanes]
        P[:, kn.P_SETTLE] = [sc.settle for sc in scs]
        P[:, kn.P_GROUP] = group_of
        P[:, kn.P_NOISE] = noise_of
        esos: dict[tuple[int, str], list[tuple[int, ADRC]]] = {}  # by n_ext and discretisation
        others: list[tuple[int, MFC | PD]] = []
        for i, lane in enumerate(lanes):
            if isinstance(lane, ADRC):
                esos.setdefault((lane.n_ext, lane.discretization), []).append((i, lane))
            else:
                others.append((i, lane))
        for (_, method), group in esos.items():
            o = group[0][1].order
            idx = np.array([i for i, _ in group])
            Phi, Gamma, Lp, Lc = discretize_many([a.omega for _, a in group], [a.beta_hat for _, a in group], o,
                                                 [ts[i] for i, _ in group], method)
            P[idx, kn.P_CTRL] = kn.CTRL_ADRC
            P[idx, kn.P_NOBS] = o
            self.PHI[idx, :o, :o] = Phi
            self.GAM[idx, :o] = Gamma
            self.LP[idx, :o] = Lp
            self.LC[idx, :o] = Lc
        if others:
            self._fill_derivatives(others, ts)
        for i, sc in enumerate(scs):
            terms = sc.disturbance.plant_terms()
            if terms:
                P[i, kn.P_NDIST] = len(terms)
                self.D[i, : len(terms)] = [disturbances.term_row(term) for term in terms]

    def params(self, idx: NDArray[np.int64] | None = None) -> kn.Params:
        """The lane kernel's parameters of every lane, or of the lanes ``idx`` (contiguous copies)."""
        if idx is None:
            return kn.Params(self.P, _TFLAT, self.D, self.PHI, self.GAM, self.LP, self.LC, self.W1, self.W2)
        c = np.ascontiguousarray
        return kn.Params(c(self.P[idx]), _TFLAT, c(self.D[idx]), c(self.PHI[idx]), c(self.GAM[idx]),
                         c(self.LP[idx]), c(self.LC[idx]), c(self.W1[idx]), c(self.W2[idx]))

    def _plant_cols(self, scs: list[Scenario]) -> Array:
        """Every lane's ``_PLANT_COLS``, each distinct plant's worked out once."""
        rows: list[Array] = []
        of: list[int] = []
        for sc in scs:
            key = tuple(sc.plant.__dict__.values())
            j = self._plants.get(key)
            if j is None:
                j = self._plants[key] = len(rows)
                row = np.zeros(kn.NP)
                _plant_params(sc.plant, row)
                rows.append(row[_PLANT_COLS])
            of.append(j)
        return np.array(rows)[of]

    def _fill_derivatives(self, lanes: list[tuple[int, MFC | PD]], ts: list[float]) -> None:
        """The MFC and PD lanes (index, lane): controller, integral gain, derivative estimator, its weights."""
        idx = np.array([i for i, _ in lanes])
        P = self.P
        P[idx, kn.P_CTRL] = [kn.CTRL_MFC if isinstance(lane, MFC) else kn.CTRL_PD for _, lane in lanes]
        P[idx, kn.P_KINT] = [lane.ki if isinstance(lane, PD) else 0.0 for _, lane in lanes]
        P[idx, kn.P_DERIV] = [_DERIV_INDEX[lane.derivative] for _, lane in lanes]
        P[idx, kn.P_WIN] = [lane.window for _, lane in lanes]
        windows: dict[tuple[int, float], list[int]] = {}
        for i, lane in lanes:
            if lane.derivative == "algebraic":
                windows.setdefault((lane.window, ts[i]), []).append(i)
        if windows:  # only as wide as the widest window, not HIST_LEN: a batch zeroes them for every lane
            width = max(win for win, _ in windows)
            self.W1, self.W2 = np.zeros((len(P), width)), np.zeros((len(P), width))
        for (win, t), rows in windows.items():
            self.W1[rows, :win], self.W2[rows, :win] = algebraic_weights(win, t)


_SOLVER_INDEX = {name: i for i, name in enumerate(SOLVER_ORDER)}
_DERIV_INDEX = {name: i for i, name in enumerate(DERIVATIVES)}


def sample_times(k0: int, n: int, ts: float) -> Array:
    """t_k = k T_s [s] for the samples k0 .. k0 + n - 1."""
    t: Array = (k0 + np.arange(n, dtype=np.float64)) * ts
    return t


@functools.lru_cache(maxsize=8)
def _no_output_disturbance(n: int) -> Array:
    """Zeros (3, n): the output disturbance of the many scenarios without one. Shared, so never written (the
    kernels only read it; a read-only flag would make numba compile them once more for read-only arrays)."""
    return np.zeros((3, n))


def sample_inputs(sc: Scenario, t: Array) -> tuple[Array, Array]:
    """Reference (3, n) and output disturbance (3, n) at the sample times ``t``."""
    ref = references.evaluate(sc.reference, t)
    if not sc.disturbance.has_output_terms():
        return ref, _no_output_disturbance(t.shape[0])
    return ref, disturbances.evaluate(sc.disturbance, t, "output")


def lane_signals(t: Array, ref: Array, raw: dict[str, Array]) -> dict[str, Array]:
    """Every signal of ``SIGNALS``: the kernel's columns (it derives e, e_true, q_link and the current in its
    loop, where they cost nothing), the reference and the time."""
    sig = {"t": t, "q_ref": ref[0], "dq_ref": ref[1], "ddq_ref": ref[2], **raw}
    return {key: sig[key] for key in SIGNALS}


def metrics_of(ACC: Array, energy: Array) -> list[dict[str, float]]:
    """Every lane's metrics (``METRIC_NAMES``) from its accumulators (ACC's rows) and its energy, read as Python
    floats at once and built as dict displays (the cheapest way Python has; a batch builds thousands)."""
    cols = np.stack([ACC[:, kn.A_IAE], ACC[:, kn.A_IAE_T], ACC[:, kn.A_ISE], ACC[:, kn.A_ITAE], ACC[:, kn.A_ISE_E],
                     ACC[:, kn.A_MAXE], ACC[:, kn.A_MAXE_T], ACC[:, kn.A_TV],
                     ACC[:, kn.A_NSAT] / np.maximum(ACC[:, kn.A_N], 1.0), energy], axis=1)
    return [{"iae": iae, "iae_true": iae_t, "ise": ise, "itae": itae, "ise_e": ise_e, "max_e": max_e,
             "max_e_true": max_e_t, "tv_u": tv_u, "sat_frac": sat, "energy": en}
            for iae, iae_t, ise, itae, ise_e, max_e, max_e_t, tv_u, sat, en in cols.tolist()]


def initial_state(plants: Sequence[Plant]) -> Array:
    """The kernel's state X of lanes on these plants at t = 0."""
    X = np.zeros((len(plants), kn.NX))
    X[:, kn.X_QM] = [p.qm0 for p in plants]
    X[:, kn.X_DQM] = [p.dqm0 for p in plants]
    return X


# -------------------------------------------------------------------------------------------- batching


def simulate_many(
    scenarios: Sequence[Scenario], keep_signals: bool = False, parallel: bool = True, block: int = 2048
) -> list[Result]:
    """Run many scenarios through the batch path: every lane of every scenario in one parallel kernel call
    per block. Metrics always; signals only with ``keep_signals`` (memory: 11 x 8 bytes per lane-sample)."""
    results: list[Result] = []
    for start in range(0, len(scenarios), block):
        results.extend(_batch(list(scenarios[start : start + block]), keep_signals, parallel))
    return results


def _fields(model: BaseModel) -> tuple[Any, ...]:
    """A model's field values as a key (its lists of frozen, hence hashable, models as tuples)."""
    return tuple([tuple(v) if v.__class__ is list else v for v in model.__dict__.values()])


def _batch(scenarios: list[Scenario], keep: bool, parallel: bool) -> list[Result]:
    items: list[tuple[Scenario, str]] = []
    n_of: list[int] = []  # samples of each lane's run
    groups: dict[tuple[Any, ...], int] = {}
    group_of: list[int] = []
    noises: dict[tuple[int, float], int] = {}
    noise_of: list[int] = []
    group_src: list[Scenario] = []
    noise_src: list[Scenario] = []
    for sc in scenarios:
        m = sc.n_samples
        key = (sc.ts, m, _fields(sc.reference), _fields(sc.disturbance))
        g = groups.setdefault(key, len(groups))
        if g == len(group_src):
            group_src.append(sc)
        z = -1
        if sc.measurement.noise_std > 0:
            z = noises.setdefault((sc.measurement.seed, sc.measurement.noise_std), len(noises))
            if z == len(noise_src):
                noise_src.append(sc)
        for name in sc.lanes:
            items.append((sc, name))
            n_of.append(m)
            group_of.append(g)
            noise_of.append(z)
    n = max(n_of)
    pack = Pack(items, group_of, noise_of)
    REF = np.zeros((len(group_src), 3, n))
    DOUT = np.zeros((len(group_src), 3, n))
    for g, sc in enumerate(group_src):
        m = sc.n_samples
        REF[g, :, :m], DOUT[g, :, :m] = sample_inputs(sc, sample_times(0, m, sc.ts))
    NOISE = np.zeros((max(len(noise_src), 1), n))
    for j, sc in enumerate(noise_src):
        m = sc.n_samples
        NOISE[j, :m] = np.random.default_rng(sc.measurement.seed).standard_normal(m) * sc.measurement.noise_std
    X = initial_state([sc.plant for sc, _ in items])
    ACC = np.zeros((len(items), kn.NA))
    STATUS = np.zeros((len(items), 2), dtype=np.int64)
    OUT = np.full((len(items), kn.NO, n if keep else 0), np.nan)
    _run_lanes(n_of, pack, REF, DOUT, NOISE, X, ACC, STATUS, OUT, parallel)
    results: list[Result] = []
    metrics = metrics_of(ACC, X[:, kn.X_E])
    status = STATUS.tolist()  # Python numbers at once
    i = 0
    for sc in scenarios:
        horizon = n_of[i]
        lanes: dict[str, LaneResult] = {}
        diverged_at: list[float] = []
        for name, lane in sc.lanes.items():
            code, k_div = status[i]
            at: float | None = None
            state, msg = "completed", ""
            if code != kn.STATUS_OK:
                at, state = k_div * sc.ts, "diverged"
                msg = f"diverged at t = {at:g} s: the state went non-finite"
                diverged_at.append(at)
            signals = None
            if keep:
                m = horizon if at is None else k_div + 1
                t = sample_times(0, m, sc.ts)
                raw = {key: OUT[i, col, :m].copy() for key, col in OUT_COLS.items()}
                signals = lane_signals(t, REF[group_of[i], :, :m], raw)
            lanes[name] = LaneResult(name, lane.controller, signals, metrics[i], state, at, msg)
            i += 1
        results.append(Result(sc, lanes, min(diverged_at) if diverged_at else horizon * sc.ts))
    return results


def _run_lanes(n_of: list[int], pack: Pack, REF: Array, DOUT: Array, NOISE: Array, X: Array, ACC: Array,
               STATUS: NDArray[np.int64], OUT: Array, parallel: bool) -> None:
    """Every lane (``n_of``: its horizon in samples), in groups of equal horizon, from a zero y history;
    signals only if OUT has room.

    Without signals, lanes the block kernel takes run in SIMD blocks of lanes of one structure (``_block``),
    whatever their number, so that a lane's result does not depend on the company it is batched in; the
    rest, and every lane when signals are kept, run one by one in the lane kernel."""
    by_len: dict[int, list[int]] = {}
    for i, m in enumerate(n_of):
        by_len.setdefault(m, []).append(i)
    c = np.ascontiguousarray
    blocks = OUT.shape[2] == 0
    for m, idx_list in by_len.items():
        if blocks:
            idx_list = _run_blocks(idx_list, m, pack, REF, DOUT, NOISE, X, ACC, STATUS, parallel)
            if not idx_list:
                continue
        idx = np.array(idx_list)
        sub_out = c(OUT[idx][:, :, :m])
        sub_x, sub_a, sub_s = X[idx], ACC[idx], STATUS[idx]
        sub_h = np.zeros((len(idx), HIST_LEN))  # here only: the blocks keep their own
        _threads.spread(kn.run_serial, len(idx), parallel, 0, m, pack.params(idx), kn.Inputs(REF, DOUT, NOISE),
                        kn.State(sub_x, sub_h, sub_a, sub_s), sub_out)
        X[idx], ACC[idx], STATUS[idx] = sub_x, sub_a, sub_s
        OUT[idx, :, :m] = sub_out


def _run_blocks(idx_list: list[int], m: int, pack: Pack, REF: Array, DOUT: Array, NOISE: Array, X: Array,
                ACC: Array, STATUS: NDArray[np.int64], parallel: bool) -> list[int]:
    """Run the lanes ``idx_list`` (horizon m samples) that the block kernel takes; returns the others."""
    by_key: dict[tuple[int, int, int, int, int, float], list[int]] = {}
    rest: list[int] = []
    for i, key in zip(idx_list, bk.block_keys(pack.P[idx_list]), strict=True):
        if key is None:
            rest.append(i)
        else:
            by_key.setdefault(key, []).append(i)
    noise = np.concatenate([NOISE, np.zeros((1, NOISE.shape[1]))])
    for (tab, nsub, ctrl, der, win, h), lanes in by_key.items():
        idx = np.array(lanes)
        PB, W, W1, W2 = bk.pack(idx, pack.P, pack.PHI, pack.GAM, pack.LP, pack.LC, pack.W1, pack.W2, X,
                                ACC, max(win, 1), noise.shape[0] - 1)
        _threads.spread(bk.run_blocks, PB.shape[0], parallel, m, ctrl, der, win, nsub,
                        bk.step_table(_TFLAT[tab], h), PB, REF, DOUT, noise, W1, W2, W, HIST_LEN)
        bk.unpack(idx, W, X, ACC, STATUS)
    return sorted(rest)


__all__ = ["HIST_LEN", "NO_NOISE", "OUT_COLS", "SOLVER_ORDER", "Pack", "initial_state", "lane_signals",
           "metrics_of", "sample_inputs", "sample_times", "simulate_many"]
