"""The compiled engine against the readable model, and the engine's own contracts (chunks, batches, retunes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_core import SIGNALS, Run, RunStateError, preset, simulate, simulate_many, simulate_readable, with_overrides
from sim_core import _kernel as kn

KEYS = ("q", "y", "u", "u_cmd", "d_hat", "d_true", "qm", "dqm", "energy")

CASES = {
    "C3-euler-difference": ("C3", {"duration": 1.0}),
    "demo-noise-quantised-algebraic": (
        "demo",
        {"duration": 3.0, "measurement.noise_std": 1e-4, "measurement.quantization": 2e-4, "measurement.seed": 7},
    ),
    "motor-zoh-n3-exact-ode3-substeps-input-sine-pid": (
        "C2-motor",
        {
            "duration": 1.0, "solver": "ode3", "substeps": 3, "plant.back_emf": "physical", "plant.friction": "tanh",
            "lanes.adrc.discretization": "zoh", "lanes.adrc.n_ext": 3, "lanes.mfc.derivative": "exact",
            "lanes.pd": {"controller": "pd", "ki": 5.0},
            "disturbance.extra": [{"kind": "sine", "amplitude": 2.0, "frequency": 5.0, "t0": 0.3, "where": "input"},
                                  {"kind": "step", "amplitude": 1.0, "t0": 0.5, "where": "load"}],
        },
    ),
    "ode1-ode2-ode4-unsaturated": ("C1-motor", {"duration": 0.5, "solver": "ode2", "plant.u_max": None}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_kernel_equals_readable_model(case: str) -> None:
    name, overrides = CASES[case]
    sc = preset(name, overrides)
    fast = simulate(sc)
    slow = simulate_readable(sc)
    for lane in sc.lanes:
        sig = fast.lanes[lane].signals
        assert sig is not None
        for key in KEYS:
            ref = slow[lane][key]
            scale = max(1.0, float(np.max(np.abs(ref))))
            np.testing.assert_allclose(sig[key], ref, rtol=0, atol=1e-9 * scale, err_msg=f"{lane}.{key}")


@pytest.mark.parametrize("solver", ["ode1", "ode4", "ode5"])
def test_every_solver_in_the_kernel_equals_the_readable_stepper(solver: str) -> None:
    sc = preset("demo", {"duration": 0.5, "solver": solver})
    fast, slow = simulate(sc), simulate_readable(sc)
    for lane in sc.lanes:
        sig = fast.lanes[lane].signals
        assert sig is not None
        np.testing.assert_allclose(sig["qm"], slow[lane]["qm"], rtol=0, atol=1e-11)


def test_chunked_run_is_bit_identical_to_one_shot() -> None:
    sc = preset("demo", {"duration": 2.0, "measurement.noise_std": 1e-4, "measurement.seed": 3})
    whole = simulate(sc)
    run = Run(sc)
    sizes = [1, 7, 100, 333, 2, 1000]
    for n in sizes:
        run.advance(n)
    run.advance()
    assert run.done
    chunked = run.result()
    for lane in sc.lanes:
        a, b = whole.lanes[lane].signals, chunked.lanes[lane].signals
        assert a is not None and b is not None
        for key in a:
            assert np.array_equal(a[key], b[key]), key
        assert whole.lanes[lane].metrics == chunked.lanes[lane].metrics
    with pytest.raises(RunStateError):
        run.advance(1)


def test_the_carried_sine_of_the_link_angle_stays_that_of_the_state() -> None:
    """The lane kernel carries sin and cos of eta qm from step to step by adding angles (a full sine every
    kn.RESYNC samples): after a run and after a retune of eta, they are those of the state's angle."""
    sc = preset("C1", {"duration": 10.0})
    run = Run(sc)
    moved = 0.0
    while not run.done:
        run.advance(1237)  # chunks end anywhere between two resyncs
        for i in range(len(run.names)):
            angle = sc.plant.eta * run._x[i, kn.X_QM]
            moved = max(moved, abs(angle))
            # within what qm's own rounding moves eta qm in the (at most 63) steps since the full sine:
            # ulp(qm) / 2 at qm ~ 40 rad is 3.6e-15 rad, times eta
            assert abs(run._x[i, kn.X_SIN] - math.sin(angle)) < 1e-14
            assert abs(run._x[i, kn.X_COS] - math.cos(angle)) < 1e-14
    assert moved > 0.5  # the link has swung
    # a retuned eta makes the carried pair stale: the kernel starts from a full sine again
    run = Run(sc)
    run.advance(1000)
    run.retune({"plant.eta": 0.5})
    run.advance(10)
    angle = 0.5 * run._x[0, kn.X_QM]
    assert abs(run._x[0, kn.X_SIN] - math.sin(angle)) < 1e-15
    assert run._x[0, kn.X_SETA] == 0.5


def test_batch_path_equals_single_runs() -> None:
    scenarios = [preset("C3", {"duration": 1.0, "lanes.adrc.omega": w, "plant.J": j})
                 for w, j in [(100.0, 0.083), (300.0, 0.09), (600.0, 0.07)]]
    scenarios.append(preset("demo", {"duration": 0.7, "measurement.noise_std": 1e-4}))
    batch = simulate_many(scenarios, keep_signals=True)
    serial = simulate_many(scenarios, keep_signals=False, parallel=False)
    for sc, b, s in zip(scenarios, batch, serial, strict=True):
        one = simulate(sc)
        for lane in sc.lanes:
            # the batch kernels (SIMD-friendly sine, other operation order) agree to rounding, not bit for bit
            for key, value in one.lanes[lane].metrics.items():
                assert b.lanes[lane].metrics[key] == pytest.approx(value, rel=1e-11, abs=1e-14), key
                assert s.lanes[lane].metrics[key] == pytest.approx(value, rel=1e-11, abs=1e-14), key
            sig_b, sig_1 = b.lanes[lane].signals, one.lanes[lane].signals
            assert sig_b is not None and sig_1 is not None
            np.testing.assert_allclose(sig_b["u"], sig_1["u"], rtol=0, atol=1e-9)
            assert s.lanes[lane].signals is None


def test_retune_leaves_samples_before_it_untouched() -> None:
    sc = preset("C3-motor", {"duration": 2.0})
    base = simulate(sc)
    run = Run(sc)
    run.advance(1234)
    run.retune({"lanes.adrc.kp": 20.0, "disturbance.amplitude": 0.2})
    run.advance()
    res = run.result()
    for lane in sc.lanes:
        a, b = base.lanes[lane].signals, res.lanes[lane].signals
        assert a is not None and b is not None
        assert np.array_equal(a["u"][:1234], b["u"][:1234])
        assert not np.array_equal(a["y"][1234:], b["y"][1234:])  # the new disturbance arrived
    assert run.events == [{"t": pytest.approx(1.234), "sample": 1234,
                           "overrides": {"lanes.adrc.kp": 20.0, "disturbance.amplitude": 0.2}}]


def _jump_at(overrides: dict[str, object], lane: str, k: int = 1500) -> tuple[float, float]:
    """|u(k) - u(k-1)| with the retune at sample k, and the largest such step of the untouched run nearby."""
    sc = preset("demo", {"duration": 2.0, "disturbance.enabled": False})
    base = simulate(sc).lanes[lane].signals
    assert base is not None
    run = Run(sc)
    run.advance(k)
    run.retune(overrides)
    run.advance(50)
    u = np.concatenate([c.signals[lane]["u"] for c in run._chunks])
    typical = float(np.max(np.abs(np.diff(base["u"][k - 50 : k + 50]))))
    return abs(float(u[k] - u[k - 1])), typical


@pytest.mark.parametrize(
    ("lane", "overrides"),
    [
        ("adrc", {"lanes.adrc.omega": 120.0}),
        ("adrc", {"lanes.adrc.beta_hat": 0.1}),
        ("adrc", {"lanes.adrc.n_ext": 3}),
        ("adrc", {"lanes.adrc.discretization": "euler"}),
        ("mfc", {"lanes.mfc.alpha_hat": 0.1}),
        ("mfc", {"lanes.mfc.window": 80}),
        ("pd", {"lanes.pd.ki": 50.0}),
    ],
)
def test_retune_causes_no_jump_in_u(lane: str, overrides: dict[str, object]) -> None:
    # bumpless: no bigger than the run's own sample-to-sample steps, give or take 0.1 V (1% of the 12 V range)
    jump, typical = _jump_at(overrides, lane)
    assert jump <= 3.0 * typical + 0.1, (jump, typical)


def test_naive_beta_hat_change_would_jump() -> None:
    """The check above can fail: changing beta_hat without re-expressing D_hat moves u by far more."""
    jump, typical = _jump_at({"lanes.adrc.beta_hat": 0.1}, "adrc")
    sc = preset("demo", {"duration": 2.0, "disturbance.enabled": False})
    run = Run(sc)
    run.advance(1500)
    state_before = run._x[0].copy()
    run.retune({"lanes.adrc.beta_hat": 0.1})
    run._x[0] = state_before  # undo the re-expression of the disturbance state
    run.advance(2)
    u = np.concatenate([c.signals["adrc"]["u"] for c in run._chunks])
    naive = abs(u[1500] - u[1499])
    assert naive > 3.0 * typical + 0.1 and naive > 20 * jump, (naive, jump, typical)


def test_retune_refuses_what_cannot_change_live() -> None:
    run = Run(preset("C1", {"duration": 1.0}))
    run.advance(10)
    for bad in ({"ts": 0.002}, {"lanes.pd": {"controller": "pd"}}, {"lanes.adrc.controller": "mfc"}):
        with pytest.raises(ValueError):
            run.retune(bad)
    assert run.scenario.ts == 0.001 and list(run.scenario.lanes) == ["adrc", "mfc"]


def test_unstable_gains_end_as_diverged_at_a_time() -> None:
    sc = preset("C1-motor", {"duration": 5.0, "plant.u_max": None, "lanes.mfc.alpha_hat": 0.05})
    res = simulate(sc)
    mfc = res.lanes["mfc"]
    assert mfc.status == "diverged" and not res.success
    assert mfc.diverged_at is not None and 0.0 < mfc.diverged_at < 5.0
    assert mfc.signals is not None and np.all(np.isfinite(mfc.signals["u"][:-1]))
    assert mfc.signals["t"][-1] == pytest.approx(mfc.diverged_at)
    assert res.lanes["adrc"].status == "completed"  # the other lane carries on
    adrc = res.lanes["adrc"].signals
    assert adrc is not None and adrc["t"].shape[0] == sc.n_samples


def test_a_chunk_block_holds_every_signal_of_every_lane_and_done_follows_the_divergences() -> None:
    # MFC diverges within the run and ADRC does not; then every lane of an all-unstable run diverges
    sc = preset("C1-motor", {"duration": 5.0, "plant.u_max": None, "lanes.mfc.alpha_hat": 0.05})
    whole = simulate(sc)
    run = Run(sc)
    names = list(SIGNALS)
    got: dict[str, dict[str, list[np.ndarray]]] = {lane: {key: [] for key in names} for lane in sc.lanes}
    while not run.done:
        chunk = run.advance(700)
        assert chunk.block is not None and chunk.block.shape == (len(sc.lanes), len(names), len(chunk.t))
        for i, (lane, sig) in enumerate(chunk.signals.items()):
            for j, key in enumerate(names):  # the signals are the block's rows, not copies of them
                assert np.shares_memory(sig[key], chunk.block) and np.array_equal(
                    sig[key], chunk.block[i, j], equal_nan=True)
                got[lane][key].append(sig[key])
    for lane, result in whole.lanes.items():
        assert result.signals is not None
        n = len(result.signals["t"])
        for key in names:  # the NaN after a divergence is in the block too; before it, the one-shot run's values
            np.testing.assert_array_equal(np.concatenate(got[lane][key])[:n], result.signals[key])
    assert run.k == sc.n_samples and whole.lanes["mfc"].status == "diverged"
    unstable = Run(with_overrides(sc, {"lanes.adrc.beta_hat": 0.01}))
    while not unstable.done:
        unstable.advance(500)
    assert unstable.k < sc.n_samples and all(s == "diverged" for s, _ in unstable.lane_status().values())


def test_metrics_so_far_grow_with_the_run() -> None:
    run = Run(preset("C2", {"duration": 2.0}))
    run.advance(500)
    early = run.metrics()["adrc"]["ise"]
    run.advance()
    assert run.metrics()["adrc"]["ise"] > early > 0


def test_output_option_switches_the_controlled_angle() -> None:
    link = with_overrides(preset("C1-motor"), {"duration": 0.5, "plant.output": "link"})
    res = simulate(link).lanes["adrc"].signals
    assert res is not None
    np.testing.assert_allclose(res["q"], link.plant.eta * res["qm"], rtol=1e-15)


def test_batch_blocks_cover_every_controller_estimator_and_disturbance_point() -> None:
    scenarios = [preset(name, overrides) for name, overrides in CASES.values()]
    scenarios += [preset("C3-motor", {"duration": 1.0, "lanes.mfc.derivative": d, "lanes.adrc.n_ext": n,
                                      "lanes.adrc.discretization": "zoh", "plant.friction": "tanh"})
                  for d, n in [("exact", 2), ("algebraic", 3)]]
    for parallel in (True, False):
        for sc, batch in zip(scenarios, simulate_many(scenarios, parallel=parallel), strict=True):
            one = simulate(sc)
            for lane in sc.lanes:
                for key, value in one.lanes[lane].metrics.items():
                    assert batch.lanes[lane].metrics[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (lane, key)


def test_batch_reports_divergence_per_lane() -> None:
    good = preset("C1-motor", {"duration": 5.0})
    bad = preset("C1-motor", {"duration": 5.0, "plant.u_max": None, "lanes.mfc.alpha_hat": 0.05})
    single = simulate(bad).lanes["mfc"]
    r_good, r_bad = simulate_many([good, bad, good])[:2]
    assert r_good.success and not r_bad.success
    assert r_bad.lanes["mfc"].status == "diverged"
    assert r_bad.lanes["mfc"].diverged_at == single.diverged_at
    assert r_bad.lanes["adrc"].status == "completed"


def test_result_as_arrow_and_pandas_tables() -> None:
    res = simulate(preset("demo", {"duration": 0.5}))
    table = res.to_arrow()
    assert table.num_rows == 3 * 500 and {"lane", "t", "q_ref", "q", "y", "u", "e", "d_hat", "d_true"} <= set(
        table.column_names)
    frame = res.to_pandas()
    pd_lane = frame[frame["lane"] == "mfc"]
    sig = res.lanes["mfc"].signals
    assert sig is not None
    np.testing.assert_array_equal(pd_lane["u"].to_numpy(), sig["u"])


def test_a_batch_packs_each_lane_as_it_packs_it_alone() -> None:
    from sim_core.batch import Pack

    scs = [preset("C1", {"lanes.adrc.omega": 150.0}), preset("C1", {"lanes.adrc.omega": 250.0}),
           preset("C1", {"plant.J": 0.09, "plant.output": "motor"}), preset("C3", {"plant.u_max": None}),
           preset("C2", {"ts": 0.002, "lanes.adrc.discretization": "zoh", "lanes.adrc.n_ext": 3,
                         "lanes.mfc.derivative": "algebraic", "lanes.mfc.window": 30}),
           preset("demo", {"lanes.pd.ki": 2.0})]  # zoh, algebraic MFC and PID, load disturbances
    items = [(sc, name) for sc in scs for name in sc.lanes]
    batch = Pack(items, [0] * len(items), [-1] * len(items))
    assert len(batch._plants) == 4  # C1 and C2 share one plant
    for i, item in enumerate(items):
        alone = Pack([item], [0], [-1])
        for key in ("P", "D", "PHI", "GAM", "LP", "LC"):
            np.testing.assert_array_equal(getattr(batch, key)[i], getattr(alone, key)[0], err_msg=f"{i} {key}")
        for key in ("W1", "W2"):  # as wide as the pack's longest algebraic window, zeros beyond the lane's
            w = getattr(alone, key).shape[1]
            np.testing.assert_array_equal(getattr(batch, key)[i, :w], getattr(alone, key)[0], err_msg=f"{i} {key}")
            assert not getattr(batch, key)[i, w:].any()
