"""The messages between the server and its worker processes: one frozen dataclass per message.

Commands go from the server (``server.workers.pool``) to a worker (``server.workers.process``) down one
pipe; reports come back up another. Both sides dispatch with ``match`` on the class. Every message pickles as
its class and its fields, no more than the dict it replaces: chunks of samples cross at up to a frame rate.

Commands (server -> worker): ``Start`` a job, then while it runs ``Patch``, ``Pause``, ``Resume``, ``Rate``
and ``Stop``, each with a request id ``req`` that its ``Reply`` carries back and the ``run`` it is for (a live
worker hosts many runs); ``Exit`` at any time.

Reports (worker -> server): ``Loading`` (whether it compiles the kernels), ``Ready``, then per job
``Started``, ``Samples`` (one chunk of every lane's signals), ``Reply`` (to a command) and ``Ended``. A live
worker sends the chunks of every run due in one tick of its scheduler as one ``Frames``: one pickle and one
pipe write per tick rather than per run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, NotRequired, TypeAlias, TypedDict

import numpy as np
from numpy.typing import NDArray

import sim_core

# the payloads are dicts with declared keys, not classes: they are JSON as they are, kept in the store's rows
# and sent to the browsers without a conversion

JSONValue: TypeAlias = "str | int | float | bool | None | list[JSONValue] | dict[str, JSONValue]"
Overrides: TypeAlias = dict[str, JSONValue]  # dotted path -> its value (``sim_core._overrides``)


class LaneState(TypedDict):
    """One lane's report: its controller, status (running, completed or diverged), when it diverged [s] and its
    metrics so far (None: not finite)."""

    controller: str
    status: str
    diverged_at: float | None
    metrics: dict[str, float | None]


LaneReport: TypeAlias = dict[str, LaneState]  # lane -> its report


class RigSummary(TypedDict):
    """A rig run's exchange so far: the lane and the rig's address, the periods the rig reported (``samples``),
    its deadline misses (periods its watchdog applied 0 V to), samples lost on the way, datagrams or lines that
    were no message, and the round trips it measured [s] (median, p99, max; None: none yet)."""

    lane: str
    address: str
    samples: int
    misses: int
    lost: int
    garbage: int
    rtt_s: dict[str, float | None]


class Event(TypedDict):
    """A run's event at simulated time ``t`` [s], from ``sample`` on: a change (its ``overrides``), a
    ``warning``, or a rig run's summary at its end (``rig``)."""

    t: float
    sample: int
    overrides: NotRequired[Overrides]
    warning: NotRequired[str]
    rig: NotRequired[RigSummary]


@dataclass(frozen=True)
class Change:
    """A change the server has checked (``sim_core.run.retuned``): its ``overrides`` and the run's
    ``scenario`` with them. The worker applies it as it is (``Run.apply``), without validating it again."""

    overrides: Overrides
    scenario: sim_core.Scenario


# ------------------------------------------------------------------------------- server -> worker


@dataclass(frozen=True)
class RigSpec:
    """Run lane ``lane`` against the rig at ``address`` (``udp://HOST:PORT`` or ``serial:PATH``), in a worker
    of its own paced by the rig's clock; ``timeout``: the longest wait for one of its samples [s]."""

    lane: str
    address: str
    timeout: float = 2.0


@dataclass(frozen=True)
class Start:
    """Run a job: ``scenario`` as created, with ``changes`` (those accepted while it was queued) applied before
    its first sample. A live job is paced to ``realtime_factor`` in chunks of one frame of wall time;
    a batch job goes as fast as it can in chunks of ``batch_chunk`` samples. ``once``: exit after it."""

    run: str
    scenario: sim_core.Scenario
    limits: sim_core.Limits
    mode: Literal["live", "batch"]
    changes: tuple[Change, ...] = ()
    realtime_factor: float | None = None
    frame_rate: float = 30.0
    batch_chunk: int = 20_000
    once: bool = False
    recording: str | None = None  # where the job's Rerun recording goes (None: no recording)
    rerun_url: str | None = None  # a live viewer to stream the recording to as well
    rig: RigSpec | None = None  # a live job one of whose lanes runs against a rig as well
    nice: int = 0  # the worker runs this much below the server's priority from this job on (not a rig's)


@dataclass(frozen=True)
class Patch:
    """Apply a checked change from the run's next sample (``Run.apply``)."""

    req: int
    change: Change
    run: str = ""


@dataclass(frozen=True)
class Pause:
    req: int
    run: str = ""


@dataclass(frozen=True)
class Resume:
    req: int
    run: str = ""


@dataclass(frozen=True)
class Rate:
    """Pace the live job to a new realtime factor from now on."""

    req: int
    realtime_factor: float
    run: str = ""


@dataclass(frozen=True)
class Stop:
    """End the job where it is (its ``Ended`` says ``stopped``)."""

    req: int
    run: str = ""


@dataclass(frozen=True)
class Exit:
    """Leave: stop a running job where it is, complete its recording, and exit without an ``Ended``."""


JobCommand: TypeAlias = Patch | Pause | Resume | Rate | Stop
Command: TypeAlias = Start | JobCommand | Exit

# ------------------------------------------------------------------------------- worker -> server


@dataclass(frozen=True)
class Loading:
    """The worker has started; ``compiling``: numba's cache has no kernels for this machine, it compiles them."""

    compiling: bool


@dataclass(frozen=True)
class Ready:
    """The kernels and Rerun are loaded: the worker takes a ``Start``."""

    pid: int


@dataclass(frozen=True)
class Started:
    """The job's pace began at ``wall`` (the worker's clock, seconds since the epoch): its t = 0."""

    run: str
    pid: int
    t: float
    wall: float


RIG_ROWS = {"t": "s", "rtt": "s", "flags": "1", "residual": "rad", "u_rig": "V"}  # a rig's extras per sample:
# the round trip it measured, its flags, y_rig - y_twin (the simulated lane's y) and the voltage it applied


@dataclass(frozen=True)
class RigRows:
    """A rig's extras of samples ``k0 .. k0 + n - 1`` in one ``(len(RIG_ROWS), n)`` block, and its summary so far
    (the rig says a period's round trip in the next sample: these rows lag the lane's by a sample)."""

    k0: int
    block: NDArray[np.float64]
    summary: RigSummary


@dataclass(frozen=True)
class Samples:
    """Samples ``k0 .. k0 + n - 1`` of every lane in one ``(lanes, len(SIGNALS), n)`` block (lanes in the order
    of the scenario's, rows in that of ``sim_core.SIGNALS``: one array to pickle and to keep, not one per lane),
    the simulated time reached and each lane's report so far (None: as in the last chunk that had one; a live
    job sends it a few times a second, on every change of status, and with its last)."""

    run: str
    k0: int
    n: int
    block: NDArray[np.float64]
    t: float
    lanes: LaneReport | None
    rig: RigRows | None = None  # a rig run's: its extras (its lane's rows are in the block, the last lane)


@dataclass(frozen=True)
class Reply:
    """The answer to the command ``req``: ``ok`` or an ``error``; ``t`` the simulated time it took effect at and
    ``sample`` the first sample it applies to (a ``Patch``'s event, with the change the server sent); ``run`` that
    of the command."""

    req: int
    ok: bool
    error: str = ""
    t: float | None = None
    sample: int | None = None
    run: str = ""


@dataclass(frozen=True)
class Frames:
    """The chunks of every live run that one tick of a live worker's scheduler advanced, in the order of that
    tick (each run's chunks arrive in order, one ``Frames`` after another)."""

    samples: tuple[Samples, ...]


@dataclass(frozen=True)
class Ended:
    """The job's end: its final status, a message, and (None for a job that crashed) the time reached, the
    lanes' final report, the run's events, and when it stopped advancing (the worker's clock, seconds since the
    epoch: its recording is completed after that, and a worker ending several runs at once ends them in turn)."""

    run: str
    status: str
    message: str
    t: float | None = None
    lanes: LaneReport | None = None
    events: list[Event] | None = field(default=None)
    wall: float | None = None


Report: TypeAlias = Loading | Ready | Started | Samples | Frames | Reply | Ended

__all__ = ["Change", "Command", "Ended", "Event", "Exit", "Frames", "JobCommand", "JSONValue", "LaneReport",
           "LaneState", "Loading", "Overrides", "Patch", "Pause", "RIG_ROWS", "Rate", "Ready", "Reply", "Report",
           "Resume", "RigRows", "RigSpec", "RigSummary", "Samples", "Start", "Started", "Stop"]
