"""MFC (section II-B): the ultra-local model eq. (15), the F estimate eq. (24) and the control law eq. (17).

    eq. (24)  F(n) = y''(n) - alpha_hat u(n-1)     (u(n-1): the saturated voltage applied over the last step)
    eq. (17)  u(n) = (q_ref''(n) + k_p e(n) + k_d e'(n) - F(n)) / alpha_hat

y' and y'' come from the estimator chosen by ``derivative`` (see ``_derivative``).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field

from .._model import Model
from .derivative import OutputDerivative


class MFC(Model):
    """MFC lane: input-gain estimate, derivative estimator and PD gains."""

    controller: Literal["mfc"] = "mfc"
    alpha_hat: Annotated[float, Field(gt=0.0, le=1e6)] = Field(
        1.0, description="the constant alpha of the ultra-local model (15) [rad/(s^2 V)]"
    )
    kp: Annotated[float, Field(ge=0.0, le=1e8)] = Field(6.0, description="proportional gain k_p [1/s^2]")
    kd: Annotated[float, Field(ge=0.0, le=1e5)] = Field(3.0, description="derivative gain k_d [1/s]")
    derivative: Literal["exact", "difference", "algebraic"] = Field(
        "difference", description="how y' and y'' are obtained"
    )
    window: Annotated[int, Field(ge=3, le=1000)] = Field(
        20, description="samples in the algebraic estimator's window"
    )

    @property
    def b_hat(self) -> float:
        return self.alpha_hat


class MFCController:
    """The readable, sample-by-sample MFC; the compiled kernel does the same arithmetic."""

    def __init__(self, cfg: MFC, ts: float) -> None:
        self.cfg = cfg
        self.deriv = OutputDerivative(cfg.derivative, cfg.window, ts)
        self.u_prev = 0.0  # u(n-1), the saturated voltage applied over the last step [V]

    def step(self, y: float, r: float, dr: float, ddr: float, u_max: float,
             exact: tuple[float, float] = (math.nan, math.nan)) -> tuple[float, float, float]:
        """One sample: returns (u applied [V], u commanded [V], F [rad/s^2]). ``exact``: the plant's true y' and
        y'' (the ``exact`` estimator's, which only a simulation has)."""
        cfg = self.cfg
        dy, ddy = self.deriv.update(y, exact=exact)
        e = r - y
        d_hat = ddy - cfg.alpha_hat * self.u_prev  # eq. (24)
        u_cmd = (ddr + cfg.kp * e + cfg.kd * (dr - dy) - d_hat) / cfg.alpha_hat  # eq. (17)
        u = min(max(u_cmd, -u_max), u_max)
        self.u_prev = u
        return u, u_cmd, d_hat
