"""The linearised loops of ``sim_core.analysis`` against closed forms and against the nonlinear simulator.

Closed forms, on a plant that fits the controllers' model (M = 0, no friction, no back-EMF: the motor angle is
a double integrator of the voltage with gain k_i/(J R), matched by beta_hat and alpha_hat):

- ADRC with the ZOH ESO: by the separation principle the closed-loop poles are the ESO's error poles
  exp(-omega T_s), ``order`` times, and the sampled PD loop of eq. (20), eig(Phi_2 - Gamma_2 [k_p, k_d]);
- MFC with exact derivatives: F = D exactly, so the loop is eq. (20) sampled: the same two poles;
- ADRC's disturbance rejection y/d at a small T_s tends to the continuous loop's (ESO eq. (21) with the gains
  of eq. (23), the law eqs. (9), (19)), built here as a continuous state space and evaluated at s = j omega;
- the FIR estimators' responses: backward differences (1 - z^-1)/T_s, (1 - z^-1)^2/T_s^2; the algebraic window
  against its direct sum and, being exact on quadratics, j omega and -omega^2 at low frequency.

Against the simulator, in its linear regime (f_c = 0, no saturation, small amplitudes about the rest point):
a sine at 2, 5, 12, 40 and 150 rad/s at each input, the steady-state amplitude and phase of y, e, u and d_hat
fitted over the last whole periods, within 1 % and 1 degree of the analysis, for ADRC (Euler, ZOH with
n_ext = 2), MFC (algebraic, difference, exact) and PID. And where the analysis says unstable (MFC's alpha_hat
too small, ADRC's Euler ESO at omega T_s = 1.5 < 2) the simulation diverges, where it says stable it does not.
The noise input likewise: the simulator's noise draws are replaced by a sine in the test, so it enters at the
samples through the simulator's own measurement path, giving the exact estimator no derivatives.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sim_core import Result, ScenarioError, preset, simulate_many, validate
from sim_core.analysis import INPUTS, WHERE_INPUT, analyze
from sim_core.analysis.loops import _fir
from sim_core.controllers.adrc import eso_gains
from sim_core.controllers.derivative import algebraic_weights, difference_weights

K_I, J, R = 0.241, 0.083, 2.23
BETA = K_I / (J * R)
IDEAL_PLANT: dict[str, Any] = {"M": 0.0, "f_c": 0.0, "f_v": 0.0, "k_e": 0.0, "output": "motor", "u_max": None}
KP, KD = 100.0, 20.0


def _ideal(lanes: dict[str, Any], ts: float = 1e-3) -> Any:
    return validate({"ts": ts, "plant": IDEAL_PLANT, "lanes": lanes})


def _pd_poles(ts: float, kp: float, kd: float) -> np.ndarray:
    """eq. (20) sampled: the ZOH double integrator under u = -(k_p y + k_d y') / b with exact y'."""
    Phi = np.array([[1.0, ts], [0.0, 1.0]])
    Gam = np.array([ts * ts / 2, ts])
    return np.linalg.eigvals(Phi - np.outer(Gam, [kp, kd]))


def _nonzero(poles: np.ndarray) -> np.ndarray:
    kept: np.ndarray = poles[np.abs(poles) > 1e-6]
    return kept


@pytest.mark.parametrize("n_ext", [1, 2, 3])
def test_adrc_zoh_poles_are_the_eso_error_poles_and_eq20(n_ext: int) -> None:
    ts, omega = 1e-3, 150.0
    sc = _ideal({"adrc": {"controller": "adrc", "beta_hat": BETA, "kp": KP, "kd": KD, "omega": omega,
                          "n_ext": n_ext, "discretization": "zoh"}}, ts)
    lane = analyze(sc, [1.0]).lanes["adrc"]
    expected = np.concatenate([_pd_poles(ts, KP, KD), np.full(2 + n_ext, math.exp(-omega * ts))])
    assert lane.poles is not None and lane.stable
    got = _nonzero(lane.poles)
    # as polynomials: a repeated root moves by eps^(1/order) in floating point, the coefficients do not
    np.testing.assert_allclose(np.poly(got).real, np.poly(expected), atol=1e-9)
    assert len(got) == len(expected)


def test_mfc_exact_derivatives_reduce_to_eq20() -> None:
    ts = 1e-3
    sc = _ideal({"mfc": {"controller": "mfc", "alpha_hat": BETA, "kp": KP, "kd": KD, "derivative": "exact"}}, ts)
    lane = analyze(sc, [1.0]).lanes["mfc"]
    assert lane.poles is not None
    np.testing.assert_allclose(np.sort_complex(_nonzero(lane.poles)), np.sort_complex(_pd_poles(ts, KP, KD)),
                               rtol=1e-9)
    # and F = D exactly: the estimate equals the lumped disturbance at every frequency, from every input
    for inp in ("load_torque", "input_disturbance"):
        np.testing.assert_allclose(lane.estimation[inp].response, 1.0, rtol=1e-9)


def test_adrc_disturbance_rejection_tends_to_the_continuous_loop() -> None:
    omega_o, ts = 200.0, 1e-5
    n = 3
    sc = _ideal({"adrc": {"controller": "adrc", "beta_hat": BETA, "kp": KP, "kd": KD, "omega": omega_o,
                          "discretization": "zoh"}}, ts)
    w = np.array([1.0, 12.0, 60.0, 300.0])
    got = analyze(sc, w, inputs=["input_disturbance"], outputs=["y"]).lanes["adrc"]
    # continuous: states [y, y', xh1, xh2, xh3]; y'' = b (u + v_in); xh' = A xh + B u + L (y - xh1)
    L = eso_gains(omega_o, n)
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    u_row = np.array([-KP, 0.0, 0.0, -KD, -1.0]) / BETA  # eqs. (9), (19): u = (-k_p y - k_d xh2 - xh3) / b
    A[1] = BETA * u_row
    A[2, 3] = 1.0
    A[3, 4] = 1.0
    A[3] += BETA * u_row
    A[2:, 0] += L
    A[2:, 2] -= L
    Bd = np.array([0.0, BETA, 0.0, 0.0, 0.0])
    cont = np.array([np.linalg.solve(1j * wi * np.eye(5) - A, Bd)[0] for wi in w])
    disc = got.response("input_disturbance", "y").response
    np.testing.assert_allclose(np.abs(disc / cont), 1.0, atol=5e-3)
    np.testing.assert_allclose(np.degrees(np.angle(disc / cont)), 0.0, atol=0.5)


def test_fir_responses() -> None:
    ts = 1e-3
    w = np.geomspace(0.5, 3000.0, 50)
    zinv = np.exp(-1j * w * ts)
    d1, d2 = difference_weights(ts)
    np.testing.assert_allclose(_fir(d1, zinv), (1 - zinv) / ts, rtol=1e-12)
    np.testing.assert_allclose(_fir(d2, zinv), (1 - zinv) ** 2 / ts**2, rtol=1e-9)
    for window in (3, 10, 37, 1000):
        w1, w2 = algebraic_weights(window, ts)
        direct = np.exp(-1j * np.outer(w * ts, np.arange(window - 1, -1, -1)))
        np.testing.assert_allclose(_fir(w1, zinv), direct @ w1, rtol=1e-9, atol=1e-9 * np.abs(w1).sum())
        np.testing.assert_allclose(_fir(w2, zinv), direct @ w2, rtol=1e-9, atol=1e-9 * np.abs(w2).sum())
        # exact on quadratics: the derivative of a slow sine, j omega and -omega^2 up to O((omega T window)^3)
        slow = np.array([1e-3 / (ts * window)])
        zs = np.exp(-1j * slow * ts)
        np.testing.assert_allclose(_fir(w1, zs), 1j * slow, rtol=1e-5)
        np.testing.assert_allclose(_fir(w2, zs), -(slow**2), rtol=1e-2)


def test_noise_is_the_output_disturbance_without_its_derivatives() -> None:
    sc = preset("demo", {"lanes.mfcd": {"controller": "mfc", "derivative": "difference"}})
    a = analyze(sc, np.geomspace(1.0, 1000.0, 20), outputs=["y", "u", "d_hat"])
    for name, lane in a.lanes.items():
        for out in lane.responses["noise"]:
            np.testing.assert_allclose(lane.response("noise", out).response,
                                       lane.response("output_disturbance", out).response, rtol=1e-12,
                                       err_msg=name)


def test_bad_requests_name_the_value_and_range() -> None:
    sc = preset("C3")
    with pytest.raises(ScenarioError, match=r"omega = 4000 rad/s: allowed 0 < omega < pi/ts = 3141\.59"):
        analyze(sc, [1.0, 4000.0])
    with pytest.raises(ScenarioError, match="omega = 0"):
        analyze(sc, [0.0])
    with pytest.raises(ScenarioError, match="inputs = 'torque': unknown; allowed: reference"):
        analyze(sc, [1.0], inputs=["torque"])
    with pytest.raises(ScenarioError, match="outputs = 'q'"):
        analyze(sc, [1.0], outputs=["q"])


def test_neglected_and_operating_point() -> None:
    sc = preset("C3")
    a = analyze(sc, [12.0], q_rest=0.5)
    assert any("Coulomb" in n for n in a.neglected) and any("saturation" in n for n in a.neglected)
    p = sc.plant
    op = a.operating_point
    assert op.q_rad == pytest.approx(0.5)
    assert op.gravity_slope_1_s2 == pytest.approx(p.eta * p.eta * p.M * p.G * p.L * math.cos(0.5) / p.J)
    assert op.u_rest_V == pytest.approx(p.eta * p.M * p.G * p.L * math.sin(0.5) * p.R / p.k_i)


# ---------------------------------------------------------------------------- against the simulator

FREQS = (2.0, 5.0, 12.0, 40.0, 150.0)
AMPLITUDE = {"reference": 0.01, "output": 0.01, "input": 0.05, "load": 0.05}
LANES: dict[str, Any] = {
    "adrc": {"controller": "adrc", "omega": 60.0, "beta_hat": 0.062, "kp": KP, "kd": KD, "discretization": "euler"},
    "adrc_zoh2": {"controller": "adrc", "omega": 80.0, "beta_hat": 0.062, "kp": KP, "kd": KD, "n_ext": 2},
    "mfc_alg": {"controller": "mfc", "alpha_hat": 0.25, "kp": KP, "kd": KD, "derivative": "algebraic", "window": 10},
    "mfc_diff": {"controller": "mfc", "alpha_hat": 0.25, "kp": KP, "kd": KD, "derivative": "difference"},
    "mfc_exact": {"controller": "mfc", "alpha_hat": 0.25, "kp": KP, "kd": KD, "derivative": "exact"},
    "pid": {"controller": "pd", "b_hat": 0.062, "kp": KP, "kd": KD, "ki": 400.0, "derivative": "algebraic",
            "window": 10},
}
# the linear regime: no Coulomb friction, no saturation, the physical plant about q = 0
LINEAR: dict[str, Any] = {
    "ts": 0.001, "duration": 12.0, "plant": {"f_c": 0.0, "u_max": None, "output": "link"},
    "reference": {"kind": "constant", "amplitude": 0.0}, "disturbance": {"kind": "none"}, "lanes": LANES,
}


def _linear(where: str, omega: float) -> dict[str, Any]:
    data = {**LINEAR}
    sine = {"kind": "sine", "amplitude": AMPLITUDE[where], "frequency": omega}
    if where == "reference":
        data["reference"] = sine
    else:
        data["disturbance"] = {**sine, "where": where}
    return data


@pytest.fixture(scope="module")
def runs() -> dict[tuple[str, float], Result]:
    keys = [(where, w) for where in AMPLITUDE for w in FREQS]
    results = simulate_many([validate(_linear(*k)) for k in keys], keep_signals=True)
    return dict(zip(keys, results, strict=True))


def _phasor(t: np.ndarray, x: np.ndarray, omega: float) -> complex:
    """Least-squares fit of x = Re(P exp(j omega t)) + c over whole periods: P."""
    basis = np.stack([np.cos(omega * t), np.sin(omega * t), np.ones_like(t)], axis=1)
    (a, b, _), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return complex(a, -b)


@pytest.mark.parametrize("where", list(AMPLITUDE))
def test_responses_match_the_simulator(where: str, runs: dict[tuple[str, float], Result]) -> None:
    inp = "reference" if where == "reference" else WHERE_INPUT[where]
    analysis = analyze(validate(_linear(where, FREQS[0])), FREQS, inputs=[inp])
    checked = 0
    for i, w in enumerate(FREQS):
        result = runs[(where, w)]
        assert result.success
        for name, lane in result.lanes.items():
            assert lane.metrics["sat_frac"] == 0.0
            sig = lane.signals
            assert sig is not None
            t = sig["t"]
            period = 2 * math.pi / w
            window = period * max(1.0, math.floor(2.0 / period))  # the last whole periods, >= 2 s
            keep = t > t[-1] - window
            for out, fr in analysis.lanes[name].responses[inp].items():
                # the input is a sin(w t) = Re(-j a exp(j w t))
                measured = _phasor(t[keep], sig[out][keep], w) / (-1j * AMPLITUDE[where])
                ratio = measured / fr.response[i]
                label = f"{inp} at {w} rad/s, lane {name}, output {out}"
                assert abs(ratio) == pytest.approx(1.0, abs=0.01), label
                assert abs(math.degrees(np.angle(ratio))) < 1.0, label
                checked += 1
    assert checked == len(FREQS) * (4 * len(LANES) - 1)  # PID has no d_hat


class _SineSource:
    """Stands in for numpy's generator where the simulator draws its sensor noise: a unit sine at the frequency
    the seed names, sample k at t_k = k T_s (the simulator scales it by measurement.noise_std)."""

    def __init__(self, seed: int) -> None:
        self.omega = FREQS[seed]

    def standard_normal(self, n: int) -> np.ndarray:
        sine: np.ndarray = np.sin(self.omega * LINEAR["ts"] * np.arange(n))
        return sine


NOISE_AMPLITUDE = 1e-3


@pytest.fixture(scope="module")
def noise_runs() -> list[Result]:
    """The linear-regime runs with a sine as the sensor noise: the simulator's own measurement path (the noise
    enters y at the samples and gives the exact estimator no derivatives), the sine in place of its draws."""
    scenarios = [validate({**LINEAR, "measurement": {"noise_std": NOISE_AMPLITUDE, "seed": i}})
                 for i in range(len(FREQS))]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(np.random, "default_rng", _SineSource)
        return simulate_many(scenarios, keep_signals=True)


def test_noise_responses_match_the_simulator(noise_runs: list[Result]) -> None:
    analysis = analyze(validate(LINEAR), FREQS, inputs=["noise"])
    checked = 0
    for i, (w, result) in enumerate(zip(FREQS, noise_runs, strict=True)):
        assert result.success
        for name, lane in result.lanes.items():
            sig = lane.signals
            assert sig is not None and lane.metrics["sat_frac"] == 0.0
            t = sig["t"]
            # the sine went in where the noise does: y - q is the injected sine, nothing else
            np.testing.assert_allclose(sig["y"] - sig["q"], NOISE_AMPLITUDE * np.sin(w * t), atol=1e-12)
            period = 2 * math.pi / w
            keep = t > t[-1] - period * max(1.0, math.floor(2.0 / period))
            for out, fr in analysis.lanes[name].responses["noise"].items():
                measured = _phasor(t[keep], sig[out][keep], w) / (-1j * NOISE_AMPLITUDE)
                ratio = measured / fr.response[i]
                label = f"noise at {w} rad/s, lane {name}, output {out}"
                assert abs(ratio) == pytest.approx(1.0, abs=0.01), label
                assert abs(math.degrees(np.angle(ratio))) < 1.0, label
                checked += 1
    assert checked == len(FREQS) * (4 * len(LANES) - 1)  # PID has no d_hat


def test_instability_where_the_simulation_diverges() -> None:
    """MFC's alpha_hat below its stable range (its margins turn negative) and ADRC's Euler ESO at
    omega T_s = 1.5: the analysis says unstable exactly where the linear-regime simulation diverges."""
    cases = [("mfc", {"lanes.mfc.alpha_hat": a}) for a in (0.05, 0.03)]
    cases += [("adrc", {"lanes.adrc.omega": w}) for w in (1000.0, 1500.0)]
    scenarios = []
    for lane, over in cases:
        base = {"plant.f_c": 0.0, "plant.u_max": None, "duration": 30.0, "reference.amplitude": 0.01,
                "lanes": {lane: preset("C1").lanes[lane].model_dump()}}
        scenarios.append(preset("C1", {**base, **over}))
    results = simulate_many(scenarios)
    verdicts = []
    for (lane, _), sc, res in zip(cases, scenarios, results, strict=True):
        la = analyze(sc, [1.0]).lanes[lane]
        verdicts.append(la.stable)
        run = res.lanes[lane]
        # diverged: non-finite, or grown past any size a 0.01 rad reference explains
        grown = not run.success or not math.isfinite(run.metrics["iae"]) or run.metrics["max_e"] > 10.0
        assert la.stable == (not grown), (lane, sc.lanes[lane], la.spectral_radius, run.metrics["max_e"])
        if lane == "mfc":
            assert la.margins.gain_margin_db is not None and la.margins.phase_margin_deg is not None
            assert (la.margins.gain_margin_db > 0 and la.margins.phase_margin_deg > 0) == la.stable
    assert verdicts == [True, False, True, False]


def test_every_input_and_output_is_reported() -> None:
    a = analyze(preset("demo"), np.geomspace(0.1, 1000, 7))
    for name, lane in a.lanes.items():
        assert set(lane.responses) == set(INPUTS)
        for inp in INPUTS:
            outs = set(lane.responses[inp])
            assert outs == ({"y", "e", "u"} if lane.controller == "pd" else {"y", "e", "u", "d_hat"}), name
            for fr in lane.responses[inp].values():
                assert fr.response.shape == (7,) and np.all(np.isfinite(fr.response))
        assert lane.loop_gain.response.shape == (7,)


def test_long_windows_stability_by_the_argument_principle(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above POLE_DEGREE_MAX the poles are not listed and stability comes from the winding number of the
    characteristic polynomial on the unit circle: it agrees with the roots and with the simulation (the demo's
    MFC with a 10-sample window is stable, with 40 samples its delay makes the loop grow)."""
    from sim_core.analysis import poles

    scenarios, verdicts = [], []
    for window in (10, 40):
        sc = preset("demo", {"lanes": {"mfc": preset("demo").lanes["mfc"].model_dump()}, "lanes.mfc.window": window,
                             "plant.f_c": 0.0, "plant.u_max": None, "duration": 20.0})
        listed = analyze(sc, [1.0]).lanes["mfc"]
        assert listed.poles is not None and listed.spectral_radius is not None
        monkeypatch.setattr(poles, "POLE_DEGREE_MAX", 4)
        wound = analyze(sc, [1.0]).lanes["mfc"]
        monkeypatch.undo()
        assert wound.poles is None and wound.stable == listed.stable == (listed.spectral_radius < 1.0)
        scenarios.append(sc)
        verdicts.append(listed.stable)
    assert verdicts == [True, False]
    for sc, stable, res in zip(scenarios, verdicts, simulate_many(scenarios), strict=True):
        run = res.lanes["mfc"]
        assert (run.success and run.metrics["max_e"] < 1.0) == stable, sc.lanes["mfc"]


@pytest.mark.parametrize("lane", list(LANES))
def test_the_state_space_loop_is_the_loop_in_z(lane: str) -> None:
    """python-control's interconnection of the ZOH plant and the controller's state space (where the poles come
    from) and the equations in z (where the responses come from) are one loop: the same loop gain at every
    frequency, and the same closed-loop poles as the characteristic polynomial's roots."""
    import control as ct

    from sim_core.analysis import loops, plant, poles

    sc = validate({**LINEAR, "lanes": {lane: LANES[lane]}})
    w = np.geomspace(0.5, 3000.0, 40)
    got = analyze(sc, w).lanes[lane]
    pl = plant._plant(sc, plant.operating_point(sc))
    K = loops._controller_ss(sc.lanes[lane], pl, sc.ts)
    series = -(K * pl.ss)  # the loop broken at the plant input: the voltage round the loop, negated
    L = np.array([complex(np.squeeze(series(z))) for z in np.exp(1j * w * sc.ts)])
    np.testing.assert_allclose(L, got.loop_gain.response, rtol=1e-8)
    closed = ct.feedback(pl.ss, K, sign=1).poles()
    (roots, _, stable), _ = poles._poles_by_winding(sc.lanes[lane], pl, sc.ts)
    assert roots is not None and got.poles is not None
    np.testing.assert_allclose(np.poly(_nonzero(closed)).real, np.poly(_nonzero(roots)).real, atol=1e-8)
    assert got.stable == stable


def test_the_linear_range_is_where_the_loop_gain_changes_by_the_limit() -> None:
    """At the edges of a soft PD loop's linear range, the loop linearised there instead (q_rest = the edge) has a
    loop gain at the crossover that differs from the rest point's by the limit (10%); ADRC's loop crosses over
    so far above gravity's slope that no angle moves it that much."""
    from sim_core.analysis import PLANT_CHANGE_LIMIT

    sc = preset("demo", {"lanes.pd.kp": 0.05, "lanes.pd.kd": 0.3})
    rest = analyze(sc, [1.0]).lanes
    band = rest["pd"].linear_range
    assert band.q_low_rad is not None and band.q_high_rad is not None
    assert rest["adrc"].linear_range.q_low_rad is None and rest["adrc"].linear_range.q_high_rad is None
    wc = band.crossover_rad_s
    base = analyze(sc, [wc]).lanes["pd"].loop_gain.response[0]
    for edge in (band.q_low_rad, band.q_high_rad):
        moved = analyze(sc, [wc], q_rest=edge).lanes["pd"].loop_gain.response[0]
        assert abs(moved / base - 1.0) == pytest.approx(PLANT_CHANGE_LIMIT, rel=0.02), edge


@pytest.mark.parametrize("lane", list(LANES))
def test_the_margins_are_where_the_loop_gain_says(lane: str) -> None:
    """The loop gain evaluated at the crossovers the margins name: |L| = 1 and the phase 180 deg below the phase
    margin at the gain crossover, the phase -180 deg and |L| = 1/gain margin at the phase crossover. (This is
    also why the margins are not python-control's stability_margins: on the lane adrc its polynomial method puts
    the gain crossovers at 26.1 and 26.4 rad/s, where |L| = 1.2; this reading finds |L| = 1 at 31.1 rad/s.)"""
    sc = validate({**LINEAR, "lanes": {lane: LANES[lane]}})
    m = analyze(sc, [1.0]).lanes[lane].margins
    assert m.gain_crossover_rad_s is not None and m.phase_margin_deg is not None
    assert m.phase_crossover_rad_s is not None and m.gain_margin is not None
    at = analyze(sc, [m.gain_crossover_rad_s, m.phase_crossover_rad_s]).lanes[lane].loop_gain.response
    assert abs(at[0]) == pytest.approx(1.0, abs=1e-3)
    assert (math.degrees(np.angle(at[0])) - (m.phase_margin_deg - 180.0) + 180.0) % 360.0 - 180.0 == pytest.approx(
        0.0, abs=0.1)
    assert abs(at[1]) == pytest.approx(1.0 / m.gain_margin, rel=1e-2)
    assert (math.degrees(np.angle(at[1])) + 180.0 + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=0.1)
