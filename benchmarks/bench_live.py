"""The worker's CPU of one live run of the demo with its Rerun recording, and the recording's size.

    python benchmarks/bench_live.py [--duration 10] [--rate 1] [--repeat 3] [--patch-every 2] [--py-spy FILE]
                                    [--no-recording] [--runs 1]

A worker (``server.workers.process.worker_main``, spawn start method) runs ``--runs`` live jobs of the demo preset at
once (its one scheduler paces them all), each of ``--duration`` simulated seconds at ``--rate`` times real time,
writing its recording to a temporary folder, their chunks (``Frames``) read here as the server's reader thread reads
them, a gain of each retuned (``Patch``) every ``--patch-every`` s as a dashboard's slider would. Printed per round:
the worker's user + system CPU seconds from the first ``Start`` to the last ``Ended`` (psutil) as a share of one
core, in all and per run, and since it was spawned (its start-up and the kernels' loading too); its resident memory
(RSS) at the end; the CPU of each of its threads by name; the ``.rrd`` size per simulated second. ``--py-spy FILE``:
the first job is also sampled by py-spy (``record --format raw``, collapsed stacks to FILE) and the share of the
worker's samples under a few functions is printed. For an A/B against another version of ``server/recording/``,
run this script in turn with ``PYTHONPATH`` pointing at each tree (the worker is spawned, so it imports from the
same path). The load average is printed: the machine may be shared. Not a test: nothing here fails on a figure.
"""

from __future__ import annotations

import argparse
import collections
import math
import multiprocessing as mp
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import psutil

import sim_core
from server.config import Settings
from server.workers.process import worker_main
from server.workers.protocol import Change, Ended, Exit, Frames, Patch, Ready, Samples, Start
from sim_core.run import retuned

# where a worker's time goes: (label, a frame's function name as py-spy writes it, "name (file.py:line)")
BUCKETS = (
    ("Rerun send_columns", "send_columns"),
    ("Rerun log (static)", " log ("),
    ("RecordingSink.log_chunk (all of it)", "log_chunk ("),
    ("  the arm's strips", "_arm_op ("),
    ("sending Samples (pickle + pipe)", "_send ("),
    ("Run.advance (the simulation)", "advance ("),
    ("waiting for the next frame (poll/sleep)", "_commands ("),
)


@dataclass(frozen=True)
class Job:
    """One live job's figures: the worker's CPU from ``Start`` to ``Ended`` and since it was spawned (its start-up
    and the kernels' loading too) [s], the wall time from ``Start`` to ``Ended`` [s], the chunks it sent, the
    recording's size [bytes] and the CPU of each of the worker's threads since it was spawned, by name [s]."""

    cpu: float
    cpu_process: float
    wall: float
    chunks: int
    ticks: int
    rrd_bytes: int
    rss: int
    threads: dict[str, float]


def live_job(duration: float, rate: float, folder: Path, record: bool, patch_every: float, py_spy: Path | None,
             runs: int = 1) -> Job:
    """``runs`` live jobs of the demo in a fresh worker, each retuned every ``patch_every`` s of wall time (0:
    never)."""
    ctx = mp.get_context("spawn")
    cmd_r, cmd_w = ctx.Pipe(duplex=False)
    out_r, out_w = ctx.Pipe(duplex=False)
    process = ctx.Process(target=worker_main, args=(cmd_r, out_w), daemon=True)
    process.start()
    cmd_r.close()
    out_w.close()
    while not isinstance(out_r.recv(), Ready):
        pass
    assert process.pid is not None
    spy = None
    if py_spy is not None:
        spy = subprocess.Popen([shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy")), "record",
                                "--pid", str(process.pid), "--format", "raw", "--rate", "200", "--output",
                                str(py_spy), "--nonblocking", "--duration", str(math.ceil(duration / rate) + 1)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(1.0)  # py-spy attaching
    proc = psutil.Process(process.pid)
    stamp = time.monotonic_ns()
    rrds = [folder / f"{stamp}-{i}.rrd" for i in range(runs)]
    ids = [f"{stamp % 10**12:012x}{i:04x}" for i in range(runs)]
    cpu0, wall0 = sum(proc.cpu_times()[:2]), time.monotonic()
    scenario = sim_core.preset("demo", overrides={"duration": duration})
    for run_id, rrd in zip(ids, rrds, strict=True):
        cmd_w.send(Start(run_id, scenario, Settings().limits, "live", realtime_factor=rate,
                         recording=str(rrd) if record else None))
    chunks = ticks = 0
    kp = scenario.lanes["pd"].kp
    gains = [{"lanes.pd.kp": kp * 1.0}, {"lanes.pd.kp": kp * 1.1}]
    changes = [Change(g, retuned(scenario, g)) for g in gains]  # checked once, as the server does
    next_patch = wall0 + patch_every if patch_every > 0 else float("inf")
    req = 0
    ended = 0
    while ended < runs:
        if time.monotonic() >= next_patch:  # a retune as the dashboard's slider sends it, alternating two gains
            req += 1
            for run_id in ids:
                cmd_w.send(Patch(req, changes[req % 2], run=run_id))
            next_patch += patch_every
        if not out_r.poll(0.05):
            continue
        report = out_r.recv()
        if isinstance(report, Frames):
            chunks += len(report.samples)
            ticks += 1
        elif isinstance(report, Samples):
            chunks += 1
            ticks += 1
        elif isinstance(report, Ended):
            ended += 1
    cpu1, wall1 = sum(proc.cpu_times()[:2]), time.monotonic()
    rss = proc.memory_info().rss
    threads = thread_cpu(process.pid)
    if spy is not None:
        spy.wait(30)
    cmd_w.send(Exit())
    process.join(10)
    size = sum(rrd.stat().st_size for rrd in rrds if rrd.exists())
    return Job(cpu1 - cpu0, cpu1, wall1 - wall0, chunks, ticks, size, rss, threads)


def thread_cpu(pid: int) -> dict[str, float]:
    """User + system CPU seconds of each thread of ``pid`` by its name (Rerun's Rust threads are named)."""
    tick = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/stat") as fh:
            stat = fh.read()
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        out[name] = out.get(name, 0.0) + (int(fields[11]) + int(fields[12])) / tick  # utime, stime
    return out


def shares(raw: Path) -> list[tuple[str, float]]:
    """Share of the sampled stacks that pass through each of ``BUCKETS`` (a stack may count in several)."""
    counts: collections.Counter[str] = collections.Counter()
    total = 0
    for line in raw.read_text().splitlines():
        stack, _, n = line.rpartition(" ")
        total += int(n)
        for label, needle in BUCKETS:
            if needle in stack:
                counts[label] += int(n)
    return [(label, 100 * counts[label] / max(total, 1)) for label, _ in BUCKETS]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds of the job (default 10)")
    ap.add_argument("--rate", type=float, default=1.0, help="realtime_factor of the job (default 1)")
    ap.add_argument("--repeat", type=int, default=3, help="jobs, each in a fresh worker (default 3)")
    ap.add_argument("--patch-every", type=float, default=2.0, help="seconds between retunes (default 2; 0: none)")
    ap.add_argument("--no-recording", action="store_true", help="run without a recording (the baseline)")
    ap.add_argument("--py-spy", metavar="FILE", type=Path, help="sample the first job's worker with py-spy")
    ap.add_argument("--runs", type=int, default=1, help="live jobs at once in the one worker (default 1)")
    args = ap.parse_args()
    if not (1 <= args.duration <= 120 and 0 < args.rate <= 100 and 1 <= args.repeat <= 20 and 1 <= args.runs <= 64):
        ap.error("bounded: --duration 1..120, --rate 0..100, --repeat 1..20, --runs 1..64")
    import server.recording.sink

    print(f"load average {os.getloadavg()[0]:.2f} at start, {os.cpu_count()} cores; "
          f"sink {server.recording.sink.__file__}")
    with tempfile.TemporaryDirectory(prefix="pm1r-live-") as tmp:
        for i in range(args.repeat):
            job = live_job(args.duration, args.rate, Path(tmp), not args.no_recording, args.patch_every,
                           args.py_spy if i == 0 else None, args.runs)
            print(f"{args.runs} live job(s): {job.chunks} chunks in {job.ticks} messages, worker CPU {job.cpu:.3f} s "
                  f"over {job.wall:.2f} s wall: {100 * job.cpu / job.wall:.2f} % of a core, "
                  f"{100 * job.cpu / job.wall / args.runs:.2f} % per run (since spawned {job.cpu_process:.2f} s); "
                  f"RSS {job.rss / 2**20:.0f} MiB; rrd {job.rrd_bytes / 1e6 / args.runs:.2f} MB per run, "
                  f"{job.rrd_bytes / 1e6 / args.duration / args.runs:.3f} MB per simulated second")
            print("  CPU by thread since the worker was spawned [s]: " + ", ".join(
                f"{name} {sec:.2f}" for name, sec in sorted(job.threads.items(), key=lambda x: -x[1]) if sec > 0))
    if args.py_spy is not None and args.py_spy.exists():
        print(f"py-spy samples of the first job's worker ({args.py_spy}):")
        for label, share in shares(args.py_spy):
            print(f"  {share:5.1f} %  {label}")
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
