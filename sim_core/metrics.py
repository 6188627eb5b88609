"""Performance indices of a lane, over the whole run or a time window.

The paper: "IAE (which was calculated from the tracking error) and ISE (which was calculated from the control
signal)". Integrals are left Riemann sums over the samples t_n = n T_s of [t0, t1): exact for the voltage, which
is held over each sample (zero-order hold), and the discrete-time IAE of the sampled error (within
O(T_s) of the continuous integral). The electrical energy is integrated by the solver as a plant state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Metric:
    name: str
    unit: str
    description: str


METRICS: tuple[Metric, ...] = (
    Metric("iae", "rad s", "integral of |q_ref - y| dt: the paper's IAE, on the error the controller sees"),
    Metric("iae_true", "rad s", "integral of |q_ref - q| dt: on where the link really is"),
    Metric("ise", "V^2 s", "integral of u^2 dt: the paper's ISE, of the control signal"),
    Metric("itae", "rad s^2", "integral of t |q_ref - y| dt"),
    Metric("ise_e", "rad^2 s", "integral of (q_ref - y)^2 dt: ISE of the error"),
    Metric("max_e", "rad", "max |q_ref - y| after the settling time"),
    Metric("max_e_true", "rad", "max |q_ref - q| after the settling time"),
    Metric("tv_u", "V", "total variation of u: sum of |u(n) - u(n-1)|"),
    Metric("sat_frac", "1", "fraction of samples in which the voltage saturated"),
    Metric("energy", "J", "electrical energy integral of v i dt, i = (v - k_e qm') / R"),
)
METRIC_NAMES = tuple(m.name for m in METRICS)
UNITS = {m.name: m.unit for m in METRICS}


def lane_metrics(
    t: Array,
    q_ref: Array,
    y: Array,
    q: Array,
    u: Array,
    u_cmd: Array,
    energy: Array,
    ts: float,
    settle: float = 0.0,
    t0: float | None = None,
    t1: float | None = None,
    energy_end: float | None = None,
) -> dict[str, float]:
    """Every metric of METRICS from a lane's sampled signals (arrays of equal length, samples t_n = n ts).

    ``energy`` is the cumulative electrical energy at each sample [J]; ``energy_end`` its value after the last
    sample (the end of the horizon), used when the window reaches the end.
    """
    lo = -np.inf if t0 is None else t0
    hi = np.inf if t1 is None else t1
    sel = (t >= lo - 1e-12) & (t < hi - 1e-12)
    e = (q_ref - y)[sel]
    e_true = (q_ref - q)[sel]
    uu = u[sel]
    tt = t[sel]
    idx = np.flatnonzero(sel)
    after = tt >= settle
    if idx.size:
        first, last = idx[0], idx[-1]
        e_end = energy[last + 1] if last + 1 < energy.size else (energy_end if energy_end is not None else np.nan)
        d_energy = float(e_end - energy[first])
        du = np.abs(np.diff(u[max(first - 1, 0) : last + 1]))
        tv = float(du.sum())  # includes the step into the window from the sample before it
    else:
        d_energy, tv = 0.0, 0.0
    n = max(int(sel.sum()), 1)
    return {
        "iae": float(np.sum(np.abs(e)) * ts),
        "iae_true": float(np.sum(np.abs(e_true)) * ts),
        "ise": float(np.sum(uu * uu) * ts),
        "itae": float(np.sum(tt * np.abs(e)) * ts),
        "ise_e": float(np.sum(e * e) * ts),
        "max_e": float(np.max(np.abs(e[after]), initial=0.0)),
        "max_e_true": float(np.max(np.abs(e_true[after]), initial=0.0)),
        "tv_u": tv,
        "sat_frac": float(np.count_nonzero(u_cmd[sel] != uu) / n),
        "energy": d_energy,
    }
