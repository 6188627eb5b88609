"""What runs in a worker process (spawn start method): the engine, never on the server's event loop.

A worker reads commands (``server.workers.protocol``) from one pipe and writes reports to another. A batch worker
waits for a ``Start`` and runs that job to its end (``server.workers.job``), then waits for the next; the first
live ``Start`` makes it a live host of many live jobs for good (``server.workers.live_host``). The server's side
of the pipes is ``server.workers.pool``. A worker runs its jobs at the niceness their ``Start`` says above the
server's (the settings' ``worker_nice``); a rig's job at the server's. A worker told to exit, or whose server is
gone, stops its runs where they are and still completes the recordings.
"""

from __future__ import annotations

import contextlib
import os
import signal
from multiprocessing.connection import Connection

import sim_core
from server.workers.job import Job, failure
from server.workers.live_host import LiveHost
from server.workers.protocol import Command, Ended, Exit, Loading, Ready, Reply, RigSpec, Start
from server.workers.rig_job import RigJob
from sim_core.warmup import kernels_cached


def worker_main(cmd: Connection, out: Connection) -> None:
    """The worker's loop: announce readiness, then run each batch ``Start`` job until told to ``Exit``; the first
    live ``Start`` makes it a live host for good."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the server stops us
    out.send(Loading(compiling=kernels_cached() is False))  # the server says why runs wait
    # load the compiled kernel and Rerun now, so the first job (its recording) does not pay for them
    sim_core.Run(sim_core.preset("C1", overrides={"duration": 0.002})).advance()
    import server.recording.blueprint  # (here: the server, which imports this module, need not load Rerun)

    server.recording.blueprint.warm_up()
    out.send(Ready(os.getpid()))
    base = os.getpriority(os.PRIO_PROCESS, 0)  # (the server's)
    while True:
        try:
            command: Command = cmd.recv()
        except (EOFError, OSError):
            return
        if isinstance(command, Start) and command.rig is None:
            # below the server (its event loop answers the students' changes and feeds the streams: a live host's
            # frame of slack absorbs the wait) and above the sweeps (PM1R_WORKER_NICE)
            os.setpriority(os.PRIO_PROCESS, 0, min(19, base + command.nice))
        match command:
            case Exit():
                return
            case Start(mode="live", rig=RigSpec()):  # one run at a time, paced by the rig's clock
                try:
                    RigJob(command, cmd, out).execute()
                except SystemExit:
                    return
                except BaseException as exc:
                    with contextlib.suppress(OSError):
                        out.send(Ended(command.run, "failed", failure(exc)))
                if command.once:
                    return
                continue
            case Start(mode="live"):
                LiveHost(cmd, out, command.frame_rate).serve_first(command)
                return
            case Start():
                job = command
            case _:
                out.send(Reply(command.req, ok=False, error="no job is running", run=command.run))
                continue
        try:
            Job(job, cmd, out).execute()
        except SystemExit:
            return
        except BaseException as exc:  # a crash of the job is the run's failure, not the worker's
            try:
                out.send(Ended(job.run, "failed", failure(exc)))
            except OSError:  # the server is gone
                return
        if job.once:
            return


__all__ = ["worker_main"]
