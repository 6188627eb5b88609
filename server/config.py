"""The server's settings: one ``Settings`` class, every field also a ``PM1R_<FIELD>`` environment variable."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import AliasChoices, Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

import sim_core
from server.access import is_loopback
from server.rig.link import parse_address


def default_data_dir() -> Path:
    """The per-user data folder: $XDG_DATA_HOME/pm1r, else ~/.local/share/pm1r."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "pm1r"


def _default_workers() -> int:
    return max(1, min(4, (os.cpu_count() or 2) - 1))


LIVE_RUNS_PER_CORE = 16  # what one core holds at real time, measured (docs/performance.md, "A classroom")


def default_max_live_runs() -> int:
    """Live runs at once by default: ``LIVE_RUNS_PER_CORE`` per core of this machine, at most 256."""
    return max(1, min(256, LIVE_RUNS_PER_CORE * (os.cpu_count() or 1)))


def _default_live_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


def _default_web_dir() -> Path:
    """The source checkout's web/ (beside server/): there for `make run` and editable installs."""
    return Path(__file__).resolve().parent.parent / "web"


class Settings(BaseSettings):
    """Where to listen, where to keep runs, how many workers, and the limits every request is held to."""

    model_config = SettingsConfigDict(env_prefix="PM1R_", extra="ignore", populate_by_name=True)

    host: str = Field("127.0.0.1", description="address to bind; 127.0.0.1 keeps the server on this machine")
    port: Annotated[int, Field(ge=0, le=65535)] = Field(8000, description="TCP port")
    data_dir: Path = Field(default_factory=default_data_dir, description="SQLite index and Parquet signals")
    workers: Annotated[int, Field(ge=1, le=64)] = Field(
        default_factory=_default_workers, description="processes in the batch pool"
    )
    warm_workers: bool = Field(True, description="start the batch pool and a spare live worker at start-up")
    preload_analysis: bool = Field(
        True, description="import python-control in a thread at start-up (2-4 s of CPU), so that the first analysis "
        "does not wait for it")
    web_dir: Path = Field(
        default_factory=_default_web_dir, description="the dashboard's files (index.html, node_modules/uplot); by "
        "default the source checkout's web/, which an installed wheel does not contain"
    )
    teacher_token: SecretStr | None = Field(
        None, validation_alias=AliasChoices("PM1R_TEACHER_TOKEN", "PM1R_API_TOKEN"),
        description="the teacher's Bearer token; setting it means class mode (PM1R_API_TOKEN is its old name; the "
        "server keeps only its SHA-256). Class mode without one: made at the first start, kept hashed in the data "
        "directory, the teacher's link printed once")
    mode: Literal["auto", "solo", "class"] = Field(
        "auto", description="solo: one person on this machine, nothing to log in to; class: a teacher, classes and "
        "students, every run its owner's; auto: class when a teacher token is set or the server listens beyond "
        "loopback, else solo")
    auth_failures_per_minute: Annotated[int, Field(ge=1, le=10_000)] = Field(
        20, description="wrong tokens one client address may present in a minute; beyond, 429 with Retry-After "
        "until the oldest is a minute old")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="origins allowed by CORS (comma-separated); none: CORS off"
    )

    max_live_runs: Annotated[int, Field(ge=1, le=256)] = Field(
        default_factory=default_max_live_runs, description="live runs at once (default: 16 per core, at most 256)"
    )
    live_runs_per_worker: Annotated[int, Field(ge=1, le=256)] = Field(
        16, description="live runs one live worker process hosts, paced by its one scheduler"
    )
    live_workers: Annotated[int, Field(ge=1, le=64)] = Field(
        default_factory=_default_live_workers, description="live worker processes kept started (default: one per "
        "core, at most 4); a new live run goes to the one with the fewest runs, and another starts when all are full"
    )
    max_queued_batch: Annotated[int, Field(ge=1, le=100_000)] = Field(64, description="batch runs waiting")
    max_lanes: Annotated[int, Field(ge=1, le=64)] = Field(8, description="lanes per run")
    max_duration: Annotated[float, Field(gt=0)] = Field(3600.0, description="simulated horizon per run [s]")
    max_samples: Annotated[int, Field(ge=1)] = Field(
        1_000_000, description="samples per run"
    )
    # memory: a running run keeps its latest samples in memory, older ones are read back from disk; exports
    # stream from the run's file, a bounded number at a time
    live_window_mb: Annotated[float, Field(ge=1, le=100_000)] = Field(
        32.0, description="megabytes of a running run's latest samples kept in memory (what streams and late "
        "joiners read); older ones are read back from its checkpoint parts on disk (docs/limits.md)"
    )
    max_concurrent_exports: Annotated[int, Field(ge=1, le=1000)] = Field(
        4, description="signal exports (GET /api/runs/{id}/signals) sent at once; beyond: 429"
    )
    max_realtime_factor: Annotated[float, Field(gt=0)] = Field(1000.0, description="fastest live pace")
    bulk_mb_per_s: Annotated[float, Field(gt=0, le=100_000)] = Field(
        16.0, description="pace of every bulk send together [MB/s]: the Rerun viewer's files and the recordings, "
        "whole or followed, share it in turn, so that a class opening the viewer at once leaves the live streams "
        "their time")
    max_followed_recordings: Annotated[int, Field(ge=1, le=4096)] = Field(
        256, description="running runs' recordings followed at once (recording.rrd?follow=true, a viewer each); "
        "beyond: 429")
    share_lifetime_s: Annotated[float, Field(ge=1, le=90 * 86400)] = Field(
        7 * 86400.0, description="how long a recording's share link works [s] (POST /api/runs/{id}/shares), unless "
        "revoked first")
    max_shares_per_run: Annotated[int, Field(ge=1, le=1000)] = Field(
        16, description="share links of one run that work at once; beyond: 429")
    max_events: Annotated[int, Field(ge=1, le=1_000_000)] = Field(
        1000, description="changes (PATCHes) one live run accepts; beyond: 409 (every change is kept with the run)"
    )
    max_record_bytes: Annotated[int, Field(ge=1024, le=1 << 30)] = Field(
        16 << 20, description="largest body of POST /api/identifications (a measured record, CSV in JSON) [bytes]: "
        "about 4 minutes at 1 kHz of t, u and y; parsed off the event loop, one at a time per student")
    max_body_bytes: Annotated[int, Field(ge=1024, le=1 << 30)] = Field(
        1 << 20, description="largest request body [bytes]; a larger one is refused with 413 before it is parsed"
    )

    # a student's fair share and the classroom's bounds (class mode, students only; solo and the teacher: none)
    max_live_runs_per_student: Annotated[int, Field(ge=1, le=256)] = Field(
        2, description="live runs one student may have at once (queued, running or paused); beyond: 429")
    max_live_wall_s: Annotated[float, Field(gt=0)] = Field(
        1800.0, description="a student's live run's wall-clock life, duration / realtime_factor [s]; a run or a "
        "change of pace beyond it: 422")
    idle_end_s: Annotated[float, Field(gt=0)] = Field(
        600.0, description="a student's live run paused by them, or with no stream watching it, this long [s] is "
        "ended (stopped); a pause by the teacher is not idleness")
    idle_check_s: Annotated[float, Field(gt=0, le=3600)] = Field(
        5.0, description="how often the idle live runs are looked for [s]: one ends at most this long after "
        "idle_end_s")
    max_sweeps_per_student: Annotated[int, Field(ge=1, le=10_000)] = Field(
        1, description="sweeps one student may have queued or running; beyond: 429")
    max_student_sweep_runs: Annotated[int, Field(ge=1)] = Field(
        10_000, description="runs in one sweep of a student (10,000 of the demo: about 66 s of CPU, a minute on the "
        "one sweep process of a 2-core server); beyond: 422")
    max_student_lane_samples: Annotated[int, Field(ge=1)] = Field(
        400_000, description="lanes x samples of one batch run of a student (the demo's 3 lanes for 120 s at 1 kHz "
        "is 360,000; held whole in its worker's memory, about 140 bytes per lane-sample; its file about 150 bytes "
        "and its recording about 260 bytes per lane-sample); beyond: 422")
    max_student_live_lane_samples: Annotated[int, Field(ge=1)] = Field(
        6_000_000, description="lanes x samples of one live run of a student (in memory only a window; on disk "
        "about 410 bytes per lane-sample, file and recording: 2.5 GB at most; the demo's 3 lanes at max_samples "
        "are 3,000,000); beyond: 422")

    frame_rate: Annotated[float, Field(gt=0, le=120)] = Field(30.0, description="stream frames per second")
    ws_compression: bool = Field(
        False, description="permessage-deflate on streams: about half the bytes for several times the CPU per frame"
    )
    client_queue: Annotated[int, Field(ge=1, le=10_000)] = Field(64, description="frames a slow client may lag")
    batch_chunk: Annotated[int, Field(ge=1)] = Field(20_000, description="samples per batch chunk")
    record: bool = Field(True, description="write a Rerun recording (.rrd) of every run beside its signals")
    rerun: bool = Field(False, description="start the bundled Rerun viewer (gRPC proxy and web viewer) on loopback")
    rerun_port: Annotated[int, Field(ge=1, le=65535)] = Field(9876, description="the bundled viewer's gRPC port")
    rerun_web_port: Annotated[int, Field(ge=1, le=65535)] = Field(9090, description="its web viewer's port")
    rerun_viewer_url: str | None = Field(None, description="a web viewer showing rerun_url (set by --rerun)")
    rerun_url: str | None = Field(
        None, description="a Rerun viewer or gRPC proxy that live runs also stream to, e.g. "
        "rerun+http://127.0.0.1:9876/proxy; a viewer that is down never blocks or fails a run"
    )

    sweep_workers: Annotated[int, Field(ge=1, le=256)] = Field(
        default_factory=_default_workers, description="local processes that run sweep chunks"
    )
    sweep_nice: Annotated[int, Field(ge=0, le=19)] = Field(
        15, description="niceness of the sweep processes, so that live runs keep their pace"
    )
    worker_nice: Annotated[int, Field(ge=0, le=19)] = Field(
        9, description="niceness of the processes of live and batch runs (not a rig's): the server's answers and "
        "streams come first, the live runs keep their pace on what is left (below sweep_nice)"
    )
    sweep_inline_samples: Annotated[int, Field(ge=0)] = Field(
        3_000_000, description="a sweep of at most this many lane-samples (runs x samples x lanes) runs in the "
        "server's process, where it starts at once, not niced: a fraction of a second of CPU (0: never)"
    )
    sweep_chunk: Annotated[int, Field(ge=1, le=100_000)] = Field(1000, description="most runs in one sweep chunk")
    max_sweep_runs: Annotated[int, Field(ge=1)] = Field(1_000_000, description="runs in one sweep")
    max_queued_sweeps: Annotated[int, Field(ge=1, le=10_000)] = Field(16, description="sweeps waiting or running")
    max_axis_values: Annotated[int, Field(ge=2, le=1_000_000)] = Field(
        4096, description="values over all the axes of one sweep (each is checked on its own before it is queued)"
    )
    max_sweep_fields: Annotated[int, Field(ge=1, le=1000)] = Field(
        16, description="axes plus Monte Carlo fields in one sweep"
    )
    max_tune_budget: Annotated[int, Field(ge=1)] = Field(
        5000, description="candidate runs in one tune (POST /api/tunes); beyond: 422")
    max_tunes_per_owner: Annotated[int, Field(ge=1, le=10_000)] = Field(
        2, description="tunes one owner (a student, the teacher, the solo user) may have queued or running; "
        "beyond: 429")
    max_queued_tunes: Annotated[int, Field(ge=1, le=10_000)] = Field(16, description="tunes waiting or running; "
                                                                    "beyond: 429")
    dask_address: str | None = Field(
        None, description="run sweeps on the Dask scheduler at this address (tcp://host:8786) instead of local "
        "processes; its workers need pm1r installed. pm1r sweep reads it too (--dask overrides it)"
    )
    dask_retries: Annotated[int, Field(ge=0, le=10)] = Field(
        2, description="times Dask runs a sweep chunk again after its task failed"
    )
    lessons_dir: Path | None = Field(
        None, description="a teacher's lesson files (*.yaml, *.json), offered beside the shipped lessons"
    )
    rigs: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="rigs this server may drive, comma-separated udp://HOST:PORT or "
        "serial:PATH (a live run's lane against one: POST /api/runs with rig); none by default"
    )
    rig_timeout_s: Annotated[float, Field(gt=0.0, le=60.0)] = Field(
        2.0, description="a run against a rig fails when the rig sends no sample for this long [s]"
    )
    @field_validator("teacher_token", mode="before")
    @classmethod
    def _empty_token_is_none(cls, value: object) -> object:
        # PM1R_TEACHER_TOKEN= (set but empty, as compose's ${PM1R_API_TOKEN:-} gives) means no token, not the empty one
        if isinstance(value, str) and not value.strip():
            return None
        return value

    @field_validator("rigs", mode="before")
    @classmethod
    def _split_rigs(cls, value: object) -> object:
        items = [r.strip() for r in value.split(",") if r.strip()] if isinstance(value, str) else value
        if not isinstance(items, list):
            return items
        out = []
        for item in items:
            try:  # one spelling of each (udp://localhost:9 and udp://localhost:0009 are one rig)
                out.append(str(parse_address(str(item))))
            except ValueError as exc:
                raise ValueError(f"rigs: {exc}") from None
        return out

    @field_validator("cors_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: object) -> object:
        if isinstance(value, str):
            return [o.strip() for o in value.split(",") if o.strip()]
        return value

    @model_validator(mode="after")
    def _runs_above_sweeps(self) -> Settings:
        if self.sweep_nice and self.worker_nice >= self.sweep_nice:
            raise ValueError(f"worker_nice = {self.worker_nice} with sweep_nice = {self.sweep_nice}: allowed "
                             "worker_nice < sweep_nice (the sweeps' processes yield to the live runs, which must keep "
                             "their pace)")
        return self

    @model_validator(mode="after")
    def _class_beyond_loopback(self) -> Settings:
        if self.mode == "solo" and not is_loopback(self.host):
            raise ValueError(f"mode = solo with host = {self.host}: serving beyond loopback needs class mode (a "
                             "teacher token and students' own tokens); use mode = class or auto, or host = 127.0.0.1")
        return self

    @property
    def class_mode(self) -> bool:
        """Class mode: asked for, or (auto) a teacher token is set or the server listens beyond loopback."""
        if self.mode != "auto":
            return self.mode == "class"
        return self.teacher_token is not None or not is_loopback(self.host)

    @property
    def limits(self) -> sim_core.Limits:
        """The limits sim_core validates every scenario and retune against."""
        return sim_core.Limits(max_duration=self.max_duration, max_samples=self.max_samples,
                               max_lanes=self.max_lanes)

    def limits_data(self) -> dict[str, float | int]:
        return {
            "max_live_runs": self.max_live_runs, "max_queued_batch": self.max_queued_batch,
            "max_lanes": self.max_lanes, "max_duration": self.max_duration, "max_samples": self.max_samples,
            "max_realtime_factor": self.max_realtime_factor, "max_sweep_runs": self.max_sweep_runs,
            "max_queued_sweeps": self.max_queued_sweeps, "max_axis_values": self.max_axis_values,
            "max_sweep_fields": self.max_sweep_fields, "max_events": self.max_events,
            "max_body_bytes": self.max_body_bytes, "max_record_bytes": self.max_record_bytes,
            # a student's share (class mode): the dashboard says them before a request is refused
            "max_live_runs_per_student": self.max_live_runs_per_student, "max_live_wall_s": self.max_live_wall_s,
            "idle_end_s": self.idle_end_s, "max_sweeps_per_student": self.max_sweeps_per_student,
            "max_student_sweep_runs": self.max_student_sweep_runs,
            "max_student_lane_samples": self.max_student_lane_samples,
            "max_student_live_lane_samples": self.max_student_live_lane_samples,
            "max_tune_budget": self.max_tune_budget, "max_tunes_per_owner": self.max_tunes_per_owner,
            "max_queued_tunes": self.max_queued_tunes,
        }
