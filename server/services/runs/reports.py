"""What the workers report: readiness, a run's start, its chunks, its end, a command's reply; and a worker's exit."""

from __future__ import annotations

from server.services.runs.active import now
from server.services.runs.persistence import CHECKPOINT_S
from server.services.runs.placement import Placement
from server.workers.pool import WorkerHandle
from server.workers.protocol import Ended, Frames, Loading, Ready, Reply, Report, Samples, Started


class Reports(Placement):
    """The workers' reports, dispatched on the loop as they are read from the pipes."""

    def _on_message(self, worker: WorkerHandle, report: Report) -> None:
        match report:
            case Loading(compiling):
                worker.compiling = compiling
            case Ready():
                self._on_ready(worker)
            case Reply(req=req, run=run_id):
                run = self.active.get(run_id or worker.run_id or "")
                fut = None if run is None else run.pending.pop(req, None)
                if fut is not None and not fut.done():
                    fut.set_result(report)
            case Frames(samples):
                for chunk in samples:
                    self._on_job_report(worker, chunk)
            case Started() | Samples() | Ended():
                self._on_job_report(worker, report)

    def _on_ready(self, worker: WorkerHandle) -> None:
        worker.compiling = False
        worker.ready = True
        if worker.kind == "batch":
            self._dispatch()
            return
        if self.closing:
            worker.close()
            return
        for run_id in sorted(worker.runs):  # the live runs that waited for it
            run = self.active.get(run_id)
            if run is not None and run.status == "queued" and run.job_sent is None:
                self._send_job(run, worker, once=False)
        self._balance_live()

    def _on_job_report(self, worker: WorkerHandle, report: Started | Samples | Ended) -> None:
        run = self.active.get(report.run)
        if run is None or run.finished_state:
            if isinstance(report, Ended):
                self._worker_free(worker, report.run)
            return
        match report:
            case Started(wall=wall):
                run.status = "running"
                run.started = now(wall)  # the worker's clock when its pace began: t = 0 of a live run
                # the first checkpoint 2.5 .. 5 s in, by the run's id (a short run writes none): the runs of a
                # class, started together, do not all write their parts in the same tick
                run.checkpoint = self.loop.time() - CHECKPOINT_S * int(run.id[:4], 16) / 0x20000
                self._persist(run, status=run.status, started=run.started)
            case Samples(k0=k0, block=block, t=t, lanes=lanes, rig=rig):
                extras = None if rig is None else self.rigs.extras.get(run.id)
                if extras is not None and rig is not None:
                    extras.add(rig)
                if block.shape[2]:
                    run.buffer.append(k0, block)
                run.t = t
                if lanes is not None:
                    run.lanes = lanes
                run.publisher.changed(run.buffer.n, run.t, run.status, run.lanes)
                if self.loop.time() - run.checkpoint > CHECKPOINT_S:  # so a crash of the server loses little
                    run.checkpoint = self.loop.time()
                    self._persist(run, t=run.t, lanes=run.lanes, events=run.events)
                    self._write_part(run)
                elif run.buffer.spill_due(run.parts_k):  # a fast run's samples reach disk before they fill memory
                    self._write_part(run)
            case Ended(status=status, message=message, t=t, lanes=lanes, events=events, wall=wall):
                if t is not None:
                    run.t = t
                if lanes:
                    run.lanes = lanes
                if events is not None:
                    run.events = [dict(event) for event in events]
                run.worker_done = True
                self._finish(run, status, message, wall)
                self._worker_free(worker, run.id)
    def _on_exit(self, worker: WorkerHandle, reason: str) -> None:
        """A worker process is gone: exactly the runs it hosted fail, each saying how its worker ended."""
        worker.alive = False
        hosted = sorted(worker.runs) if worker.kind == "live" else [worker.run_id] if worker.run_id else []
        of = f", the live worker of {len(hosted)} runs" if len(hosted) > 1 else ""
        for run_id in hosted:
            run = self.active.get(run_id)
            if run is not None and not run.finished_state:
                self._finish(run, "failed", f"{reason} (pid {worker.pid}{of}) at t = {run.t:g} s")
                self.store.drop_partial_recording(run.id)
        worker.run_id = None
        worker.runs.clear()
        if worker.kind == "batch":
            self.pool.replace(worker, reason)
            if self.pool.broken is not None:
                for run_id in list(self.pool.queue):
                    queued = self.active.get(run_id)
                    if queued is not None and not queued.finished_state:
                        self._finish(queued, "failed", f"batch runs cannot start: {self.pool.broken}")
                self.pool.queue.clear()
            self._dispatch()
        elif worker in self.live_workers:
            self.live_workers.remove(worker)
            self._balance_live()
        elif worker in self.rig_workers:
            self.rig_workers.remove(worker)


__all__ = ["Reports"]
