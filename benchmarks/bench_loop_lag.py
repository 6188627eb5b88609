"""Loop lag under a hostile client, for a set time: the harness of ``tests/server/test_loop_lag.py`` (a real
``pm1r serve`` with a shared server's limits, a probe process asking ``GET /api/health`` every 10 ms) while the
hostile traffic goes round and round (the careless requests, the extreme values, every operation of the
schema through schemathesis) until the time is up. It prints the machine's load average at the start and at the
end, then the probe's figures: the raw answers' p50, p99 and maximum (idle and under the hostile traffic), the
answers' own time (less the waits of the server's threads and of the probe for a core, from schedstat) p99 and
maximum, the request each maximum came with, and the server's peak resident memory above idle.

    python benchmarks/bench_loop_lag.py                  # 120 s of hostile traffic
    python benchmarks/bench_loop_lag.py --seconds 600

On an idle machine the waits are nil and the raw maximum is the figure to report; on a shared one the raw
figures are mostly the load (compare the idle window's).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# the project first: tests/sim_core (a folder of tests) would otherwise be imported as a namespace package sim_core
sys.path[:0] = [str(Path(__file__).resolve().parent.parent)]
sys.path.append(str(Path(__file__).resolve().parent.parent / "tests"))
import schemathesis  # noqa: E402
from lag_harness import (  # noqa: E402
    extreme_values,
    fuzz_every_operation,
    memory_kib,
    restore,
    start,
    stop,
    the_careless_requests,
    wait_for_sweeps,
)

from server.config import Settings  # noqa: E402
from server.main import create_app  # noqa: E402


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f} (1, 5, 15 min; {os.cpu_count()} cores)"


def ms(x: float) -> str:
    return f"{x * 1e3:.0f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=120.0, help="of hostile traffic")
    parser.add_argument("--idle", type=float, default=5.0, help="seconds of the idle windows before and after")
    parser.add_argument("--examples", type=int, default=3, help="schemathesis cases per operation and mode")
    parser.add_argument("--duration", type=float, default=30.0,
                        help="of the finished run whose signals are exported [s] (30: the longest allowed)")
    args = parser.parse_args()
    print(f"load average at start: {load()}", flush=True)
    schema = schemathesis.openapi.from_dict(create_app(Settings(data_dir=Path("unused"))).openapi())
    h = start(Path(tempfile.mkdtemp(prefix="pm1r-lag-")), args.duration)
    try:
        time.sleep(args.idle)
        end = time.monotonic() + args.seconds
        rounds = 0
        while time.monotonic() < end:
            the_careless_requests(h, repeat=1)
            extreme_values(h)
            fuzz_every_operation(h, schema, args.examples, max(1.0, end - time.monotonic()))
            rounds += 1
            wait_for_sweeps(h)
            restore(h, args.duration)
        h.probe.phase = "idle"
        time.sleep(args.idle)
        h.probe.stop()
        got = h.probe.answers()
        peak = memory_kib(h.pid, "VmHWM") - h.idle_kib
    finally:
        stop(h)
    idle, busy = got.phases == "idle", got.phases != "idle"
    print(f"{rounds} rounds of hostile traffic in {args.seconds:.0f} s, {h.sent} requests; the probe answered "
          f"{busy.sum()} times meanwhile, {idle.sum()} idle ({len(got.bad)} not 200)")
    for label, mask in (("idle", idle), ("hostile", busy)):
        took, own = got.took[mask], got.own[mask]
        p50, p99 = np.quantile(took, [0.5, 0.99])
        print(f"{label:8s} raw p50 {ms(p50)}, p99 {ms(p99)}, max {ms(took.max())}; "
              f"own p99 {ms(float(np.quantile(own, 0.99)))}, max {ms(own.max())}")
    for name, values in (("raw", got.took), ("own", got.own)):
        worst = int(np.argmax(np.where(busy, values, -1.0)))
        print(f"the {name} maximum came with: {got.phases[worst]}")
    print(f"peak resident memory {peak / 1024:.0f} MB above idle ({h.idle_kib / 1024:.0f} MB)")
    print(f"load average at end: {load()}")


if __name__ == "__main__":
    main()
