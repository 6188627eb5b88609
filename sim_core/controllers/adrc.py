"""ADRC (section II-A): a linear extended state observer, eq. (8), and the control law eq. (9) with PD eq. (19).

The observer has ``2 + n_ext`` states: y, y', the total disturbance D and, for ``n_ext > 1``, its derivatives
(the improvement the paper suggests for case C3). Gains put every observer pole at -omega: the characteristic
polynomial is (s + omega)^(2 + n_ext), which for ``n_ext = 1`` is eq. (23), L = [3 omega, 3 omega^2, omega^3].

Discretisations, both written as "correct with y(n), compute u(n), predict":
- ``euler``: forward Euler of eq. (8): x(n+1) = x(n) + T_s (A x(n) + B u(n) + L (y(n) - x1(n))).
  Poles of the error dynamics at z = 1 - omega T_s; stable only for omega T_s < 2.
- ``zoh``: the exact zero-order-hold "current observer" (Miklosovic, Radke, Gao 2006; Herbst 2013):
  predict xbar(n+1) = Phi x(n) + Gamma u(n), correct x(n) = xbar(n) + Lc (y(n) - xbar1(n)), with
  Phi = exp(A T_s) and every pole of (I - Lc C) Phi at z = exp(-omega T_s), stable for any omega T_s.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from .._model import Model

Array = NDArray[np.float64]
N_MAX = 5  # largest observer order (n_ext = 3)


class ADRC(Model):
    """ADRC lane: ESO bandwidth, input-gain estimate, observer order and PD gains."""

    controller: Literal["adrc"] = "adrc"
    omega: Annotated[float, Field(gt=0.0, le=1e5)] = Field(300.0, description="observer bandwidth [rad/s]")
    beta_hat: Annotated[float, Field(gt=0.0, le=1e6)] = Field(
        1.0, description="estimate of the input gain beta of eq. (5) [rad/(s^2 V)]"
    )
    n_ext: Annotated[int, Field(ge=1, le=3)] = Field(
        1, description="extended states: 1 = D (the paper's), 2 = D and D', 3 = D, D', D''"
    )
    kp: Annotated[float, Field(ge=0.0, le=1e8)] = Field(6.0, description="proportional gain k_p [1/s^2]")
    kd: Annotated[float, Field(ge=0.0, le=1e5)] = Field(3.0, description="derivative gain k_d [1/s]")
    discretization: Literal["euler", "zoh"] = Field("zoh", description="ESO discretisation")

    @property
    def order(self) -> int:
        return 2 + self.n_ext

    @property
    def b_hat(self) -> float:
        return self.beta_hat


@functools.lru_cache(maxsize=256)
def continuous_model(order: int, beta_hat: float) -> tuple[Array, Array, Array]:
    """A, B, C of the extended model (7) generalised to ``order`` states (eq. (21)); read-only, because they are
    cached (a batch packs thousands of lanes of a few models)."""
    A = np.eye(order, k=1)
    B = np.zeros(order)
    B[1] = beta_hat
    C = np.zeros(order)
    C[0] = 1.0
    for m in (A, B, C):
        m.flags.writeable = False
    return A, B, C


@functools.lru_cache(maxsize=8)
def _identity(order: int) -> Array:
    eye = np.eye(order)
    eye.flags.writeable = False
    return eye


def eso_gains(omega: float, order: int) -> Array:
    """L with |sI - (A - L C)| = (s + omega)^order; eq. (23) for order 3."""
    return np.array([math.comb(order, i) * omega**i for i in range(1, order + 1)], dtype=np.float64)


@dataclass(frozen=True)
class DiscreteESO:
    """x(n) += Lc (y - x1);  u from x(n);  x(n+1) = Phi x(n) + Gamma u + Lp (y - x1).

    The zoh observer's Phi and Lc are cached, hence read-only and shared."""

    Phi: Array
    Gamma: Array
    Lp: Array
    Lc: Array

    def error_matrix(self) -> Array:
        """Matrix of the estimation error's dynamics e(n+1) = M e(n) for a plant that fits the model."""
        n = self.Phi.shape[0]
        C = np.zeros(n)
        C[0] = 1.0
        return (self.Phi - np.outer(self.Lp, C)) @ (np.eye(n) - np.outer(self.Lc, C))


def discretize(omega: float, beta_hat: float, order: int, ts: float, method: str) -> DiscreteESO:
    """The ESO's discrete matrices for sampling time ``ts`` [s]."""
    A, B, C = continuous_model(order, beta_hat)
    if method == "euler":
        L = eso_gains(omega, order)
        return DiscreteESO(A * ts + _identity(order), ts * B, ts * L, np.zeros(order))
    Phi, integral = _zoh_parts(order, ts)
    return DiscreteESO(Phi, integral @ B, np.zeros(order), _current_gain(omega, order, ts))


@functools.lru_cache(maxsize=64)
def _zoh_parts(order: int, ts: float) -> tuple[Array, Array]:
    """Phi = exp(A ts) and its integral, which zoh observers of one order and ``ts`` share whatever omega and
    beta_hat; read-only (cached: the lanes of a batch share them)."""
    A, _, _ = continuous_model(order, 1.0)  # A does not depend on beta_hat
    # A is nilpotent, so exp(A ts) and its integral are finite sums (A's powers are 0/1 shifts: exact)
    Phi = np.zeros((order, order))
    integral = np.zeros((order, order))
    power = np.eye(order)
    for j in range(order):
        Phi += power * ts**j / math.factorial(j)
        integral += power * ts ** (j + 1) / math.factorial(j + 1)
        power = power @ A
    for m in (Phi, integral):
        m.flags.writeable = False
    return Phi, integral


@functools.lru_cache(maxsize=64)
def _ackermann_columns(order: int, ts: float) -> tuple[tuple[tuple[int, ...], ...], int]:
    """Phi^k obs^-1 e_last for k = 0 .. order, exactly (rationals of the float Phi), as integers over one
    common denominator: the columns that Ackermann's formula combines with the coefficients of the wanted
    characteristic polynomial. Exact rather than by NumPy's products and LAPACK's solve, whose last bits
    change with the BLAS kernels that OpenBLAS picks for the CPU and the install (docs/docker.md)."""
    Phi, _ = _zoh_parts(order, ts)
    P = [[Fraction(float(x)) for x in row] for row in Phi]

    def times(v: list[Fraction], M: list[list[Fraction]]) -> list[Fraction]:  # v M
        return [sum((v[k] * M[k][j] for k in range(order)), Fraction(0)) for j in range(order)]

    # obs's rows C Phi^(i+1), i = 0 .. order - 1 (Phi's first row times Phi^i), then x with obs x = e_last
    rows = [P[0]]
    for _ in range(order - 1):
        rows.append(times(rows[-1], P))
    columns = [_solve_exactly(rows, [Fraction(int(i == order - 1)) for i in range(order)])]
    for _ in range(order):
        columns.append([sum((a * b for a, b in zip(row, columns[-1], strict=True)), Fraction(0)) for row in P])
    den = math.lcm(*(x.denominator for c in columns for x in c))
    return tuple(tuple(int(x * den) for x in c) for c in columns), den


def _solve_exactly(M: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """x with M x = b, M square and invertible, in exact arithmetic (Gauss-Jordan, a non-zero pivot)."""
    n = len(b)
    aug = [[*row, rhs] for row, rhs in zip(M, b, strict=True)]
    for c in range(n):
        pivot = next(r for r in range(c, n) if aug[r][c] != 0)
        aug[c], aug[pivot] = aug[pivot], aug[c]
        lead = aug[c][c]
        aug[c] = [a / lead for a in aug[c]]
        for r in range(n):
            if r != c and aug[r][c] != 0:
                f = aug[r][c]
                aug[r] = [a - f * p for a, p in zip(aug[r], aug[c], strict=True)]
    return [row[n] for row in aug]


@functools.lru_cache(maxsize=4096)
def _current_gain(omega: float, order: int, ts: float) -> Array:
    """Lc of the zoh current observer, by Ackermann's formula for the pair (Phi, C Phi): every pole of
    (I - Lc C) Phi at z = exp(-omega ts), Lc = (Phi - z I)^order obs^-1 e_last, summed exactly in integers
    and rounded once (Python's int / int is correctly rounded). Read-only (cached: a sweep packs the same
    omega with many gains)."""
    columns, den = _ackermann_columns(order, ts)
    zn, zd = math.exp(-omega * ts).as_integer_ratio()  # z = zn / zd, zd a power of two
    # (Phi - z I)^order = sum_i comb(order, i) (-z)^i Phi^(order - i), times zd^order
    coef = [math.comb(order, i) * (-zn) ** i * zd ** (order - i) for i in range(order + 1)]
    scale = den * zd**order
    Lc: Array = np.array([sum(coef[i] * columns[order - i][j] for i in range(order + 1)) / scale
                          for j in range(order)])
    Lc.flags.writeable = False
    return Lc


def discretize_many(omega: Sequence[float], beta_hat: Sequence[float], order: int, ts: Sequence[float],
                    method: str) -> tuple[Array, Array, Array, Array]:
    """``discretize`` for many observers of one order and method at once (what a batch packs): Phi
    (n, order, order), Gamma, Lp and Lc (n, order), bit for bit what ``discretize`` gives one by one."""
    n = len(omega)
    if method != "euler":
        esos = [discretize(w, b, order, t, method) for w, b, t in zip(omega, beta_hat, ts, strict=True)]
        return (np.array([e.Phi for e in esos]), np.array([e.Gamma for e in esos]), np.zeros((n, order)),
                np.array([e.Lc for e in esos]))
    A, _, _ = continuous_model(order, 1.0)
    t = np.array(ts, dtype=np.float64)[:, None]
    B = np.zeros((n, order))
    B[:, 1] = beta_hat
    # eso_gains' comb(order, i) omega**i, the powers by Python's pow (libm's) as there: NumPy's vectorised
    # power need not round as libm's does
    L = np.empty((n, order))
    for i in range(1, order + 1):
        L[:, i - 1] = list(map(pow, omega, itertools.repeat(i)))
    L *= [math.comb(order, i) for i in range(1, order + 1)]
    return A * t[:, :, None] + _identity(order), t * B, t * L, np.zeros((n, order))


def euler_omega_limit(ts: float) -> float:
    """Largest omega [rad/s] for which the forward-Euler ESO is stable at ``ts`` (|1 - omega ts| < 1)."""
    return 2.0 / ts


class ADRCController:
    """The readable, sample-by-sample ADRC; the compiled kernel does the same arithmetic."""

    def __init__(self, cfg: ADRC, ts: float) -> None:
        self.cfg = cfg
        self.eso = discretize(cfg.omega, cfg.beta_hat, cfg.order, ts, cfg.discretization)
        self.x = np.zeros(cfg.order)

    def step(self, y: float, r: float, dr: float, ddr: float, u_max: float) -> tuple[float, float, float]:
        """One sample: returns (u applied [V], u commanded [V], D_hat [rad/s^2])."""
        cfg, eso = self.cfg, self.eso
        self.x = self.x + eso.Lc * (y - self.x[0])
        d_hat = float(self.x[2])
        u_cmd = (ddr + cfg.kp * (r - y) + cfg.kd * (dr - self.x[1]) - d_hat) / cfg.beta_hat  # eqs. (9), (19)
        u = min(max(u_cmd, -u_max), u_max)
        self.x = eso.Phi @ self.x + eso.Gamma * u + eso.Lp * (y - self.x[0])
        return u, u_cmd, d_hat
