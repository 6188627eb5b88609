"""What a record of voltage and angle can tell about the plant: four groups of its parameters, and the plant
parameters they give once the others are held.

Divided by J and seen at the controlled output y = c_out qm (c_out = eta for the link, 1 for the motor), eqs.
(1)-(3) with no disturbance read

    y'' = gain v - viscous y' - coulomb phi(qm') - gravity sin(eta qm)

    gain    = c_out k_i / (J R)           [rad/(s^2 V)]  (Plant.gain: what beta_hat estimates)
    viscous = (f_v - s k_i k_e / R) / J   [1/s]          (viscous friction and back-EMF, s = Plant.emf_sign)
    coulomb = c_out f_c / J               [rad/s^2]
    gravity = c_out eta M G L / J         [rad/s^2]

Only these four are identifiable: J, k_i and R, for instance, enter only through k_i / (J R). Each group gives
one plant parameter, the first of its candidates that is not held (``CANDIDATES``: the gain gives J, or k_i if J
is held, or R); a group whose every candidate is held is known, and held in the fit too.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pydantic import ValidationError

from .._errors import scenario_error
from ..exceptions import ScenarioError
from ..plant import Plant

GROUPS: dict[str, tuple[str, str]] = {
    "gain": ("rad/(s^2 V)", "input gain of the output, c_out k_i/(J R)"),
    "viscous": ("1/s", "viscous friction and back-EMF over inertia, (f_v - s k_i k_e/R)/J"),
    "coulomb": ("rad/s^2", "Coulomb friction over inertia at the output, c_out f_c/J"),
    "gravity": ("rad/s^2", "gravity torque over inertia at the output, c_out eta M G L/J"),
}
CANDIDATES: dict[str, tuple[str, ...]] = {
    "gain": ("J", "k_i", "R"), "viscous": ("f_v", "k_e"), "coulomb": ("f_c",), "gravity": ("M", "L"),
}
# what --fix may hold: the parameters the groups are made of
FIXABLE = ("J", "k_i", "R", "k_e", "f_v", "f_c", "M", "L", "G", "eta")
UNITS = {"J": "kg m^2", "k_i": "Nm/A", "R": "Ohm", "k_e": "V s/rad", "f_v": "Nm s/rad", "f_c": "Nm", "M": "kg",
         "L": "m", "G": "m/s^2", "eta": "1"}


def groups_of(p: Plant) -> dict[str, float]:
    """The four groups of a plant's parameters."""
    c = p.out_gain
    return {"gain": c * p.k_i / (p.J * p.R), "viscous": (p.f_v - p.emf_sign * p.k_i * p.k_e / p.R) / p.J,
            "coulomb": c * p.f_c / p.J, "gravity": c * p.eta * p.M * p.G * p.L / p.J}


def held_plant(plant: Plant, fix: Mapping[str, float]) -> Plant:
    """``plant`` with the held values of ``fix`` (keys ``plant.X``), validated; ScenarioError names a bad one."""
    values: dict[str, float] = {}
    for path, value in fix.items():
        name = path.removeprefix("plant.")
        if not path.startswith("plant.") or name not in FIXABLE:
            raise ScenarioError(f"fix {path} = {value!r}: not a parameter the groups are made of; allowed: "
                                + ", ".join(f"plant.{n}" for n in FIXABLE))
        values[name] = value
    try:
        return Plant.model_validate({**plant.model_dump(), **values})
    except ValidationError as exc:  # its message starts with the field's name: "J = -1.0: ..."
        raise ScenarioError(f"fix plant.{scenario_error(exc, Plant)}") from None


@dataclass(frozen=True)
class Structure:
    """Which plant parameter each fitted group gives; the groups held, with their values."""

    plant: Plant  # the held values (the others are starting values only)
    gives: dict[str, str]  # fitted group -> the plant parameter it gives
    held: dict[str, float]  # held group -> its value

    @property
    def fitted(self) -> tuple[str, ...]:
        return tuple(g for g in GROUPS if g in self.gives)


def structure(plant: Plant, fix: Mapping[str, float]) -> Structure:
    """The groups to fit and what each gives, for the parameters held in ``fix``."""
    held_names = {path.removeprefix("plant.") for path in fix}
    p = held_plant(plant, fix)
    known = groups_of(p)
    gives: dict[str, str] = {}
    held: dict[str, float] = {}
    for group, names in CANDIDATES.items():
        free = [n for n in names if n not in held_names]
        if free:
            gives[group] = free[0]
        else:
            held[group] = known[group]
    if "gravity" in gives and gives["gravity"] == "L" and p.M == 0.0:
        raise ScenarioError("fix plant.M = 0: then gravity cannot give plant.L; hold plant.L too (no gravity)")
    if not gives:
        raise ScenarioError("fix: every parameter of every group is held; leave at least one free to fit")
    return Structure(p, gives, held)


def parameters(s: Structure, groups: Mapping[str, float]) -> dict[str, float]:
    """The plant parameters the (fitted and held) ``groups`` give, the held ones from ``s.plant``: the gain
    first (it gives J, k_i or R, which the others use)."""
    p = s.plant
    c, J, k_i, R, k_e = p.out_gain, p.J, p.k_i, p.R, p.k_e
    out: dict[str, float] = {}
    gain = s.gives.get("gain")
    if gain == "J":
        J = out["J"] = c * k_i / (groups["gain"] * R)
    elif gain == "k_i":
        k_i = out["k_i"] = groups["gain"] * J * R / c
    elif gain == "R":
        R = out["R"] = c * k_i / (groups["gain"] * J)
    if "coulomb" in s.gives:
        out["f_c"] = groups["coulomb"] * J / c
    if s.gives.get("gravity") == "M":
        out["M"] = groups["gravity"] * J / (c * p.eta * p.G * p.L) if p.L * p.G > 0 else float("nan")
    elif s.gives.get("gravity") == "L":
        out["L"] = groups["gravity"] * J / (c * p.eta * p.G * p.M) if p.G > 0 else float("nan")
    s_emf = p.emf_sign
    if s.gives.get("viscous") == "f_v":
        out["f_v"] = groups["viscous"] * J + s_emf * k_i * k_e / R
    elif s.gives.get("viscous") == "k_e":
        out["k_e"] = (p.f_v - groups["viscous"] * J) * R / (s_emf * k_i)
    return out
