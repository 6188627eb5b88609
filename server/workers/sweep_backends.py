"""Where a sweep's chunks run: a pool of local worker processes (the default) or a Dask cluster.

Both hand out the same pure calls, ``sim_core.sweep.run_chunk(sweep, start, stop)`` over ``chunk_bounds``,
gather the parts as they complete (reporting progress after each) and ``assemble`` them, so a sweep gives the
same table on either. Distribution is Dask's own: tasks, ``as_completed``, and ``retries=`` plus the scheduler's
rescheduling when a worker is lost. The chunks run single-threaded (``parallel=False``): a pool has one process
per core, a Dask worker one task per thread.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import multiprocessing as mp
import os
import secrets
import signal
import threading
from collections.abc import Callable, Iterator
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

import sim_core
from sim_core.sweep import Sweep, SweepPart, SweepResult, assemble, chunk_bounds, run_chunk

Progress = Callable[[int, int], None]
POLL_S = 0.2  # how often a waiting backend looks at the cancel flag
# the largest sweep run in the calling process when no backend is asked for (docs/first-minutes.md: measured)
INLINE_MAX_LANE_SAMPLES = 50_000_000
TERMINATE_WAIT_S = 10.0  # how long terminate lets the pool's thread clean up after its processes are killed


class SweepCancelled(Exception):
    """The sweep was cancelled before all its chunks were done; ``partial`` is the table of the chunks that were
    (``SweepResult.done`` runs; the others have status ``cancelled``)."""

    def __init__(self, sweep: Sweep, parts: list[SweepPart]) -> None:
        self.partial = assemble(sweep, parts, cancelled=True)
        super().__init__(f"cancelled after {self.partial.done} of {sweep.n_runs} runs")


class SweepFailed(Exception):
    """A chunk could not be computed (a worker process died, the cluster is unreachable, ...)."""


class Control:
    """Cancellation shared between the caller and a running backend (thread-safe)."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._hooks: list[Callable[[], None]] = []
        self._lock = threading.Lock()

    @property
    def cancelled(self) -> bool:
        return self._event.is_set()

    def cancel(self) -> None:
        with self._lock:
            self._event.set()
            hooks = list(self._hooks)
        for hook in hooks:
            hook()

    def on_cancel(self, hook: Callable[[], None]) -> None:
        """Call ``hook`` when the sweep is cancelled (at once if it already is)."""
        with self._lock:
            self._hooks.append(hook)
            now = self._event.is_set()
        if now:
            hook()


class Backend(Protocol):
    name: str

    def describe(self) -> str: ...

    def run(self, sweep: Sweep, chunk: int | None = None, progress: Progress | None = None,
            control: Control | None = None) -> SweepResult:
        """Every run of ``sweep``, ``chunk`` runs per task (default ``auto_chunk``); ``progress(done, total)``
        after each chunk (an exception it raises stops the sweep); SweepFailed, or SweepCancelled once
        ``control`` is cancelled: no chunk starts after that, those being simulated are waited for and kept."""
        ...

    def close(self) -> None:
        """Release the backend's resources, waiting for the chunks still being simulated."""
        ...

    def terminate(self) -> None:
        """Stop what simulates chunks at once, for a process about to exit (a second Ctrl-C): the chunks being
        simulated are lost."""
        ...


def lane_samples(sweep: Sweep) -> int:
    """The size of a sweep's work: runs x samples x lanes of its base scenario (an axis over the duration or
    the lanes makes it an estimate)."""
    return sweep.n_runs * sweep.base.n_samples * len(sweep.base.lanes)


def runs_inline(sweep: Sweep, limit: int = INLINE_MAX_LANE_SAMPLES) -> bool:
    """Whether a sweep is small enough to run in the calling process: worker processes have to start, import
    numba and load the kernels before their first run, which costs more than a small sweep takes."""
    return lane_samples(sweep) <= limit


def auto_chunk(n_runs: int, workers: int, largest: int = 1000, per_worker: int = 4) -> int:
    """Runs per chunk: about ``per_worker`` chunks per worker (so they share the work and progress moves), at
    most ``largest`` (memory), at least one."""
    return max(1, min(largest, math.ceil(n_runs / (per_worker * max(1, workers)))))


@contextlib.contextmanager
def _interrupts_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while it starts worker processes: they inherit the mask across exec, so a
    Ctrl-C at a terminal, which reaches the whole process group, cannot kill one while it starts (before
    ``_worker_init``). Here a Ctrl-C then waits, pending, until the block ends: none is lost."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _worker_init(nice: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the parent stops us
    if nice:
        os.nice(nice)  # below live runs, which must keep their pace


class InProcess:
    """The chunks one after another in the calling thread, each on all cores (threads over the lanes,
    ``sim_core._threads``): no processes to start, for small sweeps and scripts."""

    name = "inline"
    workers = 1

    def describe(self) -> str:
        return "this process"

    def close(self) -> None:
        """Nothing to stop."""

    def terminate(self) -> None:
        """Nothing to stop."""

    def run(self, sweep: Sweep, chunk: int | None = None, progress: Progress | None = None,
            control: Control | None = None) -> SweepResult:
        parts: list[SweepPart] = []
        for a, b in chunk_bounds(sweep.n_runs, chunk or 1000):
            if control is not None and control.cancelled:
                raise SweepCancelled(sweep, parts)
            parts.append(run_chunk(sweep, a, b, parallel=True))
            if progress is not None:
                progress(b, sweep.n_runs)
        return assemble(sweep, parts)


class LocalPool:
    """``workers`` spawn-started processes on this machine, each running one chunk at a time.

    ``nice`` lowers their priority (the server keeps them below its live runs). The processes are started on
    the first sweep and kept for the next ones until ``close``.
    """

    name = "local"

    def __init__(self, workers: int | None = None, nice: int = 0) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.nice = nice
        self._executor: cf.ProcessPoolExecutor | None = None
        self._lock = threading.Lock()

    def describe(self) -> str:
        return f"{self.workers} local process(es)"

    def _pool(self) -> cf.ProcessPoolExecutor:
        with self._lock:
            if self._executor is None:
                self._executor = cf.ProcessPoolExecutor(self.workers, mp.get_context("spawn"),
                                                        initializer=_worker_init, initargs=(self.nice,))
            return self._executor

    def _drop(self, executor: cf.ProcessPoolExecutor) -> None:
        with self._lock:
            if self._executor is executor:
                self._executor = None
        executor.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """Stop the processes (waiting for the chunks they are running)."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Kill the processes now (the chunks they are running are lost)."""
        with self._lock:
            executor, self._executor = self._executor, None
        if executor is not None:  # (no public way to the processes and the executor's thread)
            for proc in list((getattr(executor, "_processes", None) or {}).values()):
                with contextlib.suppress(OSError):
                    proc.kill()
            executor.shutdown(wait=False)
            manager = getattr(executor, "_executor_manager_thread", None)
            if manager is not None:  # it sees the processes gone, fails their futures and cleans up
                manager.join(TERMINATE_WAIT_S)

    def run(self, sweep: Sweep, chunk: int | None = None, progress: Progress | None = None,
            control: Control | None = None) -> SweepResult:
        """The chunks are handed out as the processes take them, two per process in flight (one running, one
        waiting), so a cancel has only to stop handing them out: no future is ever cancelled (Python 3.11's
        executor fails on cancelled futures when its processes die). After a cancel the processes finish the
        chunks they have, about two each, which are kept."""
        todo = iter(chunk_bounds(sweep.n_runs, chunk or auto_chunk(sweep.n_runs, self.workers)))
        executor = self._pool()
        pending: set[cf.Future[SweepPart]] = set()

        def hand_out() -> None:
            if control is not None and control.cancelled:
                return  # none after a cancel; those the processes have are waited for, and kept
            try:
                while len(pending) < 2 * self.workers and (bounds := next(todo, None)) is not None:
                    pending.add(executor.submit(run_chunk, sweep, *bounds, False))
            except BrokenProcessPool as exc:
                self._drop(executor)
                raise SweepFailed(f"the local worker processes are gone: {exc}") from None

        with _interrupts_blocked():  # the processes started now never see a Ctrl-C
            hand_out()
        parts: list[SweepPart] = []
        done = 0
        while pending:
            finished, pending = cf.wait(pending, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                try:
                    part = fut.result()
                except BrokenProcessPool:
                    self._drop(executor)
                    raise SweepFailed("a local worker process died (killed, or out of memory) while "
                                      "simulating a chunk") from None
                parts.append(part)
                done += len(part)
                if progress is not None:
                    progress(done, sweep.n_runs)
            hand_out()
        if done < sweep.n_runs:
            raise SweepCancelled(sweep, parts)
        return assemble(sweep, parts)


def _run_part(scenarios: list[Any]) -> list[Any]:
    """On a Dask worker: a part of a tune's batch through the batch kernel (``DaskRunner``)."""
    return sim_core.simulate_many(scenarios, parallel=False, block=max(1, len(scenarios)))


class DaskRunner:
    """A tune's batches on a Dask scheduler at ``address`` (``sim_core.tune``'s ``runner``): each batch split in
    one part per worker, run there, and gathered in order. A context manager: its client lives as long as it."""

    def __init__(self, address: str, timeout: float = 30.0, retries: int = 2) -> None:
        import distributed

        dask: Any = distributed  # partly typed: used through Any
        self.address = address
        self.retries = retries
        try:
            self.client = dask.Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepFailed(f"the Dask scheduler at {address} does not answer ({exc})") from None
        self.parts = max(1, len(self.client.scheduler_info(n_workers=-1).get("workers", {})))

    def __call__(self, scenarios: list[Any]) -> list[Any]:
        size = -(-len(scenarios) // self.parts)
        pieces = [scenarios[i:i + size] for i in range(0, len(scenarios), size)]
        futures = [self.client.submit(_run_part, piece, pure=False, retries=self.retries) for piece in pieces]
        out: list[Any] = []
        for part in self.client.gather(futures):
            out.extend(part)
        return out

    def __enter__(self) -> DaskRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.client.close()


class DaskCluster:
    """A Dask distributed scheduler at ``address`` (``tcp://host:8786``): one task per chunk.

    ``retries`` is Dask's ``submit(..., retries=)``: a chunk whose task fails is run again; a chunk on a worker
    that is lost is rescheduled by the scheduler. ``timeout`` [s] bounds connecting to the scheduler. The
    workers need pm1r installed (the same version as here).
    """

    name = "dask"

    def __init__(self, address: str, retries: int = 2, timeout: float = 30.0) -> None:
        self.address = address
        self.retries = retries
        self.timeout = timeout

    def describe(self) -> str:
        return f"the Dask scheduler at {self.address}"

    def close(self) -> None:
        """Nothing to stop: each sweep has its own client."""

    def terminate(self) -> None:
        """Nothing to stop: a sweep's client cancels its chunks as it leaves."""

    def run(self, sweep: Sweep, chunk: int | None = None, progress: Progress | None = None,
            control: Control | None = None) -> SweepResult:
        import distributed

        dask: Any = distributed  # partly typed: used through Any
        try:
            client = dask.Client(self.address, timeout=self.timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SweepFailed(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
        with client:
            threads = sum(client.nthreads().values())
            tag = secrets.token_hex(6)
            chunk = chunk or auto_chunk(sweep.n_runs, threads)
            futures: list[Any] = [
                client.submit(run_chunk, sweep, a, b, False, key=f"pm1r-sweep-{tag}-{a}", retries=self.retries,
                              pure=False)
                for a, b in chunk_bounds(sweep.n_runs, chunk)
            ]
            if control is not None:  # the chunks not done yet; those done are still fetched, below
                control.on_cancel(lambda: client.cancel([f for f in futures if not f.done()]))
            parts: list[SweepPart] = []
            fetched: set[str] = set()
            done = 0
            cancelled = False
            try:
                for fut in dask.as_completed(futures, loop=client.loop):
                    if control is not None and control.cancelled:
                        cancelled = True
                        break
                    try:
                        part: SweepPart = fut.result()
                    except dask.CancelledError:
                        cancelled = True
                        break
                    except Exception as exc:  # the task's own error, or KilledWorker after repeated losses
                        raise SweepFailed(f"chunk {fut.key} failed on the cluster: {type(exc).__name__}: {exc}"
                                          ) from None
                    parts.append(part)
                    fetched.add(fut.key)
                    done += len(part)
                    if progress is not None:
                        progress(done, sweep.n_runs)
                if cancelled:
                    for fut in futures:  # the chunks that were done when the sweep was cancelled are kept
                        if fut.key not in fetched and fut.status == "finished":
                            with contextlib.suppress(Exception):
                                parts.append(fut.result())
                    raise SweepCancelled(sweep, parts)
            finally:
                client.cancel([f for f in futures if not f.done()])
        return assemble(sweep, parts)


def backend_for(dask_address: str | None, workers: int | None = None, nice: int = 0, retries: int = 2
                ) -> Backend:
    """The Dask backend when an address is given, else the local process pool (``workers = 0``: this
    process)."""
    if dask_address:
        return DaskCluster(dask_address, retries=retries)
    if workers == 0:
        return InProcess()
    return LocalPool(workers, nice)


__all__ = ["INLINE_MAX_LANE_SAMPLES", "Backend", "Control", "DaskCluster", "InProcess", "LocalPool", "SweepCancelled",
           "SweepFailed", "auto_chunk", "backend_for", "lane_samples", "runs_inline"]
