"""The kernels' sines (sim_core/_trig.py) against libm's and against an 80-bit reference."""

from __future__ import annotations

import math

import numpy as np

from sim_core import _trig as tg


def test_sine_is_within_an_ulp_of_libm() -> None:
    rng = np.random.default_rng(1)
    xs = np.concatenate([np.linspace(-7.0, 7.0, 20001), rng.uniform(-1e4, 1e4, 20000),
                         [0.0, -0.0, math.pi / 4, math.pi / 2, math.pi, 1e-300, 5e-324]])
    got = np.array([tg.sin(float(x)) for x in xs])
    want = np.sin(xs)
    err = np.abs(got - want)
    ulps = err / np.spacing(np.maximum(np.abs(want), 1e-300))
    # one ulp, except right at multiples of pi, where the three-part pi/2 leaves ~1e-31 absolute
    assert bool(np.all((ulps <= 1.0) | (err <= 1e-30))), float(np.max(ulps))
    assert float(np.mean(ulps == 0.0)) > 0.5  # and mostly the same double
    assert math.isnan(tg.sin(math.inf)) and math.isnan(tg.sin(math.nan))  # divergence stays visible
    assert all(abs(tg.sin(x)) <= 1.0 for x in (1e16, -3e200, 1.7e308))  # as libm: bounded for any finite x


def _ulps(got: np.ndarray, want: np.ndarray) -> np.ndarray:
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), 1e-300))


def test_sincos_and_the_sine_wave_are_within_ulps_of_libm() -> None:
    rng = np.random.default_rng(2)
    xs = np.concatenate([np.linspace(-7.0, 7.0, 20001), rng.uniform(-1e4, 1e4, 20000)])
    got = np.array([tg.sincos(float(x)) for x in xs])
    small = np.abs(xs) <= 7.0
    for col, ref, far in ((0, np.sin(xs), 1.0), (1, np.cos(xs), 2.0)):  # cos: 2 ulp at 2 of 20,000 large x
        ulps = _ulps(got[:, col], ref)
        assert bool(np.all((ulps[small] <= 1.0) | (np.abs(got[small, col] - ref[small]) <= 1e-30))), col
        assert float(np.max(ulps[~small])) <= far, col
    assert all(math.isnan(v) for v in tg.sincos(math.inf) + tg.sincos(math.nan))
    # the reference's compiled sine: a sin(w t + phase) and its derivatives
    t = np.arange(20000) * 1e-3
    out = np.empty((3, t.size))
    tg.sine_wave(t, 0.7, 3.0, 0.25, out)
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
    d = np.concatenate([rng.uniform(-tg.SHIFT_MAX, tg.SHIFT_MAX, 11000), rng.uniform(-1e-6, 1e-6, 2000),
                        rng.uniform(-tg.SHIFT_SHORT, tg.SHIFT_SHORT, 5995),  # the shorter polynomials
                        [0.0, tg.SHIFT_MAX, -tg.SHIFT_MAX, tg.SHIFT_SHORT, -tg.SHIFT_SHORT],
                        rng.uniform(-3.0, 3.0, 1000)])
    assert d.size == x0.size
    both = np.array([tg.shifted(math.sin(a), math.cos(a), b, a + b) for a, b in zip(x0, d, strict=True)])
    exact = np.longdouble(x0) + np.longdouble(d)
    near = np.abs(d) <= tg.SHIFT_MAX
    for col, f in ((0, np.sin), (1, np.cos)):
        got, want = both[:, col], f(exact).astype(np.float64)
        err = np.abs(got - want)[near]
        # three half-ulps of 1: libm's sin or cos of x0 and two roundings (measured: an ulp at most)
        assert float(np.max(err)) <= 1.5 * np.spacing(1.0), col
        # the full function of the rounded sum x0 + d, what a stage computed before, is further off
        assert float(np.max(err)) < float(np.max(np.abs(f(x0 + d) - want)[near])), col
        far = ~near  # the full sine or cosine of the given x, as libm's (within 2 ulp: the cosine at large x)
        assert bool(np.all(_ulps(got[far], f(x0[far] + d[far])) <= 2.0)), col
