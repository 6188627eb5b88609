"""Where runs go: live runs onto the live worker processes, batch runs onto the batch pool's.

A live worker process hosts up to ``live_runs_per_worker`` live runs, spread: the first ``live_workers`` live
runs get a process each (a core each to pace their runs on), later ones go to the ready one with the fewest runs.
``live_workers`` of them are kept started, and one more once every started one is full, so that past the server's
first seconds a live run does not wait for a process to start. Batch runs wait for a worker of the batch pool.
"""

from __future__ import annotations

import math
import time

from server.services.runs.active import ActiveRun
from server.services.runs.persistence import Persistence
from server.workers.pool import WorkerHandle
from server.workers.protocol import Report, Start


class Placement(Persistence):
    """Live runs on live workers, batch runs on the batch pool; the workers' reports go to ``_on_message``."""

    def _on_message(self, worker: WorkerHandle, report: Report) -> None:
        raise NotImplementedError  # (``Reports``)

    def _on_exit(self, worker: WorkerHandle, reason: str) -> None:
        raise NotImplementedError  # (``Reports``)

    def _live_worker(self) -> WorkerHandle:
        worker = WorkerHandle("live", self.loop, self._on_message, self._on_exit)
        self.live_workers.append(worker)
        return worker

    def _live_target(self) -> WorkerHandle | None:
        """Where a new live run goes: while fewer than ``live_workers`` processes host runs, one hosting none
        (ready, else still starting: the first runs get a process, a core, each, as the first two got before live
        workers hosted many); then the ready one with room and the fewest runs (the first started of those), else
        one still starting with room. None: a new one is needed."""
        per = self.settings.live_runs_per_worker
        alive = [w for w in self.live_workers if w.alive]
        if sum(1 for w in alive if w.runs) < self.settings.live_workers:
            empty = sorted((w for w in alive if not w.runs), key=lambda w: not w.ready)
            return empty[0] if empty else None
        room = [w for w in alive if w.ready and len(w.runs) < per]
        if room:
            return min(room, key=lambda w: len(w.runs))
        return next((w for w in alive if len(w.runs) < per), None)

    def _start_live(self, run: ActiveRun) -> None:
        """Hand the run to its live worker (``_live_target``; a new one if there is none): one that is ready gets
        the job now, one still starting when it is ready; then see that the next live run finds room too."""
        worker = self._live_target() or self._live_worker()
        worker.runs.add(run.id)
        run.worker = worker
        if worker.ready:
            self._send_job(run, worker, once=False)  # (one that cannot be reached is gone: _on_exit fails it)
        self._balance_live()

    def _start_rig(self, run: ActiveRun) -> None:
        """A run against a rig gets a worker process of its own: its exchange with the rig, sample by sample,
        waits for no other run's chunks. One that a rig run has left (kept, ``_worker_free``) takes it now, else a
        new one once it is ready (``_on_ready``)."""
        idle = [w for w in self.rig_workers if w.alive and w.ready and not w.runs]
        worker = idle[0] if idle else WorkerHandle("live", self.loop, self._on_message, self._on_exit)
        if not idle:
            self.rig_workers.append(worker)
        worker.runs.add(run.id)
        run.worker = worker
        if worker.ready:
            self._send_job(run, worker, once=False)

    def _trim_rig_workers(self) -> None:
        """A rig run has ended: one rig worker with no run is kept for the next (a ready one first), the others
        are closed."""
        spare = sorted((w for w in self.rig_workers if not w.runs), key=lambda w: not (w.alive and w.ready))
        for extra in spare[1:]:
            self.rig_workers.remove(extra)
            extra.close()

    def _balance_live(self) -> None:
        """Keep ``live_workers`` live worker processes started, and one with no run once every started one is
        full; close those with no run beyond that. One starts at a time: not beside another still starting, where
        both would compete for the cores (and, after an install, both compile the kernels)."""
        s = self.settings
        if self.closing or any(not w.ready for w in self.live_workers):
            return
        hosting = [w for w in self.live_workers if w.runs]
        empty = [w for w in self.live_workers if not w.runs]
        room = any(len(w.runs) < s.live_runs_per_worker for w in hosting)
        need = max(s.live_workers - len(hosting), 0 if room else 1)
        if len(empty) < need and len(self.live_workers) < math.ceil(s.max_live_runs / s.live_runs_per_worker) + 1:
            self._live_worker()
        for worker in empty[need:]:
            self.live_workers.remove(worker)
            worker.close()

    def _send_job(self, run: ActiveRun, worker: WorkerHandle, once: bool) -> bool:
        if worker.send(self._job(run, once)):
            run.job_sent = time.time()
            return True
        return False

    def _job(self, run: ActiveRun, once: bool) -> Start:
        s = self.settings
        return Start(run=run.id, scenario=run.scenario if run.first is None else run.first, limits=s.limits,
                     mode="live" if run.mode == "live" else "batch", changes=tuple(run.changes),
                     realtime_factor=run.realtime_factor, frame_rate=s.frame_rate, batch_chunk=s.batch_chunk,
                     once=once,
                     recording=str(self.store.recording_path(run.id)) if s.record else None,
                     rerun_url=s.rerun_url if run.mode == "live" else None, rig=run.rig,
                     nice=0 if run.rig is not None else s.worker_nice)

    def _dispatch(self) -> None:
        for worker in self.pool.idle():
            while self.pool.queue:
                run = self.active.get(self.pool.queue.popleft())
                if run is None or run.status != "queued":
                    continue
                worker.run_id = run.id
                run.worker = worker
                if not self._send_job(run, worker, once=False):
                    self._finish(run, "failed", "the batch worker could not be reached")
                break
            if not self.pool.queue:
                return
    def _worker_free(self, worker: WorkerHandle, run_id: str) -> None:
        if worker.kind == "batch":
            if worker.run_id == run_id:
                worker.run_id = None
                self._dispatch()
            return
        worker.runs.discard(run_id)
        if worker in self.rig_workers:
            self._trim_rig_workers()
            return
        self._balance_live()


__all__ = ["Placement"]
