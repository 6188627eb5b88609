"""Estimators of y' and y'' (MFC, PD): exactness on polynomials, least-squares optimality against NumPy's
polyfit, and noise gains against their closed forms and asymptotic rates."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from sim_core.controllers.derivative import OutputDerivative, algebraic_weights, difference_weights, noise_gain

WINDOWS = [3, 4, 5, 7, 20, 40, 101, 400, 1000]


def _samples(window: int, ts: float, t_new: float, a: float, b: float, c: float) -> np.ndarray:
    """y = a + b t + c t^2 at the last ``window`` samples, oldest first, the newest at t_new."""
    t = t_new - ts * np.arange(window - 1, -1, -1)
    return a + b * t + c * t * t


@pytest.mark.parametrize("ts", [1e-3, 0.05])
@pytest.mark.parametrize("window", WINDOWS)
def test_algebraic_weights_exact_for_quadratics(window: int, ts: float) -> None:
    w1, w2 = algebraic_weights(window, ts)
    assert w1.shape == w2.shape == (window,)
    rng = np.random.default_rng(window)
    for _ in range(5):
        a, b, c = rng.uniform(-2, 2, 3)
        t_new = rng.uniform(0, 3)
        y = _samples(window, ts, t_new, a, b, c)
        tol1 = 1e-12 * np.sum(np.abs(w1)) * np.max(np.abs(y)) + 1e-12
        tol2 = 1e-12 * np.sum(np.abs(w2)) * np.max(np.abs(y)) + 1e-12
        assert abs(w1 @ y - (b + 2 * c * t_new)) <= tol1  # y'(t_new)
        assert abs(w2 @ y - 2 * c) <= tol2  # y''
    # the moment conditions behind it, in time relative to the newest sample
    s = -ts * np.arange(window - 1, -1, -1)
    np.testing.assert_allclose([w1.sum(), w1 @ s, w1 @ s**2], [0, 1, 0], rtol=0, atol=1e-9 * max(1, ts * ts))
    np.testing.assert_allclose([w2.sum() * ts * ts, w2 @ s * ts, w2 @ s**2], [0, 0, 2], rtol=0, atol=1e-9)


def test_three_samples_give_the_one_sided_difference_formulas() -> None:
    h = 0.01
    w1, w2 = algebraic_weights(3, h)
    np.testing.assert_allclose(w1, np.array([1.0, -4.0, 3.0]) / (2 * h), rtol=1e-13)
    np.testing.assert_allclose(w2, np.array([1.0, -2.0, 1.0]) / h**2, rtol=1e-13)


@pytest.mark.parametrize("window", [4, 11, 40, 250])
def test_algebraic_weights_are_the_least_squares_quadratic(window: int) -> None:
    """On arbitrary data the estimate is the derivative of NumPy's least-squares quadratic at the newest sample."""
    ts = 2e-3
    rng = np.random.default_rng(1)
    y = rng.standard_normal(window)
    t = ts * np.arange(window - 1, -1, -1) * -1.0
    fit = np.polynomial.Polynomial.fit(t, y, 2)
    w1, w2 = algebraic_weights(window, ts)
    assert math.isclose(w1 @ y, float(fit.deriv(1)(0.0)), rel_tol=1e-8, abs_tol=1e-8 * np.sum(np.abs(w1)))
    assert math.isclose(w2 @ y, float(fit.deriv(2)(0.0)), rel_tol=1e-8, abs_tol=1e-8 * np.sum(np.abs(w2)))


def test_algebraic_window_too_short() -> None:
    with pytest.raises(ValueError, match="at least 3"):
        algebraic_weights(2, 1e-3)


def test_noise_gain_decreases_with_the_window() -> None:
    ts = 1e-3
    g1 = [noise_gain(algebraic_weights(w, ts)[0]) for w in WINDOWS]
    g2 = [noise_gain(algebraic_weights(w, ts)[1]) for w in WINDOWS]
    assert all(x > y for x, y in zip(g1, g1[1:], strict=False)), g1
    assert all(x > y for x, y in zip(g2, g2[1:], strict=False)), g2
    # least-squares derivatives of a fixed-degree fit: std ~ N^-1.5 / ts for y', N^-2.5 / ts^2 for y''
    n_a, n_b = 400, 1000
    s1 = math.log(noise_gain(algebraic_weights(n_b, ts)[0]) / noise_gain(algebraic_weights(n_a, ts)[0]))
    s2 = math.log(noise_gain(algebraic_weights(n_b, ts)[1]) / noise_gain(algebraic_weights(n_a, ts)[1]))
    assert abs(s1 / math.log(n_b / n_a) + 1.5) < 0.02
    assert abs(s2 / math.log(n_b / n_a) + 2.5) < 0.02
    # the gain is the weights' 2-norm: std of the estimate for unit white noise, checked by the variance sum
    w1, _ = algebraic_weights(20, ts)
    assert math.isclose(noise_gain(w1), math.sqrt(float(np.sum(w1**2))), rel_tol=1e-15)


def test_difference_weights() -> None:
    h = 1e-3
    d1, d2 = difference_weights(h)
    # the documented noise gains sqrt(2) / T_s and sqrt(6) / T_s^2
    assert math.isclose(noise_gain(d1), math.sqrt(2) / h, rel_tol=1e-15)
    assert math.isclose(noise_gain(d2), math.sqrt(6) / h**2, rel_tol=1e-15)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a, b, c = rng.uniform(-2, 2, 3)
        t_new = rng.uniform(0, 3)
        y = _samples(3, h, t_new, a, b, c)
        # y'' exact for quadratics
        assert abs(d2 @ y - 2 * c) <= 1e-12 * np.sum(np.abs(d2)) * np.max(np.abs(y)) + 1e-12
        # y' exact for quadratics at the midpoint t - T_s / 2 (the documented delay T_s / 2)
        assert abs(d1 @ y - (b + 2 * c * (t_new - h / 2))) <= 1e-12 * np.sum(np.abs(d1)) * np.max(np.abs(y))
        # and exact at the newest sample for straight lines
        yl = _samples(3, h, t_new, a, b, 0.0)
        assert abs(d1 @ yl - b) <= 1e-12 * np.sum(np.abs(d1)) * np.max(np.abs(yl))


@pytest.mark.parametrize("method,window", [("algebraic", 25), ("difference", 20), ("exact", 20)])
def test_output_derivative_on_a_sampled_quadratic(method: str, window: int) -> None:
    ts = 1e-3
    a, b, c = 0.3, -1.2, 2.5
    est = OutputDerivative(method, window, ts)
    for n in range(60):
        t = n * ts
        y = a + b * t + c * t * t
        exact = (b + 2 * c * t, 2 * c)
        dy, ddy = est.update(y, exact=exact)
        if method == "exact":
            assert (dy, ddy) == exact
            continue
        if n < (window - 1 if method == "algebraic" else 2):
            continue  # zeros before t = 0 fill the history
        if method == "algebraic":
            assert math.isclose(dy, b + 2 * c * t, rel_tol=1e-9, abs_tol=1e-9)
        else:
            assert math.isclose(dy, b + 2 * c * (t - ts / 2), rel_tol=1e-9, abs_tol=1e-9)
        assert math.isclose(ddy, 2 * c, rel_tol=1e-6)


def test_the_algebraic_weights_are_the_exact_least_squares_ones_rounded_once() -> None:
    """The weights MFC's and PD's kernels get are the exact rationals rounded once, which no library's
    arithmetic changes (an independent exact fit: the normal equations solved in fractions)."""
    for window, ts in [(3, 0.01), (10, 1e-3), (37, 2e-3), (250, 1e-4)]:
        t = [Fraction(k - (window - 1)) * Fraction(ts) for k in range(window)]
        rows = [[Fraction(1), x, x * x] for x in t]
        g = [[sum(r[i] * r[j] for r in rows) for j in range(3)] + [Fraction(int(i == j)) for j in range(3)]
             for i in range(3)]
        for c in range(3):  # Gauss-Jordan: g's right half becomes (V^T V)^-1
            g[c] = [a / g[c][c] for a in g[c]]
            for r in range(3):
                if r != c:
                    g[r] = [a - g[r][c] * b for a, b in zip(g[r], g[c], strict=True)]
        inv = [row[3:] for row in g]
        slope = [float(sum(inv[1][j] * r[j] for j in range(3))) for r in rows]
        curvature = [float(2 * sum(inv[2][j] * r[j] for j in range(3))) for r in rows]
        w1, w2 = algebraic_weights(window, ts)
        assert w1.tolist() == slope and w2.tolist() == curvature, (window, ts)
