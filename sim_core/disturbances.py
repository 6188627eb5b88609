"""Disturbances: none, constant, step at t0, sine, and sums, each entering at a chosen point.

``where``:
- ``output``: added to the measured output y (the paper's "added to the system output"; unit rad),
- ``input``:  added to the motor voltage after the controller's saturation (unit V),
- ``load``:   the load torque tau_d of eq. (1) at the link side (unit Nm).

Terms: ``constant`` = amplitude for all t >= 0; ``step`` = amplitude for t >= t0;
``sine`` = amplitude sin(frequency (t - t0) + phase) for t >= t0; ``none`` = 0.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ._model import Model
from ._trig import sine_wave

Array = NDArray[np.float64]

KINDS = ("none", "constant", "step", "sine")
WHERES = ("output", "input", "load")


class DisturbanceTerm(Model):
    kind: Literal["none", "constant", "step", "sine"] = Field("none", description="shape of this term")
    amplitude: Annotated[float, Field(ge=-1e4, le=1e4)] = Field(
        0.0, description="amplitude [rad at the output, V at the input, Nm at the load]"
    )
    frequency: Annotated[float, Field(ge=0.0, le=1e5)] = Field(1.0, description="sine frequency [rad/s]")
    phase: Annotated[float, Field(ge=-1e3, le=1e3)] = Field(0.0, description="sine phase [rad]")
    t0: Annotated[float, Field(ge=0.0, le=1e6)] = Field(0.0, description="onset of step and sine [s]")
    where: Literal["output", "input", "load"] = Field("output", description="injection point")


class Disturbance(DisturbanceTerm):
    """The disturbance: this term plus ``extra`` terms; ``enabled = false`` switches all of it off."""

    enabled: bool = Field(True, description="master switch of every term")
    extra: list[DisturbanceTerm] = Field(default_factory=list, max_length=8, description="terms added")

    def terms(self) -> list[DisturbanceTerm]:
        if not self.enabled:
            return []
        head = DisturbanceTerm(**self.model_dump(exclude={"extra", "enabled"}))
        return [term for term in (head, *self.extra) if term.kind != "none"]

    def wheres(self) -> set[str]:
        """Where the terms enter (``output``, ``input``, ``load``), without building them (a batch asks for
        every lane)."""
        return {t.where for t in (self, *self.extra) if t.kind != "none"} if self.enabled else set()

    def has_output_terms(self) -> bool:
        """Whether any term is added to the measured output."""
        return "output" in self.wheres()

    def plant_terms(self) -> list[DisturbanceTerm]:
        """The terms at the input or the load, which the plant integrates; none built when there are none."""
        if not self.wheres() - {"output"}:
            return []
        return [term for term in self.terms() if term.where != "output"]


def term_row(term: DisturbanceTerm) -> list[float]:
    """A term as the compiled kernel's row: kind, amplitude, frequency, phase, t0, where (codes as floats)."""
    return [
        float(KINDS.index(term.kind)),
        term.amplitude,
        term.frequency,
        term.phase,
        term.t0,
        float(WHERES.index(term.where)),
    ]


def evaluate(disturbance: Disturbance, t: Array, where: str) -> Array:
    """Value and first two time derivatives of the terms entering at ``where``: array (3, len(t))."""
    out = np.zeros((3, t.shape[0]))
    for term in disturbance.terms():
        if term.where != where:
            continue
        on = t >= (term.t0 if term.kind != "constant" else 0.0)
        a = term.amplitude
        if term.kind in ("constant", "step"):
            out[0] += np.where(on, a, 0.0)
        else:
            wave = np.empty_like(out)
            sine_wave(t - term.t0, a, term.frequency, term.phase, wave)
            out += np.where(on, wave, 0.0)
    return out


class Measurement(Model):
    """What the sensor adds to the controlled output: seeded Gaussian noise and quantisation."""

    noise_std: Annotated[float, Field(ge=0.0, le=1e3)] = Field(0.0, description="noise std. deviation [rad]")
    seed: Annotated[int, Field(ge=0, le=2**63 - 1)] = Field(0, description="noise generator seed")
    quantization: Annotated[float, Field(ge=0.0, le=1e3)] = Field(
        0.0, description="encoder resolution [rad]; 0 = none"
    )
