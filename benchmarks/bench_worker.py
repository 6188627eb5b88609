"""CPU of one live worker process over a live job, and the cost of one chunk message through a pipe.

    python benchmarks/bench_worker.py [--duration 30] [--rate 1] [--repeat 2]

A worker (``server.workers.process.worker_main``, spawn start method) runs a live C3 job of ``--duration``
simulated seconds at ``--rate`` times real time without a recording, its ``Samples`` read here as the server's
reader thread reads them. Printed: the worker's user + system CPU seconds from its ``Start`` to its ``Ended``
(psutil; the start-up and the kernels' loading are not counted) as a share of one core, the chunks it sent,
and the pickle ``dumps`` and ``loads`` times of one chunk message (one frame of samples of C3's lanes), the cost
the protocol adds per chunk. The load average is printed: the machine may be shared. Not a test.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import pickle
import time
import timeit

import psutil

import sim_core
from server.config import Settings
from server.workers.job import lane_report
from server.workers.process import worker_main
from server.workers.protocol import Ended, Exit, Ready, Samples, Start


def live_job(duration: float, rate: float) -> tuple[float, float, int]:
    """(worker CPU seconds, wall seconds, chunks) of one live job in a fresh worker."""
    ctx = mp.get_context("spawn")
    cmd_r, cmd_w = ctx.Pipe(duplex=False)
    out_r, out_w = ctx.Pipe(duplex=False)
    process = ctx.Process(target=worker_main, args=(cmd_r, out_w), daemon=True)
    process.start()
    cmd_r.close()
    out_w.close()
    while not isinstance(out_r.recv(), Ready):
        pass
    proc = psutil.Process(process.pid)
    cpu0, wall0 = sum(proc.cpu_times()[:2]), time.monotonic()
    scenario = sim_core.preset("C3", overrides={"duration": duration})
    cmd_w.send(Start("0123456789abcdef", scenario, Settings().limits, "live", realtime_factor=rate))
    chunks = 0
    while True:
        report = out_r.recv()
        if isinstance(report, Samples):
            chunks += 1
        elif isinstance(report, Ended):
            break
    cpu1, wall1 = sum(proc.cpu_times()[:2]), time.monotonic()
    cmd_w.send(Exit())
    process.join(10)
    return cpu1 - cpu0, wall1 - wall0, chunks


def message_cost() -> tuple[int, float, float]:
    """(bytes, microseconds of dumps, of loads) of one frame's chunk message of C3: best of 30 rounds of 2,000."""
    run = sim_core.Run(sim_core.preset("C3"), keep=False)
    chunk = run.advance(33)  # one frame of samples at T_s = 1 ms, 30 frames a second, real time
    assert chunk.block is not None
    msg = Samples("0123456789abcdef", chunk.k0, len(chunk.t), chunk.block, run.t, lane_report(run))
    data = pickle.dumps(msg, pickle.HIGHEST_PROTOCOL)
    n = 2_000
    dumps = min(timeit.repeat(lambda: pickle.dumps(msg, pickle.HIGHEST_PROTOCOL), number=n, repeat=30))
    loads = min(timeit.repeat(lambda: pickle.loads(data), number=n, repeat=30))
    return len(data), 1e6 * dumps / n, 1e6 * loads / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=30.0, help="simulated seconds of the job (default 30)")
    ap.add_argument("--rate", type=float, default=1.0, help="realtime_factor of the job (default 1)")
    ap.add_argument("--repeat", type=int, default=2, help="jobs, each in a fresh worker (default 2)")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores")
    size, dumps_us, loads_us = message_cost()
    print(f"one chunk message: {size} bytes, pickle dumps {dumps_us:.1f} us, loads {loads_us:.1f} us (best of 30)")
    for _ in range(args.repeat):
        cpu, wall, chunks = live_job(args.duration, args.rate)
        print(f"live job: {chunks} chunks, worker CPU {cpu:.3f} s over {wall:.2f} s wall: "
              f"{100 * cpu / wall:.1f} % of a core")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
