"""The C export's pure parts: the constants are the simulation's own bits, the operations counted are those the
laws need (closed forms per controller), the state's size, what is refused, and golden.csv's rows.

Compiling the code and replaying golden.csv through it is tests/server/test_export_cli.py's."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pytest

from sim_core import ScenarioError, preset, simulate
from sim_core import _kernel as kn
from sim_core.batch import Pack
from sim_core.export_c import OpCount, c_identifier, count_ops, export_c, golden_csv

CONST = re.compile(r"static const pm1r_real (\w+) = \(pm1r_real\)([^;]+);")
ARRAY = re.compile(r"static const pm1r_real (\w+)\[(\d+)\] = \{([^}]*)\};")


def _scenario(lane: dict[str, Any], **over: Any) -> Any:
    return preset("C3", overrides={"duration": 0.05, "lanes": {"x": lane}, **over})


def _consts(source: str) -> dict[str, float]:
    return {name: float(value) for name, value in CONST.findall(source)}


def _arrays(source: str) -> dict[str, list[float]]:
    return {name: [float(v.replace("(pm1r_real)", "")) for v in body.split(",")]
            for name, _n, body in ARRAY.findall(source)}


def test_count_ops_tells_binary_operators_from_unary_ones_casts_and_arrows() -> None:
    assert count_ops(["u = u_cmd < -U_MAX ? -U_MAX : u_cmd;"]) == OpCount(0, 0, 0, 0, 1)
    assert count_ops(["x0 = s->x[0] + LC0 * (y - s->x[1]);  /* a - b * c */"]) == OpCount(2, 1, 0, 0, 0)
    assert count_ops(["dy += W1[k] * yj;", "a = (pm1r_real)b / c - -d;"]) == OpCount(2, 1, 1, 0, 0)
    assert count_ops(["if (!(u != u_cmd && e * u_cmd > 0)) s->i = s->i + KI * e * TS;"]) == OpCount(1, 3, 0, 0, 2)
    assert count_ops(["y = sin(x) + fabs(z);"]) == OpCount(1, 0, 0, 2, 0)


@pytest.mark.parametrize("n_ext", [1, 2, 3])
@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_adrc_operations_are_the_observers_nonzero_terms(method: str, n_ext: int) -> None:
    n = 2 + n_ext
    ex = export_c(_scenario({"controller": "adrc", "n_ext": n_ext, "discretization": method}), "x")
    law_add, law_mul = 5, 3  # (r'' + kp (r - y) + kd (r' - x1) - x2) / b_hat: five +/-, three products
    if method == "zoh":  # innovation, Lc's n corrections; Phi upper triangular (n(n-1)/2 off the diagonal), Gamma's 2
        add, mul = 1 + n + law_add + n * (n - 1) // 2 + 2, n + law_mul + n * (n - 1) // 2 + 2
    else:  # innovation; Phi = I + T_s A (n - 1 off the diagonal), Gamma's 1, Lp's n
        add, mul = 1 + law_add + (n - 1) + 1 + n, law_mul + (n - 1) + 1 + n
    assert ex.ops == OpCount(add, mul, 0, 0, 2)
    assert ex.state_bytes == 8 * n and ex.state_bytes_float == 4 * n
    assert f"Per step: {ex.ops}" in ex.source and f"State: {8 * n} bytes (double), {4 * n} bytes (float)" in ex.source


@pytest.mark.parametrize("window", [3, 10, 41])
def test_mfc_and_pid_operations_and_state(window: int) -> None:
    # e = r - y; d_hat = ddy - alpha u(n-1); (r'' + kp e + kd (r' - y') - F) / alpha: 1 + 1 + 4 +/-, 1 + 3 *;
    # backward differences: y' one - and one *, y'' two +/- and two * (2 y1, 1 / T_s^2)
    diff = export_c(_scenario({"controller": "mfc", "derivative": "difference"}), "x")
    assert diff.ops == OpCount(1 + 3 + 1 + 4, 3 + 1 + 3, 0, 0, 2)
    assert (diff.state_bytes, diff.state_bytes_float) == (24, 12)  # y1, y2, u(n-1)
    alg = export_c(_scenario({"controller": "mfc", "derivative": "algebraic", "window": window}), "x")
    assert alg.ops == OpCount(1 + 2 * window + 1 + 4, 2 * window + 1 + 3, 0, 0, 2)
    # the window and u(n-1), then the ring's uint16_t index, padded to the reals' alignment
    assert alg.state_bytes == 8 * (window + 2) and alg.state_bytes_float == 4 * (window + 2)
    pid = export_c(_scenario({"controller": "pd", "derivative": "algebraic", "window": window, "ki": 3.0}), "x")
    # e; the y' window; (r'' + kp e + kd (r' - y') + I) / b_hat; anti-windup e u_cmd > 0, I + ki e T_s
    assert pid.ops == OpCount(1 + window + 4 + 1, window + 3 + 1 + 2, 0, 0, 2 + 2)
    pd = export_c(_scenario({"controller": "pd", "derivative": "difference"}, **{"plant.u_max": None}), "x")
    assert pd.ops == OpCount(1 + 1 + 3, 1 + 3, 0, 0, 0) and pd.state_bytes == 8  # no limit: no comparisons
    assert "u = u_cmd;" in pd.source and "U_MAX" not in pd.source and "integ" not in pd.source


@pytest.mark.parametrize("n_ext", [1, 3])
@pytest.mark.parametrize("method", ["euler", "zoh"])
def test_the_observers_constants_are_the_simulations_bits(method: str, n_ext: int) -> None:
    sc = _scenario({"controller": "adrc", "n_ext": n_ext, "discretization": method, "omega": 250.0,
                    "beta_hat": 0.7, "kp": 9.0, "kd": 5.5})
    consts = _consts(export_c(sc, "x").source)
    pack = Pack([(sc, "x")], [0], [-1])  # what the kernel reads
    n = 2 + n_ext
    for i in range(n):
        for j in range(n):
            phi = pack.PHI[0, i, j]
            assert consts.get(f"PHI{i}{j}", 1.0 if i == j else 0.0) == phi, (i, j)
        assert consts.get(f"GAM{i}", 0.0) == pack.GAM[0, i]
        assert consts.get(f"LP{i}", 0.0) == pack.LP[0, i]
        assert consts.get(f"LC{i}", 0.0) == pack.LC[0, i]
    assert consts["KP"] == pack.P[0, kn.P_KP] and consts["KD"] == pack.P[0, kn.P_KD]
    assert consts["INV_B"] == 1.0 / pack.P[0, kn.P_B] and consts["U_MAX"] == pack.P[0, kn.P_UMAX]


def test_the_estimators_weights_are_the_simulations_bits() -> None:
    sc = _scenario({"controller": "mfc", "derivative": "algebraic", "window": 17, "alpha_hat": 0.3})
    ex = export_c(sc, "x")
    pack = Pack([(sc, "x")], [0], [-1])
    arrays = _arrays(ex.source)
    assert arrays["W1"] == pack.W1[0, :17].tolist() and arrays["W2"] == pack.W2[0, :17].tolist()
    consts = _consts(export_c(_scenario({"controller": "mfc"}, ts=0.0007), "x").source)
    assert consts["INV_TS"] == 1.0 / 0.0007 and consts["INV_TS2"] == 1.0 / (0.0007 * 0.0007)


def test_no_allocation_no_libm_and_the_interfaces_names() -> None:
    for lane in ({"controller": "adrc", "n_ext": 3}, {"controller": "mfc", "derivative": "algebraic"},
                 {"controller": "pd", "ki": 1.0}):
        ex = export_c(_scenario(lane), "x")
        for word in ("malloc", "calloc", "realloc", "free(", "math.h", "static pm1r_real"):
            assert word not in ex.source + ex.header, word
        assert ex.ops.call == 0 and ex.ops.div == 0
        assert re.findall(r"#include <(\w+)\.h>", ex.header) == ["stddef", "stdint"]
        for decl in ("size_t pm1r_x_state_size(void);", "void pm1r_x_init(void *state);",
                     "double pm1r_x_step(void *state, double y, double r, double dr, double ddr);"):
            assert decl in ex.header
        assert set(ex.files()) == {"pm1r_x.h", "pm1r_x.c", "check.c"}


def test_lane_names_become_c_identifiers() -> None:
    assert c_identifier("adrc") == "pm1r_adrc"
    assert c_identifier("adrc-fast2") == "pm1r_adrc_fast2"
    ex = export_c(preset("C3", overrides={"lanes.my-lane": {"controller": "pd"}}), "my-lane")
    assert ex.ident == "pm1r_my_lane" and "pm1r_my_lane_step(" in ex.header and "my-lane" not in ex.files()


@pytest.mark.parametrize("controller", ["mfc", "pd"])
def test_the_exact_estimator_and_unknown_lanes_are_refused(controller: str) -> None:
    sc = _scenario({"controller": controller, "derivative": "exact"})
    with pytest.raises(ScenarioError, match=r"lanes\.x\.derivative = 'exact': .*true derivatives.*'difference'"):
        export_c(sc, "x")
    with pytest.raises(ScenarioError, match=r"--lane = 'nope': not a lane .*its lanes: x"):
        export_c(sc, "nope")


def test_golden_csv_holds_what_the_controller_saw_and_gave() -> None:
    sc = preset("C2", overrides={"duration": 0.02, "measurement.noise_std": 1e-3, "measurement.quantization": 1e-3})
    result = simulate(sc)
    lines = golden_csv(result, "mfc").splitlines()
    assert lines[0] == "k,t,y,r,dr,ddr,u" and len(lines) == 1 + sc.n_samples
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    s = result.lanes["mfc"].signals
    assert s is not None
    assert rows[:, 0].tolist() == list(range(sc.n_samples))
    for col, key in enumerate(("t", "y", "q_ref", "dq_ref", "ddq_ref", "u"), start=1):
        assert rows[:, col].tolist() == s[key].tolist(), key  # 17 digits: the same floats
    # y is the measured angle: the output disturbance (10 rad in C2), noise and quantisation in it, not q
    assert np.all(np.abs(rows[:, 2] - (s["q"] + 10.0)) <= 0.5e-3 + 5e-3)
    assert not np.array_equal(rows[:, 2], s["q"])


@pytest.mark.parametrize("n_ext", [1, 2, 3])
def test_the_controllers_integrators_behind_the_documented_drift(n_ext: int) -> None:
    """docs/export.md: the ESO and the law, from y to u, have n_ext poles at z = 1 with the euler observer and one
    with zoh (the others inside the unit circle): why rounding differences drift rather than fade."""
    from sim_core.controllers.adrc import discretize

    n = 2 + n_ext
    k = np.zeros(n)
    k[1], k[2] = 3.0, 1.0  # u = (... - kd x1 - x2) / b_hat, b_hat = 1
    c = np.zeros(n)
    c[0] = 1.0
    at_one = {}
    for method in ("euler", "zoh"):
        e = discretize(300.0, 1.0, n, 1e-3, method)
        m = (e.Phi - np.outer(e.Gamma, k) - np.outer(e.Lp, c)) @ (np.eye(n) - np.outer(e.Lc, c))
        ev = np.linalg.eigvals(m)
        at_one[method] = int(np.sum(np.abs(ev - 1.0) < 1e-4))
        assert np.all(np.abs(ev[np.abs(ev - 1.0) >= 1e-4]) < 1.0)
    assert at_one == {"euler": n_ext, "zoh": 1}
