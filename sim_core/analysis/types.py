"""What an analysis gives back: the rest point, frequency responses, margins, each lane's loop and where a run
must stay for it, and the names and units of the inputs and outputs."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from ..scenario import Scenario

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

INPUTS: Final = ("reference", "output_disturbance", "input_disturbance", "load_torque", "noise")
OUTPUTS: Final = ("y", "e", "u", "d_hat")
INPUT_UNITS: Final = {"reference": "rad", "output_disturbance": "rad", "input_disturbance": "V",
                      "load_torque": "Nm", "noise": "rad"}
OUTPUT_UNITS: Final = {"y": "rad", "e": "rad", "u": "V", "d_hat": "rad/s^2"}
#: Where each disturbance entry point of a scenario (``disturbance.where``) enters the analysis.
WHERE_INPUT: Final = {"output": "output_disturbance", "input": "input_disturbance", "load": "load_torque"}


@dataclass(frozen=True)
class OperatingPoint:
    """The rest point the plant is linearised about and what the linear model keeps of the plant."""

    qm_rad: float  # motor angle at rest [rad]
    q_rad: float  # controlled output at rest [rad]
    u_rest_V: float  # voltage that holds the link there against gravity [V]
    gravity_slope_1_s2: float  # -d(qm'')/d(qm) from gravity at the rest point [1/s^2]
    damping_1_s: float  # d(qm'')/d(qm'): back-EMF and viscous friction [1/s] (> 0: the 'paper' sign amplifies)
    gain_rad_s2_V: float  # d(output'')/dv, what beta_hat and alpha_hat estimate [rad/(s^2 V)]


@dataclass(frozen=True)
class FrequencyResponse:
    """One complex frequency response at the samples: ``response[i]`` at ``omega_rad_s[i]``."""

    input: str
    output: str
    unit: str  # output unit per input unit, e.g. "V/rad"
    omega_rad_s: Array
    response: CArray

    @property
    def magnitude(self) -> Array:
        return np.abs(self.response)

    @property
    def phase_deg(self) -> Array:
        """Phase [deg], unwrapped along the frequencies and started in (-180, 180]."""
        return np.degrees(np.unwrap(np.angle(self.response)))


@dataclass(frozen=True)
class Margins:
    """Stability margins of the loop gain L broken at the plant input (read on a dense internal grid).

    The gain margin is 1/|L| at the phase crossover (phase -180 deg mod 360) where |L| is largest; the phase
    margin 180 deg + the phase of L at the gain crossover (|L| = 1) where it is smallest. ``None`` where L has
    no such crossing below the Nyquist frequency. For a loop whose plant is unstable on its own (the 'paper'
    back-EMF sign) positive margins do not imply stability: :attr:`LaneAnalysis.stable` comes from the poles.
    """

    gain_margin: float | None  # [1]
    gain_margin_db: float | None  # [dB]
    phase_crossover_rad_s: float | None
    phase_margin_deg: float | None
    gain_crossover_rad_s: float | None


@dataclass(frozen=True)
class LaneAnalysis:
    """One lane's linearised loop: its closed-loop responses, loop gain, margins and poles."""

    lane: str
    controller: str
    omega_rad_s: Array
    responses: dict[str, dict[str, FrequencyResponse]]  # responses[input][output]
    loop_gain: FrequencyResponse  # L(z) at the plant input, [V/V]
    margins: Margins
    poles: CArray | None  # closed-loop poles in z (None: too many to list, see POLE_DEGREE_MAX)
    spectral_radius: float | None  # max |pole|
    stable: bool
    #: poles of the loop gain outside the unit circle (plant and controller each on its own; None: too
    #: many to list). With any, the margins alone do not decide stability (Nyquist's criterion counts them).
    open_loop_unstable: int | None
    linear_range: LinearRange  # where a run must stay for this view to describe it
    estimation: dict[str, FrequencyResponse] = field(default_factory=dict)  # D_hat / D per input

    def response(self, input: str, output: str) -> FrequencyResponse:
        return self.responses[input][output]


@dataclass(frozen=True)
class Analysis:
    """Every lane of a scenario, linearised about one rest point, at the caller's frequencies."""

    scenario: Scenario
    ts: float
    omega_rad_s: Array
    operating_point: OperatingPoint
    lanes: dict[str, LaneAnalysis]
    neglected: tuple[str, ...]  # what the linear view leaves out, in words



@dataclass(frozen=True)
class LinearRange:
    """Where one lane's run must stay for the linear view to describe it.

    Gravity's slope, eta^2 M G L cos(eta qm) / J, is frozen at the rest point. Away from it the plant the loop
    sees changes, and what matters is how much against the loop itself: the band of the controlled output about
    the rest point within which the changed slope alters the plant's response at the loop's gain crossover
    ``crossover_rad_s`` by at most ``plant_change_limit`` (relative). Also the fraction of samples the voltage
    may spend at its limit. ``None`` bounds: no such angle (no gravity, or gravity too weak beside the loop).
    """

    q_rest_rad: float
    q_low_rad: float | None
    q_high_rad: float | None
    crossover_rad_s: float  # where the plant's change is weighed (the gain crossover, or sqrt(k_p) without one)
    plant_change_limit: float  # [1]
    sat_frac_limit: float  # [1]

