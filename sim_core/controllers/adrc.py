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
import math
from dataclasses import dataclass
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
    """x(n) += Lc (y - x1);  u from x(n);  x(n+1) = Phi x(n) + Gamma u + Lp (y - x1)."""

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
    # A is nilpotent, so exp(A ts) and its integral are finite sums.
    Phi = np.zeros((order, order))
    integral = np.zeros((order, order))
    power = np.eye(order)
    for j in range(order):
        Phi += power * ts**j / math.factorial(j)
        integral += power * ts ** (j + 1) / math.factorial(j + 1)
        power = power @ A
    Gamma = integral @ B
    # Ackermann's formula for the pair (Phi, C Phi): poles of (I - Lc C) Phi at exp(-omega ts).
    z = math.exp(-omega * ts)
    H = C @ Phi
    obs = np.array([H @ np.linalg.matrix_power(Phi, i) for i in range(order)])
    poly = np.poly(np.full(order, z))
    p_of_phi = sum(c * np.linalg.matrix_power(Phi, order - i) for i, c in enumerate(poly))
    e_last = np.zeros(order)
    e_last[-1] = 1.0
    Lc = p_of_phi @ np.linalg.solve(obs, e_last)
    return DiscreteESO(Phi, Gamma, np.zeros(order), Lc)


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
