"""The SIMD block kernel (sim_core/_block.py) against the lane kernel, and its sine against libm's."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sim_core import _block as bk
from sim_core import _kernel as kn
from sim_core import preset, simulate, simulate_many


def test_sine_is_within_an_ulp_of_libm() -> None:
    rng = np.random.default_rng(1)
    xs = np.concatenate([np.linspace(-7.0, 7.0, 20001), rng.uniform(-1e4, 1e4, 20000),
                         [0.0, -0.0, math.pi / 4, math.pi / 2, math.pi, 1e-300, 5e-324]])
    got = np.array([kn.sin(float(x)) for x in xs])
    want = np.sin(xs)
    err = np.abs(got - want)
    ulps = err / np.spacing(np.maximum(np.abs(want), 1e-300))
    # one ulp, except right at multiples of pi, where the three-part pi/2 leaves ~1e-31 absolute
    assert bool(np.all((ulps <= 1.0) | (err <= 1e-30))), float(np.max(ulps))
    assert float(np.mean(ulps == 0.0)) > 0.5  # and mostly the same double
    assert math.isnan(kn.sin(math.inf)) and math.isnan(kn.sin(math.nan))  # divergence stays visible
    assert all(abs(kn.sin(x)) <= 1.0 for x in (1e16, -3e200, 1.7e308))  # as libm: bounded for any finite x


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))


def test_sincos_and_the_sine_wave_are_within_ulps_of_libm() -> None:
    rng = np.random.default_rng(2)
    xs = np.concatenate([np.linspace(-7.0, 7.0, 20001), rng.uniform(-1e4, 1e4, 20000)])
    got = np.array([kn.sincos(float(x)) for x in xs])
    small = np.abs(xs) <= 7.0
    for col, ref, far in ((0, np.sin(xs), 1.0), (1, np.cos(xs), 2.0)):  # cos: 2 ulp at 2 of 20,000 large x
        ulps = _ulps(got[:, col], ref)
        assert bool(np.all((ulps[small] <= 1.0) | (np.abs(got[small, col] - ref[small]) <= 1e-30))), col
        assert float(np.max(ulps[~small])) <= far, col
    assert all(math.isnan(v) for v in kn.sincos(math.inf) + kn.sincos(math.nan))
    # the reference's compiled sine: a sin(w t + phase) and its derivatives
    t = np.arange(20000) * 1e-3
    out = np.empty((3, t.size))
    kn.sine_wave(t, 0.7, 3.0, 0.25, out)
    arg = 3.0 * t + 0.25
    np.testing.assert_allclose(out[0], 0.7 * np.sin(arg), rtol=0, atol=4e-16)
    np.testing.assert_allclose(out[1], 2.1 * np.cos(arg), rtol=0, atol=1.2e-15)
    np.testing.assert_allclose(out[2], -6.3 * np.sin(arg), rtol=0, atol=3.6e-15)


def test_the_shifted_sine_and_cosine_are_those_of_the_sum() -> None:
    """sin and cos of x0 + d from sin x0, cos x0 and d, against an 80-bit reference of the exact sum: within 1.5
    ulp of 1 (their scale) for |d| up to 1/16, where they add angles (two polynomial lengths), and the full
    sincos beyond."""
    rng = np.random.default_rng(3)
    x0 = rng.uniform(-50.0, 50.0, 20000)
    d = np.concatenate([rng.uniform(-kn.SHIFT_MAX, kn.SHIFT_MAX, 11000), rng.uniform(-1e-6, 1e-6, 2000),
                        rng.uniform(-kn.SHIFT_SHORT, kn.SHIFT_SHORT, 5995),  # the shorter polynomials
                        [0.0, kn.SHIFT_MAX, -kn.SHIFT_MAX, kn.SHIFT_SHORT, -kn.SHIFT_SHORT],
                        rng.uniform(-3.0, 3.0, 1000)])
    assert d.size == x0.size
    both = np.array([kn.shifted(math.sin(a), math.cos(a), b, a + b) for a, b in zip(x0, d, strict=True)])
    exact = np.longdouble(x0) + np.longdouble(d)
    near = np.abs(d) <= kn.SHIFT_MAX
    for col, f in ((0, np.sin), (1, np.cos)):
        got, want = both[:, col], f(exact).astype(np.float64)
        err = np.abs(got - want)[near]
        # three half-ulps of 1: libm's sin or cos of x0 and two roundings (measured: an ulp at most)
        assert float(np.max(err)) <= 1.5 * np.spacing(1.0), col
        # the full function of the rounded sum x0 + d, what a stage computed before, is further off
        assert float(np.max(err)) < float(np.max(np.abs(f(x0 + d) - want)[near])), col
        far = ~near  # the full sine or cosine of the given x, as libm's (within 2 ulp: the cosine at large x)
        assert bool(np.all(_ulps(got[far], f(x0[far] + d[far])) <= 2.0)), col


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the lanes the block kernel runs (it must run them, or the comparison below means nothing)."""
    lanes: list[int] = []

    def spying(orig: Any) -> Any:
        def run(*args: Any) -> int:
            PB = args[6]
            lanes.append(PB.shape[0] * bk.LB)
            return int(orig(*args))
        return run

    monkeypatch.setattr(bk, "run_blocks", spying(bk.run_blocks))
    monkeypatch.setattr(bk, "run_blocks_serial", spying(bk.run_blocks_serial))
    return lanes


FAMILIES = {
    "C1 ADRC euler, n_ext 1-3": [
        preset("C1", {"duration": 1.0, "lanes.adrc.omega": w, "lanes.adrc.n_ext": n})
        for w in (80.0, 250.0, 600.0) for n in (1, 2, 3)],
    "C2 ADRC zoh + MFC difference": [
        preset("C2", {"duration": 1.0, "lanes.adrc.discretization": "zoh", "lanes.adrc.omega": w,
                      "lanes.mfc.kp": kp}) for w, kp in [(100.0, 4.0), (200.0, 6.0), (400.0, 9.0), (500.0, 2.0),
                                                          (150.0, 5.0)]],
    "C3 MFC algebraic, noise, quantised, ode3 with 2 substeps": [
        preset("C3", {"duration": 1.0, "solver": "ode3", "substeps": 2, "lanes.mfc.derivative": "algebraic",
                      "lanes.mfc.window": 15, "measurement.noise_std": 1e-4, "measurement.seed": s,
                      "measurement.quantization": 1e-4}) for s in range(5)],
    "C1-motor MFC exact and PID, ode1/ode4": [
        preset("C1-motor", {"duration": 1.0, "solver": solver, "lanes.mfc.derivative": "exact",
                            "lanes.pd": {"controller": "pd", "ki": ki}})
        for solver in ("ode1", "ode4") for ki in (0.0, 2.0, 5.0, 8.0)],
}


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_block_kernel_equals_the_lane_kernel(family: str, monkeypatch: pytest.MonkeyPatch) -> None:
    scenarios = FAMILIES[family]
    lanes = _spy(monkeypatch)
    blocked = simulate_many(scenarios)
    assert sum(lanes) >= len(scenarios)  # the block kernel ran (at least one lane per scenario, padded)
    for sc, got in zip(scenarios, blocked, strict=True):
        one = simulate(sc)  # the lane kernel
        for name in sc.lanes:
            assert got.lanes[name].status == one.lanes[name].status, name
            for key, value in one.lanes[name].metrics.items():
                assert got.lanes[name].metrics[key] == pytest.approx(value, rel=1e-10, abs=1e-13), (name, key)


def test_a_diverging_lane_stops_where_the_lane_kernel_stops_it(monkeypatch: pytest.MonkeyPatch) -> None:
    base = {"duration": 3.0, "plant.u_max": None, "lanes.adrc": None}
    scenarios = [preset("C1-motor", {**base, "lanes.mfc.alpha_hat": a}) for a in (0.05, 1.0, 0.08, 1.2, 0.9)]
    lanes = _spy(monkeypatch)
    blocked = simulate_many(scenarios)
    assert lanes
    statuses = []
    for sc, got in zip(scenarios, blocked, strict=True):
        one = simulate(sc).lanes["mfc"]
        lane = got.lanes["mfc"]
        statuses.append(lane.status)
        assert lane.status == one.status
        if one.diverged_at is None:  # close to instability, the loop amplifies rounding: 1e-8, not 1e-10
            for key, value in one.metrics.items():
                assert lane.metrics[key] == pytest.approx(value, rel=1e-8, abs=1e-13), key
        else:  # the same sums in the same order: the state overflows in the same step
            assert lane.diverged_at == one.diverged_at
    assert "diverged" in statuses and "completed" in statuses  # both kinds share a block


def test_lanes_the_block_kernel_does_not_take_run_in_the_lane_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    lanes = _spy(monkeypatch)
    tanh = [preset("C1", {"duration": 0.3, "plant.friction": "tanh", "lanes.adrc.omega": w})
            for w in (100.0, 200.0, 300.0, 400.0, 500.0)]
    load = [preset("C1", {"duration": 0.3, "disturbance.kind": "step", "disturbance.where": "load",
                          "disturbance.amplitude": 0.5, "lanes.adrc.omega": w}) for w in (100.0, 200.0, 300.0, 400.0)]
    results = simulate_many(tanh + load)
    assert lanes == []
    for sc, got in zip(tanh + load, results, strict=True):
        assert got.lanes["adrc"].metrics == simulate(sc).lanes["adrc"].metrics  # the same kernel: bit for bit


def test_a_lanes_result_does_not_depend_on_its_company(monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks run any number of lanes (padded): a lane gives the same bits alone, in a crowd, serial or parallel."""
    crowd = [preset("C3", {"duration": 0.5, "lanes.adrc.omega": 100.0 + 37.0 * i, "lanes.mfc.kp": 3.0 + i})
             for i in range(11)]
    lanes = _spy(monkeypatch)
    together = simulate_many(crowd)
    alone = [simulate_many([sc], parallel=False)[0] for sc in (crowd[0], crowd[5], crowd[10])]
    assert len(lanes) == 2 + 3 * 2  # adrc and mfc blocks of the crowd, then of each lone run
    for got, i in zip(alone, (0, 5, 10), strict=True):
        for name in ("adrc", "mfc"):
            assert got.lanes[name].metrics == together[i].lanes[name].metrics
