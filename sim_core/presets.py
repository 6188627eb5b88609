"""Named scenarios: the paper's cases C1-C3 as printed, their motor-angle readings, and a demo.

The paper leaves open the horizon, how MFC gets q'', where exactly d enters and the initial state; the presets
fix each (10 s; backward differences with the saturated u(n-1); d added to the measured output from t = 0;
zero initial state and zero controller memories) and keep eq. (3)'s back-EMF sign as printed (+) and eq. (2)'s
exact sign(). Every choice is a field that can be overridden.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from typing import Any

from .exceptions import UnknownPresetError
from .scenario import DEFAULT_LIMITS, Limits, Scenario, validate, with_overrides


def _paper(name: str, description: str, disturbance: dict[str, Any], output: str = "link") -> dict[str, Any]:
    return {
        "name": name,
        "description": description,
        "duration": 10.0,
        "ts": 0.001,
        "solver": "ode5",
        "plant": {"back_emf": "paper", "friction": "sign", "output": output, "u_max": 12.0},
        "reference": {"kind": "sine", "amplitude": 1.0, "frequency": 1.0},
        "disturbance": disturbance,
        "lanes": {
            "adrc": {"controller": "adrc", "omega": 300.0, "beta_hat": 1.0, "n_ext": 1, "kp": 6.0, "kd": 3.0,
                     "discretization": "euler"},
            "mfc": {"controller": "mfc", "alpha_hat": 1.0, "kp": 6.0, "kd": 3.0, "derivative": "difference"},
        },
    }


_NONE: dict[str, Any] = {"kind": "none"}
_C2: dict[str, Any] = {"kind": "constant", "amplitude": 10.0, "where": "output"}
_C3: dict[str, Any] = {"kind": "sine", "amplitude": 0.05, "frequency": 12.0, "where": "output"}

_TEXT = {
    "C1": "Paper case C1: no disturbance; ADRC and MFC tuned to track sin(t) alike.",
    "C2": "Paper case C2: a constant d = 10 added to the measured output; no retuning after C1.",
    "C3": "Paper case C3: d = 0.05 sin(12 t) added to the measured output; no retuning after C1.",
}
_MOTOR = (" Read with the motor angle as the controlled output, the one reading in which beta_hat ="
          " alpha_hat = 1 fits the plant (gain k_i/(J R) = 1.30 rad/(s^2 V)).")


def _demo() -> dict[str, Any]:
    return {
        "name": "demo",
        "description": (
            "The link swings between 0 and 1 rad, q_ref = 0.5 (1 - cos t), with the controllers' input gain "
            "matched to the link "
            "(beta_hat = eta k_i/(J R) = 0.062 rad/(s^2 V); MFC's alpha_hat = 4x that, for a damped F loop). "
            "At t = 4 s a 3 Nm load torque pushes the arm, from t = 10 s the load also swings by 1.5 Nm at "
            "3 rad/s. ADRC and MFC reject both; the PD baseline cannot."
        ),
        "duration": 16.0,
        "ts": 0.001,
        "plant": {"output": "link"},
        # 0.5 (1 - cos t): starts at rest where the arm is, so no start-up transient saturates the voltage
        "reference": {"kind": "sine", "amplitude": 0.5, "frequency": 1.0, "phase": -math.pi / 2,
                      "extra": [{"kind": "constant", "amplitude": 0.5}]},
        "disturbance": {
            "kind": "step", "amplitude": 3.0, "t0": 4.0, "where": "load",
            "extra": [{"kind": "sine", "amplitude": 1.5, "frequency": 3.0, "t0": 10.0, "where": "load"}],
        },
        "lanes": {
            "adrc": {"controller": "adrc", "omega": 60.0, "beta_hat": 0.062, "kp": 16.0, "kd": 8.0},
            "mfc": {"controller": "mfc", "alpha_hat": 0.25, "kp": 16.0, "kd": 8.0, "derivative": "algebraic",
                    "window": 10},
            "pd": {"controller": "pd", "b_hat": 0.062, "kp": 16.0, "kd": 8.0, "derivative": "algebraic",
                   "window": 10},
        },
    }


PRESETS: dict[str, Callable[[], dict[str, Any]]] = {
    "C1": lambda: _paper("C1", _TEXT["C1"], _NONE),
    "C2": lambda: _paper("C2", _TEXT["C2"], _C2),
    "C3": lambda: _paper("C3", _TEXT["C3"], _C3),
    "C1-motor": lambda: _paper("C1-motor", _TEXT["C1"] + _MOTOR, _NONE, "motor"),
    "C2-motor": lambda: _paper("C2-motor", _TEXT["C2"] + _MOTOR, _C2, "motor"),
    "C3-motor": lambda: _paper("C3-motor", _TEXT["C3"] + _MOTOR, _C3, "motor"),
    "demo": _demo,
}
DEFAULT_PRESET = "demo"


def preset_data(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise UnknownPresetError(f"preset = {name!r}: unknown; available: {', '.join(PRESETS)}")
    return copy.deepcopy(PRESETS[name]())


def preset(name: str, overrides: Mapping[str, Any] | None = None, limits: Limits = DEFAULT_LIMITS) -> Scenario:
    """The named scenario, with dotted-path ``overrides`` applied, validated."""
    data = preset_data(name)
    return with_overrides(data, overrides, limits) if overrides else validate(data, limits)
