"""The closed loop's poles and the loop gain's: python-control's interconnection of the ZOH plant and the
controller, or, above POLE_DEGREE_MAX states, stability by the argument principle on the equations in z."""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from ..controllers import ADRC, MFC, PD
from .loops import _UC, _UP, _build_z, _controller_order, _controller_ss
from .plant import _Plant
from .types import CArray

#: an open-loop pole counts as unstable when it grows faster than this [1/s]: |z| > exp(rate T_s). The 'paper'
#: back-EMF sign's plant grows at about 0.01/s; a repeated root at z = 1 (an integrator chain) moves by about
#: 1e-8 in floating point, 1e-5/s at T_s = 1 ms
UNSTABLE_RATE: Final = 1e-3
POLE_DEGREE_MAX: Final = 80  # states of the closed loop above which no pole list: stability by the argument principle
# (a long FIR window: the eigenvalues of a 600-state loop take seconds, minutes on a loaded machine)



_Poles = tuple[CArray | None, float | None, bool]



def _listed(poles: CArray) -> _Poles:
    radius = float(np.max(np.abs(poles))) if poles.size else 0.0
    return poles, radius, radius < 1.0


def _poles(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> tuple[_Poles, _Poles]:
    """The closed loop's poles and the loop gain's (plant and controller each on its own), each as (poles or
    None, max |pole| or None, all inside the unit circle): python-control's feedback interconnection of the
    ZOH plant and the controller and its eigenvalues, up to POLE_DEGREE_MAX states; above (a long FIR window)
    no list, stability by the argument principle on the equations in z."""
    import control as ct

    if 2 + _controller_order(lane, ts) > POLE_DEGREE_MAX:
        return _poles_by_winding(lane, pl, ts)
    K = _controller_ss(lane, pl, ts)
    closed = ct.feedback(pl.ss, K, sign=1)  # u = K(y, y', ...): the controller's voltage is the plant's
    opened = np.concatenate([pl.ss.poles(), K.poles()])
    return _listed(np.asarray(closed.poles(), dtype=np.complex128)), _listed(opened.astype(np.complex128))


def _poles_by_winding(lane: ADRC | MFC | PD, pl: _Plant, ts: float) -> tuple[_Poles, _Poles]:
    """Roots of z^neg det M(z), interpolated at roots of unity (an FFT gives the coefficients): of the closed
    loop, and of the loop broken at the plant input."""
    probe = _build_z(lane, pl, ts, np.array([1.0 + 0j]))
    k = probe.M.shape[1]
    degree = probe.neg + (k - 2)  # z appears in the 2 plant rows and each controller state's row
    size = 1 << max(4, int(math.ceil(math.log2(degree + 1))))
    zs = np.exp(2j * math.pi * np.arange(size) / size)
    M = _build_z(lane, pl, ts, zs, unity=True).M
    closed = _roots(np.linalg.det(M) * zs**probe.neg, degree)
    M[:, _UP, _UC] = 0.0
    return closed, _roots(np.linalg.det(M) * zs**probe.neg, degree)


def _roots(values: CArray, degree: int) -> _Poles:
    """The roots of the polynomial of ``degree`` whose values at the len(values)-th roots of unity are given."""
    size = values.shape[0]
    if not np.all(np.isfinite(values)):  # gains so extreme that the determinant overflows: no verdict to give
        return None, None, False
    coef = (np.fft.fft(values) / size)[: degree + 1]  # coef[j] multiplies z^j
    scale = float(np.max(np.abs(coef)))
    top = degree
    while top > 0 and abs(coef[top]) <= 1e-12 * scale:
        top -= 1
    if top <= POLE_DEGREE_MAX:
        roots: CArray = np.roots(coef[top::-1]).astype(np.complex128)
        radius = float(np.max(np.abs(roots))) if roots.size else 0.0
        return roots, radius, radius < 1.0
    # the argument principle: zeros inside the unit circle = winding number of p(e^{j theta}) around 0
    fine = 1 << int(math.ceil(math.log2(16 * (top + 1))))
    vals = np.fft.ifft(coef[: top + 1], fine) * fine
    winding = np.sum(np.diff(np.unwrap(np.angle(np.append(vals, vals[0]))))) / (2 * math.pi)
    return None, None, bool(round(float(winding)) == top)

