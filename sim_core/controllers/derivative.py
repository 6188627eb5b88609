"""Estimators of y' and y'' from the sampled, measured output, shared by MFC and the PD/PID baseline.

- ``exact``:      the simulator's true derivatives of the noise-free measured output (q' plus the output
                  disturbance's derivative; q'' from the plant's right-hand side with the input held over the
                  last step, u(n-1)). The ideal a Simulink model that wires the plant's acceleration may use.
                  No delay, no noise; not available on a real testbed.
- ``difference``: backward differences y' = (y_n - y_{n-1}) / T_s, y'' = (y_n - 2 y_{n-1} + y_{n-2}) / T_s^2.
                  Delay T_s/2 and T_s; white noise of std sigma becomes sqrt(2) sigma / T_s and
                  sqrt(6) sigma / T_s^2 (2.4e6 sigma rad/s^2 at 1 ms): unusable with any noise.
- ``algebraic``:  a sliding-window estimator after Fliess, Join and Mboup: the least-squares fit of a
                  quadratic to the last ``window`` samples, differentiated at the newest sample (the discrete
                  form of their annihilator estimator with kappa = mu = 0). Exact on quadratics; a longer window
                  lowers the noise gain roughly as window^-2.5 for y'' and adds lag on faster signals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

DERIVATIVES = ("exact", "difference", "algebraic")


def algebraic_weights(window: int, ts: float) -> tuple[Array, Array]:
    """FIR weights (oldest sample first) of y' and y'' at the newest of ``window`` samples spaced ``ts``.

    Worked out in exact rational arithmetic and rounded once, so that they are the same bits on every
    machine: a least-squares solve by LAPACK (``np.linalg.pinv``) gives weights that differ in their last
    bits with the BLAS kernels OpenBLAS picks for the CPU and the install, and MFC's and PD's results with
    them (docs/docker.md). With tau = -(window - 1) .. 0 the samples' times in steps and G = V^T V for
    V's rows (1, tau, tau^2), the fit's slope and curvature at tau = 0 are rows 1 and 2 of G^-1 V^T:
    integers over det(G) (G's adjugate), divided by ts and ts^2 / 2.
    """
    if window < 3:
        raise ValueError(f"window = {window}: the algebraic estimator needs at least 3 samples")
    taus = range(-(window - 1), 1)
    s0, s1, s2, s3, s4 = (sum(tau**p for tau in taus) for p in range(5))
    # G = [[s0, s1, s2], [s1, s2, s3], [s2, s3, s4]]: rows 1 and 2 of its adjugate (G is symmetric), its determinant
    a10, a11, a12 = s2 * s3 - s1 * s4, s0 * s4 - s2 * s2, s1 * s2 - s0 * s3
    a20, a21, a22 = s1 * s3 - s2 * s2, s1 * s2 - s0 * s3, s0 * s2 - s1 * s1
    det = s0 * (s2 * s4 - s3 * s3) + s1 * a10 + s2 * a20
    p, q = ts.as_integer_ratio()  # the float ts exactly, p / q
    # Python's int / int is correctly rounded: one rounding per weight
    w1 = np.array([(a10 + a11 * tau + a12 * tau * tau) * q / (det * p) for tau in taus])
    w2 = np.array([2 * (a20 + a21 * tau + a22 * tau * tau) * q * q / (det * p * p) for tau in taus])
    return w1, w2


def difference_weights(ts: float) -> tuple[Array, Array]:
    """Backward-difference weights (oldest first) over the last three samples."""
    return np.array([0.0, -1.0, 1.0]) / ts, np.array([1.0, -2.0, 1.0]) / ts**2


def noise_gain(weights: Array) -> float:
    """Standard deviation of the estimate per unit standard deviation of white measurement noise."""
    return float(np.sqrt(np.sum(weights * weights)))


class OutputDerivative:
    """The readable estimator: feed each measured sample, get (y', y'')."""

    def __init__(self, method: str, window: int, ts: float) -> None:
        self.method = method
        self.ts = ts
        self.hist = np.zeros(max(window, 3))  # y(n - len + 1) .. y(n); zeros before t = 0
        if method == "algebraic":
            self.w1, self.w2 = algebraic_weights(window, ts)
        else:
            self.w1, self.w2 = difference_weights(ts)
            self.hist = np.zeros(3)

    def update(self, y: float, exact: tuple[float, float]) -> tuple[float, float]:
        self.hist = np.roll(self.hist, -1)
        self.hist[-1] = y
        if self.method == "exact":
            return exact
        if self.method == "difference":
            y0, y1, y2 = self.hist[-1], self.hist[-2], self.hist[-3]
            return (y0 - y1) / self.ts, (y0 - 2.0 * y1 + y2) / (self.ts * self.ts)
        return float(self.w1 @ self.hist), float(self.w2 @ self.hist)
