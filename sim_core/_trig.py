"""Sines and cosines for the compiled kernels: branch-free (so that the block kernel's lane loops vectorise),
within an ulp or two of libm's, and the angle-added form the lane kernel uses on its chain of dependent
operations (``shifted``). Scalar functions, inlined by LLVM into their callers (``forceinline``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# contract (FMA), reassociation and reciprocals, but no assumptions about NaN/inf: divergence must be seen
FAST = {"contract", "nsz", "arcp"}


@njit(cache=True, forceinline=True, fastmath=FAST)
def _reduced(x):  # type: ignore[no-untyped-def]
    """sin and cos of x reduced to [-pi/4, pi/4], and x's quadrant 0..3: a three-part Cody-Waite reduction by
    pi/2 (fdlibm's 33-bit parts, exact products for |x| < 1e6), then fdlibm's kernel polynomials."""
    k = np.floor(x * 0.6366197723675814 + 0.5)  # np: a float; math.floor returns an int (two conversions)
    r = ((x - k * 1.57079632673412561417e+00) - k * 6.07710050630396597660e-11) - k * 2.02226624871116645580e-21
    # beyond |x| ~ 1e15 the reduction is meaningless; keep the result in [-1, 1] as libm's is (a diverging
    # lane must go non-finite when its state does, not when its angle passes 1e16 rad)
    r = math.copysign(0.8, r) if abs(r) > 0.8 else r
    z = r * r
    s = r + r * z * (-1.66666666666666324348e-01 + z * (8.33333333332248946124e-03 + z * (
        -1.98412698298579493134e-04 + z * (2.75573137070700676789e-06 + z * (
            -2.50507602534068634195e-08 + z * 1.58969099521155010221e-10)))))
    c = 1.0 - 0.5 * z + z * z * (4.16666666666666019037e-02 + z * (-1.38888888888741095749e-03 + z * (
        2.48015872894767294178e-05 + z * (-2.75573143513906633035e-07 + z * (
            2.08757232129817482790e-09 + z * -1.13596475577881948265e-11)))))
    return s, c, k - 4.0 * np.floor(k * 0.25)


@njit(cache=True, forceinline=True, fastmath=FAST)
def sin(x):  # type: ignore[no-untyped-def]
    """sin(x), branch-free (``_reduced``, the polynomial chosen by the quadrant). Within one ulp of glibc's
    sin for |x| < 1e4 (tested)."""
    s, c, q = _reduced(x)
    v = c if (q == 1.0 or q == 3.0) else s
    return (-v if q >= 2.0 else v) + (x - x)  # x - x: NaN for a non-finite x, whatever the selects did


@njit(cache=True, forceinline=True, fastmath=FAST)
def sincos(x):  # type: ignore[no-untyped-def]
    """sin(x) and cos(x) from one reduction: within one ulp of glibc's for |x| <= 7, two up to 1e4 (tested)."""
    s, c, q = _reduced(x)
    odd = q == 1.0 or q == 3.0
    vs = c if odd else s
    vc = s if odd else c
    nan = x - x
    return (-vs if q >= 2.0 else vs) + nan, (-vc if (q == 1.0 or q == 2.0) else vc) + nan


@njit(cache=True, fastmath=FAST)
def sine_wave(t, a, w, phase, out):  # type: ignore[no-untyped-def]
    """out[:, i] = a sin(w t_i + phase) and its first two time derivatives: a sine reference at many
    samples (SIMD, where NumPy's sin and cos are scalar libm calls for float64)."""
    aw = a * w
    aww = -a * w * w
    for i in range(t.shape[0]):
        s, c = sincos(w * t[i] + phase)
        out[0, i] = a * s
        out[1, i] = aw * c
        out[2, i] = aww * s


@njit(cache=True, fastmath=FAST)
def sincos_far(x):  # type: ignore[no-untyped-def]
    """``sincos`` out of line: the rare path of ``shifted``, called rather than inlined at each of its uses."""
    return sincos(x)


SHIFT_MAX = 0.0625  # |d| up to which ``shifted`` adds angles; beyond, it takes the full sine and cosine
SHIFT_SHORT = 0.00390625  # |d| up to which shorter polynomials do (a link below 3.9 rad/s at h = 1 ms)


@njit(cache=True, forceinline=True, fastmath=FAST)
def shifted(s0, c0, d, x):  # type: ignore[no-untyped-def]
    """sin(x) and cos(x) for x = x0 + d, given s0 = sin x0 and c0 = cos x0: sin x0 + cos x0 sin d + sin x0
    (cos d - 1) and its cosine twin, with Taylor polynomials of sin d and cos d - 1. Their first omitted terms
    stay below 5e-18 (a fiftieth of an ulp of 1): up to d^5 and d^4 for |d| <= 1/256, up to d^9 and d^8 for
    |d| <= 1/16. Far shorter than a full sine, which matters where the sine is on the chain of dependent
    operations (a Runge-Kutta stage's angle is its step's start plus a small d); the sums are ordered so that
    d's terms come last. Beyond ``SHIFT_MAX`` (a very fast link, or a diverging one) it is ``sincos(x)``."""
    ad = abs(d)
    if ad > SHIFT_MAX:
        return sincos_far(x)
    z = d * d
    if ad <= SHIFT_SHORT:
        sd = d + (d * z) * (-1.66666666666666666667e-01 + z * 8.33333333333333333333e-03)
        cm = z * (-0.5 + z * 4.16666666666666666667e-02)
    else:
        sd = d + (d * z) * (-1.66666666666666666667e-01 + z * (8.33333333333333333333e-03 + z * (
            -1.98412698412698412698e-04 + z * 2.75573192239858906526e-06)))
        cm = z * (-0.5 + z * (4.16666666666666666667e-02 + z * (-1.38888888888888888889e-03 + z * (
            2.48015873015873015873e-05))))
    return (s0 + c0 * sd) + s0 * cm, (c0 - s0 * sd) + c0 * cm


