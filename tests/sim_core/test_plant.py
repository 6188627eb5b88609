"""The PM1R plant, eqs. (1)-(4), against hand-written equations, SciPy references and closed-form solutions.

(1) the free swing of the frictionless link (u = 0) against ``solve_ivp(DOP853)`` at tight tolerances, through
    ``plant.rhs`` + ``rk_step`` and through the compiled engine;
(2) exact-sign Coulomb friction: a spinning motor decelerates exactly linearly and then stays at rest within
    the dither bound f_c h / J; a swinging link loses exactly f_c times the distance travelled in energy and
    stops where the Filippov solution sticks;
(3) the electrical-energy state against the closed form for a constant voltage (first-order speed response);
(4) the right-hand side against eq. (3) written out by hand, for both back-EMF signs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sim_core import Scenario, simulate, validate
from sim_core.plant import Plant, friction_torque, rhs
from sim_core.solvers import ODE5, rk_step


def _ref_rhs(p: Plant, v: float = 0.0, tau_d: float = 0.0) -> Callable[[float, np.ndarray], list[float]]:
    """Eqs. (1)-(3) written out independently of ``plant.rhs`` (exact sign(), sign(0) = 0)."""
    s = -1.0 if p.back_emf == "physical" else 1.0

    def f(t: float, x: np.ndarray) -> list[float]:
        qm, w = x[0], x[1]
        tau_m = (p.k_i * v + s * p.k_i * p.k_e * w) / p.R  # eq. (3)
        tau_f = p.f_c * np.sign(w) + p.f_v * w  # eq. (2)
        tau_g = p.M * p.G * p.L * math.sin(p.eta * qm)
        ddqm = (tau_m - tau_f - p.eta * tau_g - p.eta * tau_d) / p.J  # eq. (1)
        return [w, ddqm, v * (v + s * p.k_e * w) / p.R]

    return f


def _open_loop(plant: dict[str, object], duration: float, solver: str = "ode5", **extra: object) -> Scenario:
    """A scenario whose only lane applies u = 0 (PD with zero gains, zero reference)."""
    data: dict[str, object] = {
        "duration": duration, "ts": 0.001, "solver": solver, "plant": plant,
        "reference": {"kind": "constant", "amplitude": 0.0},
        "lanes": {"pd": {"controller": "pd", "kp": 0.0, "kd": 0.0}},
    }
    data.update(extra)
    return validate(data)


# ------------------------------------------------------------------------------------ (1) free swing

SWINGS = {
    # Table I, frictionless, link released at 1 rad; the physical back-EMF damps the swing through R
    "table1": {"f_c": 0.0, "f_v": 0.0, "qm0": 21.0},
    # lighter inertia, heavier link, released at 2.5 rad with a push: large-angle (nonlinear) pendulum
    "nonlinear": {"f_c": 0.0, "f_v": 0.0, "k_e": 0.0, "J": 0.002, "M": 1.0, "qm0": 2.5 * 21, "dqm0": 5.0},
    # the printed back-EMF sign feeds energy in: a growing swing
    "paper_emf": {"f_c": 0.0, "f_v": 0.0, "J": 0.01, "back_emf": "paper", "qm0": 10.0},
}


def _scipy_swing(p: Plant, t: np.ndarray) -> np.ndarray:
    sol = solve_ivp(_ref_rhs(p), (0.0, float(t[-1])), [p.qm0, p.dqm0, 0.0], method="DOP853", rtol=1e-12,
                    atol=1e-12, t_eval=t)
    assert sol.success
    return np.asarray(sol.y)


@pytest.mark.parametrize("case", list(SWINGS))
def test_free_swing_engine_matches_scipy(case: str) -> None:
    sc = _open_loop(SWINGS[case], 10.0)
    sig = simulate(sc).lanes["pd"].signals
    assert sig is not None
    assert np.all(sig["u"] == 0.0)
    t = sig["t"]
    np.testing.assert_allclose(t, np.arange(sc.n_samples) * sc.ts, rtol=0, atol=1e-12)
    ref = _scipy_swing(sc.plant, t)
    eta = sc.plant.eta
    assert np.max(np.abs(sig["q"] - eta * ref[0])) < 1e-8  # link angle [rad]
    assert np.max(np.abs(sig["q_link"] - eta * ref[0])) < 1e-8
    assert np.max(np.abs(sig["qm"] - ref[0])) < 1e-8 / eta
    assert np.max(np.abs(sig["dqm"] - ref[1])) < 1e-7
    assert np.max(np.abs(sig["energy"])) == 0.0  # no voltage, no electrical energy
    # the swing really is large: the test is not satisfied by a link at rest
    assert np.ptp(sig["q"]) > 0.5


def test_free_swing_rhs_rk_step_matches_scipy() -> None:
    p = Plant(**SWINGS["nonlinear"])
    h, n = 0.001, 10_000
    t = np.arange(n + 1) * h
    ref = _scipy_swing(p, t)
    x = np.array([p.qm0, p.dqm0, 0.0])
    u = np.zeros(2)
    err = 0.0
    for k in range(n):
        x = rk_step(lambda tt, xx: rhs(tt, xx, u, p), k * h, x, h, ODE5)
        err = max(err, abs(p.eta * (x[0] - ref[0, k + 1])))
    assert err < 1e-8


# ------------------------------------------------------------------------------------ (2) Coulomb friction


@pytest.mark.parametrize("solver", ["ode1", "ode4", "ode5"])
@pytest.mark.parametrize("w0", [0.1, -0.0777])
def test_coulomb_spin_down_stops_and_stays(solver: str, w0: float) -> None:
    """No gravity, no viscous friction, no back-EMF: J w' = -f_c sign(w), so w falls linearly to zero at
    t* = J |w0| / f_c; afterwards the exact-sign model dithers within f_c h / J and must not grow."""
    sc = _open_loop({"M": 0.0, "k_e": 0.0, "f_v": 0.0, "qm0": 0.3, "dqm0": w0}, 8.0, solver)
    p, h = sc.plant, sc.ts
    sig = simulate(sc).lanes["pd"].signals
    assert sig is not None
    t, w, qm = sig["t"], sig["dqm"], sig["qm"]
    a = p.f_c / p.J
    t_stop = abs(w0) / a
    bound = p.f_c * h / p.J
    before = t < t_stop - h
    sgn = math.copysign(1.0, w0)
    # constant deceleration is integrated exactly while the sign does not change: the velocity by every method,
    # the position by methods of order >= 2; Euler's position is the sum h (w0 - a k h), k < n, exactly
    np.testing.assert_allclose(w[before], w0 - sgn * a * t[before], rtol=0, atol=1e-12)
    lag = h if solver == "ode1" else 0.0
    np.testing.assert_allclose(qm[before], p.qm0 + w0 * t[before] - sgn * a * (t[before] ** 2 - lag * t[before]) / 2,
                               rtol=0, atol=1e-12)
    after = t > t_stop + h
    assert np.max(np.abs(w[after])) <= bound * (1 + 1e-9)
    # no growth: the last second dithers no more than the first second after stopping
    first = after & (t < t_stop + 1.0)
    last = t > t[-1] - 1.0
    assert np.max(np.abs(w[last])) <= np.max(np.abs(w[first])) * (1 + 1e-9) + 1e-15
    # the rest position: within what a velocity bounded by f_c h / J can creep from the analytic one
    q_rest = p.qm0 + sgn * w0**2 / (2 * a) + sgn * a * lag * t_stop / 2
    assert np.all(np.abs(qm[after] - q_rest) <= bound * (t[after] - t_stop + 2 * h))


def _filippov_swing(p: Plant, T: float) -> tuple[list[object], float, float]:
    """Pendulum with Coulomb friction: smooth segments of fixed friction sign joined at w = 0; sticks when the
    gravity torque at the reversal point is within the static band |eta M G L sin(eta qm)| <= f_c."""
    mgl = p.M * p.G * p.L
    t, q, w = 0.0, p.qm0, p.dqm0
    segments: list[object] = []
    while True:
        g = p.eta * mgl * math.sin(p.eta * q)
        if w == 0.0:
            if abs(g) <= p.f_c:
                return segments, t, q
            sgn = -math.copysign(1.0, g)
        else:
            sgn = math.copysign(1.0, w)

        def f(tt: float, x: np.ndarray, s: float = sgn) -> list[float]:
            return [x[1], (-p.f_c * s - p.eta * mgl * math.sin(p.eta * x[0])) / p.J]

        def reversal(tt: float, x: np.ndarray) -> float:
            return float(x[1])

        reversal.terminal = True  # type: ignore[attr-defined]
        reversal.direction = -sgn  # type: ignore[attr-defined]
        sol = solve_ivp(f, (t, T), [q, w], method="DOP853", rtol=1e-12, atol=1e-12, events=reversal,
                        dense_output=True)
        assert sol.status == 1, "the reference never stuck within the horizon"
        segments.append(sol)
        t, q, w = float(sol.t_events[0][0]), float(sol.y_events[0][0][0]), 0.0


def test_coulomb_pendulum_energy_balance_and_sticking() -> None:
    sc = _open_loop({"J": 0.005, "k_e": 0.0, "f_v": 0.0, "dqm0": 2.0}, 12.0)
    p, h = sc.plant, sc.ts
    sig = simulate(sc).lanes["pd"].signals
    assert sig is not None
    t, qm, w = sig["t"], sig["qm"], sig["dqm"]
    segments, t_stick, q_stick = _filippov_swing(p, 12.0)
    assert len(segments) >= 2 and t_stick < 8.0  # it reverses at least once, then sticks
    mgl = p.M * p.G * p.L
    energy = 0.5 * p.J * w**2 + mgl * (1.0 - np.cos(p.eta * qm))  # kinetic + potential [J]
    moving = t < t_stick - 0.05
    # dE/dt = -f_c |w|: the energy lost equals f_c times the distance travelled (to O(h^2) at reversals)
    travelled = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(qm)))])
    lost = energy[0] - energy
    np.testing.assert_allclose(lost[moving], p.f_c * travelled[moving], rtol=0, atol=1e-8 * energy[0])
    # never gains energy beyond the dither's kinetic energy J/2 (2 f_c h / J)^2
    dither_e = 0.5 * p.J * (2 * p.f_c * h / p.J) ** 2
    assert np.all(energy[1:] <= np.minimum.accumulate(energy)[:-1] + dither_e)
    # the angle follows the Filippov reference while moving; each straddled reversal may shift the velocity by
    # at most 2 f_c h / J
    q_ref = np.empty(int(moving.sum()))
    for i, tt in enumerate(t[moving]):
        seg = next(s for s in reversed(segments) if tt >= s.t[0])  # type: ignore[attr-defined]
        q_ref[i] = seg.sol(tt)[0]  # type: ignore[attr-defined]
    n_rev = len(segments) - 1
    assert np.max(np.abs(qm[moving] - q_ref)) < (n_rev + 1) * 2 * p.f_c * h / p.J * t_stick
    # at rest: inside the static band, with a bounded dither
    rest = t > t_stick + 0.05
    g_band = p.eta * mgl * np.abs(np.sin(p.eta * qm[rest]))
    assert np.all(g_band < p.f_c)
    assert np.max(np.abs(w[rest])) <= (p.f_c + g_band.max()) * h / p.J * (1 + 1e-9)
    assert abs(qm[rest][0] - q_stick) < 1e-3


# ------------------------------------------------------------------------------------ (3) electrical energy


def _constant_voltage_closed_form(p: Plant, V: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M = 0, f_c = 0, constant voltage V: w' = a V + lam w with a = k_i / (J R), lam = (s k_i k_e / R - f_v) / J.

    w(t) = a V (e^{lam t} - 1) / lam,  qm(t) = qm0 + a V ((e^{lam t} - 1) / lam - t) / lam,
    E(t) = int V i dt = V (V t + s k_e (qm(t) - qm0)) / R."""
    s = p.emf_sign
    a = p.k_i / (p.J * p.R)
    lam = (s * p.k_i * p.k_e / p.R - p.f_v) / p.J
    em1 = np.expm1(lam * t)
    w = a * V * em1 / lam
    dq = a * V * (em1 / lam - t) / lam
    E = V * (V * t + s * p.k_e * dq) / p.R
    return p.qm0 + dq, w, E


@pytest.mark.parametrize("back_emf", ["physical", "paper"])
def test_energy_state_rhs_rk_step_closed_form(back_emf: str) -> None:
    p = Plant(M=0.0, f_c=0.0, J=0.001, back_emf=back_emf)
    V, h, n = 7.0, 0.001, 2000
    x = np.array([0.0, 0.0, 0.0])
    u = np.array([V, 0.0])
    xs = [x]
    for k in range(n):
        x = rk_step(lambda tt, xx: rhs(tt, xx, u, p), k * h, x, h, ODE5)
        xs.append(x)
    X = np.array(xs)
    t = np.arange(n + 1) * h
    qm, w, E = _constant_voltage_closed_form(p, V, t)
    if back_emf == "physical":  # first order: w -> w_inf (1 - exp(-t / tau))
        tau = p.J / (p.k_i * p.k_e / p.R + p.f_v)
        w_inf = V * p.k_i / p.R / (p.k_i * p.k_e / p.R + p.f_v)
        np.testing.assert_allclose(w, w_inf * (1 - np.exp(-t / tau)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(X[:, 1], w, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(X[:, 0], qm, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(X[:, 2], E, rtol=1e-10, atol=1e-10)
    assert E[-1] > 1.0  # a real amount of energy [J]


@pytest.mark.parametrize("via", ["saturation", "input_disturbance"])
def test_energy_signal_engine_closed_form(via: str) -> None:
    """The engine's energy signal and metric: V applied by a saturated PD lane (u = u_max) or as an input
    voltage disturbance with u = 0."""
    V = 6.0
    plant: dict[str, object] = {"M": 0.0, "f_c": 0.0, "J": 0.001, "output": "motor"}
    if via == "saturation":
        plant["u_max"] = V
        sc = validate({
            "duration": 2.0, "ts": 0.001, "plant": plant, "reference": {"kind": "constant", "amplitude": 1000.0},
            "lanes": {"pd": {"controller": "pd", "kp": 1e8, "kd": 0.0}},
        })
    else:
        sc = _open_loop(plant, 2.0, disturbance={"kind": "constant", "amplitude": V, "where": "input"})
    res = simulate(sc).lanes["pd"]
    sig = res.signals
    assert sig is not None
    p = sc.plant
    t = sig["t"]
    qm, w, E = _constant_voltage_closed_form(p, V, t)
    np.testing.assert_allclose(sig["u"], V if via == "saturation" else 0.0, rtol=0, atol=0)
    np.testing.assert_allclose(sig["dqm"], w, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(sig["energy"], E, rtol=1e-10, atol=1e-10)
    E_end = _constant_voltage_closed_form(p, V, np.array([sc.n_samples * sc.ts]))[2][0]
    assert math.isclose(res.metrics["energy"], E_end, rel_tol=1e-10)


@pytest.mark.parametrize("via", ["saturation", "input_disturbance"])
def test_current_signal_is_the_armature_current(via: str) -> None:
    """signals['current'] at t_n: i = (v - k_e qm') / R with v the whole terminal voltage (u plus any input
    voltage disturbance), the current whose power v i the energy state integrates."""
    V = 6.0
    plant: dict[str, object] = {"M": 0.0, "f_c": 0.0, "J": 0.001, "output": "motor"}
    if via == "saturation":
        plant["u_max"] = V
        sc = validate({
            "duration": 0.5, "ts": 0.001, "plant": plant, "reference": {"kind": "constant", "amplitude": 1000.0},
            "lanes": {"pd": {"controller": "pd", "kp": 1e8, "kd": 0.0}},
        })
    else:
        sc = _open_loop(plant, 0.5, disturbance={"kind": "constant", "amplitude": V, "where": "input"})
    sig = simulate(sc).lanes["pd"].signals
    assert sig is not None
    p = sc.plant
    w = _constant_voltage_closed_form(p, V, sig["t"])[1]
    np.testing.assert_allclose(sig["current"], (V - p.k_e * w) / p.R, rtol=1e-10, atol=1e-10)
    # power from the current signal integrates (left sums of a smooth power) to the energy state
    np.testing.assert_allclose(np.sum(V * sig["current"][:-1]) * sc.ts, sig["energy"][-1], rtol=1e-2)


# ------------------------------------------------------------------------------------ (4) eq. (3), both signs


def test_rhs_against_eq3_by_hand() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        qm, w = rng.uniform(-40, 40), rng.uniform(-20, 20)
        v, tau_d = rng.uniform(-12, 12), rng.uniform(-3, 3)
        kw = {"J": rng.uniform(0.01, 0.2), "k_e": rng.uniform(0.0, 0.1), "k_i": rng.uniform(0.1, 0.5),
              "R": rng.uniform(1.0, 5.0), "f_c": rng.uniform(0, 0.01), "f_v": rng.uniform(0, 0.01),
              "M": rng.uniform(0, 2)}
        out = {}
        for sign_name, s in (("physical", -1.0), ("paper", 1.0)):
            p = Plant(back_emf=sign_name, **kw)
            tau_m = (p.k_i * v + s * p.k_i * p.k_e * w) / p.R
            tau_f = p.f_c * math.copysign(1.0, w) + p.f_v * w
            ddqm = (tau_m - tau_f - p.eta * p.M * p.G * p.L * math.sin(p.eta * qm) - p.eta * tau_d) / p.J
            got = rhs(0.0, np.array([qm, w, 0.0]), np.array([v, tau_d]), p)
            assert got[0] == w
            assert math.isclose(got[1], ddqm, rel_tol=1e-12, abs_tol=1e-12)
            assert math.isclose(got[2], v * (v + s * p.k_e * w) / p.R, rel_tol=1e-12, abs_tol=1e-12)
            out[sign_name] = got[1]
        p = Plant(**kw)
        # the two signs differ by exactly 2 k_i k_e qm' / (R J) in the acceleration
        assert math.isclose(out["paper"] - out["physical"], 2 * p.k_i * p.k_e * w / (p.R * p.J), rel_tol=1e-9,
                            abs_tol=1e-12)


def test_back_emf_physical_opposes_motion() -> None:
    """With v = 0 and nothing else acting, the physical back-EMF brakes a spinning motor, the printed one
    speeds it up."""
    kw = {"M": 0.0, "f_c": 0.0, "f_v": 0.0}
    phys = rhs(0.0, np.array([0.0, 10.0, 0.0]), np.zeros(2), Plant(back_emf="physical", **kw))[1]
    paper = rhs(0.0, np.array([0.0, 10.0, 0.0]), np.zeros(2), Plant(back_emf="paper", **kw))[1]
    p = Plant()
    assert math.isclose(phys, -p.k_i * p.k_e * 10.0 / (p.R * p.J), rel_tol=1e-14)
    assert math.isclose(paper, -phys, rel_tol=1e-14)


def test_friction_models() -> None:
    p = Plant(f_c=0.003, f_v=0.001)
    assert friction_torque(0.0, p) == 0.0  # sign(0) = 0
    assert friction_torque(2.0, p) == pytest.approx(0.003 + 0.002, rel=1e-15)
    assert friction_torque(-2.0, p) == pytest.approx(-0.005, rel=1e-15)
    pt = Plant(f_c=0.003, f_v=0.001, friction="tanh", friction_eps=1e-3)
    for w in (0.5, -0.03, 2e-4):
        assert friction_torque(w, pt) == pytest.approx(0.003 * math.tanh(w / 1e-3) + 0.001 * w, rel=1e-14)
    # tanh -> sign as eps -> 0, at a fixed velocity
    gaps = [abs(friction_torque(0.01, Plant(friction="tanh", friction_eps=e)) - friction_torque(0.01, Plant()))
            for e in (1e-2, 3e-3, 1e-3)]
    assert gaps[0] > gaps[1] > gaps[2] and gaps[2] < 1e-6
