"""Performance indices: ``lane_metrics`` on signals with known sums and integrals, and the engine's online
accumulators against ``lane_metrics`` of the same run's signals.

The integrals are left Riemann sums over the samples t_n = n T_s of [t0, t1) (see ``metrics``): exact for the
held voltage, and with closed forms for the sampled error used here (e.g. sum |sin| = cot(T_s / 2)).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sim_core import Run, Scenario, preset, simulate
from sim_core.metrics import METRIC_NAMES, lane_metrics


def _metrics(t: np.ndarray, e: np.ndarray, u: np.ndarray | None = None, **kw: Any) -> dict[str, float]:
    """lane_metrics with q_ref = e, y = q = 0 (so the error is e) and u = u_cmd unless given."""
    n = t.size
    u = np.zeros(n) if u is None else u
    args: dict[str, Any] = {"u_cmd": u, "energy": np.zeros(n), "ts": float(t[1] - t[0]), "q": np.zeros(n)}
    args.update(kw)
    return lane_metrics(t, e, np.zeros(n), args.pop("q"), u, args.pop("u_cmd"), args.pop("energy"), **args)


def test_iae_and_ise_of_a_sine_over_whole_periods() -> None:
    m_half = 500
    N = 2 * m_half
    ts = 2 * math.pi / N
    t = np.arange(N) * ts
    e = np.sin(t)
    m = _metrics(t, e)
    # sum_{n<N} |sin(2 pi n / N)| = 2 sum_{k<m} sin(k pi / m) = 2 cot(pi / (2 m)): IAE = 2 ts cot(ts / 2) -> 4
    assert math.isclose(m["iae"], 2 * ts / math.tan(ts / 2), rel_tol=1e-12)
    assert abs(m["iae"] - 4.0) < 4.0 * ts**2 / 12 * 1.01
    # discrete orthogonality: sum sin^2(2 pi n / N) = N / 2 exactly, so ISE of the error = pi
    assert math.isclose(m["ise_e"], math.pi, rel_tol=1e-12)
    # ITAE: int_0^pi t sin t dt + int_pi^{2 pi} -t sin t dt = pi + 3 pi = 4 pi; the integrand vanishes at both
    # ends, so the left sum is the trapezoidal rule: O(ts^2)
    assert math.isclose(m["itae"], 4 * math.pi, rel_tol=ts**2)
    # one half period as a window [0, pi): half of the IAE, exactly
    w = _metrics(t, e, t0=0.0, t1=math.pi)
    assert math.isclose(w["iae"], ts / math.tan(ts / 2), rel_tol=1e-12)
    # the other half [pi, 2 pi): same IAE, the window starting at a sample
    w2 = _metrics(t, e, t0=math.pi, t1=2 * math.pi)
    assert math.isclose(w2["iae"], ts / math.tan(ts / 2), rel_tol=1e-12)


def test_iae_true_uses_the_true_angle() -> None:
    ts = 0.01
    t = np.arange(300) * ts
    q_ref = np.sin(t)
    y = q_ref - 0.2  # measured output off by 0.2: e = 0.2
    q = q_ref + 0.05  # the link itself off by -0.05: e_true = -0.05
    m = lane_metrics(t, q_ref, y, q, np.zeros(300), np.zeros(300), np.zeros(300), ts)
    assert math.isclose(m["iae"], 0.2 * 3.0, rel_tol=1e-12)
    assert math.isclose(m["iae_true"], 0.05 * 3.0, rel_tol=1e-12)
    assert math.isclose(m["ise_e"], 0.04 * 3.0, rel_tol=1e-12)
    assert math.isclose(m["max_e"], 0.2, rel_tol=1e-12)
    assert math.isclose(m["max_e_true"], 0.05, rel_tol=1e-12)


def test_ise_of_a_piecewise_constant_voltage_is_exact() -> None:
    ts = 1e-3
    t = np.arange(4000) * ts
    u = np.where(t < 1.0 - 1e-9, 2.0, np.where(t < 2.5 - 1e-9, -3.0, 0.0))
    m = _metrics(t, np.zeros_like(t), u)
    assert math.isclose(m["ise"], 4.0 * 1.0 + 9.0 * 1.5, rel_tol=1e-12)  # 17.5 V^2 s
    w = _metrics(t, np.zeros_like(t), u, t0=0.5, t1=2.0)
    assert math.isclose(w["ise"], 4.0 * 0.5 + 9.0 * 1.0, rel_tol=1e-12)
    assert m["sat_frac"] == 0.0  # u_cmd == u


def test_itae_of_a_constant_error() -> None:
    ts, N, c = 0.002, 1500, -0.3
    t = np.arange(N) * ts
    m = _metrics(t, np.full(N, c))
    # sum_{n<N} n ts |c| ts = |c| ts^2 N (N - 1) / 2 = |c| (T^2 - T ts) / 2 with T = N ts
    assert math.isclose(m["itae"], abs(c) * ts * ts * N * (N - 1) / 2, rel_tol=1e-12)
    T = N * ts
    assert math.isclose(m["itae"], abs(c) * (T * T - T * ts) / 2, rel_tol=1e-12)
    # windowed: sum over n in [n0, n1) of n ts^2 |c|
    w = _metrics(t, np.full(N, c), t0=1.0, t1=2.0)
    n0, n1 = 500, 1000
    assert math.isclose(w["itae"], abs(c) * ts * ts * (n1 * (n1 - 1) - n0 * (n0 - 1)) / 2, rel_tol=1e-12)


def test_max_error_ignores_the_settling_time() -> None:
    ts = 0.01
    t = np.arange(500) * ts
    e = 0.01 * np.sin(7 * t)
    e[50] = 5.0  # t = 0.5, before settle
    e[300] = -0.7  # t = 3.0, after
    m = _metrics(t, e, settle=1.0)
    assert m["max_e"] == 0.7
    assert _metrics(t, e, settle=0.0)["max_e"] == 5.0
    assert _metrics(t, e, settle=0.5)["max_e"] == 5.0  # t >= settle counts
    assert _metrics(t, e, settle=0.51)["max_e"] == 0.7
    # a window after the spike at 3 s: only the small sine is left
    assert math.isclose(_metrics(t, e, settle=1.0, t0=3.5)["max_e"], float(np.max(np.abs(e[350:]))), rel_tol=0)
    assert _metrics(t, e, settle=10.0)["max_e"] == 0.0  # nothing after settle


def test_total_variation_of_a_staircase() -> None:
    ts = 0.1
    u = np.array([0.0, 0.0, 1.0, 1.0, 3.0, 3.0, 2.0, 2.0, -2.0, -2.0])
    t = np.arange(u.size) * ts
    m = _metrics(t, np.zeros(u.size), u)
    assert math.isclose(m["tv_u"], 1 + 2 + 1 + 4, rel_tol=1e-15)
    # a window [0.4, 0.8): samples 4..7; the jump into sample 4 (1 -> 3) counts, the one after 7 does not
    w = _metrics(t, np.zeros(u.size), u, t0=0.4, t1=0.8)
    assert math.isclose(w["tv_u"], 2 + 1, rel_tol=1e-15)
    # a window [0.5, 0.6) of one flat sample
    assert _metrics(t, np.zeros(u.size), u, t0=0.5, t1=0.6)["tv_u"] == 0.0
    # a single sample at 0 has no predecessor
    assert _metrics(t, np.zeros(u.size), u, t1=0.1)["tv_u"] == 0.0


def test_saturation_fraction() -> None:
    ts = 0.01
    t = np.arange(200) * ts
    u_cmd = 20.0 * np.sin(2 * math.pi * t)
    u = np.clip(u_cmd, -12.0, 12.0)
    m = _metrics(t, np.zeros(200), u, u_cmd=u_cmd)
    assert math.isclose(m["sat_frac"], np.count_nonzero(np.abs(u_cmd) > 12.0) / 200, rel_tol=1e-15)
    # analytically |sin(2 pi t)| > 0.6 for a fraction 1 - 2 asin(0.6) / pi of the time
    assert abs(m["sat_frac"] - (1 - 2 * math.asin(0.6) / math.pi)) < 0.02
    half = _metrics(t, np.zeros(200), u, u_cmd=u_cmd, t0=0.0, t1=0.5)
    assert math.isclose(half["sat_frac"], np.count_nonzero(np.abs(u_cmd[:50]) > 12.0) / 50, rel_tol=1e-15)


def test_energy_is_a_difference_of_the_cumulative_state() -> None:
    ts = 0.5
    t = np.arange(6) * ts
    energy = np.array([0.0, 1.0, 3.0, 6.0, 10.0, 15.0])  # at t_n
    m = _metrics(t, np.zeros(6), energy=energy, energy_end=21.0)
    assert m["energy"] == 21.0  # to the end of the horizon, t = 3.0
    w = _metrics(t, np.zeros(6), energy=energy, t0=0.5, t1=2.0)  # samples 1..3: E(2.0) - E(0.5)
    assert w["energy"] == 10.0 - 1.0
    assert math.isnan(_metrics(t, np.zeros(6), energy=energy)["energy"])  # end of horizon unknown
    # an empty window
    empty = _metrics(t, np.ones(6), energy=energy, t0=1.1, t1=1.2)
    assert empty["iae"] == 0.0 and empty["energy"] == 0.0 and empty["tv_u"] == 0.0


# ------------------------------------------------------------------------------ engine accumulators


def _signal_metrics(sc: Scenario, sig: dict[str, np.ndarray], energy_end: float | None,
                    t1: float | None = None) -> dict[str, float]:
    return lane_metrics(sig["t"], sig["q_ref"], sig["y"], sig["q"], sig["u"], sig["u_cmd"], sig["energy"], sc.ts,
                        settle=sc.settle, t1=t1, energy_end=energy_end)


CASES = {
    "C2": ("C2", None),  # saturates at the start
    "C3": ("C3", None),
    "demo": ("demo", None),
    "noisy": ("C1-motor", {"measurement.noise_std": 1e-3, "measurement.quantization": 5e-4, "duration": 4.0}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_engine_accumulators_equal_lane_metrics(case: str) -> None:
    name, overrides = CASES[case]
    sc = preset(name, overrides=overrides)
    res = simulate(sc)
    # the energy at the end of the horizon is the state after the last sample: the next sample of a run one
    # sample longer (the first n samples of which are the same computation)
    longer = simulate(preset(name, overrides={**(overrides or {}), "duration": sc.n_samples * sc.ts + sc.ts}))
    for lane, lr in res.lanes.items():
        sig = lr.signals
        assert sig is not None and lr.success
        long_sig = longer.lanes[lane].signals
        assert long_sig is not None
        np.testing.assert_array_equal(long_sig["energy"][: sc.n_samples], sig["energy"])
        ref = _signal_metrics(sc, sig, float(long_sig["energy"][sc.n_samples]))
        assert set(ref) == set(METRIC_NAMES) == set(lr.metrics)
        for key in METRIC_NAMES:
            assert math.isclose(lr.metrics[key], ref[key], rel_tol=1e-12, abs_tol=1e-300), (lane, key)
    if case == "C2":
        assert max(lr.metrics["sat_frac"] for lr in res.lanes.values()) > 0.0
    if case == "noisy":  # the measured and the true error differ
        assert all(not math.isclose(lr.metrics["iae"], lr.metrics["iae_true"]) for lr in res.lanes.values())


def test_run_metrics_part_way_equal_windowed_lane_metrics() -> None:
    sc = preset("demo")
    run = Run(sc)
    k = 4321
    run.advance(k)
    partial = run.metrics()
    run.advance()
    res = run.result()
    for lane, lr in res.lanes.items():
        sig = lr.signals
        assert sig is not None
        ref = _signal_metrics(sc, sig, None, t1=k * sc.ts)
        for key in METRIC_NAMES:
            assert math.isclose(partial[lane][key], ref[key], rel_tol=1e-12, abs_tol=1e-300), (lane, key)
