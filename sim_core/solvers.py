"""Fixed-step explicit Runge-Kutta methods as Butcher tables, and one stepper that walks any of them.

The names follow Simulink's fixed-step solvers: ode1 (Euler), ode2 (Heun), ode3 (Bogacki-Shampine),
ode4 (classic Runge-Kutta) and ode5 (Dormand-Prince), which the paper used at T_s = 1 ms. Only the stages that
contribute to the propagated solution are kept: Bogacki-Shampine's and Dormand-Prince's last (FSAL) stage only
serves their embedded error estimate, which a fixed-step solver does not use.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ButcherTable:
    """An explicit Runge-Kutta method: ``A`` (s x s, strictly lower triangular), ``B`` (s), ``C`` (s)."""

    name: str
    A: Array
    B: Array
    C: Array
    order: int

    @property
    def stages(self) -> int:
        return int(self.B.shape[0])


def _table(name: str, a: list[list[float]], b: list[float], order: int) -> ButcherTable:
    A = np.array(a, dtype=np.float64)
    B = np.array(b, dtype=np.float64)
    C = A.sum(axis=1)
    for arr in (A, B, C):
        arr.setflags(write=False)
    return ButcherTable(name, A, B, C, order)


ODE1 = _table("ode1", [[0.0]], [1.0], 1)

ODE2 = _table("ode2", [[0.0, 0.0], [1.0, 0.0]], [0.5, 0.5], 2)

ODE3 = _table(
    "ode3",
    [[0.0, 0.0, 0.0], [1 / 2, 0.0, 0.0], [0.0, 3 / 4, 0.0]],
    [2 / 9, 1 / 3, 4 / 9],
    3,
)

ODE4 = _table(
    "ode4",
    [[0.0, 0.0, 0.0, 0.0], [1 / 2, 0.0, 0.0, 0.0], [0.0, 1 / 2, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]],
    [1 / 6, 1 / 3, 1 / 3, 1 / 6],
    4,
)

ODE5 = _table(
    "ode5",
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    ],
    [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    5,
)

SOLVERS: dict[str, ButcherTable] = {t.name: t for t in (ODE1, ODE2, ODE3, ODE4, ODE5)}


def rk_step(fun: Callable[[float, Array], Array], t: float, y: Array, h: float, table: ButcherTable) -> Array:
    """Advance ``y' = fun(t, y)`` by one step ``h`` with the method ``table``.

    Parameters
    ----------
    fun : callable ``(t, y) -> dy``, ``y`` of shape (n,)
    t : float, time at the start of the step [s]
    y : ndarray (n,), state at ``t``
    h : float, step [s]
    table : ButcherTable

    Returns
    -------
    ndarray (n,), the state at ``t + h``.
    """
    s = table.stages
    K = np.empty((s, y.shape[0]), dtype=np.float64)
    for i in range(s):
        dy = y + h * (table.A[i, :i] @ K[:i]) if i else y
        K[i] = fun(t + table.C[i] * h, dy)
    result: Array = y + h * (table.B @ K)
    return result
