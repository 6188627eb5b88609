"""The lane kernel's plant step for one sample, compiled and called from Python: ``stepper.CompiledPlant``
integrates with it what ``_kernel.run_serial`` integrates, in the same arithmetic (``_laws.rk6_step``, the sine
of the link angle carried from step to step and made anew every ``_kernel.RESYNC`` samples)."""

from __future__ import annotations

from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from . import _laws as lw
from ._kernel import P_CST, RESYNC
from ._laws import C_ETA
from ._trig import FAST, sincos


@njit(cache=True, fastmath=FAST, error_model="numpy", nogil=True)
def plant_sample(x, carried, k, u, ts, nsub, T, D, nd, p):  # type: ignore[no-untyped-def]
    """Step x = [qm, dqm, E] (in place) over [k ts, (k + 1) ts] with the voltage u held, by ``nsub`` steps of
    the flat table T (48); carried = [sin, cos] of eta qm at sample k (in place; made anew at the kernel's
    resync samples), D (9, 6) and nd the disturbance terms, p a kernel parameter row (its plant constants)."""
    o = P_CST
    c = (p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6], p[o + 7], p[o + 8], p[o + 9])
    T6 = to_fixed_tuple(T, 48)  # type: ignore[call-arg,var-annotated]
    qm, dqm, en = x[0], x[1], x[2]
    sc = (carried[0], carried[1])
    if k % RESYNC == 0:
        sc = sincos(c[C_ETA] * qm)
    h = ts / nsub
    t = k * ts
    for sub in range(nsub):
        qm, dqm, en, _a, sc = lw.rk6_step(qm, dqm, en, u, t + sub * h, h, T6, D, nd, c, True, sc)
    x[0], x[1], x[2] = qm, dqm, en
    carried[0], carried[1] = sc[0], sc[1]
    return 0
