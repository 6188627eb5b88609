"""ADRC (section II-A, IV-B) against analytic results.

- eso_gains: |sI - (A - L C)| = (s + omega)^N, eq. (22)/(23) and its extension to N = 4, 5;
- discretize: the error matrix's characteristic polynomial is (z - (1 - omega T))^N (Euler) or
  (z - exp(-omega T))^N (ZOH); the ZOH gains for N = 3 equal Miklosovic, Radke and Gao's closed form;
- the engine's ADRC loop, on a plant that fits the model (a pure double integrator), against the exact
  sampled-data solution built here by hand, and against eq. (20), e'' + k_d e' + k_p e = 0;
- D_hat: its estimation error obeys the autonomous recurrence of (z - b)^N; it converges to a constant
  disturbance of known size (load torque, input voltage) for n_ext = 1, 2, 3; and it lags a sinusoidal one
  by the continuous observer's transfer function, improving with n_ext as the paper suggests for case C3.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
import scipy.linalg as sla

from sim_core import Scenario, simulate, validate
from sim_core.controllers.adrc import continuous_model, discretize, discretize_many, eso_gains

K_I, J, R, ETA = 0.241, 0.083, 2.23, 1 / 21
BETA_MOTOR = K_I / (J * R)  # qm'' = BETA_MOTOR v for the ideal plant
KP, KD = 6.0, 3.0

# M = 0, no friction, no back-EMF: the motor angle is exactly a double integrator of the voltage
IDEAL_PLANT: dict[str, Any] = {"M": 0.0, "f_c": 0.0, "f_v": 0.0, "k_e": 0.0, "output": "motor", "u_max": None}


def _binomial_poly(n: int, root: float) -> np.ndarray:
    """Coefficients of (x - root)^n, highest power first, from the binomial theorem."""
    return np.array([math.comb(n, k) * (-root) ** k for k in range(n + 1)])


def _adrc_scenario(plant: dict[str, Any], reference: dict[str, Any], duration: float, ts: float = 1e-3,
                   disturbance: dict[str, Any] | None = None, **lane: Any) -> Scenario:
    cfg = {"controller": "adrc", "beta_hat": BETA_MOTOR, "kp": KP, "kd": KD, "omega": 2000.0,
           "discretization": "zoh"}
    cfg.update(lane)
    data: dict[str, Any] = {"duration": duration, "ts": ts, "plant": plant, "reference": reference,
                            "lanes": {"adrc": cfg}}
    if disturbance is not None:
        data["disturbance"] = disturbance
    return validate(data)


def _signals(sc: Scenario) -> dict[str, np.ndarray]:
    res = simulate(sc).lanes["adrc"]
    assert res.success and res.signals is not None
    return res.signals


# ------------------------------------------------------------------------------ observer gains


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("omega", [1.0, 300.0, 2000.0])
def test_continuous_eso_poles_all_at_minus_omega(n: int, omega: float) -> None:
    A, B, C = continuous_model(n, 1.0)
    assert np.array_equal(A, np.eye(n, k=1)) and C[0] == 1.0 and B[1] == 1.0
    L = eso_gains(omega, n)
    coeffs = np.poly(A - np.outer(L, C))
    np.testing.assert_allclose(coeffs, _binomial_poly(n, -omega), rtol=1e-11, atol=0)


def test_eq23_gains() -> None:
    w = 300.0
    np.testing.assert_allclose(eso_gains(w, 3), [3 * w, 3 * w**2, w**3], rtol=1e-15)


# ------------------------------------------------------------------------------ discrete observers


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("omega,ts", [(300.0, 1e-3), (1500.0, 1e-3), (50.0, 1e-4)])
def test_euler_error_matrix_polynomial(n: int, omega: float, ts: float) -> None:
    eso = discretize(omega, 1.3, n, ts, "euler")
    np.testing.assert_allclose(np.poly(eso.error_matrix()), _binomial_poly(n, 1 - omega * ts), rtol=0, atol=1e-11)
    # forward Euler of eq. (8): Phi = I + T A, Gamma = T B, Lp = T L, no correction
    A, B, _ = continuous_model(n, 1.3)
    np.testing.assert_allclose(eso.Phi, np.eye(n) + ts * A, rtol=0, atol=0)
    np.testing.assert_allclose(eso.Gamma, ts * B, rtol=0, atol=0)
    np.testing.assert_allclose(eso.Lp, ts * eso_gains(omega, n), rtol=1e-15)
    assert np.all(eso.Lc == 0.0)


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("omega,ts", [(300.0, 1e-3), (2000.0, 1e-3), (5000.0, 1e-3), (50.0, 1e-4)])
def test_zoh_error_matrix_polynomial(n: int, omega: float, ts: float) -> None:
    beta = 1.3
    eso = discretize(omega, beta, n, ts, "zoh")
    np.testing.assert_allclose(np.poly(eso.error_matrix()), _binomial_poly(n, math.exp(-omega * ts)), rtol=0,
                               atol=1e-11)
    # (I - Lc C) Phi has the same spectrum as Phi (I - Lc C): check the "current observer" form too
    C = np.zeros(n)
    C[0] = 1.0
    current = (np.eye(n) - np.outer(eso.Lc, C)) @ eso.Phi
    np.testing.assert_allclose(np.poly(current), _binomial_poly(n, math.exp(-omega * ts)), rtol=0, atol=1e-11)
    # the exact zero-order-hold discretisation of the model, from SciPy's expm of the augmented matrix
    A, B, _ = continuous_model(n, beta)
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B
    E = sla.expm(aug * ts)
    np.testing.assert_allclose(eso.Phi, E[:n, :n], rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(eso.Gamma, E[:n, n], rtol=1e-13, atol=1e-20)
    assert np.all(eso.Lp == 0.0)


@pytest.mark.parametrize("method", ["euler", "zoh"])
@pytest.mark.parametrize("n", [3, 4, 5])
def test_discretize_many_is_discretize_one_by_one_bit_for_bit(method: str, n: int) -> None:
    rng = np.random.default_rng(n)
    ts = rng.choice([1e-4, 5e-4, 1e-3, 2e-3], 40)
    omega = rng.uniform(0.01, 1.99, 40) / ts if method == "euler" else rng.uniform(1.0, 1e5, 40)
    beta = rng.uniform(0.01, 1e3, 40)
    many = discretize_many(omega.tolist(), beta.tolist(), n, ts.tolist(), method)
    for i in range(40):
        one = discretize(float(omega[i]), float(beta[i]), n, float(ts[i]), method)
        for got, want in zip(many, (one.Phi, one.Gamma, one.Lp, one.Lc), strict=True):
            assert got[i].tobytes() == want.tobytes(), i


def _miklosovic_lc(omega: float, T: float) -> np.ndarray:
    b = math.exp(-omega * T)
    return np.array([1 - b**3, 1.5 / T * (1 - b) ** 2 * (1 + b), (1 - b) ** 3 / T**2])


@pytest.mark.parametrize("omega,T", [(300.0, 1e-3), (2000.0, 1e-3), (10.0, 0.1), (1.0, 1.0)])
def test_zoh_gains_equal_miklosovic_closed_form(omega: float, T: float) -> None:
    # the closed form itself: (I - Lc C) Phi has the characteristic polynomial (z - b)^3 (checked independently
    # of discretize: Phi written out, the polynomial from the trace, the principal minors and the determinant)
    b = math.exp(-omega * T)
    l1, l2, l3 = _miklosovic_lc(omega, T)
    Phi = np.array([[1.0, T, T * T / 2], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    M = Phi - np.outer([l1, l2, l3], Phi[0])
    trace = np.trace(M)
    minors = sum(np.linalg.det(M[np.ix_([i, j], [i, j])]) for i, j in ((0, 1), (0, 2), (1, 2)))
    det = np.linalg.det(M)
    np.testing.assert_allclose([trace, minors, det], [3 * b, 3 * b * b, b**3], rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(discretize(omega, 0.7, 3, T, "zoh").Lc, [l1, l2, l3], rtol=1e-11)


# ------------------------------------------------------------------------------ the loop on a double integrator


def _closed_loop_map(n: int, omega: float, ts: float, method: str, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """One sample of plant [q, q'] (exact ZOH of q'' = beta u) + ESO (stored state) + eqs. (9), (19) with a
    zero reference, written out by hand: Euler from eq. (8) directly, ZOH from expm and (for N = 3) the
    Miklosovic gains."""
    A = np.eye(n, k=1)
    B = np.zeros(n)
    B[1] = beta
    L = np.array([math.comb(n, i) * omega**i for i in range(1, n + 1)])
    if method == "euler":
        Phi, Gam, Lp, Lc = np.eye(n) + ts * A, ts * B, ts * L, np.zeros(n)
    else:
        assert n == 3
        Phi = sla.expm(A * ts)
        Gam = np.array([beta * ts * ts / 2, beta * ts, 0.0])
        Lp, Lc = np.zeros(n), _miklosovic_lc(omega, ts)
    N = 2 + n
    Mcl = np.zeros((N, N))
    for j in range(N):
        s = np.zeros(N)
        s[j] = 1.0
        q, dq, xh = s[0], s[1], s[2:]
        xc = xh + Lc * (q - xh[0])  # correct with y(n) = q(n)
        u = (KP * (0.0 - q) + KD * (0.0 - xc[1]) - xc[2]) / beta  # eqs. (9), (19)
        x_next = Phi @ xc + Gam * u + Lp * (q - xc[0])
        Mcl[:, j] = np.concatenate([[q + ts * dq + beta * ts * ts / 2 * u, dq + beta * ts * u], x_next])
    return Mcl, Lc


@pytest.mark.parametrize("method,n,omega", [("zoh", 3, 2000.0), ("zoh", 3, 300.0), ("euler", 3, 300.0),
                                            ("euler", 4, 300.0), ("euler", 5, 100.0)])
def test_engine_loop_equals_sampled_data_solution(method: str, n: int, omega: float) -> None:
    """Plant at qm0 = 0.5, observer at zero: the engine's q, dq, u and D_hat equal the powers of the closed-loop
    matrix built by hand."""
    ts = 1e-3
    sc = _adrc_scenario({**IDEAL_PLANT, "qm0": 0.5}, {"kind": "constant", "amplitude": 0.0}, 1.0,
                        n_ext=n - 2, omega=omega, discretization=method)
    sig = _signals(sc)
    Mcl, Lc = _closed_loop_map(n, omega, ts, method, BETA_MOTOR)
    s = np.zeros(2 + n)
    s[0] = 0.5
    states = []
    for _ in range(sc.n_samples):
        states.append(s)
        s = Mcl @ s
    S = np.array(states)
    scale = np.max(np.abs(S), axis=0)
    np.testing.assert_allclose(sig["q"], S[:, 0], rtol=0, atol=1e-9 * scale[0])
    np.testing.assert_allclose(sig["dq"], S[:, 1], rtol=0, atol=1e-9 * scale[1])
    # the recorded D_hat is the estimate after the correction with y(n), the one u(n) uses
    d_hat = S[:, 4] + Lc[2] * (S[:, 0] - S[:, 2])
    np.testing.assert_allclose(sig["d_hat"], d_hat, rtol=0, atol=1e-9 * np.max(np.abs(d_hat)))
    assert np.max(np.abs(d_hat)) > 1.0 and np.max(np.abs(S[:, 0])) == 0.5


@pytest.mark.parametrize("omega", [300.0, 2000.0])
@pytest.mark.parametrize("n_ext", [1, 2, 3])
def test_estimation_error_is_autonomous_for_zoh(omega: float, n_ext: int) -> None:
    """A plant that fits the model, started away from the observer: the ZOH observer's error evolves by itself,
    e(n+1) = (I - Lc C) Phi e(n), so D_hat(n) = -e_3(n) obeys the recurrence of (z - b)^N whatever u does."""
    sc = _adrc_scenario({**IDEAL_PLANT, "qm0": 0.5}, {"kind": "sine", "amplitude": 1.0}, 0.1, n_ext=n_ext,
                        omega=omega)
    d = _signals(sc)["d_hat"]
    N = 2 + n_ext
    residual = np.convolve(d, _binomial_poly(N, math.exp(-omega * sc.ts)), mode="valid")
    assert np.max(np.abs(d)) > 1e3  # the peaking is real, the recurrence is not trivially satisfied
    assert np.max(np.abs(residual)) < 1e-12 * np.max(np.abs(d))


def _eq20(e0: float, de0: float, t: np.ndarray) -> np.ndarray:
    """Solution of e'' + k_d e' + k_p e = 0 (eq. (20)); k_d^2 < 4 k_p: underdamped."""
    sigma, wd = KD / 2, math.sqrt(KP - KD * KD / 4)
    return np.exp(-sigma * t) * (e0 * np.cos(wd * t) + (de0 + sigma * e0) / wd * np.sin(wd * t))


@pytest.mark.parametrize("reference,e0,de0", [({"kind": "constant", "amplitude": 0.5}, 0.5, 0.0),
                                              ({"kind": "sine", "amplitude": 1.0, "frequency": 1.0}, 0.0, 1.0)])
def test_error_dynamics_eq20(reference: dict[str, Any], e0: float, de0: float) -> None:
    """An initial tracking error from the reference (plant and observer at rest, consistent): eq. (20).

    The sampled loop equals eq. (20) up to the zero-order hold, an O(T_s) effect (a delay of about T_s / 2):
    halving T_s halves the gap, and the gap is below T_s max|e'|."""
    gaps = []
    for ts in (1e-3, 5e-4):
        sc = _adrc_scenario(IDEAL_PLANT, reference, 6.0, ts=ts)
        sig = _signals(sc)
        t = sig["t"]
        ec = _eq20(e0, de0, t)
        # the engine's error is the true error and q' matches too: the observer never leaves the plant
        np.testing.assert_allclose(sig["e"], sig["e_true"], rtol=0, atol=0)
        dec = np.gradient(ec, t)
        gap = float(np.max(np.abs(sig["e"] - ec)))
        assert gap < ts * np.max(np.abs(dec))
        gaps.append(gap)
    assert 1.8 < gaps[0] / gaps[1] < 2.2, gaps
    assert abs(sig["e"][0] - e0) == 0.0
    assert np.max(np.abs(sig["e"])) > 0.1  # a real transient


def test_error_dynamics_eq20_after_observer_transient() -> None:
    """Plant started at qm0 = 0.5 with the observer at zero: once the observer has converged (its error decays
    as n^2 b^n) the tracking error obeys eq. (20) from whatever state the transient left, to O(T_s). The
    transient itself is not eq. (20) from e(0) = -0.5: the high-gain observer attributes the offset to a
    disturbance and the loop drives the plant to the observer's nominal state within a few 1/omega."""
    ts, omega = 1e-3, 2000.0
    sc = _adrc_scenario({**IDEAL_PLANT, "qm0": 0.5}, {"kind": "constant", "amplitude": 0.0}, 6.0, omega=omega)
    sig = _signals(sc)
    t, e = sig["t"], sig["e"]
    k1 = 40  # b^40 * 40^2 ~ 1e-32
    assert abs(e[k1]) < 0.01 * 0.5  # the peaking transient removed almost all of the initial offset
    ec = _eq20(float(e[k1]), float(-sig["dq"][k1]), t[k1:] - t[k1])
    assert np.max(np.abs(e[k1:] - ec)) < ts * 0.5 * np.max(np.abs(e[k1:])) + 1e-9


# ------------------------------------------------------------------------------ D_hat against known disturbances


CONSTANT_DISTURBANCES = {
    # load torque tau_d at the link side: J qm'' = k_i v / R - eta tau_d  ->  D = -eta tau_d / J (motor output)
    "load_motor": ({"kind": "constant", "amplitude": 2.0, "where": "load"}, "motor", -ETA * 2.0 / J),
    # the same torque, output = link angle, beta_hat = eta k_i / (J R): D = -eta^2 tau_d / J
    "load_link": ({"kind": "step", "amplitude": 2.0, "t0": 0.5, "where": "load"}, "link", -ETA * ETA * 2.0 / J),
    # an input voltage disturbance v_d: D = beta v_d
    "input_motor": ({"kind": "step", "amplitude": -3.0, "t0": 0.2, "where": "input"}, "motor", BETA_MOTOR * -3.0),
}


@pytest.mark.parametrize("method", ["zoh", "euler"])
@pytest.mark.parametrize("n_ext", [1, 2, 3])
@pytest.mark.parametrize("case", list(CONSTANT_DISTURBANCES))
def test_d_hat_converges_to_constant_disturbance(case: str, n_ext: int, method: str) -> None:
    dist, output, d_expected = CONSTANT_DISTURBANCES[case]
    beta = BETA_MOTOR * (ETA if output == "link" else 1.0)
    omega = 300.0 if method == "euler" else 2000.0
    omega = min(omega, {1: 300.0, 2: 300.0, 3: 200.0}[n_ext]) if method == "euler" else omega
    # faster PD poles (a double pole at -20) so that eq. (20)'s transient is gone within the horizon
    sc = _adrc_scenario({**IDEAL_PLANT, "output": output}, {"kind": "constant", "amplitude": 0.3}, 4.0,
                        n_ext=n_ext, omega=omega, discretization=method, beta_hat=beta, disturbance=dist,
                        kp=400.0, kd=40.0)
    sig = _signals(sc)
    t = sig["t"]
    on = t >= dist.get("t0", 0.0)
    # the engine's truth is the analytic lumped disturbance q'' - beta_hat u
    np.testing.assert_allclose(sig["d_true"][on], d_expected, rtol=1e-12)
    np.testing.assert_allclose(sig["d_true"][~on], 0.0, rtol=0, atol=1e-12 * abs(d_expected))
    late = t > t[-1] - 0.5
    # to rounding: a 5-state observer at omega = 2000 rad/s amplifies the kernel's rounding to ~1e-8
    np.testing.assert_allclose(sig["d_hat"][late], d_expected, rtol=3e-8)
    # rejected: the tracking error returns to what eq. (20) leaves, i.e. zero
    assert np.max(np.abs(sig["e"][late])) < 1e-9
    assert np.max(np.abs(sig["e"][on])) > 1e-6  # the disturbance did disturb


@pytest.mark.parametrize("n_ext", [1, 2, 3])
def test_d_hat_exact_while_tracking_with_zoh(n_ext: int) -> None:
    """With the ZOH observer the model is exact for a held voltage and a constant D: D_hat converges to D
    (geometrically, as n^2 b^n) even while the loop tracks a sine."""
    dist, _, d_expected = CONSTANT_DISTURBANCES["load_motor"]
    sc = _adrc_scenario(IDEAL_PLANT, {"kind": "sine", "amplitude": 0.3, "frequency": 2.0}, 1.0, n_ext=n_ext,
                        omega=300.0, disturbance=dist)
    sig = _signals(sc)
    late = sig["t"] > 0.5
    np.testing.assert_allclose(sig["d_hat"][late], d_expected, rtol=1e-10)
    assert np.ptp(sig["u"][late]) > 0.3  # the voltage really moves


def _eso_disturbance_error_gain(n: int, omega: float, w: float) -> float:
    """|(D - D_hat) / D| at s = jw for the continuous ESO of order N = n with every pole at -omega: the D error
    is (s^2 + L1 s + L2) s^(N-2) / (s + omega)^N times D (plant that fits the model, D = x3, x_N' unmodelled)."""
    L = eso_gains(omega, n)
    s = 1j * w
    return float(abs((s * s + L[0] * s + L[1]) * s ** (n - 2) / (s + omega) ** n))


@pytest.mark.parametrize("n_ext", [1, 2, 3])
def test_d_hat_lag_for_sinusoidal_disturbance(n_ext: int) -> None:
    """A sinusoidal load torque (the paper's case C3 has a 12 rad/s disturbance): the steady-state estimation
    error's amplitude is the continuous ESO's transfer, about C(N, 2) (w / omega)^(N - 2) of the disturbance;
    the sampled observer approaches it as omega T_s -> 0 (omega T_s = 0.03 here)."""
    omega, w, ts = 300.0, 12.0, 1e-4
    n = 2 + n_ext
    sc = _adrc_scenario(IDEAL_PLANT, {"kind": "constant", "amplitude": 0.0}, 1.2, ts=ts, n_ext=n_ext, omega=omega,
                        disturbance={"kind": "sine", "amplitude": 2.0, "frequency": w, "where": "load"})
    sig = _signals(sc)
    t = sig["t"]
    m = t > 0.6  # the observer's own transient is over (omega t > 100)
    err = sig["d_hat"][m] - sig["d_true"][m]
    d_amp = ETA * 2.0 / J
    np.testing.assert_allclose(sig["d_true"], -d_amp * np.sin(w * t), rtol=0, atol=1e-12 * d_amp)
    X = np.column_stack([np.sin(w * t[m]), np.cos(w * t[m])])
    coef = np.linalg.lstsq(X, err, rcond=None)[0]
    assert np.max(np.abs(err - X @ coef)) < 1e-6 * np.max(np.abs(err))  # a pure sinusoid at w
    measured = float(np.hypot(*coef)) / d_amp
    expected = _eso_disturbance_error_gain(n, omega, w)
    assert math.isclose(measured, expected, rel_tol=0.03), (measured, expected)
    assert math.isclose(expected, math.comb(n, 2) * (w / omega) ** (n - 2), rel_tol=0.1)
