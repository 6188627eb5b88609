"""The PD/PID baseline: the same feed-forward and feedback as ADRC/MFC, no disturbance estimate.

    u(n) = (q_ref''(n) + k_p e(n) + k_d e'(n) + I(n)) / b_hat,   I(n+1) = I(n) + k_i e(n) T_s

The integral stores k_i times the integrated error, so changing k_i live does not move u, and it stops
integrating while the voltage is saturated in the direction the error pushes (conditional integration).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field

from .._model import Model
from .derivative import OutputDerivative


class PD(Model):
    """PD (or PID with ki > 0) lane."""

    controller: Literal["pd"] = "pd"
    kp: Annotated[float, Field(ge=0.0, le=1e8)] = Field(6.0, description="proportional gain k_p [1/s^2]")
    kd: Annotated[float, Field(ge=0.0, le=1e5)] = Field(3.0, description="derivative gain k_d [1/s]")
    ki: Annotated[float, Field(ge=0.0, le=1e8)] = Field(0.0, description="integral gain k_i [1/s^3]")
    b_hat: Annotated[float, Field(gt=0.0, le=1e6)] = Field(
        1.0, description="input-gain estimate that scales the law [rad/(s^2 V)]"
    )
    derivative: Literal["exact", "difference", "algebraic"] = Field(
        "difference", description="how y' is obtained"
    )
    window: Annotated[int, Field(ge=3, le=1000)] = Field(
        20, description="samples in the algebraic estimator's window"
    )


class PDController:
    """The readable, sample-by-sample PD/PID; the compiled kernel does the same arithmetic."""

    def __init__(self, cfg: PD, ts: float) -> None:
        self.cfg = cfg
        self.ts = ts
        self.deriv = OutputDerivative(cfg.derivative, cfg.window, ts)
        self.integral = 0.0  # k_i times the integrated error [rad/s^2]

    def step(self, y: float, r: float, dr: float, ddr: float, u_max: float,
             exact: tuple[float, float] = (math.nan, math.nan)) -> tuple[float, float, float]:
        """One sample: returns (u applied [V], u commanded [V], 0). ``exact`` as for ``MFCController.step``."""
        cfg = self.cfg
        dy, _ddy = self.deriv.update(y, exact=exact)
        e = r - y
        u_cmd = (ddr + cfg.kp * e + cfg.kd * (dr - dy) + self.integral) / cfg.b_hat
        u = min(max(u_cmd, -u_max), u_max)
        if not (u != u_cmd and e * u_cmd > 0):  # conditional integration: no windup against the limit
            self.integral += cfg.ki * e * self.ts
        return u, u_cmd, 0.0
