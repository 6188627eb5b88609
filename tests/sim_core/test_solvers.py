"""The fixed-step Runge-Kutta methods against Butcher's theory and against ODEs with known solutions.

- every table is a consistent explicit method (strictly lower triangular A, row sums of A equal to C),
- the order conditions of every rooted tree up to the method's nominal order hold, and some condition of the
  next order fails (the nominal order is the true order),
- ode3 and ode5 equal SciPy's Bogacki-Shampine (RK23) and Dormand-Prince (RK45) tableaus,
- one step on y' = lambda y gives the method's stability function, which agrees with exp(z) to order p,
- the global error of ``rk_step`` on two ODEs with closed-form solutions shrinks as h^p.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import cache

import numpy as np
import pytest
from scipy.integrate import RK23, RK45

from sim_core.solvers import ODE1, ODE2, ODE3, ODE4, ODE5, SOLVERS, ButcherTable, rk_step

TABLES = [ODE1, ODE2, ODE3, ODE4, ODE5]
IDS = [t.name for t in TABLES]

# ----------------------------------------------------------------------------- rooted trees (Butcher)
# A rooted tree is the sorted tuple of its subtrees; the single vertex is ().
Tree = tuple["Tree", ...]


def _order(t: Tree) -> int:
    return 1 + sum(_order(c) for c in t)


def _gamma(t: Tree) -> int:
    """Density gamma(t) = |t| * prod gamma(children)."""
    return _order(t) * math.prod(_gamma(c) for c in t)


@cache
def _trees(n: int) -> tuple[Tree, ...]:
    """All rooted trees with n vertices (children multisets of trees of total order n - 1)."""
    if n == 1:
        return ((),)
    out: set[Tree] = set()

    def forests(total: int, max_part: int) -> list[list[Tree]]:
        # multisets of trees with orders summing to total, parts non-increasing in order
        if total == 0:
            return [[]]
        res: list[list[Tree]] = []
        for k in range(min(total, max_part), 0, -1):
            for tk in _trees(k):
                for rest in forests(total - k, k):
                    res.append([tk, *rest])
        return res

    for f in forests(n - 1, n - 1):
        out.add(tuple(sorted(f)))
    return tuple(sorted(out))


def _stage_weights(t: Tree, A: np.ndarray) -> np.ndarray:
    """Per-stage elementary weights: g(leaf) = 1, g([t1..tm]) = prod_i A g(t_i)."""
    g = np.ones(A.shape[0])
    for c in t:
        g = g * (A @ _stage_weights(c, A))
    return g


def test_number_of_rooted_trees() -> None:
    # OEIS A000081: 1, 1, 2, 4, 9, 20 rooted trees with 1..6 vertices
    assert [len(_trees(n)) for n in range(1, 7)] == [1, 1, 2, 4, 9, 20]
    assert sorted(_gamma(t) for t in _trees(4)) == [4, 8, 12, 24]


# ----------------------------------------------------------------------------- the tables


@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_table_is_explicit_and_consistent(tab: ButcherTable) -> None:
    s = tab.stages
    assert tab.A.shape == (s, s) and tab.B.shape == (s,) and tab.C.shape == (s,)
    assert np.all(np.triu(tab.A) == 0.0), "A must be strictly lower triangular (explicit method)"
    np.testing.assert_allclose(tab.A.sum(axis=1), tab.C, rtol=0, atol=1e-15)
    assert tab.C[0] == 0.0
    assert math.isclose(float(tab.B.sum()), 1.0, rel_tol=0, abs_tol=1e-15)
    assert SOLVERS[tab.name] is tab


@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_explicit_order_conditions(tab: ButcherTable) -> None:
    """The familiar conditions written out, up to the method's order."""
    A, B, C, p = tab.A, tab.B, tab.C, tab.order
    conds: list[tuple[int, float, float]] = [(1, B.sum(), 1.0), (2, B @ C, 1 / 2)]
    conds += [(3, B @ C**2, 1 / 3), (3, B @ A @ C, 1 / 6)]
    conds += [(4, B @ C**3, 1 / 4), (4, (B * C) @ A @ C, 1 / 8), (4, B @ A @ C**2, 1 / 12),
              (4, B @ A @ A @ C, 1 / 24)]
    conds += [(5, B @ C**4, 1 / 5), (5, (B * C**2) @ A @ C, 1 / 10), (5, B @ (A @ C) ** 2, 1 / 20),
              (5, (B * C) @ A @ C**2, 1 / 15), (5, B @ A @ C**3, 1 / 20), (5, (B * C) @ A @ A @ C, 1 / 30),
              (5, B @ A @ (C * (A @ C)), 1 / 40), (5, B @ A @ A @ C**2, 1 / 60), (5, B @ A @ A @ A @ C, 1 / 120)]
    for order, lhs, rhs in conds:
        if order <= p:
            assert math.isclose(float(lhs), rhs, rel_tol=1e-13, abs_tol=1e-15), (order, lhs, rhs)


@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_order_conditions_of_all_rooted_trees(tab: ButcherTable) -> None:
    """B . g(t) = 1 / gamma(t) for every rooted tree with |t| <= p, and fails for some tree with |t| = p + 1."""
    p = tab.order
    for n in range(1, p + 1):
        for t in _trees(n):
            lhs = float(tab.B @ _stage_weights(t, tab.A))
            assert math.isclose(lhs, 1.0 / _gamma(t), rel_tol=1e-12, abs_tol=1e-15), (t, lhs, 1.0 / _gamma(t))
    defects = [abs(float(tab.B @ _stage_weights(t, tab.A)) - 1.0 / _gamma(t)) for t in _trees(p + 1)]
    assert max(defects) > 1e-4, "the method satisfies every condition of order p + 1: its order is understated"


def test_ode3_and_ode5_equal_scipy_tableaus() -> None:
    np.testing.assert_allclose(ODE3.A, RK23.A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(ODE3.B, RK23.B, rtol=1e-15, atol=0)
    np.testing.assert_allclose(ODE3.C, RK23.C, rtol=1e-15, atol=1e-16)
    a45 = np.zeros((6, 6))
    a45[:, : RK45.A.shape[1]] = RK45.A  # SciPy stores the 6 x 5 nonzero block
    np.testing.assert_allclose(ODE5.A, a45, rtol=1e-15, atol=0)
    np.testing.assert_allclose(ODE5.B, RK45.B, rtol=1e-15, atol=0)
    np.testing.assert_allclose(ODE5.C, RK45.C, rtol=1e-15, atol=1e-16)
    # classic RK4 and Heun exactly as in the textbooks
    assert ODE4.B.tolist() == [1 / 6, 1 / 3, 1 / 3, 1 / 6] and ODE4.C.tolist() == [0.0, 0.5, 0.5, 1.0]
    assert ODE2.B.tolist() == [0.5, 0.5] and ODE2.C.tolist() == [0.0, 1.0]
    assert ODE1.B.tolist() == [1.0]


def _stability_function(tab: ButcherTable, z: float) -> float:
    """R(z) = 1 + z B (I - z A)^-1 1."""
    s = tab.stages
    return float(1.0 + z * tab.B @ np.linalg.solve(np.eye(s) - z * tab.A, np.ones(s)))


@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_one_step_on_linear_ode_is_the_stability_function(tab: ButcherTable) -> None:
    lam, h = -3.0, 0.05
    y1 = rk_step(lambda t, y: lam * y, 0.0, np.array([1.0]), h, tab)[0]
    z = lam * h
    assert math.isclose(y1, _stability_function(tab, z), rel_tol=1e-14)
    taylor = sum(z**k / math.factorial(k) for k in range(tab.order + 1))
    if tab.stages == tab.order:  # explicit s-stage method of order s <= 4: R is the truncated exponential
        assert math.isclose(y1, taylor, rel_tol=1e-14)
    # in any case R(z) = exp(z) + O(z^(p+1)), with the leading defect within a factor of a few of the next term
    assert abs(y1 - math.exp(z)) < abs(z) ** (tab.order + 1)


# ----------------------------------------------------------------------------- convergence order


def _forced_decay(t: float, y: np.ndarray) -> np.ndarray:
    return np.array([-y[0] + math.sin(t)])


def _forced_decay_exact(t: float) -> np.ndarray:
    # y' = -y + sin t, y(0) = 1
    return np.array([1.5 * math.exp(-t) + 0.5 * (math.sin(t) - math.cos(t))])


_W = 2.0


def _oscillator(t: float, y: np.ndarray) -> np.ndarray:
    return np.array([y[1], -_W * _W * y[0]])


def _oscillator_exact(t: float) -> np.ndarray:
    # y'' = -w^2 y, y(0) = 1, y'(0) = 0.5
    return np.array([math.cos(_W * t) + 0.5 / _W * math.sin(_W * t), -_W * math.sin(_W * t) + 0.5 * math.cos(_W * t)])


PROBLEMS: dict[str, tuple[Callable[[float, np.ndarray], np.ndarray], Callable[[float], np.ndarray], float]] = {
    "forced_decay": (_forced_decay, _forced_decay_exact, 3.0),
    "oscillator": (_oscillator, _oscillator_exact, 3.0),
}

# step counts per method for the forced decay: errors well above rounding, in the asymptotic regime; the
# oscillator (w h twice as large) gets twice as many steps
STEPS = {"ode1": (400, 800, 1600), "ode2": (50, 100, 200), "ode3": (30, 60, 120), "ode4": (20, 40, 80),
         "ode5": (24, 48, 96)}


def _global_error(tab: ButcherTable, problem: str, n: int) -> float:
    fun, exact, T = PROBLEMS[problem]
    h = T / n
    y = exact(0.0)
    for k in range(n):
        y = rk_step(fun, k * h, y, h, tab)
    return float(np.max(np.abs(y - exact(T))))


@pytest.mark.parametrize("problem", list(PROBLEMS))
@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_measured_convergence_order(tab: ButcherTable, problem: str) -> None:
    ns = tuple(n * (2 if problem == "oscillator" else 1) for n in STEPS[tab.name])
    errs = np.array([_global_error(tab, problem, n) for n in ns])
    assert np.all(errs > 1e-13), errs  # far above rounding: the estimate measures truncation error
    hs = np.array([PROBLEMS[problem][2] / n for n in ns])
    pairwise = np.log(errs[:-1] / errs[1:]) / np.log(hs[:-1] / hs[1:])
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert abs(slope - tab.order) < 0.3, (slope, errs)
    assert np.all(np.abs(pairwise - tab.order) < 0.3), (pairwise, errs)


@pytest.mark.parametrize("tab", TABLES, ids=IDS)
def test_quadrature_exact_for_polynomials_below_the_order(tab: ButcherTable) -> None:
    """y' = t^k: a method of order p integrates t^k exactly for k < p (B . C^k = 1 / (k + 1))."""
    t0, h = 0.7, 0.3
    for k in range(tab.order):
        y1 = rk_step(lambda t, y, k=k: np.array([t**k]), t0, np.array([0.0]), h, tab)[0]
        exact = ((t0 + h) ** (k + 1) - t0 ** (k + 1)) / (k + 1)
        assert math.isclose(y1, exact, rel_tol=1e-13, abs_tol=1e-15), (k, y1, exact)
