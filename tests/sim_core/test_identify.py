"""Identification: the compiled trajectory against the plant's own model, its sensitivities against finite
differences, the groups against their definition, and the fit on records that pm1r simulates with a changed
plant, sensor noise and an encoder's quantisation (which the model leaves out)."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

import sim_core
from sim_core.identify import DataError, groups_of, identify
from sim_core.identify._trajectory import trajectories, trajectory_readable
from sim_core.identify.excitation import excitation, peak_acceleration
from sim_core.identify.groups import CANDIDATES, parameters, structure
from sim_core.plant import Plant
from sim_core.references import Reference, evaluate
from sim_core.solvers import SOLVERS

TRUE = {"plant.J": 0.083 * 1.3, "plant.f_v": 0.003, "plant.f_c": 0.006}  # Table I's J x1.3, friction x3 and x2


def multisine_reference(duration: float, plant: Plant) -> dict[str, Any]:
    """A multisine over 0.05 .. 2 Hz whose feed-forward voltage stays within 30 % of the voltage limit."""
    ex = excitation("multisine", duration, 0.001, 0.5, 0.05, 2.0)
    assert plant.u_max is not None
    scale = min(1.0, 0.3 * plant.u_max * plant.gain / peak_acceleration(ex.sines, ex.t))
    terms = [{"kind": "sine", "amplitude": a * scale, "frequency": w, "phase": p} for a, w, p in ex.sines]
    return {**terms[0], "extra": terms[1:]}


def rig(noise: float = 1e-4, quantization: float = 0.0, seed: int = 0, duration: float = 10.0,
        **plant: float) -> tuple[sim_core.Scenario, dict[str, np.ndarray]]:
    """A closed-loop ADRC run of the demo's link on a changed plant, no disturbance: the scenario and signals."""
    base = sim_core.preset("demo", {"lanes.mfc": None, "lanes.pd": None, "disturbance.enabled": False})
    ov = {"duration": duration, "measurement.noise_std": noise, "measurement.quantization": quantization,
          "measurement.seed": seed, "reference": multisine_reference(duration, base.plant), **TRUE,
          **{f"plant.{k}": v for k, v in plant.items()}}
    sc = sim_core.with_overrides(base, ov)
    lane = sim_core.simulate(sc).lanes["adrc"]
    assert lane.signals is not None and lane.success
    return sc, dict(lane.signals)


def model() -> sim_core.Scenario:
    """The structure and starting values: the demo at Table I, one ADRC lane (as a user would give it)."""
    return sim_core.preset("demo", {"lanes.mfc": None, "lanes.pd": None})


# ------------------------------------------------------------------------------------------ the trajectory


@pytest.mark.parametrize(("solver", "friction", "substeps"), [("ode5", "sign", 1), ("ode4", "tanh", 2)])
def test_the_compiled_trajectory_is_the_plants_own_model(solver: str, friction: str, substeps: int) -> None:
    p = Plant(friction=friction, friction_eps=0.05, f_c=0.01, f_v=0.002, back_emf="physical")
    rng = np.random.default_rng(1)
    u = rng.uniform(-6, 6, (2, 300))
    x0 = np.array([[0.3, -2.0], [-5.0, 0.0]])
    # theta = b, a, c, g of the motor angle (the _trajectory docstring), from the plant's own parameters
    theta = np.array([p.k_i / (p.J * p.R), (p.f_v + p.k_i * p.k_e / p.R) / p.J, p.f_c / p.J,
                      p.eta * p.M * p.G * p.L / p.J])
    q, _ = trajectories(u, x0, theta, p, SOLVERS[solver], 0.001, substeps)
    for k in range(2):
        want = trajectory_readable(u[k], x0[k], p, SOLVERS[solver], 0.001, substeps)
        np.testing.assert_allclose(q[k], want, rtol=1e-12, atol=1e-12)


def test_the_sensitivities_are_the_trajectorys_derivatives() -> None:
    p = Plant(friction="tanh", friction_eps=0.5)
    u = np.sin(np.arange(400) * 0.02)[None, :] * 5.0
    x0 = np.array([[1.0, 0.5]])
    theta = np.array([1.3, 0.05, 0.04, 0.7])
    _, s = trajectories(u, x0, theta, p, SOLVERS["ode5"], 0.001)
    params = np.concatenate([theta, x0[0]])
    for i in range(6):
        h = 1e-6 * max(abs(params[i]), 1.0)
        up, down = params.copy(), params.copy()
        up[i] += h
        down[i] -= h
        qu, _ = trajectories(u, up[None, 4:], up[:4], p, SOLVERS["ode5"], 0.001)
        qd, _ = trajectories(u, down[None, 4:], down[:4], p, SOLVERS["ode5"], 0.001)
        np.testing.assert_allclose(s[0, :, i], (qu - qd)[0] / (2 * h), rtol=1e-5, atol=1e-9)


# ------------------------------------------------------------------------------------------------ the groups


def test_each_group_gives_back_the_parameter_it_was_made_of() -> None:
    p = Plant(J=0.1, k_i=0.3, R=2.0, k_e=0.03, f_v=0.004, f_c=0.005, M=0.7, L=0.3, output="motor", back_emf="paper")
    g = groups_of(p)
    assert g["gain"] == pytest.approx(p.k_i / (p.J * p.R)) and g["gain"] == pytest.approx(p.gain)
    for choice in itertools.product(*CANDIDATES.values()):
        held = {f"plant.{n}": getattr(p, n) for names in CANDIDATES.values() for n in names if n not in choice}
        # a candidate before the one chosen must be held for the chosen one to be given
        for names, pick in zip(CANDIDATES.values(), choice, strict=True):
            held.update({f"plant.{n}": getattr(p, n) for n in names[: names.index(pick)]})
        s = structure(Plant(output="motor", back_emf="paper"), held)  # only the held values are p's
        got = parameters(s, g)
        assert set(got) == set(choice)
        for name in choice:
            assert got[name] == pytest.approx(getattr(p, name), rel=1e-12), (choice, name)


def test_holding_every_parameter_of_a_group_holds_the_group() -> None:
    s = structure(Plant(), {"plant.J": 0.1, "plant.k_i": 0.3, "plant.R": 2.0})
    assert "gain" not in s.fitted and s.held["gain"] == pytest.approx(Plant().eta * 0.3 / (0.1 * 2.0))
    with pytest.raises(sim_core.ScenarioError, match=r"plant\.omega.*allowed: plant\.J"):
        structure(Plant(), {"plant.omega": 1.0})
    with pytest.raises(sim_core.ScenarioError, match="plant.J"):
        structure(Plant(), {"plant.J": -1.0})


# ------------------------------------------------------------------------------------------------ the fit


@pytest.mark.parametrize(("friction", "rel"), [("tanh", 1e-6), ("sign", 0.05)])
def test_a_noise_free_record_gives_the_plant_exactly(friction: str, rel: float) -> None:
    """Exactly with a smooth friction (to the plant kernel's sine, an ulp or two from libm's); with sign() up to
    the dither where the link reverses or sticks (docs/model.md), which amplifies those ulps into residuals of
    1e-7 rad, and the viscous group, slow beside 6 s (its time constant is about 20 s), moves by 1 % for them
    (f_v, the difference of that group's torque and the back-EMF's, by twice as much)."""
    fr = {"friction": friction, "friction_eps": 0.05}
    sc, s = rig(noise=0.0, duration=6.0, **fr)  # type: ignore[arg-type]
    ident = identify(s["t"], s["u"], s["y"], sim_core.with_overrides(model(), {f"plant.{k}": v
                                                                              for k, v in fr.items()}))
    truth = groups_of(sc.plant)
    for name, e in ident.groups.items():
        assert e.value == pytest.approx(truth[name], rel=rel), name
    for path in ("plant.J", "plant.f_v", "plant.f_c", "plant.M"):
        assert ident.parameters[path].value == pytest.approx(getattr(sc.plant, path[6:]), rel=rel), path
    assert ident.fit.nrmse_holdout < rel and ident.fit.success


def test_noise_and_quantisation_leave_the_plant_within_tolerance() -> None:
    """Sensor noise and a motor encoder of 4096 counts a turn (7.3e-5 rad at the link, which the model leaves
    out)."""
    sc, s = rig(noise=1e-4, quantization=2 * math.pi / (4096 * 21))
    ident = identify(s["t"], s["u"], s["y"], model(), fix={"plant.R": 2.23})
    tolerance = {"plant.J": 0.01, "plant.f_v": 0.25, "plant.f_c": 0.1, "plant.M": 0.1}
    for path, rel in tolerance.items():
        assert ident.parameters[path].value == pytest.approx(getattr(sc.plant, path[6:]), rel=rel), path
    assert ident.fit.nrmse_holdout < 0.02
    gain = ident.groups["gain"].value
    assert gain == pytest.approx(sc.plant.gain, rel=0.01)
    assert ident.suggested == {"lanes.adrc.beta_hat": gain}
    assert ident.overrides()["plant.R"] == 2.23


def test_the_intervals_hold_the_truth_as_often_as_they_say() -> None:
    """Noise only, 10 records: the 95 % intervals of the 4 parameters hold the truth but for at most 4 of the
    40 (2 expected), and the errors measured in their standard deviations have an rms near 1 (not far above:
    intervals too narrow; not far below: too wide to say anything)."""
    z: list[float] = []
    for seed in range(10):
        sc, s = rig(noise=2e-4, seed=seed, duration=5.0)
        ident = identify(s["t"], s["u"], s["y"], model())
        for path in ("plant.J", "plant.f_v", "plant.f_c", "plant.M"):
            e = ident.parameters[path]
            z.append((e.value - getattr(sc.plant, path[6:])) / (e.half_width / 1.96))
    assert int(np.sum(np.abs(z) > 1.96)) <= 4, np.round(z, 2)
    assert 0.6 < float(np.sqrt(np.mean(np.square(z)))) < 1.5, np.round(z, 2)


def test_a_held_parameter_moves_the_group_to_the_next() -> None:
    sc, s = rig(noise=0.0, duration=4.0)
    ident = identify(s["t"], s["u"], s["y"], model(), fix={"plant.J": sc.plant.J, "plant.M": 0.5})
    assert set(ident.parameters) == {"plant.k_i", "plant.f_v", "plant.f_c", "plant.L"}
    assert ident.parameters["plant.k_i"].value == pytest.approx(sc.plant.k_i, rel=1e-5)
    assert ident.parameters["plant.L"].value == pytest.approx(sc.plant.L, rel=1e-4)


def test_bad_records_are_refused_naming_the_field() -> None:
    t = np.arange(1000) * 0.001
    u = np.zeros(1000)
    y = np.zeros(1000)
    sc = model()
    with pytest.raises(DataError, match=r"y\[5\] = nan: every sample must be a finite number"):
        identify(t, u, np.where(np.arange(1000) == 5, np.nan, y), sc)
    with pytest.raises(DataError, match="t: 100 samples; at least 200"):
        identify(t[:100], u[:100], y[:100], sc)
    with pytest.raises(DataError, match="evenly spaced"):
        identify(np.concatenate([t[:500], t[500:] + 0.01]), u, y, sc)
    with pytest.raises(DataError, match="u: 999 samples, but t has 1000"):
        identify(t, u[:-1], y, sc)
    with pytest.raises(DataError, match="holdout = 0.9"):
        identify(t, u, y, sc, holdout=0.9)


# ----------------------------------------------------------------------------------------------- excitation


def test_a_multisine_is_the_pm1r_reference_of_its_sines() -> None:
    ex = excitation("multisine", 5.0, 0.001, 0.4, 0.1, 3.0)
    assert np.max(np.abs(ex.value)) == pytest.approx(0.4)
    terms = [{"kind": "sine", "amplitude": a, "frequency": w, "phase": p} for a, w, p in ex.sines]
    ref = Reference.model_validate({**terms[0], "extra": terms[1:]})
    np.testing.assert_allclose(evaluate(ref, ex.t)[0], ex.value, atol=1e-12)
    assert min(w for _, w, _ in ex.sines) == pytest.approx(0.2 * math.pi)
    assert max(w for _, w, _ in ex.sines) == pytest.approx(6.0 * math.pi)


def test_a_prbs_switches_between_its_two_levels_held_as_its_band_asks() -> None:
    ex = excitation("prbs", 4.0, 0.001, 3.0, 0.1, 10.0)
    assert set(np.unique(ex.value).tolist()) == {-3.0, 3.0}
    runs = np.diff(np.flatnonzero(np.diff(ex.value) != 0))
    assert runs.min() == 50 and np.all(runs % 50 == 0)  # each level held 1/(2 f1) = 50 ms
    assert abs(float(np.mean(ex.value))) < 0.5


def test_a_chirp_stays_within_its_amplitude_and_sweeps_its_band() -> None:
    ex = excitation("chirp", 20.0, 0.001, 2.0, 0.2, 5.0)
    assert np.max(np.abs(ex.value)) <= 2.0
    power = np.abs(np.fft.rfft(ex.value)) ** 2
    f = np.fft.rfftfreq(ex.t.size, 0.001)
    assert power[(f > 0.1) & (f < 6.0)].sum() > 0.95 * power.sum()
    assert power[(f > 0.1) & (f < 0.5)].sum() > 0.1 * power.sum()  # log sweep: each decade its share
    crossings = np.flatnonzero(np.diff(np.sign(ex.value)) != 0)
    late = np.diff(crossings[-3:]).mean() * 0.001 * 2  # the period at the end [s]
    assert 1 / late == pytest.approx(5.0, rel=0.1)
    with pytest.raises(sim_core.ScenarioError, match="band"):
        excitation("chirp", 10.0, 0.001, 2.0, 5.0, 600.0)
