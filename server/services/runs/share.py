"""A student's fair share of the live runs and the classroom's bounds on one run (class mode; never for the solo
user or the teacher): how many live runs at once, a live run's wall-clock life, and lanes x samples of a run.

Each refusal names the value asked for, the bound and its setting (``PM1R_...``): 429 for a share that is used up
now (``LimitReached``: stop a run and ask again), 422 for what can never be accepted (``OutOfBounds``).
"""

from __future__ import annotations

from collections.abc import Iterable

import sim_core
from server.access import STUDENT_PREFIX
from server.config import Settings
from server.errors import LimitReached, OutOfBounds
from server.services.runs.active import ActiveRun


def is_student(owner: str | None) -> bool:
    """Whether a run or sweep of this owner is held to the classroom's share and bounds."""
    return owner is not None and owner.startswith(STUDENT_PREFIX)


def span(seconds: float) -> str:
    """A wall-clock span in words: ``41.7 days``, ``2.5 h``, ``10 min``, ``30 s``."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size or (unit == "min" and seconds >= size):
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.3g} s"


def check_live_count(runs: Iterable[ActiveRun], owner: str, s: Settings) -> None:
    """429 when the student already has ``max_live_runs_per_student`` live runs queued, running or paused."""
    mine = sum(1 for r in runs if r.owner == owner and r.mode == "live" and not r.finished_state)
    if mine >= s.max_live_runs_per_student:
        raise LimitReached(
            f"live runs per student: max_live_runs_per_student = {s.max_live_runs_per_student} "
            f"(PM1R_MAX_LIVE_RUNS_PER_STUDENT); you have {mine} live runs queued, running or paused: stop one of "
            "them (POST /api/runs/{id}/stop), then start this one")


def check_wall(duration: float, t: float, realtime_factor: float, s: Settings, change: bool = False) -> None:
    """422 when a live run's life left, ``(duration - t) / realtime_factor``, is beyond ``max_live_wall_s``
    (``change``: the run's life after a PATCH)."""
    wall = max(0.0, duration - t) / realtime_factor
    if wall > s.max_live_wall_s:
        left = f"(duration - t) / realtime_factor = ({duration:g} - {t:g}) s" if t else f"duration / " \
            f"realtime_factor = {duration:g} s"
        after = "after this change, " if change else ""
        raise OutOfBounds(
            f"{after}{left} / {realtime_factor:g} = {wall:.6g} s ({span(wall)}) of wall clock; allowed <= "
            f"{s.max_live_wall_s:g} s ({span(s.max_live_wall_s)}) for a student's live run (max_live_wall_s, "
            "PM1R_MAX_LIVE_WALL_S): shorten the duration or raise the realtime_factor")


def check_lane_samples(scenario: sim_core.Scenario, s: Settings, change: bool = False, live: bool = False) -> None:
    """422 when a run's lanes x samples (every sample of every lane saved and recorded; a batch run's also held
    whole in its worker's memory) is beyond ``max_student_lane_samples``, or a live run's beyond
    ``max_student_live_lane_samples`` (a live run keeps only a window in memory) (``change``: the run's after a
    PATCH)."""
    lanes, samples = len(scenario.lanes), scenario.n_samples
    bound, name = (s.max_student_live_lane_samples, "max_student_live_lane_samples") if live else \
        (s.max_student_lane_samples, "max_student_lane_samples")
    if lanes * samples > bound:
        after = "after this change, " if change else ""
        raise OutOfBounds(
            f"{after}lanes x samples = {lanes} x {samples} (duration {scenario.duration:g} s / ts {scenario.ts:g} s)"
            f" = {lanes * samples}; allowed <= {bound} for a student's {'live' if live else 'batch'} run "
            f"({name}, PM1R_{name.upper()}): shorten the duration, raise ts or keep fewer lanes")


__all__ = ["check_lane_samples", "check_live_count", "check_wall", "is_student", "span"]
