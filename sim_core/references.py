"""Reference trajectories with analytic q_ref, q_ref' and q_ref'' (the paper feeds q_ref'' forward, eq. (9)).

A reference is one term plus optional ``extra`` terms, summed. Terms:

- ``sine``:     amplitude sin(frequency t + phase); the paper's q_ref = sin(t) is the default.
- ``constant``: amplitude, for all t.
- ``step``:     a smoothed step of height ``amplitude`` starting at ``t0`` and reaching it after ``rise``
                seconds, shaped by the quintic 10s^3 - 15s^4 + 6s^5 so that q_ref'' stays continuous.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from ._model import Model
from ._trig import sine_wave

Array = NDArray[np.float64]


class ReferenceTerm(Model):
    kind: Literal["sine", "constant", "step"] = Field("sine", description="shape of this term")
    amplitude: Annotated[float, Field(ge=-1e3, le=1e3)] = Field(1.0, description="amplitude or height [rad]")
    frequency: Annotated[float, Field(ge=0.0, le=1e4)] = Field(1.0, description="sine frequency [rad/s]")
    phase: Annotated[float, Field(ge=-1e3, le=1e3)] = Field(0.0, description="sine phase [rad]")
    t0: Annotated[float, Field(ge=0.0, le=1e6)] = Field(0.0, description="step start time [s]")
    rise: Annotated[float, Field(gt=0.0, le=1e6)] = Field(0.5, description="step rise time [s]")


class Reference(ReferenceTerm):
    """The reference q_ref(t): this term plus the ``extra`` terms."""

    extra: list[ReferenceTerm] = Field(default_factory=list, max_length=8, description="terms added")

    def terms(self) -> list[ReferenceTerm]:
        """This term and the extra ones (the reference is its own first term: no model built for each chunk of a
        live run)."""
        return [self, *self.extra]


def _term(term: ReferenceTerm, t: Array) -> tuple[Array | float, Array | float, Array | float]:
    a = term.amplitude
    if term.kind == "sine":
        w = term.frequency
        arg = w * t + term.phase
        sin = np.sin(arg)
        return a * sin, a * w * np.cos(arg), -a * w * w * sin
    if term.kind == "constant":  # (scalars: the sum takes them as they are, no arrays of zeros)
        return a, 0.0, 0.0
    s = np.clip((t - term.t0) / term.rise, 0.0, 1.0)
    inside = (s > 0.0) & (s < 1.0)
    r = a * s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    dr = np.where(inside, a * 30.0 * s**2 * (1.0 - s) ** 2 / term.rise, 0.0)
    ddr = np.where(inside, a * 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / term.rise**2, 0.0)
    return r, dr, ddr


def evaluate(reference: Reference, t: Array) -> Array:
    """q_ref, q_ref', q_ref'' at times ``t`` [s]: array (3, len(t)) in [rad], [rad/s], [rad/s^2]."""
    out = np.empty((3, t.shape[0]))
    for i, term in enumerate(reference.terms()):
        if i == 0 and term.kind == "sine":  # the common case, compiled
            sine_wave(t, term.amplitude, term.frequency, term.phase, out)
            continue
        r, dr, ddr = _term(term, t)
        if i == 0:
            out[0], out[1], out[2] = r, dr, ddr
        else:
            out[0] += r
            out[1] += dr
            out[2] += ddr
    return out
