"""The SIMD block kernel (sim_core/_block.py) against the lane kernel."""

from __future__ import annotations

from typing import Any

import pytest

from sim_core import _block as bk
from sim_core import preset, simulate, simulate_many


def _spy(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the lanes the block kernel runs (it must run them, or the comparison below means nothing)."""
    lanes: list[int] = []

    def spying(orig: Any) -> Any:
        def run(*args: Any) -> int:
            b0, b1 = args[0], args[1]  # the blocks of this call
            lanes.append((b1 - b0) * bk.LB)
            return int(orig(*args))
        return run

    monkeypatch.setattr(bk, "run_blocks", spying(bk.run_blocks))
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
