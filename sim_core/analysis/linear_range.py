"""Where a lane's run must stay for its linear view to describe it: the band of the controlled output within
which gravity's changed slope alters the plant at the loop's crossover by at most PLANT_CHANGE_LIMIT."""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from ..controllers import ADRC, MFC, PD
from ..scenario import Scenario
from .types import Array, LinearRange, Margins, OperatingPoint

#: the linear view describes a run while gravity's slope over its excursion changes the plant at the loop's
#: crossover by at most this (relative), and the voltage is at its limit in at most SAT_FRAC_LIMIT of the samples
PLANT_CHANGE_LIMIT: Final = 0.1
SAT_FRAC_LIMIT: Final = 0.01


def plant_change(scenario: Scenario, op: OperatingPoint, omega_c: float, theta: Array) -> Array:
    """|P_theta / P_rest - 1| at omega_c: the plant with gravity's slope at link angles ``theta`` against the
    linearised one, P = b / (s_g - omega^2 - j d omega)."""
    p = scenario.plant
    full = p.eta * p.eta * p.M * p.G * p.L / p.J
    den = op.gravity_slope_1_s2 - omega_c * omega_c - 1j * op.damping_1_s * omega_c
    delta = full * np.cos(theta) - op.gravity_slope_1_s2
    with np.errstate(divide="ignore", invalid="ignore"):
        change: Array = np.abs(delta / (den + delta))
    return change


def _linear_range(scenario: Scenario, op: OperatingPoint, lane: ADRC | MFC | PD, margins: Margins) -> LinearRange:
    p = scenario.plant
    omega_c = margins.gain_crossover_rad_s or math.sqrt(max(lane.kp, 1e-12))
    theta0 = p.eta * op.qm_rad  # the link angle gravity acts on
    t = np.linspace(0.0, 2.0 * math.pi, 4001)
    edges: list[float | None] = []
    for sign in (1.0, -1.0):
        over = np.flatnonzero(plant_change(scenario, op, omega_c, theta0 + sign * t) > PLANT_CHANGE_LIMIT)
        edges.append(None if over.size == 0 else float(t[over[0] - 1]))
    to_q = p.out_gain / p.eta  # link angle -> controlled output
    high = None if edges[0] is None else op.q_rad + edges[0] * to_q
    low = None if edges[1] is None else op.q_rad - edges[1] * to_q
    return LinearRange(op.q_rad, low, high, omega_c, PLANT_CHANGE_LIMIT, SAT_FRAC_LIMIT)

