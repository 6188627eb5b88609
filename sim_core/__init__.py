"""pm1r's numeric core: the PM1R plant, ADRC, MFC and PD/PID, fixed-step solvers, scenarios and metrics.

    >>> from sim_core import preset, simulate
    >>> result = simulate(preset("C2", overrides={"lanes.adrc.omega": 200}))
    >>> result.lanes["adrc"].metrics["iae"]
"""

from . import _simd  # noqa: F401  (first: it sets numba's CPU features before any kernel is compiled)
from ._errors import shown
from ._overrides import apply_overrides, lookup, parse_assignment
from .batch import simulate_many
from .exceptions import Pm1rError, RunStateError, ScenarioError, UnknownPresetError
from .metrics import METRICS, UNITS, lane_metrics
from .presets import DEFAULT_PRESET, PRESETS, preset
from .readable import simulate_readable
from .results import SIGNALS, BlockRows, Chunk, LaneResult, Result
from .run import Run, simulate
from .scenario import Limits, Scenario, validate, with_overrides
from .sweep import Sweep, SweepResult, run_sweep
from .warmup import warm_up

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_PRESET", "METRICS", "PRESETS", "SIGNALS", "UNITS", "BlockRows", "Chunk", "LaneResult", "Limits",
    "Pm1rError",
    "Result", "Run", "RunStateError", "Scenario", "ScenarioError", "Sweep", "SweepResult", "UnknownPresetError",
    "lane_metrics", "preset", "run_sweep", "simulate", "simulate_many", "simulate_readable", "validate",
    "warm_up", "with_overrides",
    "apply_overrides", "lookup", "parse_assignment",  # the dotted-path overrides, for the CLI and the lessons
    "shown",  # a value as an error message quotes it, bounded whatever its size (the API's errors too)
]
