"""The C export, measured: each controller's state and operations per step, and how far the compiled C is from the
simulation (double and float builds) over the paper's cases and a motor preset.

    python benchmarks/bench_export.py [--duration 10] [--json out.json]

Every variant is exported (``sim_core.export_c``), compiled with the system's ``cc -std=c99 -O2`` and replayed
through its ``check.c``; the table gives the largest |u - u_sim| over C1, C2, C3 and C3-motor, and the time of
one step of the double build on this host (a C loop of 2e6 steps on a ramp, timed with clock_gettime: a host
figure, not a microcontroller's). The figures go in docs/export.md.

Not a test: nothing here asserts. pytest does not collect it (testpaths = tests).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import sim_core
from sim_core.export_c import export_c, golden_csv

VARIANTS: dict[str, dict[str, Any]] = {
    "ADRC euler, n_ext 1 (the paper's)": {"controller": "adrc", "discretization": "euler", "n_ext": 1},
    "ADRC euler, n_ext 2": {"controller": "adrc", "discretization": "euler", "n_ext": 2},
    "ADRC euler, n_ext 3, omega 100": {"controller": "adrc", "discretization": "euler", "n_ext": 3, "omega": 100.0},
    "ADRC euler, n_ext 3, omega 300": {"controller": "adrc", "discretization": "euler", "n_ext": 3},
    "ADRC zoh, n_ext 1": {"controller": "adrc", "discretization": "zoh", "n_ext": 1},
    "ADRC zoh, n_ext 2": {"controller": "adrc", "discretization": "zoh", "n_ext": 2},
    "ADRC zoh, n_ext 3": {"controller": "adrc", "discretization": "zoh", "n_ext": 3},
    "MFC difference (the paper's)": {"controller": "mfc", "derivative": "difference"},
    "MFC algebraic, window 10": {"controller": "mfc", "derivative": "algebraic", "window": 10},
    "MFC algebraic, window 40": {"controller": "mfc", "derivative": "algebraic", "window": 40},
    "PD difference": {"controller": "pd", "derivative": "difference"},
    "PID algebraic, window 10": {"controller": "pd", "derivative": "algebraic", "window": 10, "ki": 20.0},
}
FAMILIES = ["C1", "C2", "C3", "C3-motor"]

TIMER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "%(h)s"
int main(void)
{
    static %(ident)s_state s;
    struct timespec a, b;
    double u = 0.0, t;
    long i, n = 2000000;
    %(ident)s_init(&s);
    clock_gettime(CLOCK_MONOTONIC, &a);
    for (i = 0; i < n; ++i) {
        t = 1e-3 * (double)(i %% 1000);
        u += %(ident)s_step(&s, 0.5 * t, t, 1.0, 0.0);
    }
    clock_gettime(CLOCK_MONOTONIC, &b);
    printf("%%.3f %%g\n", ((b.tv_sec - a.tv_sec) * 1e9 + (b.tv_nsec - a.tv_nsec)) / n, u);
    return 0;
}
"""


def _cc(args: list[str]) -> None:
    subprocess.run([shutil.which("cc") or "cc", "-std=c99", "-O2", *args, "-lm"], check=True)


def measure(duration: float, root: Path) -> list[dict[str, Any]]:
    rows = []
    for title, lane in VARIANTS.items():
        row: dict[str, Any] = {"variant": title, "double": 0.0, "float": 0.0}
        for family in FAMILIES:
            sc = sim_core.preset(family, overrides={"duration": duration, "lanes": {"x": lane}})
            ex = export_c(sc, "x")
            d = root / re.sub(r"\W", "_", title) / family
            d.mkdir(parents=True)
            for name, text in ex.files().items():
                (d / name).write_text(text)
            (d / "golden.csv").write_text(golden_csv(sim_core.simulate(sc), "x"))
            for real in ("double", "float"):
                _cc([f"-DPM1R_REAL={real}", "-o", str(d / real), str(d / "check.c"), str(d / "pm1r_x.c")])
                out = subprocess.run([str(d / real), str(d / "golden.csv"), "0"], capture_output=True, text=True)
                row[real] = max(row[real], float(out.stdout.split("= ")[1].split(" V")[0]))
        (d / "timer.c").write_text(TIMER % {"h": "pm1r_x.h", "ident": "pm1r_x"})
        _cc(["-o", str(d / "timer"), str(d / "timer.c"), str(d / "pm1r_x.c")])
        row["ns_per_step"] = float(subprocess.run([str(d / "timer")], capture_output=True, text=True).stdout.split()[0])
        row.update(summary=ex.summary, state_double=ex.state_bytes, state_float=ex.state_bytes_float,
                   add=ex.ops.add, mul=ex.ops.mul, div=ex.ops.div, call=ex.ops.call, cmp=ex.ops.cmp)
        rows.append(row)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of each case (default 10)")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="pm1r-export-") as tmp:
        rows = measure(args.duration, Path(tmp))
    cc = subprocess.run([shutil.which("cc") or "cc", "--version"], capture_output=True, text=True).stdout
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"{cc.splitlines()[0] if cc else 'cc ?'}, load average {os.getloadavg()[0]:.2f}; "
          f"{args.duration:g} s of each of {', '.join(FAMILIES)}")
    print("| lane | state double / float [bytes] | + - | * | / | calls | comparisons | max dU double [V] "
          "| max dU float [V] | ns per step (host, double) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['variant']} | {r['state_double']} / {r['state_float']} | {r['add']} | {r['mul']} | {r['div']} "
              f"| {r['call']} | {r['cmp']} | {r['double']:.2g} | {r['float']:.2g} | {r['ns_per_step']:.1f} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
