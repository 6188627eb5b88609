"""Fit the plant to a record: nonlinear least squares on the simulated output, in segments.

The record's first part (1 - ``holdout``) is cut into segments of ``segment_s`` seconds, each simulated
open-loop from its own initial state, driven by the measured voltage; the groups (``groups.GROUPS``) and every
segment's initial state are fitted together by SciPy's ``least_squares`` with the exact Jacobian of the
simulated trajectory (``_trajectory``). Short segments keep the fit well posed where one simulation of the whole
record would not be: the plant is nearly a double integrator, whose open-loop error grows with the square of
time. The start is the better of the scenario's plant and an equation-error fit (the groups by linear least
squares on smoothed derivatives). The last part of the record is held out: simulated in one piece from its own
initial state (fitted on its first segment, the groups held), it tells how well the model predicts.

Intervals are 95 %: the groups' from the covariance s^2 (J^T J)^-1 at the optimum, the plant parameters'
by the delta method through ``groups.parameters``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.signal import savgol_filter
from scipy.sparse import csr_matrix
from scipy.stats import t as student_t

from ..exceptions import ScenarioError
from ..scenario import Scenario
from ..solvers import SOLVERS
from ._trajectory import trajectories
from .groups import GROUPS, UNITS, Structure, groups_of, parameters, structure

Array = NDArray[np.float64]
MIN_SAMPLES = 200
# least_squares' tolerances: a noise-free record to 1e-7 (the default gtol stops at 1e-4 on the viscous group)
TOLERANCES = {"ftol": 1e-10, "xtol": 1e-10, "gtol": 1e-12}
MFC_ALPHA_FACTOR = 4.0  # the demo preset's MFC alpha_hat: 4x the gain, for a damped F loop (docs/model.md)
_THETA_SCALE = {"gain": True, "viscous": False, "coulomb": True, "gravity": True}  # divided by c_out in theta


class DataError(ScenarioError):
    """A record that cannot be identified from: the message names the column, the value and what is needed."""


@dataclass(frozen=True)
class Estimate:
    """A fitted (or held) quantity with its 95 % interval and unit."""

    value: float
    ci95: tuple[float, float]
    unit: str
    held: bool = False

    @property
    def half_width(self) -> float:
        return 0.5 * (self.ci95[1] - self.ci95[0])


@dataclass(frozen=True)
class FitQuality:
    """How well the fitted model explains the record: NRMSE = |y - y_fit| / |y - mean(y)| (0 is perfect)."""

    nrmse_estimation: float  # on the fitted part, each segment from its fitted initial state
    nrmse_holdout: float  # on the held-out part, simulated in one piece (nan without one)
    rms_residual_rad: float  # on the fitted part [rad]
    samples: int
    holdout_from_s: float  # the held-out part starts here [s]
    segments: int
    segment_s: float
    evaluations: int
    success: bool
    message: str


@dataclass(frozen=True)
class Identification:
    """The groups and the plant parameters a record gives, the fit's quality, and the controller gains it
    implies (``suggested``: dotted paths of the scenario's lanes)."""

    groups: dict[str, Estimate]
    parameters: dict[str, Estimate]  # "plant.J", ...: the parameters the fitted groups give
    fixed: dict[str, float]  # "plant.R", ...: the values held
    fit: FitQuality
    suggested: dict[str, float]
    signals: dict[str, Array] = field(repr=False)  # t [s], y [rad], y_fit [rad] (the plot's)

    def overrides(self) -> dict[str, float]:
        """The dotted-path overrides that apply the fitted plant and the suggested gains to a scenario."""
        plant = {path: e.value for path, e in self.parameters.items()}
        return {**self.fixed, **plant, **self.suggested}


def check_record(t: Array, u: Array, y: Array) -> float:
    """The record's sample time [s]; DataError names what is wrong with it."""
    cols = {"t": t, "u": u, "y": y}
    for name, arr in cols.items():
        if arr.ndim != 1:
            raise DataError(f"{name}: one column of numbers expected, got an array of shape {arr.shape}")
        if arr.shape[0] != t.shape[0]:
            raise DataError(f"{name}: {arr.shape[0]} samples, but t has {t.shape[0]}")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise DataError(f"{name}[{bad[0]}] = {arr[bad[0]]}: every sample must be a finite number "
                            f"({bad.size} are not)")
    if t.shape[0] < MIN_SAMPLES:
        raise DataError(f"t: {t.shape[0]} samples; at least {MIN_SAMPLES} are needed")
    dt = np.diff(t)
    ts = float(np.median(dt))
    if not ts > 0:
        raise DataError(f"t: sample time {ts} s; t must increase")
    off = np.flatnonzero(np.abs(dt - ts) > 1e-3 * ts)
    if off.size:
        i = int(off[0])
        raise DataError(f"t[{i + 1}] - t[{i}] = {dt[i]:.6g} s: the samples must be evenly spaced (ts = {ts:.6g} "
                        "s, to 0.1 %)")
    return (float(t[-1]) - float(t[0])) / float(t.shape[0] - 1)


class _Problem:
    """The segmented output-error problem: x = (fitted groups, then qm0, dqm0 of each segment)."""

    def __init__(self, s: Structure, scenario: Scenario, u: Array, y: Array, ts: float, seg: int) -> None:
        self.s, self.ts = s, ts
        self.plant = s.plant
        self.table = SOLVERS[scenario.solver]
        self.substeps = scenario.substeps
        self.c = self.plant.out_gain
        n = y.shape[0]
        self.n, self.seg = n, seg
        self.nseg = math.ceil(n / seg)
        pad = self.nseg * seg - n
        self.u = np.concatenate([u, np.zeros(pad)]).reshape(self.nseg, seg)
        self.y = y
        self.valid = np.arange(self.nseg * seg) < n
        self.fitted = s.fitted
        self.nf = len(self.fitted)
        self._key: bytes | None = None  # the x of the last simulation, and its trajectory
        self._last: tuple[Array, Array] | None = None

    def theta(self, groups: Mapping[str, float]) -> Array:
        g = {**self.s.held, **groups}
        c = self.c
        return np.array([g["gain"] / c, g["viscous"], g["coulomb"] / c, g["gravity"] / c])

    def split(self, x: Array) -> tuple[dict[str, float], Array]:
        return dict(zip(self.fitted, x[: self.nf].tolist(), strict=True)), x[self.nf :].reshape(self.nseg, 2)

    def simulate(self, x: Array) -> tuple[Array, Array]:
        groups, x0 = self.split(x)
        q, sens = trajectories(self.u, x0, self.theta(groups), self.plant, self.table, self.ts, self.substeps,
                               stick=True)
        return q, sens

    def residuals(self, x: Array) -> Array:
        q, _ = self._cached(x)
        out: Array = self.c * q.reshape(-1)[self.valid] - self.y
        return out

    def jacobian(self, x: Array) -> csr_matrix:
        """d residuals / d x, sparse: a row depends on the groups and its own segment's initial state only."""
        _, sens = self._cached(x)
        sens = sens.reshape(-1, 6)[self.valid]
        width = self.nf + 2
        data = np.empty((self.n, width))
        cols = {"gain": 0, "viscous": 1, "coulomb": 2, "gravity": 3}
        for i, g in enumerate(self.fitted):
            # d y / d group: c d qm / d theta, and theta = group / c but for the viscous group
            data[:, i] = sens[:, cols[g]] * (1.0 if _THETA_SCALE[g] else self.c)
        data[:, self.nf :] = self.c * sens[:, 4:]
        seg_of = np.arange(self.n) // self.seg
        index = np.empty((self.n, width), dtype=np.int64)
        index[:, : self.nf] = np.arange(self.nf)
        index[:, self.nf] = self.nf + 2 * seg_of
        index[:, self.nf + 1] = self.nf + 2 * seg_of + 1
        return csr_matrix((data.reshape(-1), index.reshape(-1), np.arange(0, self.n * width + 1, width)),
                          shape=(self.n, self.nf + 2 * self.nseg))

    def _cached(self, x: Array) -> tuple[Array, Array]:
        """The trajectory at x: least_squares asks for the residuals and then the Jacobian at the same x."""
        key = x.tobytes()
        if self._last is None or self._key != key:
            self._key, self._last = key, self.simulate(x)
        return self._last


def _smoothed(y: Array, ts: float) -> tuple[Array, Array, Array]:
    """y, y' and y'' from a cubic Savitzky-Golay filter over about 50 ms (at least 7 samples)."""
    n = y.shape[0]
    w = min(max(7, int(round(0.05 / ts)) | 1), n if n % 2 else n - 1)
    return (savgol_filter(y, w, 3), savgol_filter(y, w, 3, deriv=1, delta=ts),
            savgol_filter(y, w, 3, deriv=2, delta=ts))


def _equation_error(s: Structure, u: Array, ys: Array, dy: Array, ddy: Array) -> dict[str, float]:
    """The fitted groups by linear least squares on y'' = gain u - viscous y' - coulomb phi - gravity sin."""
    p = s.plant
    qm, dqm = ys / p.out_gain, dy / p.out_gain
    phi = np.sign(dqm) if p.friction == "sign" else np.tanh(dqm / p.friction_eps)
    regressors = {"gain": u, "viscous": -dy, "coulomb": -phi, "gravity": -np.sin(p.eta * qm)}
    lhs = ddy - sum((v * regressors[g] for g, v in s.held.items()), np.zeros_like(ddy))
    A = np.column_stack([regressors[g] for g in s.fitted])
    sol = np.linalg.lstsq(A, lhs, rcond=None)[0]
    return dict(zip(s.fitted, sol.tolist(), strict=True))


def _start_ok(groups: Mapping[str, float]) -> bool:
    return all(math.isfinite(v) for v in groups.values()) and groups.get("gain", 1.0) > 0


def _bounds(fitted: tuple[str, ...], nseg: int) -> tuple[Array, Array]:
    lo = np.array([0.0 if g in ("gain", "coulomb", "gravity") else -np.inf for g in fitted] + [-np.inf] * 2 * nseg)
    return lo, np.full(lo.shape, np.inf)


def _nrmse(y: Array, fit: Array) -> float:
    spread = float(np.linalg.norm(y - y.mean()))
    return float(np.linalg.norm(y - fit)) / spread if spread > 0 else float("nan")


def identify(t: Array, u: Array, y: Array, scenario: Scenario, fix: Mapping[str, float] | None = None,
             holdout: float = 0.3, segment_s: float = 1.0) -> Identification:
    """Fit the scenario's plant to a record of applied voltage and measured output.

    Parameters
    ----------
    t : ndarray (n,), sample times [s], evenly spaced
    u : ndarray (n,), the voltage applied over each sample [V] (held until the next)
    y : ndarray (n,), the measured output [rad]: the link angle, or the motor angle with plant.output = motor
    scenario : the model's structure (plant.output, back_emf, friction, eta) and starting values; its solver
        and substeps simulate the model, its lanes get the suggested gains
    fix : held plant parameters, ``{"plant.R": 2.23, ...}``; the groups give the others (``groups``)
    holdout : the fraction of the record, at its end, held out of the fit to test it (0 <= holdout <= 0.5)
    segment_s : length of the fit's segments [s]

    Returns
    -------
    Identification
    """
    s = structure(scenario.plant, fix or {})  # the held values first: a bad one is the caller's, not the data's
    t, u, y = (np.asarray(a, dtype=np.float64) for a in (t, u, y))
    ts = check_record(t, u, y)
    if not 0.0 <= holdout <= 0.5:
        raise DataError(f"holdout = {holdout}: allowed 0 <= holdout <= 0.5 (the fraction held out)")
    n_hold = int(round(holdout * t.shape[0]))
    n_est = t.shape[0] - n_hold
    if n_est < MIN_SAMPLES or (n_hold and n_hold < MIN_SAMPLES // 4):
        raise DataError(f"t: {t.shape[0]} samples leave {n_est} to fit and {n_hold} to test; at least "
                        f"{MIN_SAMPLES} and {MIN_SAMPLES // 4} are needed")
    if not segment_s > 0:
        raise DataError(f"segment_s = {segment_s}: allowed > 0 s")
    seg = max(20, min(n_est, int(round(segment_s / ts))))
    prob = _Problem(s, scenario, u[:n_est], y[:n_est], ts, seg)
    ys, dy, ddy = _smoothed(y[:n_est], ts)
    starts = np.concatenate([ys[::seg, None], dy[::seg, None]], axis=1) / s.plant.out_gain
    x0s = []  # the scenario's plant always gives one (its gain is positive)
    for cand in (_equation_error(s, u[:n_est], ys, dy, ddy), groups_of(s.plant)):
        g = {k: cand[k] for k in s.fitted}
        if _start_ok(g):
            g = {k: max(v, 0.0) if k in ("coulomb", "gravity") else v for k, v in g.items()}
            x0s.append(np.concatenate([[g[k] for k in s.fitted], starts.reshape(-1)]))
    x0 = min(x0s, key=lambda x: float(np.sum(prob.residuals(x) ** 2)))
    res = least_squares(prob.residuals, x0, jac=prob.jacobian, bounds=_bounds(s.fitted, prob.nseg),
                        method="trf", x_scale="jac", tr_solver="lsmr", max_nfev=200, **TOLERANCES)
    fitted, _ = prob.split(res.x)
    dof = max(1, n_est - res.x.size)
    s2 = float(res.fun @ res.fun) / dof
    jac = prob.jacobian(res.x)
    cov = s2 * np.linalg.pinv((jac.T @ jac).toarray())[: prob.nf, : prob.nf]
    z = float(student_t.ppf(0.975, dof))
    groups = _group_estimates(s, fitted, cov, z)
    params = _parameter_estimates(s, fitted, cov, z)
    y_fit = prob.c * prob.simulate(res.x)[0].reshape(-1)[: n_est]
    nrmse_hold, y_hold = _holdout(s, scenario, u[n_est:], y[n_est:], ts, seg, fitted)
    quality = FitQuality(_nrmse(y[:n_est], y_fit), nrmse_hold, math.sqrt(float(np.mean(res.fun**2))),
                         int(t.shape[0]), float(t[n_est]) if n_hold else float("nan"), prob.nseg, seg * ts,
                         int(res.nfev), bool(res.success), str(res.message))
    return Identification(groups, params, {k: float(v) for k, v in (fix or {}).items()}, quality,
                          suggested(scenario, groups["gain"].value),
                          {"t": t, "y": y, "y_fit": np.concatenate([y_fit, y_hold])})


def _group_estimates(s: Structure, fitted: Mapping[str, float], cov: Array, z: float) -> dict[str, Estimate]:
    out: dict[str, Estimate] = {}
    for g in GROUPS:
        if g in fitted:
            i = s.fitted.index(g)
            half = z * math.sqrt(max(float(cov[i, i]), 0.0))
            out[g] = Estimate(fitted[g], (fitted[g] - half, fitted[g] + half), GROUPS[g][0])
        else:
            out[g] = Estimate(s.held[g], (s.held[g], s.held[g]), GROUPS[g][0], held=True)
    return out


def _parameter_estimates(s: Structure, fitted: Mapping[str, float], cov: Array, z: float) -> dict[str, Estimate]:
    """Each parameter the fitted groups give, its interval by the delta method (a central-difference gradient)."""
    base = parameters(s, {**s.held, **fitted})
    names = list(base)
    grad = np.zeros((len(names), len(s.fitted)))
    for j, g in enumerate(s.fitted):
        h = 1e-6 * max(abs(fitted[g]), 1e-12)
        up = parameters(s, {**s.held, **fitted, g: fitted[g] + h})
        down = parameters(s, {**s.held, **fitted, g: fitted[g] - h})
        grad[:, j] = [(up[n] - down[n]) / (2 * h) for n in names]
    var = np.einsum("ij,jk,ik->i", grad, cov, grad)
    out: dict[str, Estimate] = {}
    for i, name in enumerate(names):
        half = z * math.sqrt(max(float(var[i]), 0.0))
        out[f"plant.{name}"] = Estimate(base[name], (base[name] - half, base[name] + half), UNITS[name])
    return out


def _holdout(s: Structure, scenario: Scenario, u: Array, y: Array, ts: float, seg: int,
             fitted: Mapping[str, float]) -> tuple[float, Array]:
    """NRMSE of the held-out part simulated in one piece, from the initial state fitted on its first segment
    with the groups held; and that simulation."""
    if y.shape[0] == 0:
        return float("nan"), np.zeros(0)
    head = min(seg, y.shape[0])
    known = Structure(s.plant, {}, {**s.held, **fitted})
    first = _Problem(known, scenario, u[:head], y[:head], ts, head)
    ys, dy, _ = _smoothed(y[:head], ts)
    start = np.array([ys[0], dy[0]]) / s.plant.out_gain
    x = least_squares(first.residuals, start, jac=lambda x: first.jacobian(x).toarray(), method="lm").x
    whole = _Problem(known, scenario, u, y, ts, y.shape[0])
    fit = whole.c * whole.simulate(x)[0].reshape(-1)
    return _nrmse(y, fit), fit


def suggested(scenario: Scenario, gain: float) -> dict[str, float]:
    """The input-gain estimates of the scenario's lanes for a plant of ``gain`` [rad/(s^2 V)]: ADRC's beta_hat
    and PD's b_hat the gain itself (eq. (5)'s beta), MFC's alpha_hat ``MFC_ALPHA_FACTOR`` times it."""
    out: dict[str, float] = {}
    for name, lane in scenario.lanes.items():
        if lane.controller == "adrc":
            out[f"lanes.{name}.beta_hat"] = gain
        elif lane.controller == "mfc":
            out[f"lanes.{name}.alpha_hat"] = MFC_ALPHA_FACTOR * gain
        else:
            out[f"lanes.{name}.b_hat"] = gain
    return out
