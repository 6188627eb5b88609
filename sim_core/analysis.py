"""The linearised sampled-data loop of each lane, in the frequency domain: why one controller wins.

For a scenario and each of its lanes, the loop as the kernel runs it, linearised:

- the plant of eqs. (1)-(3) about a rest point (gravity's slope M G L eta^2 cos(eta qm_rest) / J at the chosen
  angle, viscous friction and back-EMF as damping), **without** Coulomb friction and the voltage saturation
  (both nonlinear, both left out and said so in :attr:`Analysis.neglected`), and without quantisation;
- discretised exactly: the voltage is held over each sample (zero-order hold), the input-voltage and load-torque
  disturbances are continuous sines that the plant integrates between samples;
- the controller sample by sample as the kernel runs it: ADRC corrects its ESO with y(n), computes u(n) from the
  corrected state (eqs. (9), (19)) and predicts (Euler or ZOH, any ``n_ext``); MFC's eq. (24)
  F(n) = y''(n) - alpha_hat u(n-1) and eq. (17) with y' and y'' from its estimator (backward differences, the
  algebraic FIR window, or the exact derivatives of the plant); PD/PID likewise, its integral as the kernel sums it.

A sine of frequency omega at one input and every signal of the loop is, in steady state, a sine of the same
frequency at the samples: a phasor times z^n with z = exp(j omega T_s). The loop's equations at that z are a
small linear system in the phasors of the plant state, the voltage and the controller's states; its solution for
a unit input is the frequency response. FIR estimators enter as their polynomials in z^-1 (a 1000-sample window
costs a polynomial evaluation, not a 1000-state system). The same system with the loop broken at the plant input
gives the loop gain. The poles come from python-control (imported at the first call, not with ``sim_core``):
the ZOH plant (``control.sample_system``) and the controller as a discrete state space, closed by
``control.feedback``; a test holds that loop and the equations in z equal. Above POLE_DEGREE_MAX states (a long
FIR window) the equations' determinant, a polynomial in z, gives stability by the argument principle.

Each lane also says where a run must stay for this view to describe it (:class:`LinearRange`), and
:func:`linear_view` judges a simulated run against it: saturation, and an output so far from the rest point that
gravity's changed slope alters the plant at the loop's crossover by more than PLANT_CHANGE_LIMIT.

Inputs (unit sine of frequency omega): ``reference`` (q_ref [rad], its analytic q_ref' and q_ref'' fed forward as
the kernel does), ``output_disturbance`` (added to the measured output [rad], its derivatives given to the exact
estimator), ``input_disturbance`` (added to the voltage after the controller [V]), ``load_torque`` (tau_d of
eq. (1) [Nm]), ``noise`` (added to the measurement at the samples [rad], no derivatives). Outputs: ``y`` (the
measured output [rad]), ``e`` = q_ref - y [rad], ``u`` (the controller's voltage [V]) and ``d_hat`` (ESO x3 or MFC's
F [rad/s^2]; PD has none).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers import ADRC, MFC, PD
from .controllers.adrc import discretize
from .controllers.derivative import algebraic_weights, difference_weights
from .exceptions import ScenarioError
from .scenario import Scenario

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

INPUTS: Final = ("reference", "output_disturbance", "input_disturbance", "load_torque", "noise")
OUTPUTS: Final = ("y", "e", "u", "d_hat")
INPUT_UNITS: Final = {"reference": "rad", "output_disturbance": "rad", "input_disturbance": "V",
                      "load_torque": "Nm", "noise": "rad"}
OUTPUT_UNITS: Final = {"y": "rad", "e": "rad", "u": "V", "d_hat": "rad/s^2"}
#: Where each disturbance entry point of a scenario (``disturbance.where``) enters the analysis.
WHERE_INPUT: Final = {"output": "output_disturbance", "input": "input_disturbance", "load": "load_torque"}

MAX_FREQUENCIES: Final = 10_000
#: the linear view describes a run while gravity's slope over its excursion changes the plant at the loop's
#: crossover by at most this (relative), and the voltage is at its limit in at most SAT_FRAC_LIMIT of the samples
PLANT_CHANGE_LIMIT: Final = 0.1
SAT_FRAC_LIMIT: Final = 0.01
MARGIN_GRID: Final = 600  # log-spaced frequencies on which the margins are read
#: an open-loop pole counts as unstable when it grows faster than this [1/s]: |z| > exp(rate T_s). The 'paper'
#: back-EMF sign's plant grows at about 0.01/s; a repeated root at z = 1 (an integrator chain) moves by about
#: 1e-8 in floating point, 1e-5/s at T_s = 1 ms
UNSTABLE_RATE: Final = 1e-3
POLE_DEGREE_MAX: Final = 80  # states of the closed loop above which no pole list: stability by the argument principle
# (a long FIR window: the eigenvalues of a 600-state loop take seconds, minutes on a loaded machine)


@dataclass(frozen=True)
class OperatingPoint:
    """The rest point the plant is linearised about and what the linear model keeps of the plant."""

    qm_rad: float  # motor angle at rest [rad]
    q_rad: float  # controlled output at rest [rad]
    u_rest_V: float  # voltage that holds the link there against gravity [V]
    gravity_slope_1_s2: float  # -d(qm'')/d(qm) from gravity at the rest point [1/s^2]
    damping_1_s: float  # d(qm'')/d(qm'): back-EMF and viscous friction [1/s] (> 0: the 'paper' sign amplifies)
    gain_rad_s2_V: float  # d(output'')/dv, what beta_hat and alpha_hat estimate [rad/(s^2 V)]


@dataclass(frozen=True)
class FrequencyResponse:
    """One complex frequency response at the samples: ``response[i]`` at ``omega_rad_s[i]``."""

    input: str
    output: str
    unit: str  # output unit per input unit, e.g. "V/rad"
    omega_rad_s: Array
    response: CArray

    @property
    def magnitude(self) -> Array:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> Array:
        """Phase [deg], unwrapped along the frequencies and started in (-180, 180]."""
        return np.degrees(np.unwrap(np.angle(self.response)))


@dataclass(frozen=True)
class Margins:
    """Stability margins of the loop gain L broken at the plant input (read on a dense internal grid).

    The gain margin is 1/|L| at the phase crossover (phase -180 deg mod 360) where |L| is largest; the phase
    margin 180 deg + the phase of L at the gain crossover (|L| = 1) where it is smallest. ``None`` where L has
    no such crossing below the Nyquist frequency. For a loop whose plant is unstable on its own (the 'paper'
    back-EMF sign) positive margins do not imply stability: :attr:`LaneAnalysis.stable` comes from the poles.
    """

    gain_margin: float | None  # [1]
    gain_margin_db: float | None  # [dB]
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None


@dataclass(frozen=True)
class LaneAnalysis:
    """One lane's linearised loop: its closed-loop responses, loop gain, margins and poles."""

    lane: str
    controller: str
    omega_rad_s: Array
    responses: dict[str, dict[str, FrequencyResponse]]  # responses[input][output]
    loop_gain: FrequencyResponse  # L(z) at the plant input, [V/V]
    margins: Margins
    poles: CArray | None  # closed-loop poles in z (None: too many to list, see POLE_DEGREE_MAX)
    spectral_radius: float | None  # max |pole|
    stable: bool
    #: poles of the loop gain outside the unit circle (plant and controller each on its own; None: too
    #: many to list). With any, the margins alone do not decide stability (Nyquist's criterion counts them).
    open_loop_unstable: int | None
    linear_range: LinearRange  # where a run must stay for this view to describe it
    estimation: dict[str, FrequencyResponse] = field(default_factory=dict)  # D_hat / D per input

    def response(self, input: str, output: str) -> FrequencyResponse:
        return self.responses[input][output]


@dataclass(frozen=True)
class Analysis:
    """Every lane of a scenario, linearised about one rest point, at the caller's frequencies."""

    scenario: Scenario
    ts: float
    omega_rad_s: Array
    operating_point: OperatingPoint
    lanes: dict[str, LaneAnalysis]
    neglected: tuple[str, ...]  # what the linear view leaves out, in words


# ------------------------------------------------------------------------------------------ where the view holds


@dataclass(frozen=True)
class LinearRange:
    """Where one lane's run must stay for the linear view to describe it.

    Gravity's slope, eta^2 M G L cos(eta qm) / J, is frozen at the rest point. Away from it the plant the loop
    sees changes, and what matters is how much against the loop itself: the band of the controlled output about
    the rest point within which the changed slope alters the plant's response at the loop's gain crossover
    ``crossover_rad_s`` by at most ``plant_change_limit`` (relative). Also the fraction of samples the voltage
    may spend at its limit. ``None`` bounds: no such angle (no gravity, or gravity too weak beside the loop).
    """

    q_rest_rad: float
    q_low_rad: float | None
    q_high_rad: float | None
    crossover_rad_s: float  # where the plant's change is weighed (the gain crossover, or sqrt(k_p) without one)
    plant_change_limit: float  # [1]
    sat_frac_limit: float  # [1]


@dataclass(frozen=True)
class LinearView:
    """Whether the linear view describes one lane's run, and why not in words."""

    lane: str
    holds: bool
    reasons: tuple[str, ...]
    sat_frac: float  # fraction of the samples at the voltage limit [1]
    q_min_rad: float | None  # the run's true controlled output, lowest and highest [rad]
    q_max_rad: float | None
    plant_change: float  # the largest relative change of the plant at the crossover over the run's excursion [1]


def _plant_change(scenario: Scenario, op: OperatingPoint, omega_c: float, theta: Array) -> Array:
    """|P_theta / P_rest - 1| at omega_c: the plant with gravity's slope at link angles ``theta`` against the
    linearised one, P = b / (s_g - omega^2 - j d omega)."""
    p = scenario.plant
    full = p.eta * p.eta * p.M * p.G * p.L / p.J
    den = op.gravity_slope_1_s2 - omega_c * omega_c - 1j * op.damping_1_s * omega_c
    delta = full * np.cos(theta) - op.gravity_slope_1_s2
    with np.errstate(divide="ignore", invalid="ignore"):
        change: Array = np.abs(delta / (den + delta))
    return change


def _linear_range(scenario: Scenario, op: OperatingPoint, lane: ADRC | MFC | PD, margins: Margins) -> LinearRange:
    p = scenario.plant
    omega_c = margins.gain_crossover_rad_s or math.sqrt(max(lane.kp, 1e-12))
    theta0 = p.eta * op.qm_rad  # the link angle gravity acts on
    t = np.linspace(0.0, 2.0 * math.pi, 4001)
    edges: list[float | None] = []
    for sign in (1.0, -1.0):
        over = np.flatnonzero(_plant_change(scenario, op, omega_c, theta0 + sign * t) > PLANT_CHANGE_LIMIT)
        edges.append(None if over.size == 0 else float(t[over[0] - 1]))
    to_q = p.out_gain / p.eta  # link angle -> controlled output
    high = None if edges[0] is None else op.q_rad + edges[0] * to_q
    low = None if edges[1] is None else op.q_rad - edges[1] * to_q
    return LinearRange(op.q_rad, low, high, omega_c, PLANT_CHANGE_LIMIT, SAT_FRAC_LIMIT)


def judge(analysis: Analysis, lane: str, sat_frac: float, q_min: float | None = None,
          q_max: float | None = None) -> LinearView:
    """Whether a run of ``lane`` that saturated ``sat_frac`` of its samples and whose true controlled output
    stayed within [``q_min``, ``q_max``] [rad] is described by the linear view (see :class:`LinearRange`)."""
    band = analysis.lanes[lane].linear_range
    reasons = []
    if sat_frac > band.sat_frac_limit:
        reasons.append(f"the voltage was at its limit {100 * sat_frac:.0f}% of the time (the linear view leaves "
                       "the limit out)")
    change = 0.0
    if q_min is not None and q_max is not None:
        p = analysis.scenario.plant
        theta = np.linspace(q_min, q_max, 201) * p.eta / p.out_gain
        change = float(np.max(_plant_change(analysis.scenario, analysis.operating_point, band.crossover_rad_s,
                                            theta)))
    below = q_min is not None and band.q_low_rad is not None and q_min < band.q_low_rad
    above = q_max is not None and band.q_high_rad is not None and q_max > band.q_high_rad
    if below or above:
        low, high = (f"{v:.3g}" if v is not None else "none" for v in (band.q_low_rad, band.q_high_rad))
        reasons.append(f"the output went to {q_min if below else q_max:.3g} rad, outside {low} .. {high} rad "
                       "about the rest point: gravity's slope there changes the plant "
                       f"at the loop's crossover ({band.crossover_rad_s:.3g} rad/s) by {100 * change:.0f}%, more "
                       f"than the {100 * band.plant_change_limit:.0f}% the view allows")
    return LinearView(lane, not reasons, tuple(reasons), sat_frac, q_min, q_max, change)


def linear_view(analysis: Analysis, result: Any) -> dict[str, LinearView]:
    """For each lane of a simulation ``result`` of the analysed scenario (a :class:`sim_core.Result`: metrics,
    and signals for the excursion), whether the analysis describes its run."""
    out = {}
    for name, lane in result.lanes.items():
        q = None if lane.signals is None else np.asarray(lane.signals["q"])
        q = q[np.isfinite(q)] if q is not None else None
        q_min, q_max = (None, None) if q is None or q.size == 0 else (float(q.min()), float(q.max()))
        out[name] = judge(analysis, name, float(lane.metrics["sat_frac"]), q_min, q_max)
    return out


# ------------------------------------------------------------------------------------------ the plant


@dataclass(frozen=True)
class _Plant:
    A: Array  # continuous (2, 2) about the rest point, state [qm, qm']
    b_v: Array  # (2,) per volt
    b_tau: Array  # (2,) per Nm of load torque
    Ad: Array  # exp(A ts)
    bd: Array  # zero-order-hold input vector
    out_gain: float
    ss: Any  # control.StateSpace: the ZOH plant, voltage -> [y, y', y''] (see _controller_ss)


def operating_point(scenario: Scenario, q_rest: float | None = None) -> OperatingPoint:
    """The rest point: the controlled output at ``q_rest`` [rad] (default: where the plant starts)."""
    p = scenario.plant
    qm = p.qm0 if q_rest is None else q_rest / p.out_gain
    mgl = p.M * p.G * p.L
    slope = p.eta * p.eta * mgl * math.cos(p.eta * qm) / p.J
    damping = (p.k_i / p.R * p.emf_sign * p.k_e - p.f_v) / p.J
    u_rest = p.eta * mgl * math.sin(p.eta * qm) * p.R / p.k_i
    return OperatingPoint(qm, p.out_gain * qm, u_rest, slope, damping, p.gain)


@functools.lru_cache(maxsize=64)
def _zoh(slope: float, damping: float, gain: float, ts: float) -> tuple[Array, Array]:
    """The plant's zero-order-hold discretisation, [qm, qm'] under a held voltage: (Ad, bd).

    Cached: the panel asks again at every move of a gain, the plant stays. SciPy's matrix exponential inside
    ``control.sample_system`` wakes SciPy's own OpenBLAS thread pool, which on a loaded 2-core machine spins
    beside numpy's and costs about 20 ms of CPU per call (benchmarks/bench_analysis.py --cold), not the 1 ms of
    the arithmetic."""
    import control as ct  # here, not at the top: importing python-control takes seconds, sim_core must not

    A = np.array([[0.0, 1.0], [-slope, damping]])
    sysd = ct.sample_system(ct.ss(A, [[0.0], [gain]], [[1.0, 0.0]], 0.0), ts, method="zoh")
    Ad = np.array(sysd.A, dtype=np.float64)
    bd = np.array(sysd.B, dtype=np.float64)[:, 0]
    Ad.flags.writeable = bd.flags.writeable = False  # shared by every caller of the cache
    return Ad, bd


def _plant(scenario: Scenario, op: OperatingPoint) -> _Plant:
    import control as ct

    p = scenario.plant
    g = p.out_gain
    A = np.array([[0.0, 1.0], [-op.gravity_slope_1_s2, op.damping_1_s]])
    b_v = np.array([0.0, p.k_i / (p.R * p.J)])
    b_tau = np.array([0.0, -p.eta / p.J])
    Ad, bd = _zoh(op.gravity_slope_1_s2, op.damping_1_s, float(b_v[1]), scenario.ts)
    # for the loop's poles: the state [qm, qm', u(n-1)], the outputs y, y' and y'' (what the exact estimator reads:
    # the acceleration at t_n under the voltage held since t_n-1)
    A3 = np.zeros((3, 3))
    A3[:2, :2] = Ad
    B3 = np.array([[bd[0]], [bd[1]], [1.0]])
    C3 = np.array([[g, 0.0, 0.0], [0.0, g, 0.0], [g * A[1, 0], g * A[1, 1], g * b_v[1]]])
    sys3 = ct.ss(A3, B3, C3, np.zeros((3, 1)), scenario.ts)
    return _Plant(A, b_v, b_tau, Ad, bd, g, sys3)


def _fir(weights: Array, zinv: CArray) -> CArray:
    """sum_k w_k z^-(len-1-k) (weights oldest sample first): blocks of 32 powers of z^-1 by one matrix product,
    the blocks then by Horner in z^-32 (a long window costs len/32 vector operations, not len)."""
    coef = weights[::-1]  # coef[p] multiplies z^-p
    block = min(32, coef.shape[0])
    nb = -(-coef.shape[0] // block)
    padded = np.zeros(nb * block)
    padded[: coef.shape[0]] = coef
    powers = zinv[:, None] ** np.arange(block)  # (nw, block)
    blocks = np.ascontiguousarray(padded.reshape(nb, block).T)
    # real and imaginary parts apart, by einsum's own loop: a complex-by-real matmul misses BLAS, and BLAS's
    # threads cost more than they bring on matrices this small (the server computes this beside its workers)
    parts = np.einsum("fb,bn->fn", powers.real, blocks) + 1j * np.einsum("fb,bn->fn", powers.imag, blocks)
    step = zinv**block
    out = parts[:, -1]
    for j in range(nb - 2, -1, -1):
        out = out * step + parts[:, j]
    result: CArray = out.astype(np.complex128, copy=False)
    return result


# ------------------------------------------------------------------------------------------ the loop

# unknown phasors: plant state qm, qm'; the plant's voltage U_p; the controller's voltage U_c; then the
# controller's states (ADRC: the ESO's predicted state; PID: the integral)
_QM, _DQM, _UP, _UC, _XC = 0, 1, 2, 3, 4
# exogenous phasors at the samples: r, r', r'', d_out, d_out', d_out'', noise, v_in, tau_d; the plant forcing
# of v_in and tau_d between samples is added per frequency
_R, _DR, _DDR, _DO, _DDO, _DDDO, _N, _VIN, _TAU = range(9)
_NEXO = 9


@dataclass(frozen=True)
class _Loop:
    """The loop's linear equations at each frequency: M v = X w for exogenous phasors w."""

    M: CArray  # (nw, k, k)
    X: CArray  # (nw, k, NEXO)
    out: dict[str, CArray]  # output = out[name] @ [v, w] per frequency: (nw, k + NEXO)
    neg: int  # the largest power of z^-1 in M (for the characteristic polynomial)


def _build_z(lane: ADRC | MFC | PD, pl: _Plant, ts: float, z: CArray, unity: bool = False) -> _Loop:
    """The closed loop's equations at the points ``z`` (exp(j omega T_s) for the frequencies omega); ``unity``:
    ``z`` are the len(z)-th roots of unity exp(2 pi j k / len(z)), k = 0, 1, ..., where an FIR is an FFT."""
    nw = z.shape[0]
    zinv = 1.0 / z
    n_obs = lane.order if isinstance(lane, ADRC) else (1 if isinstance(lane, PD) and lane.ki > 0 else 0)
    k = _XC + n_obs
    M = np.zeros((nw, k, k), dtype=np.complex128)
    X = np.zeros((nw, k, _NEXO), dtype=np.complex128)
    g = pl.out_gain
    # plant: z x - Ad x - bd U_p = forcing (added per input by the caller)
    for i in range(2):
        M[:, i, _QM] = -pl.Ad[i, 0]
        M[:, i, _DQM] = -pl.Ad[i, 1]
        M[:, i, i] += z
        M[:, i, _UP] = -pl.bd[i]
    # the plant's voltage is the controller's (row 2; the loop gain breaks the loop here)
    M[:, _UP, _UP] = 1.0
    M[:, _UP, _UC] = -1.0
    row = _UC
    # y = g qm + d_out + noise as a row over [v, w]
    y_row = np.zeros((nw, k + _NEXO), dtype=np.complex128)
    y_row[:, _QM] = g
    y_row[:, k + _DO] = 1.0
    y_row[:, k + _N] = 1.0
    out: dict[str, CArray] = {"y": y_row, "u": np.zeros_like(y_row)}
    out["u"][:, _UC] = 1.0
    e_row = -y_row.copy()
    e_row[:, k + _R] += 1.0
    out["e"] = e_row
    neg = 0
    if isinstance(lane, ADRC):
        eso, Ao, Kc = _eso_recursion(lane, ts)
        n = lane.order
        Lc, Gam = eso.Lc, eso.Gamma
        # b u + kp y + kd xc1 + xc2 = r'' + kp r + kd r'
        gy = lane.kp + lane.kd * Lc[1] + Lc[2]
        M[:, row, _UC] = lane.beta_hat
        M[:, row, _QM] = gy * g
        M[:, row, _XC + 0] = -(lane.kd * Lc[1] + Lc[2])
        M[:, row, _XC + 1] = lane.kd
        M[:, row, _XC + 2] = 1.0
        X[:, row, _DDR] = 1.0
        X[:, row, _R] = lane.kp
        X[:, row, _DR] = lane.kd
        X[:, row, _DO] = -gy
        X[:, row, _N] = -gy
        for i in range(n):
            r = _XC + i
            M[:, r, _XC:_XC + n] = -Ao[i]
            M[:, r, r] += z
            M[:, r, _QM] = -Kc[i] * g
            M[:, r, _UC] = -Gam[i]
            X[:, r, _DO] = Kc[i]
            X[:, r, _N] = Kc[i]
        # d_hat = xc2 = xh2 + Lc2 (y - xh0)
        d = Lc[2] * y_row
        d[:, _XC + 2] += 1.0
        d[:, _XC + 0] -= Lc[2]
        out["d_hat"] = d
        return _Loop(M, X, out, neg)
    exact = lane.derivative == "exact"
    if not exact:
        w1, w2 = (algebraic_weights(lane.window, ts) if lane.derivative == "algebraic"
                  else difference_weights(ts))
        if unity and z.shape[0] >= w1.shape[0]:
            # sum_p c_p z_k^-p = sum_p c_p exp(-2 pi j k p / N): the FFT of the weights, newest first
            W1, W2 = np.fft.fft(w1[::-1], z.shape[0]), np.fft.fft(w2[::-1], z.shape[0])
        else:
            W1, W2 = _fir(w1, zinv), _fir(w2, zinv)
        neg = w1.shape[0] - 1
    # the exact estimator: y' = g qm' + d_out', y'' = g qm''(with u(n-1)) + d_out''
    acc_row = np.zeros((nw, k + _NEXO), dtype=np.complex128)  # g qm'' at t_n with U_p(n-1), v_in(n), tau(n)
    acc_row[:, _QM] = g * pl.A[1, 0]
    acc_row[:, _DQM] = g * pl.A[1, 1]
    acc_row[:, _UP] = g * pl.b_v[1] * zinv
    acc_row[:, k + _VIN] = g * pl.b_v[1]
    acc_row[:, k + _TAU] = g * pl.b_tau[1]
    if exact:
        dy_row = np.zeros_like(y_row)
        dy_row[:, _DQM] = g
        dy_row[:, k + _DDO] = 1.0
        ddy_row = acc_row.copy()
        ddy_row[:, k + _DDDO] += 1.0
    else:
        dy_row = W1[:, None] * y_row
        ddy_row = W2[:, None] * y_row
    b = lane.b_hat
    # b u - [u(n-1) b, MFC] - r'' - kp e - kd (r' - y') + [F: y'', MFC] - [I, PID] = 0, as a row over [v, w]
    law = np.zeros_like(y_row)
    law[:, _UC] = b
    law[:, k + _DDR] -= 1.0
    law -= lane.kp * e_row
    law[:, k + _DR] -= lane.kd
    law += lane.kd * dy_row
    if isinstance(lane, MFC):
        f_row = ddy_row.copy()  # eq. (24): F = y'' - alpha_hat u(n-1)
        f_row[:, _UC] -= b * zinv
        law += f_row
        out["d_hat"] = f_row
        neg = max(neg, 1)
    elif n_obs:
        law[:, _XC] -= 1.0
        # I(n+1) = I(n) + k_i T_s e(n)
        r = _XC
        i_row = -lane.ki * ts * e_row
        i_row[:, _XC] += z - 1.0
        M[:, r, :] = i_row[:, :k]
        X[:, r, :] = -i_row[:, k:]
    M[:, row, :] = law[:, :k]
    X[:, row, :] = -law[:, k:]
    return _Loop(M, X, out, neg)


def _exogenous(name: str, omega: Array, z: CArray, pl: _Plant) -> tuple[CArray, CArray]:
    """For a unit sine at input ``name``: the exogenous phasors w (nw, NEXO) and the plant forcing (nw, 2)."""
    nw = omega.shape[0]
    s = 1j * omega
    w = np.zeros((nw, _NEXO), dtype=np.complex128)
    force = np.zeros((nw, 2), dtype=np.complex128)
    if name == "reference":
        w[:, _R], w[:, _DR], w[:, _DDR] = 1.0, s, s * s
    elif name == "output_disturbance":
        w[:, _DO], w[:, _DDO], w[:, _DDDO] = 1.0, s, s * s
    elif name == "noise":
        w[:, _N] = 1.0
    else:
        bvec = pl.b_v if name == "input_disturbance" else pl.b_tau
        w[:, _VIN if name == "input_disturbance" else _TAU] = 1.0
        # x(T) from x(0) = 0 under the sine e^{s t} = (e^{s T} I - e^{A T}) (s I - A)^-1 b (the matrices commute)
        eye = np.eye(2)
        sIA = s[:, None, None] * eye - pl.A
        part = np.linalg.solve(sIA, np.broadcast_to(bvec, (nw, 2))[..., None])[..., 0]
        force = z[:, None] * part - part @ pl.Ad.T
    return w, force


def _solve(loop: _Loop, w: CArray, force: CArray) -> tuple[CArray, dict[str, CArray]]:
    """The unknown phasors v (nw, k, m) and the outputs (nw, m) for m sets of exogenous phasors w (nw, NEXO, m)
    and plant forcings (nw, 2, m)."""
    rhs = loop.X @ w
    rhs[:, :2] += force
    v: CArray = np.linalg.solve(loop.M, rhs).astype(np.complex128, copy=False)
    full = np.concatenate([v, w], axis=1)
    return v, {name: np.einsum("fi,fim->fm", row, full) for name, row in loop.out.items()}


def _loop_gain(loop: _Loop) -> CArray:
    """L = -U_c / U_p with the loop broken at the plant input (every exogenous input zero)."""
    M = loop.M.copy()
    M[:, _UP, _UC] = 0.0  # U_p is no longer the controller's voltage, but the unit input
    rhs = np.zeros(M.shape[:2], dtype=np.complex128)
    rhs[:, _UP] = 1.0
    v: CArray = np.linalg.solve(M, rhs[..., None])[..., 0].astype(np.complex128, copy=False)
    result: CArray = -v[:, _UC]
    return result


def _crossings(x: Array, level: float) -> NDArray[np.intp]:
    """Indices i with the segment [i, i+1] of x crossing ``level``."""
    above = x >= level
    return np.flatnonzero(above[:-1] != above[1:])


def _interp(i: int, a: Array, level: float, lw: Array) -> float:
    """log-frequency where the segment i of ``a`` reaches ``level`` (linear in log omega)."""
    t = (level - a[i]) / (a[i + 1] - a[i])
    return float(np.exp(lw[i] + t * (lw[i + 1] - lw[i])))


def _margins(omega: Array, L: CArray) -> Margins:
    """Margins of the loop gain ``L`` sampled densely at the increasing frequencies ``omega``."""
    lw = np.log(omega)
    mag_db = 20.0 * np.log10(np.maximum(np.abs(L), 1e-300))
    phase = np.degrees(np.unwrap(np.angle(L)))
    pm = wc = None
    w_top = None  # the highest gain crossover
    for i in _crossings(mag_db, 0.0):
        t = (0.0 - mag_db[i]) / (mag_db[i + 1] - mag_db[i])
        ph = phase[i] + t * (phase[i + 1] - phase[i])
        margin = (ph + 180.0) % 360.0
        margin = margin - 360.0 if margin > 180.0 else margin
        wi = _interp(int(i), mag_db, 0.0, lw)
        w_top = wi
        if pm is None or margin < pm:
            pm, wc = float(margin), wi
    # phase crossovers: the phase passes -180 + 360 k; the one nearest the highest gain crossover counts (a
    # double integrator's and an integrator's phase crosses -180 deg far below it too, where |L| >> 1)
    gm = wp = None
    turns = (phase + 180.0) / 360.0
    cells = np.floor(turns)
    best = math.inf
    for i in np.flatnonzero(cells[:-1] != cells[1:]):
        level = float(max(cells[i], cells[i + 1]))
        t = (level - turns[i]) / (turns[i + 1] - turns[i])
        m = mag_db[i] + t * (mag_db[i + 1] - mag_db[i])
        wi = _interp(int(i), turns, level, lw)
        dist = 0.0 if w_top is None else abs(math.log(wi / w_top))
        if w_top is None and m < 0.0:
            dist = -m  # no gain crossover: the crossover where |L| is largest
        if dist < best:
            best, gm, wp = dist, float(-m), wi
    return Margins(None if gm is None else 10.0 ** (gm / 20.0), gm, wp, pm, wc)


_Poles = tuple[CArray | None, float | None, bool]


def _estimator(lane: MFC | PD, ts: float) -> tuple[Array, Array] | None:
    """The FIR weights (oldest sample first) of y' and y'', or None for the exact derivatives."""
    if lane.derivative == "exact":
        return None
    return algebraic_weights(lane.window, ts) if lane.derivative == "algebraic" else difference_weights(ts)


def _controller_order(lane: ADRC | MFC | PD, ts: float) -> int:
    """States of the controller as a state space: the ESO's, or the estimator's delay line, u(n-1) and the
    integral."""
    if isinstance(lane, ADRC):
        return lane.order
    line = 0 if lane.derivative == "exact" else (lane.window if lane.derivative == "algebraic" else 3) - 1
    return line + (1 if isinstance(lane, MFC) else int(lane.ki > 0))


def _controller_ss(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> Any:
    """The controller as the kernel runs it, as a discrete-time state space from the plant's outputs [y, y',
    y''] (see :func:`_plant`; only the exact estimator reads the last two) to the
    voltage u, every reference and disturbance zero. With the plant it is the loop whose poles python-control
    computes; the frequency responses come from the same equations in z (:func:`_build_z`), and a test holds
    the two equal."""
    import control as ct

    if isinstance(lane, ADRC):
        eso, Ao, Kc = _eso_recursion(lane, ts)
        n = lane.order
        Lc, Gam = eso.Lc, eso.Gamma
        # eqs. (9), (19) from the corrected state xc = xh + Lc (y - xh0): u = -(kp y + kd xc1 + xc2) / b
        Cu = np.zeros(n)
        Cu[0] = lane.kd * Lc[1] + Lc[2]
        Cu[1], Cu[2] = -lane.kd, -1.0
        Cu /= lane.beta_hat
        du = -(lane.kp + lane.kd * Lc[1] + Lc[2]) / lane.beta_hat
        A = Ao + np.outer(Gam, Cu)
        B = np.zeros((n, 3))
        B[:, 0] = Kc + Gam * du
        D = np.array([[du, 0.0, 0.0]])
        return ct.ss(A, B, Cu[None, :], D, ts)
    b = lane.b_hat
    weights = _estimator(lane, ts)
    m = 0 if weights is None else weights[0].shape[0] - 1  # the delay line y(n-1) ... y(n-m)
    mfc = isinstance(lane, MFC)
    ki = lane.ki if isinstance(lane, PD) else 0.0
    integral = ki > 0
    k = m + int(mfc) + int(integral)
    A = np.zeros((k, k))
    B = np.zeros((k, 3))
    C = np.zeros(k)
    D = np.zeros(3)
    if m > 1:
        A[1:m, : m - 1] = np.eye(m - 1)
    if m:
        B[0, 0] = 1.0
    # y' and y'' as rows over [states], [inputs]
    dy_x, dy_in, ddy_x, ddy_in = np.zeros(k), np.zeros(3), np.zeros(k), np.zeros(3)
    if weights is None:
        dy_in[1] = 1.0
        ddy_in[2] = 1.0
    else:
        w1, w2 = weights[0][::-1], weights[1][::-1]  # newest first: w[0] multiplies y(n), w[i] y(n-i)
        dy_in[0], ddy_in[0] = w1[0], w2[0]
        dy_x[:m], ddy_x[:m] = w1[1:], w2[1:]
    # b u = -kp y - kd y' [+ b u(n-1) - y'', MFC eqs. (17), (24)] [+ I, PID]
    C -= lane.kd * dy_x
    D -= lane.kd * dy_in
    D[0] -= lane.kp
    if mfc:
        C -= ddy_x
        D -= ddy_in
        C[m] += b
    if integral:  # I(n+1) = I(n) + k_i T_s e(n), e = -y
        C[m] += 1.0
        A[m, m] = 1.0
        B[m, 0] = -ki * ts
    C /= b
    D /= b
    if mfc:  # u(n-1) is the state m
        A[m] = C
        B[m] = D
    return ct.ss(A, B, C[None, :], D[None, :], ts)


def _listed(poles: CArray) -> _Poles:
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0
    return poles, radius, radius < 1.0


def _poles(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> tuple[_Poles, _Poles]:
    """The closed loop's poles and the loop gain's (plant and controller each on its own), each as (poles or
    None, max |pole| or None, all inside the unit circle): python-control's feedback interconnection of the
    ZOH plant and the controller and its eigenvalues, up to POLE_DEGREE_MAX states; above (a long FIR window)
    no list, stability by the argument principle on the equations in z."""
    import control as ct

    if 2 + _controller_order(lane, ts) > POLE_DEGREE_MAX:
        return _poles_by_winding(lane, pl, ts)
    K = _controller_ss(lane, pl, ts)
    closed = ct.feedback(pl.ss, K, sign=1)  # u = K(y, y', ...): the controller's voltage is the plant's
    opened = np.concatenate([pl.ss.poles(), K.poles()])
    return _listed(np.asarray(closed.poles(), dtype=np.complex128)), _listed(opened.astype(np.complex128))


def _poles_by_winding(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> tuple[_Poles, _Poles]:
    """Roots of z^neg det M(z), interpolated at roots of unity (an FFT gives the coefficients): of the closed
    loop, and of the loop broken at the plant input."""
    probe = _build_z(lane, pl, ts, np.array([1.0 + 0j]))
    k = probe.M.shape[1]
    degree = probe.neg + (k - 2)  # z appears in the 2 plant rows and each controller state's row
    size = 1 << max(4, int(math.ceil(math.log2(degree + 1))))
    zs = np.exp(2j * math.pi * np.arange(size) / size)
    M = _build_z(lane, pl, ts, zs, unity=True).M
    closed = _roots(np.linalg.det(M) * zs**probe.neg, degree)
    M[:, _UP, _UC] = 0.0
    return closed, _roots(np.linalg.det(M) * zs**probe.neg, degree)


def _roots(values: CArray, degree: int) -> _Poles:
    """The roots of the polynomial of ``degree`` whose values at the len(values)-th roots of unity are given."""
    size = values.shape[0]
    if not np.all(np.isfinite(values)):  # gains so extreme that the determinant overflows: no verdict to give
        return None, None, False
    coef = (np.fft.fft(values) / size)[: degree + 1]  # coef[j] multiplies z^j
    scale = float(np.max(np.abs(coef)))
    top = degree
    while top > 0 and abs(coef[top]) <= 1e-12 * scale:
        top -= 1
    if top <= POLE_DEGREE_MAX:
        roots: CArray = np.roots(coef[top::-1]).astype(np.complex128)
        radius = float(np.max(np.abs(roots))) if roots.size else 0.0
        return roots, radius, radius < 1.0
    # the argument principle: zeros inside the unit circle = winding number of p(e^{j theta}) around 0
    fine = 1 << int(math.ceil(math.log2(16 * (top + 1))))
    vals = np.fft.ifft(coef[: top + 1], fine) * fine
    winding = np.sum(np.diff(np.unwrap(np.angle(np.append(vals, vals[0]))))) / (2 * math.pi)
    return None, None, bool(round(float(winding)) == top)


def _check_omega(omega: ArrayLike, ts: float) -> Array:
    w = np.asarray(omega, dtype=np.float64).ravel()
    nyq = math.pi / ts
    if w.size == 0 or w.size > MAX_FREQUENCIES:
        raise ScenarioError(f"omega: {w.size} frequencies; allowed 1 .. {MAX_FREQUENCIES}")
    bad = w[~((w > 0.0) & (w < nyq))] if np.all(np.isfinite(w)) else w[~np.isfinite(w)]
    if bad.size:
        raise ScenarioError(f"omega = {float(bad[0]):g} rad/s: allowed 0 < omega < pi/ts = {nyq:g} rad/s "
                            "(the Nyquist frequency of the samples)")
    return w


def _check_names(names: Sequence[str], allowed: Sequence[str], what: str) -> tuple[str, ...]:
    for n in names:
        if n not in allowed:
            raise ScenarioError(f"{what} = {n!r}: unknown; allowed: {', '.join(allowed)}")
    return tuple(names)


def neglected(scenario: Scenario) -> tuple[str, ...]:
    """What the linear view of this scenario leaves out, in words."""
    p = scenario.plant
    out = []
    if p.f_c > 0:
        out.append(f"Coulomb friction f_c = {p.f_c:g} Nm (nonlinear: left out)")
    if p.u_max is not None:
        out.append(f"voltage saturation |u| <= {p.u_max:g} V (left out: the view holds while u stays inside)")
    if scenario.measurement.quantization > 0:
        out.append(f"quantisation {scenario.measurement.quantization:g} rad (left out)")
    out.append("gravity's sin(eta qm) linearised about the rest point")
    return tuple(out)



def preload() -> None:
    """Import the linear-systems library (python-control, with SciPy's signal and stats) ahead of the first
    analysis: a few seconds of imports that a service would rather spend at start-up than in a first request."""
    import control  # noqa: F401


DEFAULT_POINTS = 200
MAX_REQUEST_FREQUENCIES: Final = 2000  # in one request: what the REST API and the CLI accept


def default_omega(ts: float, n: int = DEFAULT_POINTS) -> Array:
    """n log-spaced frequencies from 0.1 rad/s to 0.9 of the Nyquist frequency pi/ts [rad/s]."""
    return np.geomspace(0.1, 0.9 * math.pi / ts, n)


def disturbance_markers(scenario: Scenario) -> list[dict[str, Any]]:
    """The scenario's sine disturbance terms (frequency [rad/s], where, input, amplitude): where Bode plots of
    the scenario get their vertical markers."""
    return [{"frequency_rad_s": t.frequency, "where": t.where, "input": WHERE_INPUT[t.where],
             "amplitude": t.amplitude}
            for t in scenario.disturbance.terms() if t.kind == "sine" and t.frequency > 0]


def disturbance_input(scenario: Scenario) -> str | None:
    """The input where the scenario's (first) disturbance term enters, or None without one."""
    terms = scenario.disturbance.terms()
    return WHERE_INPUT[terms[0].where] if terms else None


def _eso_recursion(lane: ADRC, ts: float) -> tuple[Any, Array, Array]:
    """The lane's discrete ESO and its recursion in the predicted state: with the corrected state
    xc = (I - Lc e0') xh + Lc y (u from xc, eqs. (9), (19)) and xh(n+1) = Phi xc + Gam u + Lp (y - xc0),
    xh(n+1) = Ao xh + Kc y + Gam u. Returns (eso, Ao, Kc)."""
    eso = discretize(lane.omega, lane.beta_hat, lane.order, ts, lane.discretization)
    Lc, Lp, Phi = eso.Lc, eso.Lp, eso.Phi
    e0 = np.zeros(lane.order)
    e0[0] = 1.0
    Ao = Phi @ (np.eye(lane.order) - np.outer(Lc, e0)) - (1.0 - Lc[0]) * np.outer(Lp, e0)
    Kc = Phi @ Lc + (1.0 - Lc[0]) * Lp
    return eso, Ao, Kc


def analyze(scenario: Scenario, omega: ArrayLike | None = None, inputs: Sequence[str] = INPUTS,
            outputs: Sequence[str] = OUTPUTS, q_rest: float | None = None) -> Analysis:
    """The linearised sampled-data loop of every lane of ``scenario`` at the frequencies ``omega``.

    Parameters
    ----------
    scenario : a validated scenario; its lanes, plant, T_s and measurement are used.
    omega : frequencies [rad/s], shape (nw,), each in (0, pi / ts); default :func:`default_omega`.
    inputs, outputs : names from :data:`INPUTS` and :data:`OUTPUTS` (``d_hat`` is skipped for PD lanes).
    q_rest : the controlled output's rest angle [rad] to linearise about (default: the plant's start).

    Returns
    -------
    Analysis : per lane, ``responses[input][output]`` (complex, output unit per input unit), the loop gain at
    the plant input with its margins, the closed-loop poles in z and whether the loop is stable, and D_hat/D.
    """
    w = _check_omega(default_omega(scenario.ts) if omega is None else omega, scenario.ts)
    ins = _check_names(inputs, INPUTS, "inputs")
    outs = _check_names(outputs, OUTPUTS, "outputs")
    op = operating_point(scenario, q_rest)
    pl = _plant(scenario, op)
    ts = scenario.ts
    z = np.exp(1j * w * ts)
    lanes: dict[str, LaneAnalysis] = {}
    nyq = math.pi / ts
    grid = np.geomspace(nyq * 1e-6, nyq * 0.9999, MARGIN_GRID)
    exo = [_exogenous(inp, w, z, pl) for inp in ins]
    wx = np.stack([e[0] for e in exo], axis=2)  # (nw, NEXO, n_inputs)
    force = np.stack([e[1] for e in exo], axis=2)  # (nw, 2, n_inputs)
    z_all = np.concatenate([z, np.exp(1j * grid * ts)])
    for name, lane in scenario.lanes.items():
        try:
            lanes[name] = _lane(scenario, op, name, lane, pl, w, z_all, grid, wx, force, ins, outs)
        except np.linalg.LinAlgError:
            raise ScenarioError(f"lanes.{name}: the linearised loop is singular at one of the frequencies (a "
                                "closed-loop pole on the unit circle there); move the frequencies or the gains"
                                ) from None
    return Analysis(scenario, ts, w, op, lanes, neglected(scenario))


def _lane(scenario: Scenario, op: OperatingPoint, name: str, lane: ADRC | MFC | PD, pl: _Plant, w: Array,
          z_all: CArray, grid: Array, wx: CArray, force: CArray, ins: tuple[str, ...],
          outs: tuple[str, ...]) -> LaneAnalysis:
    """One lane: its closed loop at the caller's frequencies, its loop gain there and on ``grid``, its poles."""
    ts = scenario.ts
    nw = w.shape[0]
    both = _build_z(lane, pl, ts, z_all)
    L_all = _loop_gain(both)
    loop = _Loop(both.M[:nw], both.X[:nw], {k: r[:nw] for k, r in both.out.items()}, both.neg)
    v, sol = _solve(loop, wx, force)
    responses: dict[str, dict[str, FrequencyResponse]] = {}
    estimation: dict[str, FrequencyResponse] = {}
    d_true = _lumped(v, lane, pl, wx) if "d_hat" in sol else None
    for j, inp in enumerate(ins):
        responses[inp] = {
            o: FrequencyResponse(inp, o, f"{OUTPUT_UNITS[o]}/{INPUT_UNITS[inp]}", w, sol[o][:, j])
            for o in outs if o in sol
        }
        if d_true is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = sol["d_hat"][:, j] / d_true[:, j]
            estimation[inp] = FrequencyResponse(inp, "d_hat/d", "1", w, ratio)
    (poles, radius, stable), (open_poles, _, _) = _poles(lane, pl, ts)
    n_open = None if open_poles is None else int(np.sum(np.abs(open_poles) > math.exp(UNSTABLE_RATE * ts)))
    margins = _margins(grid, L_all[nw:])
    return LaneAnalysis(
        name, lane.controller, w, responses,
        FrequencyResponse("plant_input", "loop_gain", "V/V", w, L_all[:nw]),
        margins, poles, radius, stable, n_open, _linear_range(scenario, op, lane, margins), estimation)


def _lumped(v: CArray, lane: ADRC | MFC | PD, pl: _Plant, wx: CArray) -> CArray:
    """The lumped disturbance the estimator chases, D = y'' - b_hat u at t_n+ (the kernel's d_total)."""
    g = pl.out_gain
    acc = pl.A[1, 0] * v[:, _QM] + pl.A[1, 1] * v[:, _DQM] + pl.b_v[1] * (v[:, _UP] + wx[:, _VIN]) \
        + pl.b_tau[1] * wx[:, _TAU]
    result: CArray = g * acc - lane.b_hat * v[:, _UC] + wx[:, _DDDO]  # (nw, m)
    return result
