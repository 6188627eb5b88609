"""The PM1R plant: a DC motor driving an unbalanced link through a 1:21 gear (the paper's eqs. (1)-(4)).

State ``x = [qm, dqm, E]``: motor shaft angle [rad], its velocity [rad/s] and, as a quadrature state, the
electrical energy delivered to the motor since t = 0 [J]. Input ``u = [v, tau_d]``: the motor terminal voltage
[V] (the controller's saturated output plus any input disturbance) and the load disturbance torque [Nm].

    eq. (1)  J qm'' + tau_f + eta tau_g = tau_m - eta tau_d
             tau_g = M G L sin(eta qm)
    eq. (2)  tau_f = f_c sign(qm') + f_v qm'
    eq. (3)  tau_m = (k_i v + s k_i k_e qm') / R,  s = -1 ("physical", back-EMF opposes motion)
                                                   s = +1 ("paper", the sign as printed)
    eq. (4)  q = eta qm (the link angle)

Coulomb friction: ``friction="sign"`` is eq. (2) exactly, with sign(0) = 0. At a velocity reversal a fixed step
may straddle the zero crossing, so the friction torque flips inside the step: the velocity then dithers around
zero, but the dither is bounded by f_c h / J (3.6e-5 rad/s at Table I values and h = 1 ms) when friction acts
alone, by (f_c + |other torques|) h / J <= 2 f_c h / J while a smaller static torque (gravity) holds the link,
because the torque is bounded, and it cannot grow. Its mean need not be zero: a resting link creeps by at most
that velocity (a fixed-step artefact that vanishes as h -> 0). ``friction="tanh"`` replaces sign(w) by
tanh(w / friction_eps) for a smooth right-hand side (what the solver order tests need); it converges to eq. (2)
as friction_eps -> 0.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ._model import Model

Array = NDArray[np.float64]

Positive = Annotated[float, Field(gt=0.0, le=1e6)]
NonNegative = Annotated[float, Field(ge=0.0, le=1e6)]


class Plant(Model):
    """Physical parameters (Table I defaults) and modelling options of the PM1R plant."""

    L: NonNegative = Field(0.25, description="link length [m]")
    G: NonNegative = Field(9.81, description="gravity acceleration [m/s^2]")
    M: NonNegative = Field(0.5, description="link mass [kg]")
    eta: Annotated[float, Field(gt=0.0, le=1.0)] = Field(1 / 21, description="gear ratio (1:21) [-]")
    k_i: Positive = Field(0.241, description="torque constant [Nm/A]")
    k_e: NonNegative = Field(0.024, description="back-EMF (current) constant [V s/rad]")
    J: Positive = Field(0.083, description="combined inertia J_m + eta^2 J_l at the motor [kg m^2]")
    f_c: NonNegative = Field(0.003, description="Coulomb friction [Nm]")
    f_v: NonNegative = Field(0.001, description="viscous friction [Nm s/rad]")
    R: Positive = Field(2.23, description="armature resistance [Ohm]")
    back_emf: Literal["physical", "paper"] = Field(
        "physical",
        description="sign of the back-EMF term of eq. (3): 'physical' = -k_i k_e qm' (opposes motion), "
        "'paper' = +k_i k_e qm' as printed",
    )
    friction: Literal["sign", "tanh"] = Field(
        "sign", description="Coulomb term: exact sign() of eq. (2), or tanh(qm'/friction_eps)"
    )
    friction_eps: Annotated[float, Field(gt=0.0, le=1e3)] = Field(
        1e-3, description="velocity scale of the tanh friction [rad/s]"
    )
    output: Literal["link", "motor"] = Field(
        "link", description="controlled output: link angle q = eta qm (the paper's) or motor angle qm"
    )
    u_max: Annotated[float, Field(gt=0.0, le=1e4)] | None = Field(
        12.0, description="input saturation |u| <= u_max [V]; null disables it"
    )
    qm0: Annotated[float, Field(ge=-1e4, le=1e4)] = Field(0.0, description="initial motor angle [rad]")
    dqm0: Annotated[float, Field(ge=-1e4, le=1e4)] = Field(0.0, description="initial motor velocity [rad/s]")

    @property
    def emf_sign(self) -> float:
        return -1.0 if self.back_emf == "physical" else 1.0

    @property
    def out_gain(self) -> float:
        """d(output)/d(qm): eta for the link angle, 1 for the motor angle."""
        return self.eta if self.output == "link" else 1.0

    @property
    def gain(self) -> float:
        """High-frequency input gain of the output, d(output'')/dv [rad/(s^2 V)]: what beta_hat estimates."""
        return self.out_gain * self.k_i / (self.J * self.R)


def friction_torque(dqm: float, p: Plant) -> float:
    """eq. (2), with the chosen Coulomb model [Nm]."""
    if p.friction == "sign":
        coulomb = math.copysign(1.0, dqm) if dqm != 0.0 else 0.0
    else:
        coulomb = math.tanh(dqm / p.friction_eps)
    return p.f_c * coulomb + p.f_v * dqm


def rhs(t: float, x: Array, u: Array, p: Plant) -> Array:
    """Right-hand side of the plant, eqs. (1)-(3); see the module docstring for ``x`` and ``u``."""
    qm, dqm = float(x[0]), float(x[1])
    v, tau_d = float(u[0]), float(u[1])
    current = (v + p.emf_sign * p.k_e * dqm) / p.R  # i [A]; tau_m = k_i i is eq. (3)
    tau_m = p.k_i * current
    tau_g = p.M * p.G * p.L * math.sin(p.eta * qm)
    ddqm = (tau_m - friction_torque(dqm, p) - p.eta * tau_g - p.eta * tau_d) / p.J
    return np.array([dqm, ddqm, v * current])
