"""Tuning a lane: search its gains for the lowest run metric under limits on the run and on its linearised loop.

    >>> from sim_core import preset
    >>> from sim_core.tune import parse_constraint, tune
    >>> result = tune(preset("C1-motor"), "adrc", {"lanes.adrc.omega": (50, 1500), "lanes.adrc.kp": (1, 1e4)},
    ...               objective="iae", constraints=[parse_constraint("tv_u<50")], budget=400, seed=1)
    >>> result.best, result.feasible, result.metrics["iae"]

Candidates run a batch at a time through the batch path (``simulate_many``); the optimiser is differential
evolution with feasibility-first selection (``search``). The package, one noun a module: ``space`` (the searched
fields and their scales), ``constraints`` (what may be asked and how far a candidate is from it), ``loop`` (the
figures of a candidate's linearised loop), ``result`` (``TuneResult``, and the Pareto front of its candidates)
and ``search`` (``tune``).
"""

from .constraints import (
    CONSTRAINT_FORMS,
    LOOP_DESCRIPTIONS,
    LOOP_QUANTITIES,
    QUANTITIES,
    Constraint,
    check_objective,
    parse_constraint,
)
from .loop import LoopFigures, loop_figures
from .result import BatchRecord, Candidates, TuneResult, pareto_front
from .search import Progress, population_size, tune
from .space import PARAM_FORMS, Param, Space, default_ranges, make_space, parse_param

__all__ = ["CONSTRAINT_FORMS", "LOOP_DESCRIPTIONS", "LOOP_QUANTITIES", "PARAM_FORMS", "QUANTITIES", "BatchRecord",
           "Candidates", "Constraint", "LoopFigures", "Param", "Progress", "Space", "TuneResult", "check_objective",
           "default_ranges", "loop_figures", "make_space", "pareto_front", "parse_constraint", "parse_param",
           "population_size", "tune"]
