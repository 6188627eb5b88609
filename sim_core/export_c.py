"""A lane's controller as C99 code for a microcontroller: the same law, sample by sample, as the simulation.

``export_c(scenario, lane)`` gives the texts of ``pm1r_L.h``, ``pm1r_L.c`` and ``check.c`` (a host program that
replays ``golden.csv``, which ``golden_csv(result, lane)`` gives), the state's size and the operations of one
step. Nothing here writes a file: ``pm1r export c`` does.

The C step computes what the readable model does (``controllers.adrc.ADRCController.step``, the MFC and PD laws
of ``readable.simulate_readable``), in its order, with the kernel's reciprocals (``1 / b_hat``, ``1 / T_s``,
``1 / T_s^2`` as constants, multiplied rather than divided: what a microcontroller does fast). The gains, the
discretised observer (``adrc.discretize``) and the algebraic estimator's weights (``derivative.algebraic_weights``)
are the simulation's own floats, printed with 17 significant digits (they read back to the same bits).
The compiled kernel sums some terms in another order and may fuse multiply-adds (``_trig.FAST``), so the
double build equals the simulation to rounding, not bit for bit: within 1e-9 V is what is promised and tested.

What the controller reads is the measured y (sensor offset, noise and quantisation are the plant's side) and the
reference r, r', r''. The exact derivative estimator reads the plant's true state, which no microcontroller has:
it is refused.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .controllers import ADRC, MFC, PD
from .controllers.adrc import discretize
from .controllers.derivative import algebraic_weights
from .exceptions import ScenarioError
from .results import Result
from .scenario import Scenario

_TOKEN = re.compile(r"\s*(\d+\.?\d*(?:[eE][-+]?\d+)?|[A-Za-z_]\w*|->|\+\+|--|\+=|-=|\*=|/=|==|!=|<=|>=|&&|\|\||\S)")
_KEYWORDS = {"if", "for", "while", "return", "sizeof", "pm1r_real", "double", "unsigned"}


@dataclass(frozen=True)
class OpCount:
    """Floating-point operations of one step (the worst case: every branch taken); the ring index's integer
    bookkeeping is not counted."""

    add: int  # additions and subtractions
    mul: int  # multiplications
    div: int  # divisions
    call: int  # function calls (libm or other)
    cmp: int  # comparisons (saturation, anti-windup)

    @property
    def arithmetic(self) -> int:
        """+ - * / and calls."""
        return self.add + self.mul + self.div + self.call

    def __str__(self) -> str:
        return (f"{self.add} +/-, {self.mul} *, {self.div} /, {self.call} calls, {self.cmp} comparisons "
                f"({self.arithmetic} arithmetic operations)")


@dataclass(frozen=True)
class CExport:
    """One lane as C: the files' texts, what it is, its state's size and its operations per step."""

    lane: str  # the lane's name in the scenario
    ident: str  # the C prefix, pm1r_<lane as an identifier>
    summary: str  # the controller in words, e.g. "ADRC, zoh ESO, n_ext = 2"
    ts: float  # the sampling time the step must be called at [s]
    u_max: float | None  # the voltage limit [V], None: no saturation
    state_bytes: int  # sizeof the state in the double build (reals 8-byte aligned)
    state_bytes_float: int  # and in the float build (4-byte aligned)
    ops: OpCount
    header: str
    source: str
    check: str

    def files(self) -> dict[str, str]:
        """The file names and their texts (``golden.csv`` comes from ``golden_csv``)."""
        return {f"{self.ident}.h": self.header, f"{self.ident}.c": self.source, "check.c": self.check}


def c_identifier(lane: str) -> str:
    """The lane's name as the C prefix ``pm1r_<name>``: every character that C does not allow becomes ``_``."""
    return "pm1r_" + re.sub(r"\W", "_", lane, flags=re.ASCII)


def c_number(x: float) -> str:
    """A C floating constant that reads back to the float ``x`` (17 significant digits)."""
    text = format(float(x), ".17g")
    return text if any(c in text for c in ".en") else text + ".0"


def count_ops(lines: list[str]) -> OpCount:
    """The floating-point operations written in ``lines`` of C (binary + - * /, compound assignments, calls,
    comparisons); a unary minus, a cast and an index are no operation."""
    add = mul = div = call = cmp = 0
    for line in lines:
        tokens = _TOKEN.findall(line.split("/*")[0])
        for i, tok in enumerate(tokens):
            prev = tokens[i - 1] if i else ""
            operand_before = bool(re.match(r"[\w.)\]]", prev[-1:])) and prev not in _KEYWORDS
            if tok in ("+", "-") and operand_before or tok in ("+=", "-="):
                add += 1
            elif tok == "*" and operand_before or tok == "*=":
                mul += 1
            elif tok == "/" and operand_before or tok == "/=":
                div += 1
            elif tok in ("<", ">", "<=", ">=", "==", "!="):
                cmp += 1
            elif tok == "(" and re.match(r"[A-Za-z_]", prev) and prev not in _KEYWORDS:
                call += 1
    return OpCount(add, mul, div, call, cmp)


def _saturate(u_max: float | None) -> list[str]:
    if u_max is None:
        return ["u = u_cmd;"]
    return ["u = u_cmd < -U_MAX ? -U_MAX : u_cmd;  /* min(max(u_cmd, -u_max), u_max) */",
            "u = u > U_MAX ? U_MAX : u;"]


@dataclass
class _Law:
    """What one controller's C needs: its constants, its state's members, its init and its step."""

    summary: str
    consts: list[tuple[str, float]]
    arrays: list[tuple[str, np.ndarray]]
    members: list[str]  # struct members, the reals first
    reals: int  # reals in the state
    has_pos: bool  # a uint16_t ring index after them
    init: list[str]
    locals: list[str]  # the step's local reals
    step: list[str]  # counted lines
    loop: list[str]  # counted lines run `loop_n` times
    loop_n: int
    tail: list[str]  # counted lines after the loop


def _adrc(lane: ADRC, ts: float, u_max: float | None) -> _Law:
    n = lane.order
    eso = discretize(lane.omega, lane.beta_hat, n, ts, lane.discretization)
    consts: list[tuple[str, float]] = [("KP", lane.kp), ("KD", lane.kd), ("INV_B", 1.0 / lane.beta_hat)]
    step = ["innov = y - s->x[0];"]
    if lane.discretization == "zoh":  # correct with y(n) first: x(n) = xbar(n) + Lc (y(n) - xbar_1(n))
        for i in range(n):
            consts.append((f"LC{i}", float(eso.Lc[i])))
            step.append(f"x{i} = s->x[{i}] + LC{i} * innov;")
    else:
        step += [f"x{i} = s->x[{i}];" for i in range(n)]
    step += ["/* eqs. (9), (19): u = (r'' + kp (r - y) + kd (r' - x1) - x2) / b_hat, x1 = y', x2 = D */",
             "u_cmd = (ddr + KP * (r - y) + KD * (dr - x1) - x2) * INV_B;", *_saturate(u_max),
             "/* predict: x(n+1) = Phi x(n) + Gamma u(n) + Lp (y(n) - x0(n)) */"]
    for i in range(n):
        terms = [f"x{j}" if eso.Phi[i, j] == 1.0 else f"PHI{i}{j} * x{j}" for j in range(n) if eso.Phi[i, j] != 0.0]
        consts += [(f"PHI{i}{j}", float(eso.Phi[i, j])) for j in range(n) if eso.Phi[i, j] not in (0.0, 1.0)]
        if eso.Gamma[i] != 0.0:
            terms.append(f"GAM{i} * u")
            consts.append((f"GAM{i}", float(eso.Gamma[i])))
        if eso.Lp[i] != 0.0:
            terms.append(f"LP{i} * innov")
            consts.append((f"LP{i}", float(eso.Lp[i])))
        step.append(f"s->x[{i}] = {' + '.join(terms)};")
    return _Law(f"ADRC, {lane.discretization} ESO, n_ext = {lane.n_ext} ({n} observer states)", consts, [],
                [f"pm1r_real x[{n}];  /* the ESO's prediction xbar(n): y, y', D, D', D'' */"], n, False,
                [f"for (i = 0; i < {n}; ++i) s->x[i] = 0;"], ["innov", "u_cmd", "u", *(f"x{i}" for i in range(n))],
                step, [], 0, [])


def _estimator(name: str, lane: MFC | PD, ts: float, second: bool) -> _Law:
    """The estimate of y' (and y'' if ``second``) as the start of a law: its constants, state and step."""
    if lane.derivative == "exact":
        raise ScenarioError(
            f"lanes.{name}.derivative = 'exact': the exact estimator reads the plant's true derivatives, which a "
            "microcontroller does not have; allowed for export: 'difference', 'algebraic'")
    if lane.derivative == "difference":
        consts = [("INV_TS", 1.0 / ts)] + ([("INV_TS2", 1.0 / (ts * ts))] if second else [])
        members = ["pm1r_real y1;  /* y(n-1) */"] + (["pm1r_real y2;  /* y(n-2) */"] if second else [])
        step = ["dy = (y - s->y1) * INV_TS;  /* backward differences */"]
        if second:
            step.append("ddy = (y - 2 * s->y1 + s->y2) * INV_TS2;")
        init = ["s->y1 = 0;"] + (["s->y2 = 0;"] if second else [])
        return _Law("", consts, [], members, len(members), False, init, [], step, [], 0, [])
    w = lane.window
    w1, w2 = algebraic_weights(w, ts)
    arrays = [("W1", w1)] + ([("W2", w2)] if second else [])
    loop = ["yj = s->h[j];", "dy += W1[k] * yj;"] + (["ddy += W2[k] * yj;"] if second else [])
    return _Law("", [], arrays, [f"pm1r_real h[{w}];  /* y over the window, a ring */"], w, True,
                [f"for (i = 0; i < {w}; ++i) s->h[i] = 0;", "s->pos = 0;"], ["yj"],
                ["s->h[s->pos] = y;", "dy = 0;"] + (["ddy = 0;"] if second else []), loop, w, [])


def _mfc(name: str, lane: MFC, ts: float, u_max: float | None) -> _Law:
    law = _estimator(name, lane, ts, True)
    law.consts[:0] = [("KP", lane.kp), ("KD", lane.kd), ("ALPHA", lane.alpha_hat), ("INV_B", 1.0 / lane.alpha_hat)]
    law.tail += ["d_hat = ddy - ALPHA * s->u_prev;  /* eq. (24): F(n) = y''(n) - alpha_hat u(n-1) */",
                 "/* eq. (17): u = (r'' + kp e + kd (r' - y') - F) / alpha_hat */",
                 "u_cmd = (ddr + KP * e + KD * (dr - dy) - d_hat) * INV_B;", *_saturate(u_max), "s->u_prev = u;"]
    if lane.derivative == "difference":
        law.tail += ["s->y2 = s->y1;", "s->y1 = y;"]
    law.members.append("pm1r_real u_prev;  /* u(n-1) [V] */")
    law.reals += 1
    law.init.append("s->u_prev = 0;")
    law.locals[:0] = ["e", "dy", "ddy", "d_hat", "u_cmd", "u"]
    law.step.insert(0, "e = r - y;")
    what = "backward differences" if lane.derivative == "difference" else f"algebraic, window {lane.window}"
    law.summary = f"MFC, {what}"
    return law


def _pd(name: str, lane: PD, ts: float, u_max: float | None) -> _Law:
    law = _estimator(name, lane, ts, False)
    law.consts[:0] = [("KP", lane.kp), ("KD", lane.kd), ("INV_B", 1.0 / lane.b_hat)]
    integral = lane.ki > 0.0
    law.tail += ["/* u = (r'' + kp e + kd (r' - y') + I) / b_hat */",
                 "u_cmd = (ddr + KP * e + KD * (dr - dy)" + (" + s->integ" if integral else "") + ") * INV_B;",
                 *_saturate(u_max)]
    if integral:
        law.consts += [("KI", lane.ki), ("TS", ts)]
        law.members.append("pm1r_real integ;  /* k_i times the integrated error */")
        law.init.append("s->integ = 0;")
        law.reals += 1
        if u_max is None:
            law.tail.append("s->integ = s->integ + KI * e * TS;")
        else:  # conditional integration: frozen while the limit cuts u and e pushes further
            law.tail.append("if (!(u != u_cmd && e * u_cmd > 0)) s->integ = s->integ + KI * e * TS;")
    if lane.derivative == "difference":
        law.tail.append("s->y1 = y;")
    law.locals[:0] = ["e", "dy", "u_cmd", "u"]
    law.step.insert(0, "e = r - y;")
    what = "backward difference" if lane.derivative == "difference" else f"algebraic, window {lane.window}"
    law.summary = ("PID" if integral else "PD") + f", {what}" + (
        ", conditional integration" if integral and u_max is not None else "")
    return law


def _state_bytes(reals: int, has_pos: bool, size: int) -> int:
    """sizeof the state struct: the reals, a uint16_t, padded to the reals' alignment (their size)."""
    raw = reals * size + (2 if has_pos else 0)
    return -(-raw // size) * size


def export_c(scenario: Scenario, lane: str) -> CExport:
    """The lane ``lane`` of ``scenario`` as C99: header, source and check program; ScenarioError for an unknown
    lane or one a microcontroller cannot run (the exact derivative estimator)."""
    if lane not in scenario.lanes:
        raise ScenarioError(f"--lane = {lane!r}: not a lane of scenario {scenario.name!r}; "
                            f"its lanes: {', '.join(scenario.lanes)}")
    cfg = scenario.lanes[lane]
    u_max = scenario.plant.u_max
    law = _adrc(cfg, scenario.ts, u_max) if isinstance(cfg, ADRC) else \
        _mfc(lane, cfg, scenario.ts, u_max) if isinstance(cfg, MFC) else _pd(lane, cfg, scenario.ts, u_max)
    if u_max is not None:
        law.consts.append(("U_MAX", u_max))
    ident = c_identifier(lane)
    loop_ops = count_ops(law.loop)
    ops = count_ops(law.step + law.tail)
    ops = OpCount(*(a + law.loop_n * b for a, b in zip(
        (ops.add, ops.mul, ops.div, ops.call, ops.cmp),
        (loop_ops.add, loop_ops.mul, loop_ops.div, loop_ops.call, loop_ops.cmp), strict=True)))
    size, size_f = _state_bytes(law.reals, law.has_pos, 8), _state_bytes(law.reals, law.has_pos, 4)
    header = _header(ident, law, scenario, lane, u_max)
    source = _source(ident, law, scenario, lane, ops, size, size_f)
    return CExport(lane, ident, law.summary, scenario.ts, u_max, size, size_f, ops, header, source,
                   _check(ident))


def _header(ident: str, law: _Law, sc: Scenario, lane: str, u_max: float | None) -> str:
    guard = ident.upper() + "_H"
    members = "\n".join(f"    {m}" for m in law.members + (["uint16_t pos;  /* the ring's slot for y(n) */"]
                                                           if law.has_pos else []))
    limit = f"#define {ident.upper()}_U_MAX {c_number(u_max)}  /* the voltage limit [V] */\n" if u_max is not None \
        else ""
    return f"""\
/* {ident}: lane "{lane}" of pm1r scenario "{sc.name}" as C99 ({law.summary}).
 * Generated by pm1r export c. Call {ident}_init once, then {ident}_step every {c_number(sc.ts)} s with the
 * measured angle y [rad] and the reference r [rad], r' [rad/s], r'' [rad/s^2]; it returns the voltage [V] to
 * apply over the next sample. Build with -DPM1R_REAL=float for single precision. */
#ifndef {guard}
#define {guard}

#include <stddef.h>
#include <stdint.h>

#ifndef PM1R_REAL
#define PM1R_REAL double
#endif
#ifndef PM1R_REAL_DEFINED
#define PM1R_REAL_DEFINED
typedef PM1R_REAL pm1r_real;
#endif

#define {ident.upper()}_TS {c_number(sc.ts)}  /* the sampling time T_s [s] */
{limit}
typedef struct {{
{members}
}} {ident}_state;

#ifdef __cplusplus
extern "C" {{
#endif
size_t {ident}_state_size(void);
void {ident}_init(void *state);
double {ident}_step(void *state, double y, double r, double dr, double ddr);
#ifdef __cplusplus
}}
#endif

#endif
"""


def _source(ident: str, law: _Law, sc: Scenario, lane: str, ops: OpCount, size: int, size_f: int) -> str:
    consts = "\n".join(f"static const pm1r_real {name} = (pm1r_real){c_number(v)};" for name, v in law.consts)
    arrays = "\n".join(
        f"static const pm1r_real {name}[{len(a)}] = {{\n    " + ",\n    ".join(
            ", ".join(f"(pm1r_real){c_number(v)}" for v in a[i:i + 3]) for i in range(0, len(a), 3)) + "\n};"
        for name, a in law.arrays)
    body = [f"    {line}" for line in law.step]
    if law.loop:
        w = law.loop_n
        body += ["    {", "        unsigned j = s->pos, k;", f"        for (k = 0; k < {w}u; ++k) {{  "
                 "/* oldest sample first */", f"            if (++j == {w}u) j = 0;",
                 *(f"            {line}" for line in law.loop), "        }",
                 f"        s->pos = (uint16_t)(j + 1 == {w}u ? 0 : j + 1);  /* j is pos again: the next slot */",
                 "    }"]
    body += [f"    {line}" for line in law.tail]
    init = "\n".join(f"    {line}" for line in law.init)
    needs_i = any("for (i" in line for line in law.init)
    return f"""\
/* {ident}: lane "{lane}" of pm1r scenario "{sc.name}": {law.summary}.
 * T_s = {c_number(sc.ts)} s. State: {size} bytes (double), {size_f} bytes (float).
 * Per step: {ops}.
 * Generated by pm1r export c from the simulation's own gains; the simulation's voltage for the same inputs
 * is in golden.csv (check.c replays it). */
#include "{ident}.h"

{consts}
{arrays}

size_t {ident}_state_size(void)
{{
    return sizeof({ident}_state);
}}

void {ident}_init(void *state)
{{
    {ident}_state *s = ({ident}_state *)state;
{"    unsigned i;" + chr(10) if needs_i else ""}{init}
}}

double {ident}_step(void *state, double y_in, double r_in, double dr_in, double ddr_in)
{{
    {ident}_state *s = ({ident}_state *)state;
    const pm1r_real y = (pm1r_real)y_in, r = (pm1r_real)r_in, dr = (pm1r_real)dr_in, ddr = (pm1r_real)ddr_in;
    pm1r_real {", ".join(law.locals)};
{chr(10).join(body)}
    return (double)u;
}}
"""


def _check(ident: str) -> str:
    return f"""\
/* Replays golden.csv (k,t,y,r,dr,ddr,u: pm1r's simulation of the lane) through {ident}_step and prints the
 * largest |u - u_golden|. Usage: check golden.csv TOLERANCE_V; exit 0 within it, 1 above, 2 on a bad file.
 * Build: cc -std=c99 -O2 -o check check.c {ident}.c   (add -DPM1R_REAL=float for the float build) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "{ident}.h"

int main(int argc, char **argv)
{{
    static {ident}_state state;
    FILE *f;
    char line[512];
    long k, n = 0, worst_k = -1;
    double t, y, r, dr, ddr, u, tol, worst = 0.0;
    if (argc != 3) {{
        fprintf(stderr, "usage: %s golden.csv TOLERANCE_V\\n", argv[0]);
        return 2;
    }}
    tol = strtod(argv[2], NULL);
    f = fopen(argv[1], "r");
    if (f == NULL || fgets(line, sizeof line, f) == NULL) {{
        fprintf(stderr, "cannot read %s\\n", argv[1]);
        return 2;
    }}
    {ident}_init(&state);
    while (fgets(line, sizeof line, f) != NULL) {{
        double d;
        if (sscanf(line, "%ld,%lf,%lf,%lf,%lf,%lf,%lf", &k, &t, &y, &r, &dr, &ddr, &u) != 7 || k != n) {{
            fprintf(stderr, "%s: bad row %ld: %s", argv[1], n + 1, line);
            return 2;
        }}
        d = fabs({ident}_step(&state, y, r, dr, ddr) - u);
        if (!(d <= worst)) {{  /* a NaN is the worst */
            worst = d;
            worst_k = k;
        }}
        ++n;
    }}
    fclose(f);
    printf("%ld samples, max |u - u_golden| = %.3g V at k = %ld (tolerance %.3g V)\\n", n, worst, worst_k, tol);
    return worst <= tol ? 0 : 1;
}}
"""


def golden_csv(result: Result, lane: str) -> str:
    """``golden.csv`` of ``lane``: k, t [s], y [rad] (the measured angle the controller saw), r [rad], dr [rad/s],
    ddr [rad/s^2], u [V] (the saturated voltage), each with 17 significant digits."""
    res = result.lanes[lane]
    if not res.success or res.signals is None:
        raise ScenarioError(f"--lane = {lane!r}: the lane {res.message or 'kept no signals'}; a golden run must "
                            "complete")
    s = res.signals
    cols = [s["t"], s["y"], s["q_ref"], s["dq_ref"], s["ddq_ref"], s["u"]]
    rows = ["k,t,y,r,dr,ddr,u"]
    for k, values in enumerate(zip(*(c.tolist() for c in cols), strict=True)):
        rows.append(f"{k}," + ",".join(format(v, ".17g") for v in values))
    return "\n".join(rows) + "\n"


__all__ = ["CExport", "OpCount", "c_identifier", "c_number", "count_ops", "export_c", "golden_csv"]
