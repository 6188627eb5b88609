"""Gain and phase margins, read off the loop gain on a dense grid of frequencies."""

from __future__ import annotations

import math
from typing import Final

import numpy as np
from numpy.typing import NDArray

from .types import Array, CArray, Margins

MARGIN_GRID: Final = 600  # log-spaced frequencies on which the margins are read


def _crossings(x: Array, level: float) -> NDArray[np.intp]:
    """Indices i with the segment [i, i+1] of x crossing ``level``."""
    above = x >= level
    return np.flatnonzero(above[:-1] != above[1:])


def _interp(i: int, a: Array, level: float, lw: Array) -> float:
    """log-frequency where the segment i of ``a`` reaches ``level`` (linear in log omega)."""
    t = (level - a[i]) / (a[i + 1] - a[i])
    return float(np.exp(lw[i] + t * (lw[i + 1] - lw[i])))


def _margins(omega: Array, L: CArray) -> Margins:
    """Margins of the loop gain ``L`` sampled densely at the increasing frequencies ``omega``."""
    lw = np.log(omega)
    mag_db = 20.0 * np.log10(np.maximum(np.abs(L), 1e-300))
    phase = np.degrees(np.unwrap(np.angle(L)))
    pm = wc = None
    w_top = None  # the highest gain crossover
    for i in _crossings(mag_db, 0.0):
        t = (0.0 - mag_db[i]) / (mag_db[i + 1] - mag_db[i])
        ph = phase[i] + t * (phase[i + 1] - phase[i])
        margin = (ph + 180.0) % 360.0
        margin = margin - 360.0 if margin > 180.0 else margin
        wi = _interp(int(i), mag_db, 0.0, lw)
        w_top = wi
        if pm is None or margin < pm:
            pm, wc = float(margin), wi
    # phase crossovers: the phase passes -180 + 360 k; the one nearest the highest gain crossover counts (a
    # double integrator's and an integrator's phase crosses -180 deg far below it too, where |L| >> 1)
    gm = wp = None
    turns = (phase + 180.0) / 360.0
    cells = np.floor(turns)
    best = math.inf
    for i in np.flatnonzero(cells[:-1] != cells[1:]):
        level = float(max(cells[i], cells[i + 1]))
        t = (level - turns[i]) / (turns[i + 1] - turns[i])
        m = mag_db[i] + t * (mag_db[i + 1] - mag_db[i])
        wi = _interp(int(i), turns, level, lw)
        dist = 0.0 if w_top is None else abs(math.log(wi / w_top))
        if w_top is None and m < 0.0:
            dist = -m  # no gain crossover: the crossover where |L| is largest
        if dist < best:
            best, gm, wp = dist, float(-m), wi
    return Margins(None if gm is None else 10.0 ** (gm / 20.0), gm, wp, pm, wc)

